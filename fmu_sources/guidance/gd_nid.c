/*
 * gd_nid.c -- NID fast loop (see gd_nid.h and docs/guidance.md).
 *
 * Differentiating Eq. (7) for Y = (Theta, Phi, Psi), with s/c/t = sin/cos/tan:
 *   Theta' = Q cPhi - R sPhi
 *   Phi'   = P + (Q sPhi + R cPhi) tTheta
 *   Psi'   = (Q sPhi + R cPhi) / cTheta
 *   Y'' = J w' + J' w, with
 *   (J' w)_Theta = -Phi' (Q sPhi + R cPhi)
 *   (J' w)_Phi   =  Phi' (Q cPhi - R sPhi) tTheta + Theta' (Q sPhi + R cPhi) / cTheta^2
 *   (J' w)_Psi   =  Phi' (Q cPhi - R sPhi) / cTheta + Theta' (Q sPhi + R cPhi) tTheta / cTheta
 * (the Appendix's A'_Theta, A'_Phi, A'_Psi, with A_1^1 = Theta', A_1^3 = Psi', A_1^4 = Phi').
 */
#include "gd_nid.h"

#include <math.h>
#include <string.h>

#include "fmu_linalg.h"
#include "fmu_vec.h"

#define GD_NID_DELTA 1e-3 /* rad: surface increment for B_w */

void gd_nid_kinematics(double phi, double theta, const double w[3], double J[9], double ydot[3], double jdw[3]) {
    double sp = sin(phi), cp = cos(phi), ct = cos(theta), tt = tan(theta);
    double qs = w[1] * sp + w[2] * cp; /* Q sPhi + R cPhi */
    double qc = w[1] * cp - w[2] * sp; /* Q cPhi - R sPhi */
    J[0] = 0.0; J[1] = cp;      J[2] = -sp;
    J[3] = 1.0; J[4] = sp * tt; J[5] = cp * tt;
    J[6] = 0.0; J[7] = sp / ct; J[8] = cp / ct;
    ydot[0] = qc;
    ydot[1] = w[0] + qs * tt;
    ydot[2] = qs / ct;
    jdw[0] = -ydot[1] * qs;
    jdw[1] = ydot[1] * qc * tt + ydot[0] * qs / (ct * ct);
    jdw[2] = ydot[1] * qc / ct + ydot[0] * qs * tt / ct;
}

int gd_nid_step(const GdModel *m, const double x[AF_NX], const double yref[3], const GdNidGains *g, GdNid *o) {
    double phi, theta, psi, J[9], jdw[3], wd0[3], bw[9], xp[AF_NX], wdp[3], act[3], rhs[3], pinv[9], y[3];
    double e[3], sol[3];
    int i, j, rank = 0;
    const double *w = &x[AF_X_P];

    fv_quat_to_euler(&x[AF_X_Q0], &phi, &theta, &psi);
    if (gd_model_wdot(m, x, wd0) != 0) return 1;
    for (j = 0; j < 3; j++) { /* B_w: internal model's angular acceleration per radian of surface j */
        memcpy(xp, x, sizeof(xp));
        xp[AF_X_DE + j] += GD_NID_DELTA;
        if (gd_model_wdot(m, xp, wdp) != 0) return 1;
        for (i = 0; i < 3; i++) bw[3 * i + j] = (wdp[i] - wd0[i]) / GD_NID_DELTA;
    }
    gd_nid_kinematics(phi, theta, w, J, o->ydot, jdw);
    act[0] = x[AF_X_DE];
    act[1] = x[AF_X_DA];
    act[2] = x[AF_X_DR];
    /* angular acceleration with the surfaces at zero: w_dot(x) - B_w delta_actual */
    for (i = 0; i < 3; i++) wd0[i] -= bw[3 * i] * act[0] + bw[3 * i + 1] * act[1] + bw[3 * i + 2] * act[2];
    fla_matvec(3, 3, J, wd0, o->astar);
    for (i = 0; i < 3; i++) o->astar[i] += jdw[i];
    fla_matmul(3, 3, 3, J, bw, o->bstar);

    y[0] = theta;
    y[1] = phi;
    y[2] = psi;
    e[0] = y[0] - yref[0];
    e[1] = y[1] - yref[1];
    e[2] = fv_wrap_pi(y[2] - yref[2]);
    for (i = 0; i < 3; i++) {
        o->v[i] = -g->P1[i] * o->ydot[i] - g->P0[i] * e[i]; /* Eq. (38) */
        rhs[i] = o->v[i] - o->astar[i];
    }
    if (fla_pinv(3, 3, o->bstar, g->pinv_rtol, pinv, &rank) != FLA_OK) return 2;
    fla_matvec(3, 3, pinv, rhs, sol); /* Eq. (31) */
    o->rank = rank;
    o->saturated = 0;
    for (i = 0; i < 3; i++) {
        double c;
        if (!isfinite(sol[i])) return 3;
        /* the servo d(delta)/dt = (cmd - delta)/tau lags the inverse's demand: lead by tau d/dt */
        c = sol[i];
        if (o->have_des && g->dt > 0.0) c += g->servo_tau[i] * (sol[i] - o->des[i]) / g->dt;
        o->des[i] = sol[i];
        o->cmd[i] = fv_clamp(c, g->lo[i], g->hi[i]);
        if (o->cmd[i] != c) o->saturated |= 1 << i;
    }
    o->have_des = 1;
    return 0;
}
