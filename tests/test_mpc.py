"""The MPC fast loop (fmu_sources/guidance/gd_mpc.c) against independent oracles: python-control's
ZOH discretisation, numpy recursions and least squares for Eqs. (47)-(56), scipy.optimize for the
constrained QP, and the nonlinear airframe model for the one-step prediction.

The C code is compiled with -Werror into a test-only library (tests/support/mpc.py).
"""

from __future__ import annotations

import ctypes
import math

import control
import numpy as np
import pytest
from scipy.optimize import LinearConstraint, lsq_linear, minimize, nnls

from support import mpc as h

T = 0.1


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return h.build_library(tmp_path_factory.mktemp("mpc"))


@pytest.fixture(scope="module")
def params():
    return h.load_params()


@pytest.fixture(scope="module")
def trimmed(lib, params):
    return h.trim(lib, params, 200.0, 5000.0, 0.3)


def off_trim_state(lib, tr) -> np.ndarray:
    """A banked, pitching, yawing state with surfaces away from their commands (not an equilibrium)."""
    x = np.ascontiguousarray(tr.x[:], dtype=float)
    q = np.zeros(4)
    lib.fv_quat_from_euler(0.3, tr.theta + 0.05, 0.35, h.ptr(q))
    x[h.X_Q0 : h.X_Q0 + 4] = q
    x[h.X_P : h.X_R + 1] = [0.02, 0.03, -0.01]
    x[h.X_DE] += 0.01
    x[h.X_DA] = 0.02
    x[h.X_V] = 2.0
    return x


def model(lib, m, p, x, c0, yd):
    """(Ac, Bc, F, Gd, C, y0) of one sample from the C module."""
    mats = [
        np.zeros((h.NZ, h.NZ)),
        np.zeros((h.NZ, h.NB)),
        np.zeros((h.NZ, h.NZ)),
        np.zeros((h.NZ, h.NB)),
        np.zeros((h.NY, h.NZ)),
        np.zeros(h.NY),
    ]
    rc = lib.gd_mpc_test_model(
        ctypes.byref(m),
        ctypes.byref(p),
        h.ptr(x),
        h.ptr(np.asarray(c0, float)),
        ctypes.byref(yd),
        *[h.ptr(a) for a in mats],
    )
    assert rc == 0, lib.gd_mpc_status_str(rc)
    return mats


def problem(lib, m, p, x, c0, yd):
    """Everything of one sample: H, Y*, Ytr, Q^2 rows, W, g, A, b, unconstrained and QP moves, iterations."""
    cfg = m.cfg
    nv, nrow = h.NU * cfg.M, h.NY * cfg.P
    H, ys, ytr, qw = np.zeros((nrow, nv)), np.zeros(nrow), np.zeros(nrow), np.zeros(nrow)
    W, g = np.zeros((nv, nv)), np.zeros(nv)
    A, b = np.zeros((4 * nv, nv)), np.zeros(4 * nv)
    du_unc, du_qp = np.zeros(nv), np.zeros(nv)
    ncon, iters = ctypes.c_int(), ctypes.c_int()
    rc = lib.gd_mpc_test_problem(
        ctypes.byref(m),
        ctypes.byref(p),
        h.ptr(x),
        h.ptr(np.asarray(c0, float)),
        ctypes.byref(yd),
        h.ptr(H),
        h.ptr(ys),
        h.ptr(ytr),
        h.ptr(qw),
        h.ptr(W),
        h.ptr(g),
        h.ptr(A),
        h.ptr(b),
        ctypes.byref(ncon),
        h.ptr(du_unc),
        h.ptr(du_qp),
        ctypes.byref(iters),
    )
    assert rc == 0, lib.gd_mpc_status_str(rc)
    n = ncon.value
    return dict(
        H=H,
        ystar=ys,
        ytr=ytr,
        qw=qw,
        W=W,
        g=g,
        A=A[:n],
        b=b[:n],
        du_unc=du_unc,
        du_qp=du_qp,
        iters=iters.value,
    )


def targets(tr, **kw) -> h.GdMpcTargets:
    base = dict(theta=tr.theta, h=5000.0, h_rate=0.0, phi=0.0, psi=0.3, throttle=tr.throttle)
    base.update(kw)
    return h.GdMpcTargets(**base)


