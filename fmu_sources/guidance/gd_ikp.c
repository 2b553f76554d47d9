/*
 * gd_ikp.c -- inverse kinematics problem, paper Eqs. (13)-(26); derivations in docs/guidance.md.
 *
 * Sign conventions (NED, body x forward / z down): Theta_w is the flight-path angle, positive when
 * climbing, so Eq. (17) reads Theta_w = asin(-V_D / V) (the OCR dropped the minus sign; Eq. (23)'s
 * "- a_D sin Theta_w" is only consistent with this sign). Eq. (22) then reads Delta Theta_w = -K_V VD
 * with VD = R_D^D - R_D > 0 when the aircraft is above the reference.
 */
#include "gd_ikp.h"

#include <math.h>

#include "fmu_vec.h"

typedef struct {
    double airspeed, altitude, w[3];
} GdIkpTrimCond;

static double gd_ikp_clamp(double x, double lim) { return fv_clamp(x, -lim, lim); }

/* Wind axes in NED for heading psi, flight-path angle theta, bank phi (rows of L_WI, Eq. 15). */
static void gd_ikp_wind_axes(double psi, double theta, double phi, double xw[3], double yw[3], double zw[3]) {
    double cps = cos(psi), sps = sin(psi), cth = cos(theta), sth = sin(theta), cph = cos(phi), sph = sin(phi);
    xw[0] = cth * cps;
    xw[1] = cth * sps;
    xw[2] = -sth;
    yw[0] = sph * sth * cps - cph * sps;
    yw[1] = sph * sth * sps + cph * cps;
    yw[2] = sph * cth;
    zw[0] = cph * sth * cps + sph * sps;
    zw[1] = cph * sth * sps - sph * cps;
    zw[2] = cph * cth;
}

