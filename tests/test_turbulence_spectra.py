"""Turbulence.fmu statistics against the analytic MIL-F-8785C Dryden spectra (Welch PSD, Parseval).

Long seeded records at the paper's mission point (6000 m, 200 m/s, moderate), run through FMPy.
Record lengths are chosen so that the asserted tolerances are >= 4 standard errors (docs/turbulence.md,
"Validation"); the expected intensity comes from the MIL tables re-implemented in Python.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from support.turbulence import (
    analytic_sigmas,
    band_ratios,
    dryden_psd,
    open_turbulence,
    record,
    reference_intensity,
)
from support.fmu_driver import cleanup

V, H, B = 200.0, 6000.0, 59.64
TS = 0.02  # 50 Hz, the plant's rate
N_LONG = 2**21  # 11.6 h of flight: sigma_u standard error 0.56 %, lowest-band PSD error ~2.5 %


def _psd(level="moderate", h=H, v=V, b=B):
    ref = reference_intensity(level, h)
    return lambda f: dryden_psd(
        f, ref["sigma_u"], ref["sigma_v"], ref["sigma_w"], ref["L_u"], ref["L_v"], ref["L_w"], v, b
    )


@pytest.fixture(scope="module")
def long_record(fmu_of):
    drv = open_turbulence(
        fmu_of("turbulence"),
        intensity="moderate",
        airspeed=V,
        altitude=H,
        wingspan=B,
        sample_time=TS,
        seed=20240611,
    )
    try:
        return record(drv, N_LONG, TS)
    finally:
        cleanup(drv)


# 6000 m = 19685 ft, between the 15000 ft (8.0 ft/s) and 25000 ft (6.6 ft/s) entries of fig. 7
POE_MODERATE_6000_M = (8.0 + (6000.0 / 0.3048 - 15000.0) / 10000.0 * (6.6 - 8.0)) * 0.3048


def test_reference_oracle_intensity_at_6000_m_moderate_is_the_poe_table_value():
    """A check of the test oracle (reference_intensity) against the table, not of the FMU."""
    ref = reference_intensity("moderate", H)
    assert ref["sigma_u"] == pytest.approx(POE_MODERATE_6000_M, rel=1e-12)
    assert ref["sigma_u"] == pytest.approx(2.2385, abs=1e-4)
    assert ref["L_u"] == ref["L_w"] == pytest.approx(533.4)


def test_fmu_intensity_at_6000_m_moderate_is_the_poe_table_value(fmu_of):
    drv = open_turbulence(
        fmu_of("turbulence"), intensity="moderate", airspeed=V, altitude=H, wingspan=B, sample_time=TS
    )
    try:
        for k in ("sigma_u", "sigma_v", "sigma_w"):
            assert drv.get(f"eff_{k}") == pytest.approx(POE_MODERATE_6000_M, rel=1e-12), k
        assert drv.get("eff_length_u") == drv.get("eff_length_w") == pytest.approx(533.4)
    finally:
        cleanup(drv)


def test_sigma_of_every_channel_within_5_percent_of_the_specified_intensity(long_record):
    expected = analytic_sigmas(_psd())
    ref = reference_intensity("moderate", H)
    # the velocity channels carry the table sigma itself (Parseval of the analytic PSD)
    np.testing.assert_allclose(expected[:3], [ref["sigma_u"], ref["sigma_v"], ref["sigma_w"]], rtol=2e-3)
    measured = long_record.std(axis=0)
    np.testing.assert_allclose(measured, expected, rtol=0.05)
    assert np.all(np.abs(long_record.mean(axis=0)) < 0.05 * expected)


def test_welch_psd_matches_analytic_dryden_psd_up_to_a_fifth_of_nyquist(long_record):
    fs = 1.0 / TS
    bands, ratios = band_ratios(long_record, fs, _psd(), nperseg=2**14, f_top=0.2 * fs / 2)
    # the bands span 0.5 f_c(u) = 0.03 Hz .. 5 Hz: flat part, corners and the roll-off of every filter
    assert bands[0][0] < 0.6 * V / (2 * np.pi * 533.4) and bands[-1][1] == pytest.approx(5.0)
    assert len(bands) >= 7
    bad = [
        (f"{lo:.3f}-{hi:.3f} Hz", ch, round(float(r), 3))
        for (lo, hi), row in zip(bands, ratios)
        for ch, r in zip("uvwpqr", row)
        if abs(r - 1) > 0.10
    ]
    assert not bad, f"band-averaged PSD ratio outside 1 +- 10 %: {bad}"


def test_rotational_gusts_follow_the_minus_q_plus_r_convention(long_record):
    # q_g = -(s/V)/(1 + 4b s/(pi V)) w_g = -(pi/(4b)) (w_g - lag(w_g)), r_g = +(pi/(3b)) (v_g - lag(v_g)):
    # rebuild both from the recorded w_g, v_g with a first-order lag (trapezoidal, on the samples)
    x = long_record[: 2**18]

    def lag(sig, tau):
        a = TS / (2 * tau)
        return scipy.signal.lfilter([a / (1 + a), a / (1 + a)], [1, (a - 1) / (1 + a)], sig)

    tau_q, tau_r = 4 * B / (np.pi * V), 3 * B / (np.pi * V)
    q_est = -(np.pi / (4 * B)) * (x[:, 2] - lag(x[:, 2], tau_q))
    r_est = +(np.pi / (3 * B)) * (x[:, 1] - lag(x[:, 1], tau_r))
    for got, est in ((x[:, 4], q_est), (x[:, 5], r_est)):
        assert np.corrcoef(got, est)[0, 1] > 0.99
        assert np.dot(got, est) / np.dot(est, est) == pytest.approx(1.0, abs=0.05)


def test_noise_channels_u_v_w_p_are_mutually_uncorrelated(long_record):
    x = long_record[:, [0, 1, 2, 3]]
    # effective independent samples ~ T / (2 tau), tau = L/V = 2.67 s for u, v, w
    n_eff = N_LONG * TS / (2 * 533.4 / V)
    limit = 4.0 / np.sqrt(n_eff)
    c = np.corrcoef(x.T)
    off = c[~np.eye(4, dtype=bool)]
    assert np.all(np.abs(off) < limit), (c, limit)


@pytest.mark.parametrize("ts", [0.005, 0.02])
def test_statistics_do_not_depend_on_the_internal_sample_time(fmu_of, ts):
    # both sample times are read at the same 20 Hz communication rate: only the noise grid differs
    h, n = 0.05, 2**19
    drv = open_turbulence(
        fmu_of("turbulence"), intensity="moderate", airspeed=V, altitude=H, wingspan=B, sample_time=ts, seed=7
    )
    try:
        x = record(drv, n, h)
    finally:
        cleanup(drv)
    np.testing.assert_allclose(x.std(axis=0), analytic_sigmas(_psd()), rtol=0.05)
    bands, ratios = band_ratios(x, 1 / h, _psd(), nperseg=2**12, f_top=0.2 * (0.5 / h))
    assert np.all(np.abs(ratios - 1) < 0.10), (bands, ratios)
