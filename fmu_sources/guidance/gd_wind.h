/*
 * gd_wind.h -- the guidance's wind estimate from what it measures (docs/guidance.md, "Wind"):
 *
 *   W_raw = V_I - L_IB (-Phi, -Theta, -Psi) V_air,b,   V_air,b = V (cos a cos b, sin b, sin a cos b)
 *
 * (paper Eq. 1 for the inertial velocity, the air-relative body velocity from airspeed, alpha, beta),
 * then a low-pass so that turbulence (Dryden gusts, seconds) does not drive it while a steady wind
 * (minutes) does: the running mean of the samples since the start while that is younger than tau
 * (growing memory: the start is not one gusty sample), then a first-order filter of time constant tau.
 * Plain data, no allocation.
 */
#ifndef GD_WIND_H
#define GD_WIND_H

typedef struct {
    double w[3]; /* filtered estimate, NED air-mass velocity, m/s */
    double raw[3]; /* last unfiltered sample, m/s */
    int valid; /* 1 once initialised from a measurement */
    double age; /* s since the initialisation */
} GdWind;

/* Unfiltered wind from one measurement: inertial velocity v_ned (m/s), airspeed (m/s), alpha, beta,
 * phi, theta, psi (rad). */
void gd_wind_measure(const double v_ned[3], double airspeed, double alpha, double beta, double phi, double theta,
                     double psi, double w_raw[3]);

/* Start the estimate at the measurement w_raw (the initialisation's steady wind). */
void gd_wind_init(GdWind *e, const double w_raw[3]);

/* One filter update over dt seconds: gain max(1 - exp(-dt/tau), dt/(age + 2 dt)) (tau <= 0: no filtering). */
void gd_wind_update(GdWind *e, const double w_raw[3], double dt, double tau);

#endif