def test_discretised_local_model_equals_control_c2d_zoh(lib, params, trimmed):
    m = h.init(lib, h.config(lib), params, trimmed)
    x = off_trim_state(lib, trimmed)
    Ac, Bc, F, Gd, _, _ = model(
        lib,
        m,
        params,
        x,
        [trimmed.elevator + 0.02, 0.05, -0.01],
        targets(trimmed, throttle=trimmed.throttle + 0.1),
    )
    sysd = control.c2d(control.ss(Ac, Bc, np.eye(h.NZ), np.zeros((h.NZ, h.NB))), T, "zoh")
    np.testing.assert_allclose(F, sysd.A, rtol=0, atol=1e-9)
    np.testing.assert_allclose(Gd, sysd.B, rtol=0, atol=1e-9)
    assert np.abs(Bc[:, h.NU]).max() > 1.0  # off trim: the drift column is not trivially zero


def test_drift_column_is_zero_at_trim_with_commands_on_the_surfaces(lib, params):
    tr = h.trim(lib, params, 200.0, 5000.0, 0.0)
    m = h.init(lib, h.config(lib), params, tr)
    x = np.ascontiguousarray(tr.x[:], dtype=float)
    _, Bc, _, _, _, y0 = model(lib, m, params, x, [tr.elevator, tr.aileron, tr.rudder], targets(tr, psi=0.0))
    f0 = Bc[:, h.NU]
    assert np.abs(f0[:9]).max() < 1e-6 and abs(f0[13]) < 1e-3  # accelerations, rates, thrust rate ~ 0
    np.testing.assert_allclose(y0[:4], [tr.theta, 5000.0, 0.0, 0.0], atol=1e-9)


def test_one_step_prediction_matches_the_nonlinear_airframe(lib, params, trimmed):
    """Y(k+1) = y0 + Y*_1 + h_1 du from the affine model vs RK4 of the nonlinear model (second-order error)."""
    m = h.init(lib, h.config(lib), params, trimmed)
    x = off_trim_state(lib, trimmed)
    c0 = np.array([trimmed.elevator + 0.02, 0.05, -0.01])
    yd = targets(trimmed, throttle=trimmed.throttle)
    _, _, F, Gd, C, y0 = model(lib, m, params, x, c0, yd)
    du = np.array([0.01, -0.01, 0.005])
    y_lin = y0 + C @ (Gd[:, : h.NU] @ du + Gd[:, h.NU])
    xs = x.copy()
    u = h.AfInputs(
        elevator_cmd=c0[0] + du[0],
        aileron_cmd=c0[1] + du[1],
        rudder_cmd=c0[2] + du[2],
        throttle_cmd=yd.throttle,
    )
    xs[h.X_DT] = yd.throttle  # the linear model holds the IKP throttle on the engine directly
    for _ in range(10):
        assert lib.af_step(ctypes.byref(params), h.ptr(xs), ctypes.byref(u), T / 10) == 0
    phi, theta, psi = h.euler(lib, xs)
    beta = math.asin(xs[h.X_V] / np.linalg.norm(xs[h.X_U : h.X_W + 1]))
    y_nl = np.array([theta, -xs[h.X_D], phi, psi, beta])
    change = np.abs(y_nl - y0)
    assert change[0] > 1e-3 and change[2] > 1e-3  # the step really moves the outputs
    err = np.abs(y_lin - y_nl)
    assert np.all(err <= 1e-3 * change + np.array([2e-6, 2e-4, 2e-6, 2e-6, 2e-6])), (err, change)


def test_dynamic_matrix_and_free_response_equal_numpy_recursions(lib, params, trimmed):
    """Eqs. (47)-(52) rebuilt in numpy from F, G, C; and the prediction H dU + Y* = the simulated model."""
    m = h.init(lib, h.config(lib, P=25, M=3), params, trimmed)
    x = off_trim_state(lib, trimmed)
    c0 = [trimmed.elevator, 0.04, 0.0]
    yd = targets(trimmed, theta=trimmed.theta + 0.03, phi=0.2)
    _, _, F, Gd, C, _ = model(lib, m, params, x, c0, yd)
    pb = problem(lib, m, params, x, c0, yd)
    P, M = 25, 3
    G, g0 = Gd[:, : h.NU], Gd[:, h.NU]
    hp = [
        sum(C @ np.linalg.matrix_power(F, i - 1) @ G for i in range(1, p + 1)) for p in range(1, P + 1)
    ]  # Eq. 49
    H = np.zeros((P * h.NY, M * h.NU))
    for p in range(P):
        for i in range(min(p + 1, M)):
            H[p * h.NY : (p + 1) * h.NY, i * h.NU : (i + 1) * h.NU] = hp[p - i]  # Eq. 52
    np.testing.assert_allclose(pb["H"], H, rtol=1e-10, atol=1e-12)
    # simulate dz(j+1) = F dz + G dc + g0 with the moves held after M samples
    rng = np.random.default_rng(1)
    dU = rng.normal(scale=0.01, size=M * h.NU)
    z, dc, ysim = np.zeros(h.NZ), np.zeros(h.NU), []
    for p in range(P):
        if p < M:
            dc = dc + dU[p * h.NU : (p + 1) * h.NU]
        z = F @ z + G @ dc + g0
        ysim.append(C @ z)
    np.testing.assert_allclose(pb["H"] @ dU + pb["ystar"], np.concatenate(ysim), rtol=1e-9, atol=1e-10)


