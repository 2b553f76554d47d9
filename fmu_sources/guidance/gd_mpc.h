/*
 * gd_mpc.h -- fast time-scale loop, model predictive control (paper Section V.B, Eqs. 39-56 and
 * "MPC Implementation"; derivations and the corrected OCR equations in docs/mpc.md).
 *
 * At every sample k (period T):
 *  1. linearise the internal aircraft model (airframe.h) at the current state and controls,
 *     Eqs. (42)-(43), as an affine model in deviation coordinates dz' = A dz + B dc + f0, with the
 *     servo lags and the engine lag appended to the rigid-body states;
 *  2. discretise it by the matrix exponential, Eq. (46) (zero-order hold, the drift f0 as a held
 *     input): dz(j+1) = F dz(j) + G dc(j) + g0;
 *  3. free response Y* (commands held at their last value, Eq. 48) and step-response coefficients
 *     h_p = sum_{i=1..p} C F^(i-1) G (Eq. 49), dynamic matrix H (Eq. 52), so Y = H dU + Y* (Eq. 50);
 *  4. reference trajectory from the current outputs to the desired ones, Eq. (53) with
 *     E = diag(exp(-T/tau));
 *  5. minimise Eq. (55), J = |Q (H dU + Y* - Ytr)|^2 + |R dU|^2, Q = diag(gamma), R = diag(lambda),
 *     either unconstrained (Eq. 56, first move clipped to the limits) or as a small QP with the
 *     actuator position and rate limits solved by a primal active-set method to a fixed iteration
 *     budget (every iterate is feasible, so a truncated solve is still a safe command), and the civil
 *     limits: the predicted load factor within nz_band of the reference's and the pitch rate within
 *     q_max at GD_MPC_NC points of the horizon (a row the free response already violates is relaxed
 *     to "no worse than the free response", so holding the commands stays feasible);
 *  6. apply the first move only; next sample starts again from step 1.
 *
 * Outputs (paper: Y = (theta, h | phi, psi)): theta, h, phi, psi, plus the sideslip beta (target 0,
 * weight gamma[4]; 0 gives the paper's four outputs). Moves: elevator for (theta, h), aileron and
 * rudder for (phi, psi, beta); the throttle comes from the IKP and enters the prediction as a known
 * input. In decoupled mode (the paper's) the longitudinal and lateral models are separated.
 *
 * Pure functions on caller-owned POD data: no global state, no allocation, bounded work per sample
 * (fixed horizons, fixed QP iteration budget). A GdMpc can be copied byte for byte (saved FMU states).
 * Work arrays live on the stack (about 80 KiB at the maximum horizons, plus fla_expm's 72 KiB).
 */
#ifndef GD_MPC_H
#define GD_MPC_H

#include <stddef.h>
#include <stdint.h>

#include "airframe.h"

#define GD_MPC_NY 5 /* outputs: theta, h, phi, psi, beta */
#define GD_MPC_NU 3 /* moves: elevator, aileron, rudder commands */
#define GD_MPC_NZ 14 /* prediction states, see docs/mpc.md */
#define GD_MPC_P_MAX 80 /* largest prediction horizon (samples) */
#define GD_MPC_M_MAX 5 /* largest control horizon (samples): GD_MPC_NU * M <= 15 keeps the KKT <= 30 */
#define GD_MPC_NV (GD_MPC_NU * GD_MPC_M_MAX)
#define GD_MPC_NC 8 /* horizon points carrying the load-factor and pitch-rate rows */
#define GD_MPC_NPHI 4 /* points of the plan's bank preview, at (i + 1) P T / GD_MPC_NPHI */

enum { GD_MPC_Y_THETA = 0, GD_MPC_Y_H, GD_MPC_Y_PHI, GD_MPC_Y_PSI, GD_MPC_Y_BETA };
enum { GD_MPC_U_DE = 0, GD_MPC_U_DA, GD_MPC_U_DR };

/* Return codes of gd_mpc_step / gd_mpc_init (gd_mpc_status_str gives a message). */
enum {
    GD_MPC_OK = 0,
    GD_MPC_E_CONFIG = 1, /* configuration unusable (gd_mpc_check_config says why) */
    GD_MPC_E_MODEL = 2, /* the internal model failed at this state (airspeed < 1 m/s, NaN) */
    GD_MPC_E_DISCRETE = 3, /* matrix exponential failed */
    GD_MPC_E_SOLVE = 4, /* singular or non-finite optimisation problem */
    GD_MPC_E_INPUT = 5 /* a state, command or target is not finite */
};

typedef struct {
    double sample_time; /* T, s (call gd_mpc_step every T) */
    int32_t P; /* prediction horizon, samples (1..GD_MPC_P_MAX) */
    int32_t M; /* control horizon, samples (1..min(P, GD_MPC_M_MAX)) */
    double gamma[GD_MPC_NY]; /* Q = diag(gamma): 1/rad for angles, 1/m for h (>= 0) */
    double lambda[GD_MPC_NU]; /* R = diag(lambda): 1/rad of command move (> 0) */
    double tau[GD_MPC_NY]; /* reference-trajectory time constants, s (> 0), Eq. (53) */
    int32_t decoupled; /* 1: separate longitudinal / lateral models (paper); 0: coupled */
    int32_t constrained; /* 1: active-set QP on the limits; 0: Eq. (56) + clipping */
    int32_t qp_max_iter; /* active-set iteration budget (1..200) */
    double rate_scale; /* fraction of the servo rate limit a command move may use (0, 1] */
    /* civil limits as QP rows on the predicted response (0 = off; appended: tests mirror the layout) */
    double nz_band; /* |n(k+p) - n_ref| <= nz_band at GD_MPC_NC points of the horizon, g */
    double q_max; /* |pitch rate(k+p)| <= q_max at the same points, rad/s */
} GdMpcConfig;