void gd_ikp_kinematics(const GdIkpGains *k, const double RD[3], const double VD[3], const double aD[3],
                       const double R[3], const double V[3], const double *wind, double f_yw, GdIkp *o) {
    double e[3], u[3], vc[3], va[3], a[3], f[3], xg[3], xw[3], y0[3], z0[3], yw[3], zw[3];
    double vd = fv_norm(VD); /* Eq. (16), ground speed of the plan */
    double fpar, fperp2, lim2, A, B, r, phi0, vam;
    int i;

    for (i = 0; i < 3; i++) o->wind[i] = wind ? wind[i] : 0.0;
    if (vd < 1.0) { /* degenerate reference (hover is not a fixed-wing case): keep the current velocity */
        double vg = fv_norm(V);
        for (i = 0; i < 3; i++) u[i] = vg > 1.0 ? V[i] / vg : (i == 0 ? 1.0 : 0.0);
    } else {
        for (i = 0; i < 3; i++) u[i] = VD[i] / vd;
    }
    o->v_des = vd;
    o->psi_w = atan2(u[1], u[0]); /* Eq. (18) on the ground velocity: track */
    o->theta_w = asin(gd_ikp_clamp(-u[2], 1.0)); /* Eq. (17), positive climbing */

    for (i = 0; i < 3; i++) e[i] = RD[i] - R[i];
    o->ld = -e[0] * sin(o->psi_w) + e[1] * cos(o->psi_w); /* Eq. (19) */
    o->vd = e[2]; /* Eq. (20) */
    o->at = fv_dot(e, u); /* > 0: the aircraft is behind the reference */

    o->psi_gc = o->psi_w + gd_ikp_clamp(k->K_L * o->ld, k->dpsi_max); /* Eq. (21) */
    o->theta_gc = o->theta_w + gd_ikp_clamp(-k->K_V * o->vd, k->dgam_max); /* Eq. (22) */
    o->v_cmd = vd + gd_ikp_clamp(k->K_S * o->at, k->dv_max);

    /* corrected ground velocity V^C and the acceleration that turns the aircraft's velocity onto it: the
     * "small corrections due to the instantaneous rotation on the transient comeback trajectory" */
    xg[0] = cos(o->theta_gc) * cos(o->psi_gc);
    xg[1] = cos(o->theta_gc) * sin(o->psi_gc);
    xg[2] = -sin(o->theta_gc);
    for (i = 0; i < 3; i++) {
        vc[i] = o->v_cmd * xg[i];
        a[i] = aD[i] + (k->tau_v > 0.0 ? (vc[i] - V[i]) / k->tau_v : 0.0);
        va[i] = vc[i] - o->wind[i]; /* wind triangle: air-relative velocity = ground velocity - wind */
    }
    /* wind axes: Eqs. (16)-(18) applied to the air-relative velocity (the paper's still air is W = 0).
     * A steady wind leaves the acceleration unchanged: d(V - W)/dt = dV/dt. */
    vam = fv_norm(va);
    if (vam < 1.0) { /* wind as fast as the commanded ground velocity: keep the ground direction */
        for (i = 0; i < 3; i++) xw[i] = xg[i];
        vam = 1.0;
    } else {
        for (i = 0; i < 3; i++) xw[i] = va[i] / vam;
    }
    o->v_air_cmd = vam;
    /* the wind axes of Eqs. (23)-(26) stay within dpsi_max + dgam_max (the largest correction) of the
     * aircraft's own air-relative velocity V - W: after an upset (or in severe turbulence) the comeback is
     * then flown as a bounded turn from where the aircraft points, not as a bank computed in a frame it is
     * far from (no effect near the reference: the angle is then well below the bound) */
    {
        double bound = k->dpsi_max + k->dgam_max, xa[3], ca, d[3], dn, van = 0.0, cl = cos(bound), sl = sin(bound);
        for (i = 0; i < 3; i++) xa[i] = V[i] - o->wind[i];
        van = fv_norm(xa);
        if (van > 1.0) {
            for (i = 0; i < 3; i++) xa[i] /= van;
            ca = fv_dot(xw, xa);
            if (ca < cl) {
                for (i = 0; i < 3; i++) d[i] = xw[i] - ca * xa[i];
                dn = fv_norm(d);
                if (dn > 1e-9)
                    for (i = 0; i < 3; i++) xw[i] = cl * xa[i] + sl * d[i] / dn;
            }
        }
    }
    o->psi_wc = atan2(xw[1], xw[0]);
    o->theta_wc = asin(gd_ikp_clamp(-xw[2], 1.0));
    /* Eq. (13): specific force a - g (NED) */
    f[0] = a[0];
    f[1] = a[1];
    f[2] = a[2] - k->g;

    /* admissible load factor: |f| <= n_max g. The part of f normal to the corrected velocity is
     * bounded by scaling the acceleration demand a (never gravity), so that the aircraft keeps holding
     * itself up: f_perp(s) = s a_perp - g_perp with the largest s in [0, 1] meeting the bound. */
    fpar = fv_dot(f, xw);
    fperp2 = fv_dot(f, f) - fpar * fpar;
    lim2 = k->n_max * k->n_max * k->g * k->g - fpar * fpar;
    o->alf_limited = 0;
    if (lim2 < 0.0) lim2 = 0.0;
    if (fperp2 > lim2) {
        double gd[3] = {0.0, 0.0, k->g}, ap[3], gp[3], aa, ag, gg, disc, s;
        double apar = fv_dot(a, xw), gpar = fv_dot(gd, xw);
        for (i = 0; i < 3; i++) {
            ap[i] = a[i] - apar * xw[i];
            gp[i] = gd[i] - gpar * xw[i];
        }
        aa = fv_dot(ap, ap);
        ag = fv_dot(ap, gp);
        gg = fv_dot(gp, gp);
        disc = ag * ag - aa * (gg - lim2);
        s = (aa > 0.0 && disc >= 0.0) ? (ag + sqrt(disc)) / aa : 0.0;
        if (s < 0.0) s = 0.0;
        if (s > 1.0) s = 1.0;
        for (i = 0; i < 3; i++) f[i] = fpar * xw[i] + s * ap[i] - gp[i];
        o->alf_limited = 1;
    }
    for (i = 0; i < 3; i++) o->f_ned[i] = f[i];
    /* the corrected air-relative velocity turns at w = x_w x a / V_a (a = f + g, its part normal to x_w) */
    {
        double acc[3] = {f[0], f[1], f[2] + k->g}, vv = vam;
        o->w_turn[0] = (xw[1] * acc[2] - xw[2] * acc[1]) / vv;
        o->w_turn[1] = (xw[2] * acc[0] - xw[0] * acc[2]) / vv;
        o->w_turn[2] = (xw[0] * acc[1] - xw[1] * acc[0]) / vv;
    }

    /* Eqs. (23)-(25) in the corrected frame; Phi_w from Eq. (24) with the given f_yw */
    gd_ikp_wind_axes(o->psi_wc, o->theta_wc, 0.0, xw, y0, z0);
    o->f_xw = fv_dot(f, xw); /* Eq. (23) */
    A = fv_dot(f, z0);
    B = fv_dot(f, y0);
    r = sqrt(A * A + B * B);
    phi0 = atan2(B, -A); /* bank that puts the whole normal force on -z_w */
    o->phi_w = r > 1e-9 ? phi0 - asin(gd_ikp_clamp(f_yw / r, 1.0)) : 0.0;
    gd_ikp_wind_axes(o->psi_wc, o->theta_wc, o->phi_w, xw, yw, zw);
    o->f_yw = fv_dot(f, yw); /* Eq. (24) */
    o->f_zw = fv_dot(f, zw); /* Eq. (25) */
}

