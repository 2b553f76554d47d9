/*
 * gd_ikp.h -- slow time-scale loop: the inverse kinematics problem (paper Section IV, Eqs. 13-26).
 *
 * From the reference R^D, V^D, a^D and the aircraft's position and velocity it computes the corrected
 * wind-axis angles, the specific force the aircraft needs in wind axes, the angle of attack, thrust
 * and elevator that produce it on the internal model (a direct trim of the force and pitch-moment
 * balance), and the steady-state attitudes Phi_bar, Theta_bar, Psi_bar of Eq. (26) with beta = 0.
 * Every equation, and where the paper's OCR text was corrected, is in docs/guidance.md.
 */
#ifndef GD_IKP_H
#define GD_IKP_H

#include "gd_model.h"

typedef struct {
    double K_L; /* rad/m: heading correction per metre of lateral deviation (Eq. 21) */
    double K_V; /* rad/m: flight-path correction per metre of vertical deviation (Eq. 22) */
    double K_S; /* 1/s: speed correction per metre of along-track error (extension) */
    double tau_v; /* s: time constant that turns the velocity onto the corrected one (extension) */
    double dpsi_max; /* rad: bound on |Delta Psi_w| */
    double dgam_max; /* rad: bound on |Delta Theta_w| */
    double dv_max; /* m/s: bound on the speed correction */
    double n_max; /* admissible load factor: |specific force| <= n_max g */
    double g; /* m/s^2 */
} GdIkpGains;

typedef struct {
    /* kinematics (Eqs. 16-25); the plan is ground-referenced, the wind axes air-relative */
    double v_des; /* |V^D|, ground speed of the reference, m/s (Eq. 16) */
    double psi_w, theta_w; /* desired ground track and ground flight-path angle (Eqs. 17-18), rad */
    double psi_wc, theta_wc; /* wind axes of the corrected air-relative velocity V^C - W, rad */
    double v_cmd; /* corrected ground speed, m/s */
    double ld, vd, at; /* lateral (Eq. 19), vertical (Eq. 20), along-track deviations, m */
    double f_ned[3]; /* specific force after the ALF bound, NED, m/s^2 (Eq. 13) */
    double f_xw, f_yw, f_zw; /* wind-axis specific force (Eqs. 23-25), m/s^2 */
    double phi_w; /* wind-axis bank (Eq. 24), rad */
    int alf_limited; /* 1 when the ALF bound was active */
    double w_turn[3]; /* angular velocity of the corrected velocity vector, NED, rad/s */
    /* aerodynamics and attitude */
    double alpha, thrust, de_trim; /* rad, N, rad */
    double w_body[3]; /* steady body rates used in the trim, rad/s */
    double phi, theta, psi; /* Eq. (26), rad */
    int iterations; /* Newton iterations of the trim */
    int converged; /* 1 when the trim residuals met the tolerance */
    /* wind (appended: the layout above is shared with the tests' ctypes mirror) */
    double psi_gc, theta_gc; /* corrected ground track and ground flight-path angle (Eqs. 21-22), rad */
    double v_air_cmd; /* |V^C - W|: commanded airspeed, m/s */
    double wind[3]; /* wind used (NED air-mass velocity), m/s */
} GdIkp;

/* Kinematic part, Eqs. (13)-(25): RD, VD, aD the ground-referenced plan, R, V the aircraft's NED
 * position and inertial velocity, wind the (estimated, steady) air-mass velocity in NED (NULL = still
 * air). The corrections of Eqs. (19)-(22) act on the ground track; the wind axes are those of the
 * corrected air-relative velocity V^C - W (docs/guidance.md, "Wind"). f_yw is the side specific force
 * to keep (0 for beta = 0). */
void gd_ikp_kinematics(const GdIkpGains *k, const double RD[3], const double VD[3], const double aD[3],
                       const double R[3], const double V[3], const double *wind, double f_yw, GdIkp *o);

/* Angle of attack, thrust and trim elevator from f_xw, f_zw at the current airspeed and altitude
 * (Newton on the internal model, warm-started from o->alpha, o->thrust, o->de_trim), then the
 * attitudes of Eq. (26). o->w_turn, resolved in body axes with the previous attitude (o->phi, theta,
 * psi), gives the steady body rates of the trim's rate terms. */
void gd_ikp_solve(const GdModel *m, double airspeed, double altitude, GdIkp *o);

/* Eq. (26) with beta = 0: body attitude from the wind axes (psi_wc, theta_wc, phi_w) and alpha. */
void gd_ikp_attitude(double psi_w, double theta_w, double phi_w, double alpha, double *phi, double *theta, double *psi);

#endif