def test_reference_trajectory_is_eq53_from_the_current_outputs(lib, params, trimmed):
    cfg = h.config(lib, P=20, M=2)
    m = h.init(lib, cfg, params, trimmed)
    x = np.ascontiguousarray(trimmed.x[:], dtype=float)
    yd = targets(trimmed, theta=trimmed.theta + 0.05, h=5030.0, h_rate=2.0, phi=0.1, psi=0.3 + 0.2)
    pb = problem(lib, m, params, x, [trimmed.elevator, trimmed.aileron, trimmed.rudder], yd)
    ytr = pb["ytr"].reshape(20, h.NY)
    e = np.array([0.05, 30.0, 0.1, 0.2, 0.0])
    tau = np.array(cfg.tau[:])
    E = np.exp(-T / tau)
    for p in range(20):  # Ytr(k) = Y(k) = 0 in deviation coordinates (Eq. 54); the error decays as E^p
        ydp = e + np.array([0, 2.0 * T * (p + 1), 0, 0, 0])
        np.testing.assert_allclose(ytr[p], ydp - E ** (p + 1) * e, atol=1e-9)
    # constant-target outputs follow Ytr(k+1) = E Ytr(k) + (I - E) Yd exactly
    rec = np.zeros(h.NY)
    for p in range(20):
        rec = E * rec + (1 - E) * e
        for o in (0, 2, 3):
            assert ytr[p, o] == pytest.approx(rec[o], abs=1e-12)


def test_unconstrained_move_equals_numpy_least_squares_of_eq55(lib, params, trimmed):
    cfg = h.config(lib)
    m = h.init(lib, cfg, params, trimmed)
    x = off_trim_state(lib, trimmed)
    pb = problem(lib, m, params, x, [trimmed.elevator, 0.02, 0.0], targets(trimmed, h=5010.0, phi=0.25))
    q = np.sqrt(pb["qw"])
    lam = np.tile(np.array(cfg.lambda_[:]), cfg.M)
    A = np.vstack([q[:, None] * pb["H"], np.diag(lam)])
    rhs = np.concatenate([q * (pb["ytr"] - pb["ystar"]), np.zeros(lam.size)])
    sol, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    np.testing.assert_allclose(pb["du_unc"], sol, rtol=1e-8, atol=1e-12)
    assert np.abs(sol).max() > 1e-3


def qp_cost(W, g, x):
    return 0.5 * x @ W @ x - g @ x


def test_qp_equals_unconstrained_solution_when_no_limit_is_active(lib, params, trimmed):
    m = h.init(lib, h.config(lib), params, trimmed)
    x = np.ascontiguousarray(trimmed.x[:], dtype=float)
    pb = problem(
        lib,
        m,
        params,
        x,
        [trimmed.elevator, trimmed.aileron, trimmed.rudder],
        targets(trimmed, theta=trimmed.theta + 0.002, phi=0.01),
    )
    assert np.all(pb["A"] @ pb["du_unc"] < pb["b"])  # inactive
    np.testing.assert_allclose(pb["du_qp"], pb["du_unc"], rtol=1e-12, atol=1e-15)
    assert pb["iters"] == 2  # one full step, one multiplier check


