"""Turbulence.fmu in noise-input mode against two external engines fed the same white noise:

- MATLAB's Aerospace Blockset "Dryden Wind Turbulence Model (Continuous (-q +r))", whose recorded
  noise and outputs are in tests/data/matlab-dryden/ (AtmosphereTools.jl f62ea47, MIT; README there);
- scipy: the MIL-F-8785C transfer functions written out as polynomials, scipy.signal.tf2ss and
  cont2discrete(method="zoh"), for settings MATLAB did not record (high altitude, MIL-HDBK-1797).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import scipy.signal

from support.fmu_driver import cleanup
from support.models import REPO
from support.turbulence import FT, GUSTS, NOISES, open_turbulence, reference_intensity

MATLAB = REPO / "tests" / "data" / "matlab-dryden"
# the f62ea47 recording (h = 5 m); the 2030588 versions of V.csv and omega.csv are all zero (h = 20000 m)
MATLAB_MD5 = {
    "noise.csv": "763452e0e7e433faffeca1937311e991",
    "V.csv": "1e5a4d67a9dba0191a31c072e8bd11ec",
    "omega.csv": "c519d0ac3701aae898673fe32f7d099f",
}
# The block's settings (validation/test_dryden.m at AtmosphereTools.jl f62ea47): MIL-F-8785C, light,
# W20 = 15 m/s, wingspan 1 m, ts = 1 ms, h = 5 m, V = 10 m/s, DCM = identity.
M_TS, M_H, M_V, M_B, M_W20 = 1e-3, 5.0, 10.0, 1.0, 15.0


def matlab_low_altitude_intensity(w20: float, h_m: float) -> dict[str, float]:
    """MIL-F-8785C low-altitude sigma and L for a given W20 (m/s) -- the block used W20 = 15 m/s."""
    h = h_m / FT
    k = 0.177 + 0.000823 * h
    sw = 0.1 * w20
    return dict(
        sigma_u=sw / k**0.4,
        sigma_v=sw / k**0.4,
        sigma_w=sw,
        length_u=h / k**1.2 * FT,
        length_v=h / k**1.2 * FT,
        length_w=h_m,
    )


def replay(fmu, eta: np.ndarray, ts: float, **values) -> np.ndarray:
    """Feed N(0,1) samples eta (n, 4) one per step of ts; outputs at t = 0, ts, ..., n ts: (n + 1, 6)."""
    drv = open_turbulence(fmu, noise_input=True, sample_time=ts, **values)
    try:
        nvr = [drv.vr[x] for x in NOISES]
        gvr = [drv.vr[x] for x in GUSTS]
        out = [drv.slave.getReal(gvr)]
        for i, row in enumerate(eta):
            drv.slave.setReal(nvr, list(row))
            drv.slave.doStep(i * ts, ts)
            out.append(drv.slave.getReal(gvr))
        return np.array(out)
    finally:
        cleanup(drv)


def scipy_reference(eta: np.ndarray, ts: float, V: float, b: float, s: dict[str, float]) -> np.ndarray:
    """The six MIL-F-8785C transfer functions (8785C lengths), ZOH-discretised by scipy, driven by the
    held noise sqrt(pi/ts) eta: y[k] for k = 0..n, shape (n + 1, 6)."""
    n = eta * np.sqrt(np.pi / ts)
    Lu, Lv, Lw = s["L_u"], s["L_v"], s["L_w"]

    def second(sig, L):
        K = sig * np.sqrt(L / (np.pi * V))
        return [K * np.sqrt(3) * L / V, K], np.polymul([L / V, 1], [L / V, 1])

    num_v, den_v = second(s["sigma_v"], Lv)
    num_w, den_w = second(s["sigma_w"], Lw)
    tfs = [
        ([s["sigma_u"] * np.sqrt(2 * Lu / (np.pi * V))], [Lu / V, 1], 0),
        (num_v, den_v, 1),
        (num_w, den_w, 2),
        (
            [s["sigma_w"] * np.sqrt(0.8 / V) * (np.pi / (4 * b)) ** (1 / 6) / Lw ** (1 / 3)],
            [4 * b / (np.pi * V), 1],
            3,
        ),
        (np.polymul([-1 / V, 0], num_w), np.polymul([4 * b / (np.pi * V), 1], den_w), 2),  # -q
        (np.polymul([1 / V, 0], num_v), np.polymul([3 * b / (np.pi * V), 1], den_v), 1),  # +r
    ]
    out = np.zeros((len(eta) + 1, 6))
    for ch, (num, den, src) in enumerate(tfs):
        A, B, C, D = scipy.signal.tf2ss(num, den)
        Ad, Bd, Cd, _, _ = scipy.signal.cont2discrete((A, B, C, D), ts, method="zoh")
        x = np.zeros(A.shape[0])
        for k, u in enumerate(n[:, src]):
            x = Ad @ x + Bd[:, 0] * u
            out[k + 1, ch] = (Cd @ x).item()
    return out


def load_matlab():
    """The recorded noise (n, 5: t and four channels) and the block's six outputs (n, 6)."""
    noise = np.loadtxt(MATLAB / "noise.csv", delimiter=",", skiprows=1)
    vel = np.loadtxt(MATLAB / "V.csv", delimiter=",", skiprows=1)
    omega = np.loadtxt(MATLAB / "omega.csv", delimiter=",", skiprows=1)
    return noise, np.hstack([vel[:, 1:], omega[:, 1:]]), vel[:, 0], omega[:, 0]


