/*
 * fmu_vec.c -- vector, 3x3, quaternion and RK4 helpers (see fmu_vec.h for conventions).
 * Quaternion formulas: Stevens & Lewis, Aircraft Control and Simulation, 2nd ed., Eqs. (1.3-33)
 * (DCM), (1.3-36) (from Euler angles) and (1.3-35) (kinematics).
 */
#include <math.h>
#include <string.h>
#include "fmu_vec.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

void fv_cross(const double a[3], const double b[3], double out[3]) {
    double x = a[1] * b[2] - a[2] * b[1];
    double y = a[2] * b[0] - a[0] * b[2];
    double z = a[0] * b[1] - a[1] * b[0];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

double fv_dot(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

double fv_norm(const double a[3]) { return sqrt(fv_dot(a, a)); }

void fv_mat3_mul_vec(const double A[9], const double x[3], double out[3]) {
    out[0] = A[0] * x[0] + A[1] * x[1] + A[2] * x[2];
    out[1] = A[3] * x[0] + A[4] * x[1] + A[5] * x[2];
    out[2] = A[6] * x[0] + A[7] * x[1] + A[8] * x[2];
}

void fv_mat3_tmul_vec(const double A[9], const double x[3], double out[3]) {
    out[0] = A[0] * x[0] + A[3] * x[1] + A[6] * x[2];
    out[1] = A[1] * x[0] + A[4] * x[1] + A[7] * x[2];
    out[2] = A[2] * x[0] + A[5] * x[1] + A[8] * x[2];
}

void fv_quat_to_dcm(const double q[4], double C[9]) {
    double q0 = q[0], q1 = q[1], q2 = q[2], q3 = q[3];
    double n = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3;
    double s = (n > 0.0) ? 1.0 / n : 1.0; /* C(q)/|q|^2 is orthogonal for any nonzero q */
    C[0] = s * (q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3);
    C[1] = s * 2.0 * (q1 * q2 + q0 * q3);
    C[2] = s * 2.0 * (q1 * q3 - q0 * q2);
    C[3] = s * 2.0 * (q1 * q2 - q0 * q3);
    C[4] = s * (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3);
    C[5] = s * 2.0 * (q2 * q3 + q0 * q1);
    C[6] = s * 2.0 * (q1 * q3 + q0 * q2);
    C[7] = s * 2.0 * (q2 * q3 - q0 * q1);
    C[8] = s * (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3);
}

void fv_quat_from_euler(double phi, double theta, double psi, double q[4]) {
    double cf = cos(0.5 * phi), sf = sin(0.5 * phi);
    double ct = cos(0.5 * theta), st = sin(0.5 * theta);
    double cp = cos(0.5 * psi), sp = sin(0.5 * psi);
    q[0] = cf * ct * cp + sf * st * sp;
    q[1] = sf * ct * cp - cf * st * sp;
    q[2] = cf * st * cp + sf * ct * sp;
    q[3] = cf * ct * sp - sf * st * cp;
}

void fv_quat_to_euler(const double q[4], double *phi, double *theta, double *psi) {
    double C[9];
    fv_quat_to_dcm(q, C);
    double s = -C[2];
    if (s > 1.0) s = 1.0;
    if (s < -1.0) s = -1.0;
    *theta = asin(s);
    *phi = atan2(C[5], C[8]);
    *psi = atan2(C[1], C[0]);
}

void fv_quat_rate(const double q[4], const double w[3], double qdot[4]) {
    double p = w[0], r_q = w[1], r = w[2];
    qdot[0] = 0.5 * (-p * q[1] - r_q * q[2] - r * q[3]);
    qdot[1] = 0.5 * (p * q[0] + r * q[2] - r_q * q[3]);
    qdot[2] = 0.5 * (r_q * q[0] - r * q[1] + p * q[3]);
    qdot[3] = 0.5 * (r * q[0] + r_q * q[1] - p * q[2]);
}

int fv_quat_normalize(double q[4]) {
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(n > 0.0) || !isfinite(n)) return 0;
    for (int i = 0; i < 4; i++) q[i] /= n;
    return 1;
}

double fv_wrap_pi(double a) {
    if (a > -M_PI && a <= M_PI) return a;
    a = fmod(a + M_PI, 2.0 * M_PI);
    if (a <= 0.0) a += 2.0 * M_PI;
    return a - M_PI;
}

double fv_clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

int fv_rk4_step(fv_deriv_fn f, void *ctx, int n, double t, double h, double *x) {
    double k1[FV_RK4_MAX], k2[FV_RK4_MAX], k3[FV_RK4_MAX], k4[FV_RK4_MAX], xt[FV_RK4_MAX];
    int rc;
    if (n <= 0 || n > FV_RK4_MAX) return -1;
    if ((rc = f(ctx, t, x, k1)) != 0) return rc;
    for (int i = 0; i < n; i++) xt[i] = x[i] + 0.5 * h * k1[i];
    if ((rc = f(ctx, t + 0.5 * h, xt, k2)) != 0) return rc;
    for (int i = 0; i < n; i++) xt[i] = x[i] + 0.5 * h * k2[i];
    if ((rc = f(ctx, t + 0.5 * h, xt, k3)) != 0) return rc;
    for (int i = 0; i < n; i++) xt[i] = x[i] + h * k3[i];
    if ((rc = f(ctx, t + h, xt, k4)) != 0) return rc;
    for (int i = 0; i < n; i++) x[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    return 0;
}