def test_qp_matches_scipy_lsq_linear_when_rate_limits_are_active(lib, params, trimmed):
    """A 300 m altitude demand: the elevator moves hit their rate box; positions stay inside."""
    cfg = h.config(lib)
    m = h.init(lib, cfg, params, trimmed)
    x = np.ascontiguousarray(trimmed.x[:], dtype=float)
    pb = problem(
        lib,
        m,
        params,
        x,
        [trimmed.elevator, trimmed.aileron, trimmed.rudder],
        targets(trimmed, h=5300.0, phi=0.6),
    )
    nv = h.NU * cfg.M
    rate = np.tile(np.array(m.rate[:]) * T, cfg.M)
    lb, ub = -rate.copy(), rate.copy()
    lb[:3] = -pb["b"][1:6:2]
    ub[:3] = pb["b"][0:6:2]
    q = np.sqrt(pb["qw"])
    lam = np.tile(np.array(cfg.lambda_[:]), cfg.M)
    A = np.vstack([q[:, None] * pb["H"], np.diag(lam)])
    rhs = np.concatenate([q * (pb["ytr"] - pb["ystar"]), np.zeros(nv)])
    ref = lsq_linear(A, rhs, bounds=(lb, ub), tol=1e-14, method="bvls").x
    assert np.all(pb["A"] @ ref <= pb["b"] + 1e-12)  # the box solution satisfies the position rows too
    assert np.sum(np.isclose(np.abs(ref), rate, rtol=1e-9)) >= 2  # rate limits really active
    assert np.any(np.abs(pb["du_unc"]) > rate * 1.5)
    np.testing.assert_allclose(pb["du_qp"], ref, rtol=1e-7, atol=1e-10)


def test_qp_matches_scipy_when_position_limits_are_active(lib, params, trimmed):
    """Aileron command 1 degree below its limit with a large roll demand: cumulative position rows bind."""
    cfg = h.config(lib)
    m = h.init(lib, cfg, params, trimmed)
    x = np.ascontiguousarray(trimmed.x[:], dtype=float)
    c0 = [trimmed.elevator, params.aileron_max - math.radians(1.0), trimmed.rudder]
    pb = problem(lib, m, params, x, c0, targets(trimmed, phi=0.8, psi=0.5))
    W, g, A, b = pb["W"], pb["g"], pb["A"], pb["b"]
    ref = minimize(
        lambda z: qp_cost(W, g, z),
        np.zeros(g.size),
        jac=lambda z: W @ z - g,
        hess=lambda z: W,
        method="trust-constr",
        constraints=[LinearConstraint(A, -np.inf, b)],
        options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000},
    ).x
    du = pb["du_qp"]
    assert np.all(A @ du <= b + 1e-12)
    active = np.isclose(A @ du, b, atol=1e-12)
    assert np.any(active[6:])  # a later-move (cumulative position) row is active
    assert_kkt(W, g, A, b, du)
    assert qp_cost(W, g, du) <= qp_cost(W, g, ref) + 1e-9 * abs(qp_cost(W, g, ref))
    np.testing.assert_allclose(du, ref, atol=1e-5)


def assert_kkt(W, g, A, b, x, tol=1e-9):
    """Convex-QP optimality certificate: W x - g + A_act' lam = 0 with lam >= 0 (scipy NNLS)."""
    act = np.isclose(A @ x, b, atol=1e-12)
    grad = W @ x - g
    if not act.any():
        assert np.abs(grad).max() <= tol * (1 + np.abs(g).max())
        return
    lam, resid = nnls(A[act].T, -grad)
    assert resid <= tol * (1 + np.linalg.norm(g)), resid


def random_qp(rng, n):
    """A random strictly convex QP with rate-box and cumulative-position rows as in gd_mpc.c."""
    R = rng.normal(size=(n + 3, n))
    W = R.T @ R + 0.1 * np.eye(n)
    g = rng.normal(scale=3.0, size=n)
    rows, b = [], []
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        rows += [e, -e]
        b += [0.3, 0.3]
    for i in range(3, n):
        s = np.zeros(n)
        s[i % 3 : i + 1 : 3] = 1.0
        rows += [s, -s]
        b += [0.5, 0.4]
    return W, g, np.array(rows), np.array(b)


@pytest.mark.parametrize("seed", range(6))
def test_active_set_qp_matches_scipy_trust_constr_on_random_problems(lib, seed):
    rng = np.random.default_rng(seed)
    n = 12
    W, g, A, b = random_qp(rng, n)
    x = np.zeros(n)
    it, na = ctypes.c_int(), ctypes.c_int()
    conv = lib.gd_mpc_test_qp(
        n, h.ptr(W), h.ptr(g), len(b), h.ptr(A), h.ptr(b), 100, h.ptr(x), ctypes.byref(it), ctypes.byref(na)
    )
    assert conv == 1
    ref = minimize(
        lambda z: qp_cost(W, g, z),
        np.zeros(n),
        jac=lambda z: W @ z - g,
        hess=lambda z: W,
        method="trust-constr",
        constraints=[LinearConstraint(A, -np.inf, b)],
        options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000},
    ).x
    assert np.all(A @ x <= b + 1e-12)
    assert na.value >= 1
    assert_kkt(W, g, A, b, x)
    np.testing.assert_allclose(x, ref, atol=1e-6)
    assert qp_cost(W, g, x) <= qp_cost(W, g, ref) + 1e-10