void gd_ikp_attitude(double psi_w, double theta_w, double phi_w, double alpha, double *phi, double *theta,
                     double *psi) {
    /* L_IB = L_BW L_WI (Eq. 14) with beta = 0: the body axes are the wind axes turned by alpha about
     * y_w. x_b = cos(a) x_w - sin(a) z_w, y_b = y_w, z_b = sin(a) x_w + cos(a) z_w (NED components);
     * Euler angles: sin(Theta) = -x_b,D (Eq. 26a), tan(Phi) = y_b,D / z_b,D (Eq. 26b),
     * tan(Psi) = x_b,E / x_b,N (Eq. 26c, whose printed "sin^-1" is the cos^-1 of x_b,N / cos(Theta)). */
    double xw[3], yw[3], zw[3], xb[3], zb[3];
    double ca = cos(alpha), sa = sin(alpha);
    int i;
    gd_ikp_wind_axes(psi_w, theta_w, phi_w, xw, yw, zw);
    for (i = 0; i < 3; i++) {
        xb[i] = ca * xw[i] - sa * zw[i];
        zb[i] = sa * xw[i] + ca * zw[i];
    }
    *theta = asin(gd_ikp_clamp(-xb[2], 1.0));
    *phi = atan2(yw[2], zb[2]);
    *psi = atan2(xb[1], xb[0]);
}

/* trim residuals: wind-axis specific force errors (m/s^2) and steady pitch acceleration (rad/s^2) */
static void gd_ikp_residual(const GdModel *m, const GdIkpTrimCond *b, const GdIkp *o, const double x[3],
                            double res[3]) {
    const AfParams *p = &m->af;
    double f[3], Mo[3], ca, sa;
    gd_model_steady(m, b->airspeed, x[0], 0.0, b->altitude, b->w, x[2], 0.0, 0.0, x[1], f, Mo);
    ca = cos(x[0]);
    sa = sin(x[0]);
    res[0] = f[0] * ca + f[2] * sa - o->f_xw; /* body -> wind axes with beta = 0 */
    res[1] = -f[0] * sa + f[2] * ca - o->f_zw;
    /* steady rotation: the pitch moment balances the gyroscopic term of Eq. (4) */
    res[2] =
        (Mo[1] + (p->Izz - p->Ixx) * b->w[0] * b->w[2] + p->Ixz * (b->w[2] * b->w[2] - b->w[0] * b->w[0])) / p->Iyy;
}

