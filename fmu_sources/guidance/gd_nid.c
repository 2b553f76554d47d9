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
    J[0] = 0.0;
    J[1] = cp;
    J[2] = -sp;
    J[3] = 1.0;
    J[4] = sp * tt;
    J[5] = cp * tt;
    J[6] = 0.0;
    J[7] = sp / ct;
    J[8] = cp / ct;
    ydot[0] = qc;
    ydot[1] = w[0] + qs * tt;
    ydot[2] = qs / ct;
    jdw[0] = -ydot[1] * qs;
    jdw[1] = ydot[1] * qc * tt + ydot[0] * qs / (ct * ct);
    jdw[2] = ydot[1] * qc / ct + ydot[0] * qs * tt / ct;
}

/* The internal model's state rate at x, with the surfaces commanded where they are (no wind inside). */
static int gd_nid_rates(const GdModel *m, const double x[AF_NX], double xdot[AF_NX]) {
    AfInputs u;
    memset(&u, 0, sizeof(u));
    u.elevator_cmd = x[AF_X_DE];
    u.aileron_cmd = x[AF_X_DA];
    u.rudder_cmd = x[AF_X_DR];
    u.throttle_cmd = x[AF_X_DT];
    return af_derivatives(&m->af, x, &u, xdot, NULL) != 0;
}

/* Sideslip and its rate at x from the state rate xdot there (air-relative body velocity = the state's). */
static void gd_nid_sideslip(const double x[AF_NX], const double xdot[AF_NX], double *beta, double *beta_dot) {
    double uu = x[AF_X_U], vv = x[AF_X_V], ww = x[AF_X_W], V, Vd;
    V = sqrt(uu * uu + vv * vv + ww * ww);
    *beta = asin(vv / V);
    Vd = (uu * xdot[AF_X_U] + vv * xdot[AF_X_V] + ww * xdot[AF_X_W]) / V;
    *beta_dot = (xdot[AF_X_V] * V - vv * Vd) / (V * V * cos(*beta));
}

/* beta'' = A + B Delta_m at x: beta'(x + h f(x)) - beta'(x) over h, and its change per surface. xd[0] is
 * f(x), xd[j + 1] f at x with surface j moved by GD_NID_DELTA (gd_nid_step made them for B_w). */
static int gd_nid_beta_row(const GdModel *m, const double x[AF_NX], const double xd[4][AF_NX], double *a, double b[3],
                           double *beta, double *beta_dot) {
    const double h = 1e-3;
    double x2[AF_NX], xd2[AF_NX], bd2, bb, bdd[4], xs[AF_NX];
    int i, j;
    for (j = -1; j < 3; j++) { /* j = -1: actual surfaces; j: surface j + GD_NID_DELTA */
        const double *xdot = xd[j + 1];
        memcpy(xs, x, sizeof(xs));
        if (j >= 0) xs[AF_X_DE + j] += GD_NID_DELTA;
        gd_nid_sideslip(xs, xdot, &bb, &bd2);
        if (j < 0) {
            *beta = bb;
            *beta_dot = bd2;
        }
        for (i = 0; i < AF_NX; i++) x2[i] = xs[i] + h * xdot[i];
        x2[AF_X_DE] = xs[AF_X_DE]; /* the surfaces are inputs here, not states that move */
        x2[AF_X_DA] = xs[AF_X_DA];
        x2[AF_X_DR] = xs[AF_X_DR];
        {
            double b2, bd3;
            if (gd_nid_rates(m, x2, xd2) != 0) return 1;
            gd_nid_sideslip(x2, xd2, &b2, &bd3);
            bdd[j + 1] = (bd3 - bd2) / h;
        }
    }
    for (j = 0; j < 3; j++) b[j] = (bdd[j + 1] - bdd[0]) / GD_NID_DELTA;
    *a = bdd[0] - (b[0] * x[AF_X_DE] + b[1] * x[AF_X_DA] + b[2] * x[AF_X_DR]);
    return 0;
}

/* Roll by sideslip (gd_nid.h): update the rudder's sideslip target from the aileron demand da of this
 * sample, for the next one. */
static void gd_nid_roll_sideslip(const GdModel *m, const double x[AF_NX], const double w0[3], const double J[9],
                                 const GdNidGains *g, double da, GdNid *o) {
    double want = 0.0, k = g->dt > 0.0 && g->beta_roll_tau > 0.0 ? 1.0 - exp(-g->dt / g->beta_roll_tau) : 1.0;
    double lim = fv_clamp(da, g->lo[1], g->hi[1]);
    if (da != lim) {
        const double db = 1e-3; /* rad of sideslip: v changed at constant airspeed */
        double xb[AF_NX], w1[3], V, dphi_db;
        double uu = x[AF_X_U], vv = x[AF_X_V], ww = x[AF_X_W];
        V = sqrt(uu * uu + vv * vv + ww * ww);
        memcpy(xb, x, sizeof(xb));
        xb[AF_X_V] = vv + V * cos(o->beta) * db;
        if (gd_model_wdot(m, xb, w1) == 0) {
            dphi_db = (J[3] * (w1[0] - w0[0]) + J[4] * (w1[1] - w0[1]) + J[5] * (w1[2] - w0[2])) / db;
            if (fabs(dphi_db) > 1e-9)
                want = fv_clamp(o->beta + o->bstar[4] * (da - lim) / dphi_db, -g->beta_roll_max, g->beta_roll_max);
        }
    }
    o->beta_target += k * (want - o->beta_target);
}

int gd_nid_step(const GdModel *m, const double x[AF_NX], const double yref[3], const GdNidGains *g, GdNid *o) {
    double phi, theta, psi, J[9], jdw[3], wd0[3], bw[9], xp[AF_NX], act[3], rhs[3], pinv[9], y[3];
    double e[3], sol[3], xd[4][AF_NX]; /* f(x), then f(x) with surface j moved by GD_NID_DELTA */
    int i, j, rank = 0;
    const double *w = &x[AF_X_P];

    fv_quat_to_euler(&x[AF_X_Q0], &phi, &theta, &psi);
    for (j = -1; j < 3; j++) {
        memcpy(xp, x, sizeof(xp));
        if (j >= 0) xp[AF_X_DE + j] += GD_NID_DELTA;
        if (gd_nid_rates(m, xp, xd[j + 1]) != 0) return 1;
    }
    for (i = 0; i < 3; i++) wd0[i] = xd[0][AF_X_P + i];
    for (j = 0; j < 3; j++) /* B_w: internal model's angular acceleration per radian of surface j */
        for (i = 0; i < 3; i++) bw[3 * i + j] = (xd[j + 1][AF_X_P + i] - wd0[i]) / GD_NID_DELTA;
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
    if (g->sideslip) { /* third row: beta -> beta_target (0: coordinated) instead of Psi -> Psi_bar */
        if (gd_nid_beta_row(m, x, (const double (*)[AF_NX])xd, &o->astar[2], &o->bstar[6], &o->beta, &o->beta_dot) != 0)
            return 1;
        o->ydot[2] = o->beta_dot;
        if (g->beta_roll_max <= 0.0) o->beta_target = 0.0;
        e[2] = o->beta - o->beta_target;
    }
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
    if (g->sideslip && g->beta_roll_max > 0.0) gd_nid_roll_sideslip(m, x, &xd[0][AF_X_P], J, g, sol[1], o);
    return 0;
}