def test_truncated_qp_is_still_feasible_and_no_worse_than_zero(lib):
    rng = np.random.default_rng(42)
    W, g, A, b = random_qp(rng, 15)
    full = np.zeros(15)
    it, na = ctypes.c_int(), ctypes.c_int()
    assert (
        lib.gd_mpc_test_qp(
            15,
            h.ptr(W),
            h.ptr(g),
            len(b),
            h.ptr(A),
            h.ptr(b),
            200,
            h.ptr(full),
            ctypes.byref(it),
            ctypes.byref(na),
        )
        == 1
    )
    assert it.value > 3
    for budget in range(1, it.value):
        x = np.zeros(15)
        conv = lib.gd_mpc_test_qp(
            15,
            h.ptr(W),
            h.ptr(g),
            len(b),
            h.ptr(A),
            h.ptr(b),
            budget,
            h.ptr(x),
            ctypes.byref(it),
            ctypes.byref(na),
        )
        assert conv == 0 and it.value == budget
        assert np.all(A @ x <= b + 1e-12)
        assert qp_cost(W, g, x) <= 0.0 + 1e-15
        assert qp_cost(W, g, x) >= qp_cost(W, g, full) - 1e-12


def test_decoupled_mode_makes_elevator_independent_of_lateral_targets(lib, params, trimmed):
    x = off_trim_state(lib, trimmed)
    c0 = [trimmed.elevator, 0.02, 0.0]
    moves = {}
    for dec in (0, 1):
        m = h.init(lib, h.config(lib, decoupled=dec), params, trimmed)
        moves[dec] = [
            problem(lib, m, params, x, c0, targets(trimmed, phi=phi))["du_unc"][0::3] for phi in (0.0, 0.2)
        ]
    np.testing.assert_allclose(moves[1][0], moves[1][1], rtol=1e-9, atol=1e-14)
    assert np.abs(moves[1][0]).max() > 1e-3
    assert np.abs(moves[0][0] - moves[0][1]).max() > 1e-6  # the coupled model sees bank -> pitch coupling


def step_once(lib, m, p, x, u_prev, yd):
    out, d = np.zeros(3), h.GdMpcDiag()
    rc = lib.gd_mpc_step(
        ctypes.byref(m),
        ctypes.byref(p),
        h.ptr(x),
        h.ptr(np.asarray(u_prev, float)),
        ctypes.byref(yd),
        h.ptr(out),
        ctypes.byref(d),
    )
    return rc, out, d


def test_step_respects_position_and_rate_limits_and_reports_them(lib, params, trimmed):
    m = h.init(lib, h.config(lib), params, trimmed)
    x = np.ascontiguousarray(trimmed.x[:], dtype=float)
    u_prev = [trimmed.elevator, params.aileron_max - 0.01, trimmed.rudder]
    rc, out, d = step_once(lib, m, params, x, u_prev, targets(trimmed, h=4000.0, phi=1.0))
    assert rc == 0
    assert out[1] == pytest.approx(params.aileron_max, abs=1e-12) and d.saturated & 2
    # on its rate bound to 1e-9 rad: the active-set iterate lands on the blocking row within the KKT round-off
    # (7.6e-12 rad short of it with gamma_psi = 12)
    assert abs(out[0] - u_prev[0]) == pytest.approx(params.elevator_rate * T, abs=1e-9)
    assert d.qp_converged == 1 and d.qp_active >= 2
    np.testing.assert_allclose(d.du, out - np.array(u_prev), atol=1e-12)
    assert m.n_samples == 1 and m.last_status == 0
    # the same demand through the unconstrained law of Eq. (56): clipped into the same box
    m2 = h.init(lib, h.config(lib, constrained=0), params, trimmed)
    rc, out2, d2 = step_once(lib, m2, params, x, u_prev, targets(trimmed, h=4000.0, phi=1.0))
    assert rc == 0 and abs(d2.du_unc[0]) > params.elevator_rate * T
    assert abs(out2[0] - u_prev[0]) <= params.elevator_rate * T + 1e-12 and out2[1] <= params.aileron_max


