/*
 * gd_nid.h -- fast time-scale loop: nonlinear inverse dynamics on Y = (Theta, Phi, Psi) (paper
 * Section V.A, Eqs. 27-38; derivation of A*, B* in docs/guidance.md, "NID").
 *
 *   Y''  = A* + B* Delta_m                          (Eqs. 29, 37)
 *   v    = -P1 Y' - P0 (Y - Y^D)                     (Eqs. 32, 38; Psi error wrapped to (-pi, pi])
 *   Delta_m = B*^+ (v - A*)                          (Eq. 31 with G = B*^+, F = B*^+ A*)
 *   cmd = Delta_m + tau_s (Delta_m - Delta_m_prev) / dt   (first-order servo lag inverted; extension)
 * with A*, B* from the internal model: A* = J (w_dot(x) - B_w delta) + J_dot w, B* = J B_w, where
 * J is the Euler kinematics of Eq. (7), w_dot the internal model's angular acceleration at the
 * measured state and B_w = d w_dot / d delta by one-sided differences at the actual surfaces.
 *
 * Sideslip mode (gains.sideslip): the third output is beta with the target 0 -- the rudder coordinates
 * (turn coordinator / yaw damper of transport autopilots), the heading follows from the IKP's bank:
 *   beta'' = A_beta + B_beta Delta_m,  v_beta = -P1 beta' - P0 beta
 * with A_beta, B_beta by differences of beta'(x) along the internal model's state derivative.
 *
 * Roll by sideslip (beta_roll_max > 0): when the aileron demand exceeds its limit, the roll acceleration
 * it cannot give, dPhi'' = B*_Phi,da (da_demand - da_limit), is asked of the dihedral effect: the rudder's
 * sideslip target becomes beta + dPhi'' / (dPhi''/dbeta) (the sideslip at which the saturated aileron
 * would suffice, dPhi''/dbeta from the internal model), bounded by beta_roll_max and low-passed with
 * beta_roll_tau; without saturation it decays to 0 (coordinated flight). Cross-controlled flight is how
 * pilots hold the wings level when the ailerons run out (crosswind decrab, engine-out).
 */
#ifndef GD_NID_H
#define GD_NID_H

#include "gd_model.h"

typedef struct {
    double P1[3], P0[3]; /* prescribed dynamics per axis (Theta, Phi, Psi): 1/s and 1/s^2 */
    double pinv_rtol; /* singular values below rtol * s_max are dropped in B*^+ */
    double lo[3], hi[3]; /* command limits (elevator, aileron, rudder), rad */
    double servo_tau[3]; /* servo time constants to compensate (0 = none), s */
    double dt; /* fast-loop sample period, s (for the servo compensation) */
    int sideslip; /* 1: third output is the sideslip beta -> 0 (turn coordination) instead of Psi */
    double beta_roll_max; /* sideslip mode: largest sideslip the rudder may hold for roll when the aileron is
                           * at its limit (dihedral effect as a second roll effector), rad; 0 = off */
    double beta_roll_tau; /* time constant of that sideslip target, s */
} GdNidGains;

typedef struct {
    double ydot[3]; /* Theta', Phi', Psi' (Eq. 7) */
    double astar[3]; /* A* (Eq. 37) */
    double bstar[9]; /* B* row-major, rows Theta, Phi, Psi; columns elevator, aileron, rudder */
    double v[3]; /* prescribed Y'' (Eq. 38) */
    double des[3]; /* surface positions the inverse asks for, Eq. (31), rad */
    double cmd[3]; /* commands after the servo compensation and the limits, rad */
    int have_des; /* des holds the previous sample (servo compensation) */
    int rank; /* numerical rank of B* */
    int saturated; /* bit i set when command i hit a limit */
    double beta, beta_dot; /* internal model's sideslip and its rate at the last sample (sideslip mode) */
    double beta_target; /* rudder's sideslip target: 0, or the roll-helping sideslip under aileron saturation */
} GdNid;

/* One NID sample at the internal-model state x (gd_model_state) with reference yref = (Theta_bar,
 * Phi_bar, Psi_bar). Returns 0, or nonzero when the internal model or the pseudo-inverse failed (the
 * previous command should then be held). */
int gd_nid_step(const GdModel *m, const double x[AF_NX], const double yref[3], const GdNidGains *g, GdNid *o);

/* Euler-angle rates and their time-derivative terms: ydot = J w, jdw = J_dot w, J row-major 3x3
 * (rows Theta, Phi, Psi). Exposed for the tests. */
void gd_nid_kinematics(double phi, double theta, const double w[3], double J[9], double ydot[3], double jdw[3]);

#endif