typedef struct {
    double theta; /* desired pitch attitude Theta_bar (IKP), rad */
    double h; /* desired altitude now, m */
    double h_rate; /* desired climb rate, m/s: h_d(k+p) = h + h_rate p T over the horizon */
    double phi; /* desired roll attitude Phi_bar, rad */
    double psi; /* desired heading Psi_bar, rad (errors wrapped to (-pi, pi]) */
    double psi_rate; /* desired turn rate, rad/s: psi_d(k+p) = psi + psi_rate p T over the horizon */
    double throttle; /* IKP throttle command 0..1 (engine-lag prediction); < 0: hold the actual one */
    double load_factor; /* load factor the reference needs (IKP |f|/g), centre of the nz band; <= 0: 1 */
    double h_wind_rate; /* measured climb rate minus the model's air-relative one (the air mass's vertical
                         * velocity, up > 0, m/s): the model has no wind, so its altitude prediction gets
                         * this known disturbance as a ramp over the horizon (DMC disturbance model); 0: none */
    double h_gust_rate; /* the part of h_wind_rate that is turbulence (measured minus the steady-wind estimate),
                         * m/s: its ramp decays with h_gust_tau (its expected future, first-order gust) */
    double h_gust_tau; /* correlation time of the vertical gust, s (MIL-F-8785C L_w / V); <= 0: held */
    double phi_ahead[GD_MPC_NPHI]; /* the plan's bank at k + (i + 1) P/GD_MPC_NPHI minus its bank now, rad:
                                    * added to the roll target over the horizon (linear in between; a known
                                    * roll-in is anticipated as h_rate and psi_rate anticipate climbs and turns) */
    double phi_goal; /* bank the roll reference is moving to, rad (the bank-limited IKP bank) */
    double phi_rate; /* rate the roll reference moves at towards phi_goal, rad/s (the reference's roll-rate
                         * limit): phi_d(k+p) = phi + clamp(phi_goal - phi, +-phi_rate p T); <= 0: phi held */
} GdMpcTargets;

typedef struct {
    double y[GD_MPC_NY]; /* current outputs (theta, h, phi, psi, beta) */
    double y_pred1[GD_MPC_NY]; /* predicted outputs one sample ahead with the applied move */
    double y_free_end[GD_MPC_NY]; /* free response at the end of the horizon (deviation) */
    double du_unc[GD_MPC_NU]; /* first move of the unconstrained law, Eq. (56) */
    double du[GD_MPC_NU]; /* applied first move */
    double cost; /* Eq. (55) at the solution (without the constant term) */
    int32_t qp_iterations; /* active-set iterations used */
    int32_t qp_active; /* constraints active at the solution */
    int32_t qp_converged; /* 1: KKT conditions met; 0: budget exhausted (still feasible) */
    int32_t saturated; /* bit j: command j at a position limit after the move */
} GdMpcDiag;

/* Persistent state: plain data, no pointers. */
typedef struct {
    GdMpcConfig cfg;
    double lo[GD_MPC_NU], hi[GD_MPC_NU]; /* command position limits, rad (from AfParams at init) */
    double rate[GD_MPC_NU]; /* command rate limits, rad/s (rate_scale applied) */
    double u[GD_MPC_NU]; /* last applied commands, rad */
    double du_last[GD_MPC_NV]; /* last optimal move sequence */
    int64_t n_samples; /* samples computed */
    int32_t n_failures; /* samples that returned an error (command held) */
    int32_t last_status; /* GD_MPC_OK or an error code */
    int32_t initialized;
} GdMpc;

/* Tuned defaults for the default aircraft (B747 Airplane J, 5000-6000 m, ~200 m/s). */
void gd_mpc_config_default(GdMpcConfig *cfg);

/* 0 if usable, else 1 with a message naming the field, its value and what was expected. */
int gd_mpc_check_config(const GdMpcConfig *cfg, char *reason, size_t reason_len);

/* Set up at an equilibrium (paper: "initialization is made for an equilibrium condition"): checks
 * the configuration and that the model linearises at x_trim, takes the limits from p, and the
 * commands u_trim (elevator, aileron, rudder, rad) as the current ones. Returns GD_MPC_OK or an
 * error code with a message in reason. */
int gd_mpc_init(GdMpc *m, const GdMpcConfig *cfg, const AfParams *p, const double x_trim[AF_NX],
                const double u_trim[GD_MPC_NU], char *reason, size_t reason_len);

/* One sample: x is the internal-model airframe state at the current instant (gd_model_state),
 * u_prev the commands applied since the previous sample (elevator, aileron, rudder, rad). Writes the
 * new commands to u_out. On error u_out = u_prev (clamped to the limits) and the code is returned.
 * diag may be NULL. */
int gd_mpc_step(GdMpc *m, const AfParams *p, const double x[AF_NX], const double u_prev[GD_MPC_NU],
                const GdMpcTargets *yd, double u_out[GD_MPC_NU], GdMpcDiag *diag);

const char *gd_mpc_status_str(int status);

#endif
