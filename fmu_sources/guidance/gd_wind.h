/*
 * gd_wind.h -- the guidance's wind estimate from what it measures (docs/guidance.md, "Wind"):
 *
 *   W_raw = V_I - L_IB (-Phi, -Theta, -Psi) V_air,b,   V_air,b = V (cos a cos b, sin b, sin a cos b)
 *
 * (paper Eq. 1 for the inertial velocity, the air-relative body velocity from airspeed, alpha, beta),
 * then a first-order low-pass of time constant tau so that turbulence (Dryden gusts, seconds) does not
 * drive it while a steady wind (minutes) does. Plain data, no allocation.
 */
#ifndef GD_WIND_H
#define GD_WIND_H

typedef struct {
    double w[3];     /* filtered estimate, NED air-mass velocity, m/s */
    double raw[3];   /* last unfiltered sample, m/s */
    int valid;       /* 1 once initialised from a measurement */
} GdWind;

/* Unfiltered wind from one measurement: inertial velocity v_ned (m/s), airspeed (m/s), alpha, beta,
 * phi, theta, psi (rad). */
void gd_wind_measure(const double v_ned[3], double airspeed, double alpha, double beta, double phi,
                     double theta, double psi, double w_raw[3]);

/* Start the estimate at the measurement w_raw (the initialisation's steady wind). */
void gd_wind_init(GdWind *e, const double w_raw[3]);

/* One filter update over dt seconds with time constant tau (s; tau <= 0: no filtering). */
void gd_wind_update(GdWind *e, const double w_raw[3], double dt, double tau);

#endif