def test_saved_state_is_plain_data(lib, params, trimmed):
    """A byte copy of GdMpc (what fmi2GetFMUstate stores) continues exactly like the original."""
    m = h.init(lib, h.config(lib), params, trimmed)
    x = off_trim_state(lib, trimmed)
    yd = targets(trimmed, phi=0.2)
    _, u1, _ = step_once(lib, m, params, x, [trimmed.elevator, 0.0, 0.0], yd)
    copy = h.GdMpc()
    ctypes.memmove(ctypes.byref(copy), ctypes.byref(m), ctypes.sizeof(m))
    _, a, _ = step_once(lib, m, params, x, u1, yd)
    _, b, _ = step_once(lib, copy, params, x, u1, yd)
    assert np.array_equal(a, b)


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("sample_time", 0.0, "sample_time = 0"),
        ("P", 0, "prediction horizon P = 0"),
        ("P", 81, "P = 81"),
        ("M", 6, "control horizon M = 6"),
        ("qp_max_iter", 0, "qp_max_iter = 0"),
        ("rate_scale", 1.5, "rate_scale = 1.5"),
        ("decoupled", 2, "decoupled = 2"),
    ],
)
def test_bad_config_is_refused_with_the_field_and_value(lib, params, trimmed, field, value, words):
    cfg = h.config(lib, **{field: value})
    msg = ctypes.create_string_buffer(256)
    assert lib.gd_mpc_check_config(ctypes.byref(cfg), msg, 256) == 1
    assert words in msg.value.decode() and "expected" in msg.value.decode()
    with pytest.raises(RuntimeError, match="expected"):
        h.init(lib, cfg, params, trimmed)


@pytest.mark.parametrize(
    "arr, idx, value, words",
    [
        ("gamma", 1, -1.0, "gamma[h] = -1"),
        ("lambda_", 2, 0.0, "lambda[rudder] = 0"),
        ("tau", 3, 0.0, "tau[psi] = 0"),
        ("gamma", 0, float("nan"), "gamma[theta] = nan"),
    ],
)
def test_bad_weights_are_refused_naming_the_output_or_input(lib, arr, idx, value, words):
    cfg = h.config(lib)
    getattr(cfg, arr)[idx] = value
    msg = ctypes.create_string_buffer(256)
    assert lib.gd_mpc_check_config(ctypes.byref(cfg), msg, 256) == 1
    assert words in msg.value.decode()


def test_non_finite_input_or_failed_model_holds_the_previous_command(lib, params, trimmed):
    m = h.init(lib, h.config(lib), params, trimmed)
    u_prev = [trimmed.elevator, 0.01, -0.02]
    x = np.ascontiguousarray(trimmed.x[:], dtype=float)
    rc, out, _ = step_once(lib, m, params, x, u_prev, targets(trimmed, psi=float("nan")))
    assert rc == 5 and np.array_equal(out, u_prev)
    x[h.X_U : h.X_W + 1] = 0.0  # airspeed 0: the airframe refuses
    rc, out, _ = step_once(lib, m, params, x, u_prev, targets(trimmed))
    assert rc == 2 and np.array_equal(out, u_prev)
    assert b"internal model" in lib.gd_mpc_status_str(rc)
    assert m.n_failures == 2 and m.last_status == 2
    un = h.GdMpc()  # never initialised
    rc, out, _ = step_once(lib, un, params, x, u_prev, targets(trimmed))
    assert rc == 1


def test_heading_error_is_wrapped_across_plus_minus_pi(lib, params):
    """Heading 179 deg with target -179 deg asks for the same +2 deg turn as 0 -> 2 deg (no wind: the
    dynamics do not depend on the heading)."""
    moves = []
    a179 = math.radians(179.0)
    for psi0, psid in ((a179, -a179), (0.0, math.radians(2.0))):
        tr = h.trim(lib, params, 200.0, 5000.0, psi0)
        m = h.init(lib, h.config(lib), params, tr)
        x = np.ascontiguousarray(tr.x[:], dtype=float)
        pb = problem(lib, m, params, x, [tr.elevator, tr.aileron, tr.rudder], targets(tr, psi=psid))
        moves.append(pb["du_unc"])
    assert np.abs(moves[1]).max() > 1e-3
    np.testing.assert_allclose(moves[0], moves[1], rtol=1e-6, atol=1e-9)
