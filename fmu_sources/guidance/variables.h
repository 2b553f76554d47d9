/* Guidance FMU variables (X-macro lines, see common/fmu_model.h). SI units: m, s, rad.
 * docs/guidance.md explains every parameter; equation numbers refer to the paper. */

/* ---- flight plan (tunable: a ground station re-plans in flight; taken when plan_revision changes) */
FMU_INT(n_waypoints, parameter, tunable, 0, 0, 32, "Number of waypoints in the plan (0 = no plan: straight flight)")
FMU_REAL_ARRAY(wp_north, 32, parameter, tunable, 0.0, NOMIN, NOMAX, "m", "Waypoint north position (NED origin)")
FMU_REAL_ARRAY(wp_east, 32, parameter, tunable, 0.0, NOMIN, NOMAX, "m", "Waypoint east position")
FMU_REAL_ARRAY(wp_altitude, 32, parameter, tunable, 0.0, -1000.0, 20000.0, "m", "Waypoint altitude above mean sea level")
FMU_REAL_ARRAY(wp_time, 32, parameter, tunable, 0.0, NOMIN, NOMAX, "s", "Waypoint time of arrival (simulation time)")
FMU_INT(plan_revision, parameter, tunable, 0, NOMIN, NOMAX, "Plan revision: a change makes the FMU take the wp_* values atomically at the next doStep")

/* ---- structure and timing */
FMU_STRING(controller, parameter, tunable, "NID", "Fast-loop algorithm: NID or MPC; tunable: a change is taken at the next doStep without a bump, an unknown value is refused (logged) and the current one keeps flying")
FMU_REAL(slow_period, parameter, fixed, 0.1, 1e-3, 10.0, "s", "Slow loop (IKP) sample period")
FMU_REAL(fast_period, parameter, fixed, 0.02, 1e-3, 1.0, "s", "Fast loop (NID) sample period")

/* ---- slow loop, IKP (Eqs. 13-26) */
FMU_REAL(K_L, parameter, tunable, 5e-4, 0.0, 0.1, "rad/m", "Heading correction per metre of lateral deviation (Eq. 21)")
FMU_REAL(K_V, parameter, tunable, 5e-4, 0.0, 0.1, "rad/m", "Flight-path correction per metre of vertical deviation (Eq. 22)")
FMU_REAL(K_S, parameter, tunable, 0.02, 0.0, 10.0, "1/s", "Speed correction per metre of along-track error")
FMU_REAL(tau_v, parameter, tunable, 5.0, 0.0, 1000.0, "s", "Time constant turning the velocity onto the corrected one (0 = off)")
FMU_REAL(max_heading_correction, parameter, tunable, 0.35, 0.0, 1.5, "rad", "Bound on |Delta Psi_w| (Eq. 21)")
FMU_REAL(max_path_correction, parameter, tunable, 0.1, 0.0, 0.5, "rad", "Bound on |Delta Theta_w| (Eq. 22)")
FMU_REAL(max_speed_correction, parameter, tunable, 15.0, 0.0, 100.0, "m/s", "Bound on the along-track speed correction")
FMU_REAL(load_factor_max, parameter, tunable, 1.3, 1.0, 4.0, "1", "Admissible load factor |a - g|/g (plan check and reference bound)")
FMU_REAL(airspeed_min, parameter, tunable, 120.0, 1.0, 400.0, "m/s", "Envelope: lowest airspeed a plan may require")
FMU_REAL(airspeed_max, parameter, tunable, 260.0, 1.0, 400.0, "m/s", "Envelope: highest airspeed a plan may require")

/* ---- fast loop, NID (Eqs. 27-38): P1 = 2 zeta / T, P0 = 1 / T^2 */
FMU_REAL(nid_zeta, parameter, tunable, 0.7, 0.05, 5.0, "1", "Damping ratio of the prescribed attitude dynamics (Eq. 38)")
FMU_REAL(nid_response_time, parameter, tunable, 0.8, 0.05, 30.0, "s", "Response time T = 1/omega_n of the prescribed dynamics (paper example P1 = 1.4, P0 = 1 is T = 1 s)")
FMU_BOOL(nid_servo_compensation, parameter, tunable, 1, "Lead the commands by the internal model's servo time constants (inverts the first-order servo lag)")
FMU_REAL(nid_pinv_rtol, parameter, fixed, 1e-3, 0.0, 0.5, "1", "Singular values of B* below rtol * s_max are dropped in the pseudo-inverse")

