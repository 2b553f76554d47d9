/*
 * dryden.h -- Dryden continuous turbulence (MIL-F-8785C section 3.7.2; MIL-HDBK-1797 form
 * selectable): intensity and scale-length tables, the six shaping filters and their exact
 * zero-order-hold discretisation. Pure C99 on caller-owned plain data (no FMI types, no globals),
 * so it can be unit-tested outside the FMU. Method, equations and sources: docs/turbulence.md.
 *
 * Units: SI throughout (m, m/s, rad/s, s). The MIL tables are in feet internally.
 * Scale lengths inside this module are always in the MIL-F-8785C convention; MIL-HDBK-1797 uses
 * L_v, L_w half as long with filters in 2L, i.e. the same spectra (docs/turbulence.md, section 2),
 * and dryden_lengths_from_spec / dryden_lengths_to_spec convert.
 *
 * Filters (Dryden, MIL-F-8785C form; V true airspeed, b wingspan, frozen field):
 *   H_u(s) = sigma_u sqrt(2 L_u/(pi V)) / (1 + (L_u/V) s)
 *   H_v(s) = sigma_v sqrt(L_v/(pi V)) (1 + sqrt(3) (L_v/V) s) / (1 + (L_v/V) s)^2
 *   H_w(s) = sigma_w sqrt(L_w/(pi V)) (1 + sqrt(3) (L_w/V) s) / (1 + (L_w/V) s)^2
 *   H_p(s) = sigma_w sqrt(0.8/V) (pi/(4b))^(1/6) / (L_w^(1/3) (1 + (4b/(pi V)) s))
 *   q_g    = -(s/V) / (1 + (4b/(pi V)) s) w_g      ("-q +r" variant)
 *   r_g    = +(s/V) / (1 + (3b/(pi V)) s) v_g
 * driven by white noise of unit one-sided PSD (rad/s), realised as a held sample sequence
 * sqrt(pi/Ts) * eta_k with eta_k ~ N(0, 1).
 */
#ifndef DRYDEN_H
#define DRYDEN_H

#include <stdint.h>

#define DRYDEN_FT 0.3048 /* m per ft */
#define DRYDEN_KT (1852.0 / 3600.0) /* m/s per knot */
#define DRYDEN_V_MIN 1.0 /* m/s: airspeeds below are clamped (frozen field breaks down) */
#define DRYDEN_H_MIN (10.0 * DRYDEN_FT) /* m: altitudes below are clamped (as JSBSim FGWinds) */

typedef enum { DRYDEN_NONE = 0, DRYDEN_LIGHT = 1, DRYDEN_MODERATE = 2, DRYDEN_SEVERE = 3 } DrydenLevel;
typedef enum { DRYDEN_MIL_F_8785C = 0, DRYDEN_MIL_HDBK_1797 = 1 } DrydenSpec;

/* "none" | "light" | "moderate" | "severe" (case-insensitive) -> 0; anything else -> -1. */
int dryden_parse_level(const char *s, DrydenLevel *out);
/* "MIL-F-8785C" | "MIL-HDBK-1797" (case-insensitive) -> 0; anything else -> -1. */
int dryden_parse_spec(const char *s, DrydenSpec *out);

/* Wind speed at 20 ft that defines the low-altitude intensity: 15 / 30 / 45 kt (0 for none), m/s. */
double dryden_w20(DrydenLevel level);

/* High-altitude rms intensity (m/s) from the MIL-F-8785C probability-of-exceedance chart, linear in
 * altitude between the tabulated heights and clamped at 500 ft and 80 000 ft. */
double dryden_poe_sigma(DrydenLevel level, double altitude_m);

typedef struct {
    double sigma_u, sigma_v, sigma_w; /* rms gust velocities, m/s */
    double L_u, L_v, L_w; /* scale lengths, m (MIL-F-8785C convention) */
} DrydenIntensity;

/* Tabulated intensity at an altitude (m AGL, clamped to >= 10 ft): below 1000 ft the low-altitude
 * formulas with W20, above 2000 ft L = 1750 ft and the POE table, linear in altitude in between. */
void dryden_table_intensity(DrydenLevel level, double altitude_m, DrydenIntensity *out);

/* Convert L_v, L_w between a specification's own convention and the internal MIL-F-8785C one. */
void dryden_lengths_from_spec(DrydenSpec spec, DrydenIntensity *in_out);
void dryden_lengths_to_spec(DrydenSpec spec, DrydenIntensity *in_out);

/* Discrete filters for one (intensity, V, b, Ts). State layout per lateral/vertical channel:
 * x[0] = gust velocity (output), x[1] = second observer-form state, x[2] = first-order lag of x[0]
 * whose difference with x[0] gives the rotational gust. */
typedef struct {
    double key[9]; /* sigma_u,v,w, L_u,v,w, V, b, Ts the coefficients were made for */
    int32_t valid;
    int32_t reserved;
    double noise_gain; /* sqrt(pi/Ts): unit-PSD white noise from N(0,1) samples */
    double au, bu; /* u:  x+ = au x + bu n */
    double ap, bp; /* p:  x+ = ap x + bp n */
    double Av[9], Bv[3]; /* v/r: x+ = Av x + Bv n */
    double Aw[9], Bw[3]; /* w/q */
    double cq, cr; /* q = cq (x_w[0] - x_w[2]), r = cr (x_v[0] - x_v[2]) */
} DrydenCoeffs;

typedef struct {
    double xu, xp;
    double xv[3], xw[3];
} DrydenStates;

/* The continuous state-space model of the v/r (L = L_v, sigma_v, sign +1, corner 3b/pi) or w/q
 * (L_w, sigma_w, sign -1, corner 4b/pi) channel: A 3x3 and B 3x1, row-major. */
void dryden_lateral_model(double sigma, double L, double V, double b, double corner, double A[9], double B[3]);

/* (Re)compute the discrete coefficients; V, b, Ts, L > 0 and sigma >= 0 must hold (the FMU checks).
 * Returns 0, or an fmu_linalg status when the matrix exponential fails. */
int dryden_discretise(const DrydenIntensity *in, double V, double b, double Ts, DrydenCoeffs *k);

/* True when k was made for exactly these arguments (no recomputation needed). */
int dryden_coeffs_current(const DrydenCoeffs *k, const DrydenIntensity *in, double V, double b, double Ts);

/* One internal sample: eta[0..3] are N(0,1) samples for the u, v, w, p noise channels. */
void dryden_step(const DrydenCoeffs *k, DrydenStates *x, const double eta[4]);

/* gust_u, gust_v, gust_w (m/s), gust_p, gust_q, gust_r (rad/s) from the states. */
void dryden_outputs(const DrydenCoeffs *k, const DrydenStates *x, double out[6]);

#endif
