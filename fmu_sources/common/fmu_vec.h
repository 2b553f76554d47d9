/*
 * fmu_vec.h -- small vector, 3x3 matrix and quaternion helpers, and a generic fixed-step RK4 over a
 * flat double array. Pure functions on caller-owned arrays: no global state, no allocation.
 *
 * Conventions (Stevens & Lewis, "Aircraft Control and Simulation", 2nd ed., section 1.3):
 *  - quaternion q = (q0, q1, q2, q3), scalar first, rotating NED into body: the direction cosine
 *    matrix C_bn = fv_quat_to_dcm(q) maps NED components to body components (v_b = C_bn v_n);
 *  - Euler angles are the 3-2-1 sequence (psi about z, theta about y, phi about x);
 *  - 3x3 matrices are row-major double[9].
 */
#ifndef FMU_VEC_H
#define FMU_VEC_H

/* Largest state dimension fv_rk4_step accepts (its stage buffers live on the stack). */
#define FV_RK4_MAX 64

void fv_cross(const double a[3], const double b[3], double out[3]);
double fv_dot(const double a[3], const double b[3]);
double fv_norm(const double a[3]);

/* out = A x and out = A^T x for a row-major 3x3 A. out must not alias x. */
void fv_mat3_mul_vec(const double A[9], const double x[3], double out[3]);
void fv_mat3_tmul_vec(const double A[9], const double x[3], double out[3]);

/* C_bn (NED -> body) from a quaternion; q need not be unit length (it is normalised on the fly). */
void fv_quat_to_dcm(const double q[4], double C[9]);
/* Unit quaternion from 3-2-1 Euler angles. */
void fv_quat_from_euler(double phi, double theta, double psi, double q[4]);
/* 3-2-1 Euler angles of a (not necessarily unit) quaternion; theta in [-pi/2, pi/2], psi in (-pi, pi]. */
void fv_quat_to_euler(const double q[4], double *phi, double *theta, double *psi);
/* Quaternion rate qdot = 0.5 q (x) (0, w) for body rates w = (p, q, r). */
void fv_quat_rate(const double q[4], const double w[3], double qdot[4]);
/* Scale q to unit length; returns 0 if |q| is zero or not finite (q left unchanged). */
int fv_quat_normalize(double q[4]);

/* Wrap an angle into (-pi, pi]. */
double fv_wrap_pi(double a);
/* Clamp x into [lo, hi]. */
double fv_clamp(double x, double lo, double hi);

/* Derivative callback: xdot = f(t, x) for a flat state of n doubles. Returns 0 on success; a nonzero
 * value aborts the step and is returned by fv_rk4_step. */
typedef int (*fv_deriv_fn)(void *ctx, double t, const double *x, double *xdot);

/* One classical 4th-order Runge-Kutta step of size h, in place on x[0..n-1] (n <= FV_RK4_MAX).
 * Returns 0, -1 if n is out of range, or the callback's nonzero code (x is then unchanged). */
int fv_rk4_step(fv_deriv_fn f, void *ctx, int n, double t, double h, double *x);

#endif
