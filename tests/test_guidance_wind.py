"""The Guidance FMU's wind estimator (fmu_sources/guidance/gd_wind.c) on synthetic data, and in the FMU.

The measurement W = V_I - L_IB V_air,b is checked against scipy's Rotation; the low-pass against its
exact step response; the whole estimator against a steady wind plus Dryden-like gusts (first-order
Gauss-Markov, 1.5 m/s rms, 2.7 s correlation: light turbulence, the Dryden scale length at 200 m/s).
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from support.clib import compile_library

SRC = Path(__file__).resolve().parents[1] / "fmu_sources"
D3 = ctypes.c_double * 3


class GdWind(ctypes.Structure):
    _fields_ = [("w", D3), ("raw", D3), ("valid", ctypes.c_int), ("age", ctypes.c_double)]


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("wind") / "libwind.so"
    files = [SRC / "common" / "fmu_vec.c", SRC / "guidance" / "gd_wind.c"]
    so = compile_library(out, files, [SRC / "common"])
    dbl = ctypes.c_double
    so.gd_wind_measure.argtypes = [D3, dbl, dbl, dbl, dbl, dbl, dbl, D3]
    so.gd_wind_init.argtypes = [ctypes.POINTER(GdWind), D3]
    so.gd_wind_update.argtypes = [ctypes.POINTER(GdWind), D3, dbl, dbl]
    return so


def inertial_velocity(W, airspeed, alpha, beta, phi, theta, psi):
    """Ground velocity of an aircraft with these air data and attitude in the air-mass velocity W."""
    vb = airspeed * np.array(
        [math.cos(alpha) * math.cos(beta), math.sin(beta), math.sin(alpha) * math.cos(beta)]
    )
    return Rotation.from_euler("ZYX", [psi, theta, phi]).apply(vb) + np.asarray(W)


def test_measurement_is_inertial_minus_air_relative_velocity(lib):
    rng = np.random.default_rng(4)
    for _ in range(50):
        W = rng.normal(0, 15, 3)
        air = (rng.uniform(120, 250), rng.uniform(-0.1, 0.2), rng.uniform(-0.1, 0.1))
        att = (rng.uniform(-1, 1), rng.uniform(-0.4, 0.4), rng.uniform(-math.pi, math.pi))
        out = D3()
        lib.gd_wind_measure(D3(*inertial_velocity(W, *air, *att)), *air, *att, out)
        assert list(out) == pytest.approx(list(W), abs=1e-9)


def test_filter_is_the_running_mean_then_the_exact_first_order_response(lib):
    e = GdWind()
    lib.gd_wind_init(ctypes.byref(e), D3(0.0, 0.0, 0.0))
    tau, dt, y = 20.0, 0.1, 0.0
    for k in range(1, 3001):
        lib.gd_wind_update(ctypes.byref(e), D3(10.0, -5.0, 1.0), dt, tau)
        gain = max(1.0 - math.exp(-dt / tau), 1.0 / (k + 1))  # mean of k + 1 samples, then first order
        y += gain * (1.0 - y)
        assert list(e.w) == pytest.approx([10.0 * y, -5.0 * y, 1.0 * y], rel=1e-9)
        if k == 10:
            assert y == pytest.approx(10 / 11)  # the plain mean of the initial 0 and ten 1s


def fly_estimator(lib, seed: int, sigma: float, noise: float, tau: float = 60.0, T: float = 600.0):
    """Estimate a steady wind through gusts (first-order Gauss-Markov, sigma rms per axis, 2.7 s: the Dryden
    scale length at 200 m/s) and white airspeed noise; returns the per-axis errors after 60 s."""
    rng = np.random.default_rng(seed)
    W = np.array([-18.0, 21.0, 0.5])
    dt, tau_g = 0.1, 2.7
    phi_g = math.exp(-dt / tau_g)
    gust = rng.normal(0, sigma, 3)
    e = GdWind()
    errs = []
    for k in range(int(T / dt)):
        t = k * dt
        gust = phi_g * gust + math.sqrt(1 - phi_g**2) * rng.normal(0, sigma, 3)
        air = (200.0 + 3 * math.sin(0.05 * t), 0.04 + 0.01 * math.sin(0.3 * t), 0.01 * math.sin(0.2 * t))
        att = (0.3 * math.sin(0.02 * t), 0.05, 0.2 + 0.01 * t)
        vi = inertial_velocity(W + gust, *air, *att)
        meas = D3()
        lib.gd_wind_measure(D3(*vi), air[0] + rng.normal(0, noise), *air[1:], *att, meas)
        if k == 0:
            lib.gd_wind_init(ctypes.byref(e), meas)
        else:
            lib.gd_wind_update(ctypes.byref(e), meas, dt, tau)
        if t >= 60.0:
            errs.append(np.array(e.w) - W)
    return np.array(errs), tau_g


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_estimate_is_within_1_m_s_of_a_steady_wind_with_sensor_noise_after_60_s(lib, seed):
    errs, _ = fly_estimator(lib, seed, sigma=0.0, noise=0.3)  # the plant's default airspeed noise
    assert np.linalg.norm(errs, axis=1).max() < 1.0


def test_gust_residual_matches_the_first_order_filter_of_a_gauss_markov_process(lib):
    """In moderate gusts (3 m/s rms) the estimate's scatter is what the filter must leave: per axis
    sigma sqrt(tau_g / (tau_g + tau)) (the variance of a first-order low-pass of a first-order process)."""
    sigma, tau = 3.0, 60.0
    errs = np.vstack([fly_estimator(lib, s, sigma=sigma, noise=0.0, tau=tau, T=900.0)[0] for s in (1, 2, 3)])
    want = sigma * math.sqrt(2.7 / (2.7 + tau))
    got = np.sqrt(np.mean(errs**2, axis=0))
    assert np.all(got < 1.5 * want) and np.all(got > 0.5 * want), (got, want)