/* ---- fast loop, MPC (Eqs. 39-56, docs/mpc.md). Tunable: a usable new set is taken at the next doStep (the
 *      MPC restarts from the current state and commands); an unusable one is refused (logged) and reverted */
FMU_REAL(mpc_sample_time, parameter, tunable, 0.1, 1e-3, 10.0, "s", "MPC sample time T (a whole multiple of fast_period)")
FMU_INT(mpc_P, parameter, tunable, 40, 1, 80, "MPC prediction horizon P, samples")
FMU_INT(mpc_M, parameter, tunable, 4, 1, 5, "MPC control horizon M, samples (M <= P)")
FMU_REAL(mpc_gamma_theta, parameter, tunable, 2.0, 0.0, NOMAX, "1/rad", "MPC output weight gamma (Q = diag(gamma)) on pitch")
FMU_REAL(mpc_gamma_h, parameter, tunable, 0.2, 0.0, NOMAX, "1/m", "MPC output weight on altitude")
FMU_REAL(mpc_gamma_phi, parameter, tunable, 8.0, 0.0, NOMAX, "1/rad", "MPC output weight on roll")
FMU_REAL(mpc_gamma_psi, parameter, tunable, 12.0, 0.0, NOMAX, "1/rad", "MPC output weight on heading")
FMU_REAL(mpc_gamma_beta, parameter, tunable, 8.0, 0.0, NOMAX, "1/rad", "MPC output weight on sideslip (target 0; 0 = the paper's four outputs)")
FMU_REAL(mpc_lambda_elevator, parameter, tunable, 1.0, 0.0, NOMAX, "1/rad", "MPC move weight lambda (R = diag(lambda), > 0) on the elevator command")
FMU_REAL(mpc_lambda_aileron, parameter, tunable, 1.0, 0.0, NOMAX, "1/rad", "MPC move weight on the aileron command (> 0)")
FMU_REAL(mpc_lambda_rudder, parameter, tunable, 1.0, 0.0, NOMAX, "1/rad", "MPC move weight on the rudder command (> 0)")
FMU_REAL(mpc_tau_theta, parameter, tunable, 1.0, 0.0, NOMAX, "s", "MPC reference-trajectory time constant (Eq. 53, > 0) for pitch")
FMU_REAL(mpc_tau_h, parameter, tunable, 3.0, 0.0, NOMAX, "s", "MPC reference-trajectory time constant for altitude (> 0)")
FMU_REAL(mpc_tau_phi, parameter, tunable, 1.0, 0.0, NOMAX, "s", "MPC reference-trajectory time constant for roll (> 0)")
FMU_REAL(mpc_tau_psi, parameter, tunable, 2.0, 0.0, NOMAX, "s", "MPC reference-trajectory time constant for heading (> 0)")
FMU_REAL(mpc_tau_beta, parameter, tunable, 1.0, 0.0, NOMAX, "s", "MPC reference-trajectory time constant for sideslip (> 0)")
FMU_BOOL(mpc_decoupled, parameter, tunable, 0, "MPC on separate longitudinal and lateral models (the paper's); false: the full coupled linearisation")
FMU_BOOL(mpc_constrained, parameter, tunable, 1, "MPC limits by a box QP (active set); false: Eq. (56) with the first move clipped to the limits")
FMU_INT(mpc_qp_max_iter, parameter, tunable, 60, 1, 200, "MPC active-set QP iteration budget per sample")
FMU_REAL(mpc_rate_scale, parameter, tunable, 1.0, 0.0, 1.0, "1", "Fraction (0, 1] of the servo rate limit an MPC command move may use")

/* ---- internal-model mismatch (robustness studies; 1 = perfect model) */
FMU_REAL(mismatch_force, parameter, fixed, 1.0, 0.1, 10.0, "1", "Scale on the internal model's force coefficients CL_*, CD_*, CY_*")
FMU_REAL(mismatch_moment, parameter, fixed, 1.0, 0.1, 10.0, "1", "Scale on the stability/damping moment coefficients Cm_*, Cl_*, Cn_* (not the controls)")
FMU_REAL(mismatch_control, parameter, fixed, 1.0, 0.1, 10.0, "1", "Scale on the control moment coefficients Cm_de, Cl_da, Cl_dr, Cn_da, Cn_dr")
FMU_REAL(mismatch_inertia, parameter, fixed, 1.0, 0.1, 10.0, "1", "Scale on Ixx, Iyy, Izz, Ixz")
FMU_REAL(mismatch_thrust, parameter, fixed, 1.0, 0.1, 10.0, "1", "Scale on thrust_max_sl")

