/*
 * gd_wind.c -- wind estimate from inertial and air-relative velocity (see gd_wind.h).
 */
#include "gd_wind.h"

#include <math.h>

#include "fmu_vec.h"

void gd_wind_measure(const double v_ned[3], double airspeed, double alpha, double beta, double phi, double theta,
                     double psi, double w_raw[3]) {
    double q[4], C[9], vb[3], vn[3];
    int i;
    vb[0] = airspeed * cos(alpha) * cos(beta);
    vb[1] = airspeed * sin(beta);
    vb[2] = airspeed * sin(alpha) * cos(beta);
    fv_quat_from_euler(phi, theta, psi, q);
    fv_quat_to_dcm(q, C); /* C_bn: NED -> body */
    fv_mat3_tmul_vec(C, vb, vn); /* L_IB = C_bn^T: body -> NED */
    for (i = 0; i < 3; i++) w_raw[i] = v_ned[i] - vn[i];
}

void gd_wind_init(GdWind *e, const double w_raw[3]) {
    int i;
    for (i = 0; i < 3; i++) e->w[i] = e->raw[i] = w_raw[i];
    e->valid = 1;
    e->age = 0.0;
}

void gd_wind_update(GdWind *e, const double w_raw[3], double dt, double tau) {
    /* exact discretisation of w' = (w_raw - w) / tau for a sample held over dt, or the running mean of
     * the samples so far while it has the larger gain (age < about tau) */
    double k = tau > 0.0 ? 1.0 - exp(-dt / tau) : 1.0, k_mean;
    int i;
    if (!e->valid) {
        gd_wind_init(e, w_raw);
        return;
    }
    if (!(dt > 0.0)) return;
    for (i = 0; i < 3; i++) {
        if (!isfinite(w_raw[i])) return; /* a bad sample does not poison the estimate */
    }
    k_mean = dt / (e->age + 2.0 * dt); /* the initial sample counts as one held over dt */
    if (k_mean > k) k = k_mean;
    e->age += dt;
    for (i = 0; i < 3; i++) {
        e->raw[i] = w_raw[i];
        e->w[i] += k * (w_raw[i] - e->w[i]);
    }
}