def test_reference_data_is_the_f62ea47_recording_on_a_1_ms_grid():
    """A check of the reference data, not of the FMU: the files the golden test needs, unchanged."""
    got = {name: hashlib.md5((MATLAB / name).read_bytes()).hexdigest() for name in MATLAB_MD5}
    assert got == MATLAB_MD5, "tests/data/matlab-dryden differs from the f62ea47 recording (README there)"
    noise, ref, t_vel, t_omega = load_matlab()
    assert np.array_equal(noise[:, 0], t_vel) and np.array_equal(noise[:, 0], t_omega)
    np.testing.assert_allclose(np.diff(noise[:, 0]), M_TS, atol=1e-9)
    assert np.all(ref.std(axis=0) > 0), "every output channel of the recording must be non-zero"


def test_reference_data_noise_has_the_std_sqrt_pi_over_ts_the_replay_divides_by():
    """A check of the reference data: the block's noise is N(0, pi/ts), so eta = noise / sqrt(pi/ts)."""
    noise = load_matlab()[0]
    np.testing.assert_allclose(noise[:, 1:].std(axis=0), np.sqrt(np.pi / M_TS), rtol=0.02)


def test_matlab_dryden_block_reproduced_within_1e_6_of_each_channel_std(fmu_of):
    noise, ref, _, _ = load_matlab()
    assert np.all(ref.std(axis=0) > 0), "the recorded outputs are zero: not the f62ea47 files"
    eta = noise[:-1, 1:] / np.sqrt(np.pi / M_TS)  # the block's noise has std sqrt(pi/ts); inputs are N(0,1)
    got = replay(
        fmu_of("turbulence"),
        eta,
        M_TS,
        explicit_intensity=True,
        airspeed=M_V,
        altitude=M_H,
        wingspan=M_B,
        **matlab_low_altitude_intensity(M_W20, M_H),
    )
    err = np.max(np.abs(got - ref), axis=0) / ref.std(axis=0)
    assert np.all(err < 1e-6), dict(zip(GUSTS, err))


@pytest.mark.parametrize(
    "case", ["matlab-low-altitude", "mission-table", "hdbk-1797-explicit", "severe-1500m"]
)
def test_noise_replay_matches_scipy_zoh_of_the_transfer_functions(fmu_of, case):
    eta = np.random.default_rng(11).standard_normal((3000, 4))
    if case == "matlab-low-altitude":
        ts, V, b, alt = M_TS, M_V, M_B, M_H
        e = matlab_low_altitude_intensity(M_W20, M_H)
        values = dict(explicit_intensity=True, **e)
        ref = dict(
            sigma_u=e["sigma_u"],
            sigma_v=e["sigma_v"],
            sigma_w=e["sigma_w"],
            L_u=e["length_u"],
            L_v=e["length_v"],
            L_w=e["length_w"],
        )
    elif case == "mission-table":
        ts, V, b, alt = 0.02, 200.0, 59.64, 6000.0
        values = dict(intensity="moderate")
        ref = reference_intensity("moderate", alt)
    elif case == "hdbk-1797-explicit":
        # 1797 lengths are half the 8785C ones for v and w: L_v = L_w = 875 ft is 8785C's 1750 ft
        ts, V, b, alt = 0.01, 150.0, 30.0, 3000.0
        values = dict(
            spec="MIL-HDBK-1797",
            explicit_intensity=True,
            sigma_u=1.5,
            sigma_v=1.2,
            sigma_w=0.9,
            length_u=533.4,
            length_v=266.7,
            length_w=266.7,
        )
        ref = dict(sigma_u=1.5, sigma_v=1.2, sigma_w=0.9, L_u=533.4, L_v=533.4, L_w=533.4)
    else:  # inside the 1000-2000 ft blend, table-driven
        ts, V, b, alt = 0.01, 120.0, 40.0, 1500.0 * FT
        values = dict(intensity="severe")
        ref = reference_intensity("severe", alt)
    got = replay(fmu_of("turbulence"), eta, ts, airspeed=V, altitude=alt, wingspan=b, **values)
    want = scipy_reference(eta, ts, V, b, ref)
    err = np.max(np.abs(got - want), axis=0) / want.std(axis=0)
    assert np.all(err < 1e-6), dict(zip(GUSTS, err))