/* ---- internal model: the aircraft data, declared once for the plant and the guidance in
 *      fmu_sources/airframe/airframe_variables.h (airframe.h AF_PARAM_LIST) */
#define FMU_DESC_PREFIX "Internal model: "
#include "airframe_variables.h"
#undef FMU_DESC_PREFIX

/* ---- inputs: the plant's outputs under the same names; start values = the default plant's trimmed outputs
 * (tests/test_interfaces.py checks it), so that an unconnected guidance initialises in any tool */
FMU_REAL(north, input, continuous, 0.0, NOMIN, NOMAX, "m", "Aircraft position north")
FMU_REAL(east, input, continuous, 0.0, NOMIN, NOMAX, "m", "Aircraft position east")
FMU_REAL(down, input, continuous, -6000.0, NOMIN, NOMAX, "m", "Aircraft position down")
FMU_REAL(altitude, input, continuous, 6000.0, NOMIN, NOMAX, "m", "Aircraft altitude")
FMU_REAL(v_north, input, continuous, 205.0, NOMIN, NOMAX, "m/s", "Inertial velocity north")
FMU_REAL(v_east, input, continuous, 0.0, NOMIN, NOMAX, "m/s", "Inertial velocity east")
FMU_REAL(v_down, input, continuous, -1.7763568394002505e-15, NOMIN, NOMAX, "m/s", "Inertial velocity down")
FMU_REAL(u, input, continuous, 204.81293654005086, NOMIN, NOMAX, "m/s", "Body velocity x")
FMU_REAL(v, input, continuous, 0.0, NOMIN, NOMAX, "m/s", "Body velocity y")
FMU_REAL(w, input, continuous, 8.755628237945128, NOMIN, NOMAX, "m/s", "Body velocity z")
FMU_REAL(p, input, continuous, 0.0, NOMIN, NOMAX, "rad/s", "Roll rate")
FMU_REAL(q, input, continuous, 0.0, NOMIN, NOMAX, "rad/s", "Pitch rate")
FMU_REAL(r, input, continuous, 0.0, NOMIN, NOMAX, "rad/s", "Yaw rate")
FMU_REAL(phi, input, continuous, 0.0, NOMIN, NOMAX, "rad", "Roll angle")
FMU_REAL(theta, input, continuous, 0.04272337753324322, NOMIN, NOMAX, "rad", "Pitch angle")
FMU_REAL(psi, input, continuous, 0.0, NOMIN, NOMAX, "rad", "Yaw angle")
FMU_REAL(airspeed, input, continuous, 205.0, NOMIN, NOMAX, "m/s", "True airspeed")
FMU_REAL(alpha, input, continuous, 0.04272337753324321, NOMIN, NOMAX, "rad", "Angle of attack")
FMU_REAL(beta, input, continuous, 0.0, NOMIN, NOMAX, "rad", "Sideslip angle")
FMU_REAL(mach, input, continuous, 0.6478559485604254, NOMIN, NOMAX, "1", "Mach number")
FMU_REAL(load_factor, input, continuous, 0.9990874953173211, NOMIN, NOMAX, "1", "Load factor -accel_z/g")
FMU_REAL(accel_x, input, continuous, 0.4188457641933885, NOMIN, NOMAX, "m/s2", "Body specific force x")
FMU_REAL(accel_y, input, continuous, 0.0, NOMIN, NOMAX, "m/s2", "Body specific force y")
FMU_REAL(accel_z, input, continuous, -9.797701385953607, NOMIN, NOMAX, "m/s2", "Body specific force z")
FMU_REAL(elevator, input, continuous, 0.00033841501055048817, NOMIN, NOMAX, "rad", "Actual elevator")
FMU_REAL(aileron, input, continuous, 0.0, NOMIN, NOMAX, "rad", "Actual aileron")
FMU_REAL(rudder, input, continuous, 0.0, NOMIN, NOMAX, "rad", "Actual rudder")
FMU_REAL(throttle, input, continuous, 0.37525754912582004, NOMIN, NOMAX, "1", "Actual throttle 0..1")
FMU_REAL(thrust, input, continuous, 177023.83888583508, NOMIN, NOMAX, "N", "Engine thrust")