static int gd_ikp_solve3(double J[9], double b[3], double x[3]) {
    /* Cramer's rule for the 3x3 Newton step (well conditioned after the scaling below) */
    double det =
        J[0] * (J[4] * J[8] - J[5] * J[7]) - J[1] * (J[3] * J[8] - J[5] * J[6]) + J[2] * (J[3] * J[7] - J[4] * J[6]);
    if (!(fabs(det) > 1e-300)) return -1;
    x[0] =
        (b[0] * (J[4] * J[8] - J[5] * J[7]) - J[1] * (b[1] * J[8] - J[5] * b[2]) + J[2] * (b[1] * J[7] - J[4] * b[2])) /
        det;
    x[1] =
        (J[0] * (b[1] * J[8] - J[5] * b[2]) - b[0] * (J[3] * J[8] - J[5] * J[6]) + J[2] * (J[3] * b[2] - b[1] * J[6])) /
        det;
    x[2] =
        (J[0] * (J[4] * b[2] - b[1] * J[7]) - J[1] * (J[3] * b[2] - b[1] * J[6]) + b[0] * (J[3] * J[7] - J[4] * J[6])) /
        det;
    return 0;
}

void gd_ikp_solve(const GdModel *m, double airspeed, double altitude, GdIkp *o) {
    const double *w_turn_ned = o->w_turn;
    GdIkpTrimCond base;
    double x[3], res[3], dx[3], J[9], h[3];
    double sph = sin(o->phi), cph = cos(o->phi), sth = sin(o->theta), cth = cos(o->theta);
    double sps = sin(o->psi), cps = cos(o->psi);
    double scale_t = 1e5; /* thrust is solved in units of 100 kN to keep the Jacobian balanced */
    int it, i, j;

    /* body rates of the steady manoeuvre: w_turn (NED) resolved with the previous attitude (C_bn) */
    {
        double C[9] = {cth * cps,
                       cth * sps,
                       -sth,
                       sph * sth * cps - cph * sps,
                       sph * sth * sps + cph * cps,
                       sph * cth,
                       cph * sth * cps + sph * sps,
                       cph * sth * sps - sph * cps,
                       cph * cth};
        for (i = 0; i < 3; i++)
            o->w_body[i] = C[3 * i] * w_turn_ned[0] + C[3 * i + 1] * w_turn_ned[1] + C[3 * i + 2] * w_turn_ned[2];
    }
    base.airspeed = airspeed;
    base.altitude = altitude;
    base.w[0] = o->w_body[0];
    base.w[1] = o->w_body[1];
    base.w[2] = o->w_body[2];

    x[0] = o->alpha;
    x[1] = o->thrust;
    x[2] = o->de_trim;
    o->converged = 0;
    for (it = 0; it < 12; it++) {
        gd_ikp_residual(m, &base, o, x, res);
        if (fabs(res[0]) < 1e-7 && fabs(res[1]) < 1e-7 && fabs(res[2]) < 1e-9) {
            o->converged = 1;
            break;
        }
        h[0] = 1e-6;
        h[1] = 1e-6 * scale_t;
        h[2] = 1e-6;
        for (j = 0; j < 3; j++) {
            double xp[3] = {x[0], x[1], x[2]}, rp[3];
            xp[j] += h[j];
            gd_ikp_residual(m, &base, o, xp, rp);
            for (i = 0; i < 3; i++) J[3 * i + j] = (rp[i] - res[i]) / h[j] * (j == 1 ? scale_t : 1.0);
        }
        for (i = 0; i < 3; i++) res[i] = -res[i];
        if (gd_ikp_solve3(J, res, dx) != 0) break;
        dx[1] *= scale_t;
        /* damp steps that would leave the region where the linear aerodynamics holds */
        if (fabs(dx[0]) > 0.1) {
            double s = 0.1 / fabs(dx[0]);
            for (i = 0; i < 3; i++) dx[i] *= s;
        }
        for (i = 0; i < 3; i++) x[i] += dx[i];
        if (!isfinite(x[0]) || !isfinite(x[1]) || !isfinite(x[2])) {
            x[0] = 0.05;
            x[1] = 1e5;
            x[2] = 0.0;
        }
    }
    o->iterations = it;
    o->alpha = x[0];
    o->thrust = x[1];
    o->de_trim = x[2];
    gd_ikp_attitude(o->psi_wc, o->theta_wc, o->phi_w, o->alpha, &o->phi, &o->theta, &o->psi); /* Eq. (26) */
}