/* ---- outputs */
FMU_REAL(elevator_cmd, output, continuous, 0.0, NOMIN, NOMAX, "rad", "Elevator command (absolute)")
FMU_REAL(aileron_cmd, output, continuous, 0.0, NOMIN, NOMAX, "rad", "Aileron command (absolute)")
FMU_REAL(rudder_cmd, output, continuous, 0.0, NOMIN, NOMAX, "rad", "Rudder command (absolute)")
FMU_REAL(throttle_cmd, output, continuous, 0.0, NOMIN, NOMAX, "1", "Throttle command 0..1 (IKP thrust, Delta_f)")
FMU_REAL(phi_ref, output, continuous, 0.0, NOMIN, NOMAX, "rad", "Roll pseudocontrol Phi_bar (Eq. 26b)")
FMU_REAL(theta_ref, output, continuous, 0.0, NOMIN, NOMAX, "rad", "Pitch pseudocontrol Theta_bar (Eq. 26a)")
FMU_REAL(psi_ref, output, continuous, 0.0, NOMIN, NOMAX, "rad", "Yaw pseudocontrol Psi_bar (Eq. 26c)")
FMU_REAL(north_ref, output, continuous, 0.0, NOMIN, NOMAX, "m", "Reference position north R_N^D")
FMU_REAL(east_ref, output, continuous, 0.0, NOMIN, NOMAX, "m", "Reference position east R_E^D")
FMU_REAL(down_ref, output, continuous, 0.0, NOMIN, NOMAX, "m", "Reference position down R_D^D")
FMU_REAL(v_north_ref, output, continuous, 0.0, NOMIN, NOMAX, "m/s", "Reference velocity north")
FMU_REAL(v_east_ref, output, continuous, 0.0, NOMIN, NOMAX, "m/s", "Reference velocity east")
FMU_REAL(v_down_ref, output, continuous, 0.0, NOMIN, NOMAX, "m/s", "Reference velocity down")
FMU_REAL(lateral_deviation, output, continuous, 0.0, NOMIN, NOMAX, "m", "LD (Eq. 19): reference right of the aircraft > 0")
FMU_REAL(vertical_deviation, output, continuous, 0.0, NOMIN, NOMAX, "m", "VD (Eq. 20) = down_ref - down: aircraft above the reference > 0")
FMU_REAL(along_track_error, output, continuous, 0.0, NOMIN, NOMAX, "m", "Along-track error: aircraft behind the reference > 0")
FMU_INT(waypoint_index, output, discrete, 0, NOMIN, NOMAX, "Next waypoint, 1-based (0 = no plan)")
FMU_REAL(eta_error, output, continuous, 0.0, NOMIN, NOMAX, "s", "Predicted arrival-time error at the next waypoint (late > 0)")
FMU_INT(plan_status, output, discrete, 0, NOMIN, NOMAX, "1 flying, 0 no plan, < 0 last submitted plan rejected (docs/guidance.md)")
FMU_INT(plan_revision_active, output, discrete, 0, NOMIN, NOMAX, "plan_revision of the plan being flown")
FMU_INT(plan_rejected_leg, output, discrete, 0, NOMIN, NOMAX, "Waypoint (1-based) ending the leg of the last rejection (0 = none / not leg-specific)")
FMU_REAL(alpha_ref, output, continuous, 0.0, NOMIN, NOMAX, "rad", "IKP angle of attack")
FMU_REAL(thrust_ref, output, continuous, 0.0, NOMIN, NOMAX, "N", "IKP thrust (Delta_f)")
FMU_INT(nid_saturated, output, discrete, 0, NOMIN, NOMAX, "Bit set of NID commands at a limit (1 elevator, 2 aileron, 4 rudder; 0 while MPC flies)")
FMU_INT(controller_active, output, discrete, 0, NOMIN, NOMAX, "Fast loop flying: 1 NID, 2 MPC (0 before initialisation)")
FMU_INT(mpc_saturated, output, discrete, 0, NOMIN, NOMAX, "Bit set of MPC commands at a position limit after the last sample (1 elevator, 2 aileron, 4 rudder; 0 while NID flies)")
FMU_INT(mpc_qp_iterations, output, discrete, 0, NOMIN, NOMAX, "Active-set QP iterations of the last MPC sample")
FMU_INT(fast_loop_failures, output, discrete, 0, NOMIN, NOMAX, "Fast-loop samples (either controller) that held the previous commands because the computation failed")
