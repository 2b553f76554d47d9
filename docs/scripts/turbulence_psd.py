"""Draw docs/img/turbulence_psd.png and docs/img/turbulence_timeseries.png from Turbulence.fmu.

A seeded record at the mission point (6000 m, 200 m/s, moderate, B747 span) is run through FMPy;
its Welch PSDs are drawn over the analytic MIL-F-8785C Dryden PSDs.

    python docs/scripts/turbulence_psd.py [--hours 5.8] [--out docs/img]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from fourd_cosim.build import build_fmu  # noqa: E402

FT = 0.3048
GUSTS = ["gust_u", "gust_v", "gust_w", "gust_p", "gust_q", "gust_r"]
UNITS = ["m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s"]
V, H, B, TS = 200.0, 6000.0, 59.64, 0.02


def run(n: int, seed: int) -> tuple[np.ndarray, dict[str, float]]:
    """n samples of the six gusts at TS, and the intensity the FMU used."""
    fmu = build_fmu("turbulence")
    md = read_model_description(str(fmu))
    unzip = extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix="turb-doc-"))
    s = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzip,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="turbulence",
    )
    vr = {v.name: v.valueReference for v in md.modelVariables}
    try:
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.setString([vr["intensity"]], ["moderate"])
        s.setReal([vr["airspeed"], vr["altitude"], vr["wingspan"], vr["sample_time"]], [V, H, B, TS])
        s.setInteger([vr["seed"]], [seed])
        s.enterInitializationMode()
        s.exitInitializationMode()
        g = [vr[x] for x in GUSTS]
        out = np.empty((n, 6))
        for i in range(n):
            s.doStep(i * TS, TS)
            out[i] = s.getReal(g)
        eff = dict(
            zip(
                ("su", "sv", "sw", "Lu", "Lv", "Lw"),
                s.getReal(
                    [
                        vr[f"eff_{k}"]
                        for k in ("sigma_u", "sigma_v", "sigma_w", "length_u", "length_v", "length_w")
                    ]
                ),
            )
        )
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return out, eff


def analytic_psd(f: np.ndarray, e: dict[str, float]) -> np.ndarray:
    """MIL-F-8785C one-sided PSDs in units^2/Hz (docs/turbulence.md, section 2)."""
    w = 2 * np.pi * f
    om = w / V
    pu = e["su"] ** 2 * (2 * e["Lu"] / np.pi) / (1 + (e["Lu"] * om) ** 2) / V
    pv = e["sv"] ** 2 * (e["Lv"] / np.pi) * (1 + 3 * (e["Lv"] * om) ** 2) / (1 + (e["Lv"] * om) ** 2) ** 2 / V
    pw = e["sw"] ** 2 * (e["Lw"] / np.pi) * (1 + 3 * (e["Lw"] * om) ** 2) / (1 + (e["Lw"] * om) ** 2) ** 2 / V
    pp = (
        e["sw"] ** 2
        / (V * e["Lw"])
        * 0.8
        * (np.pi * e["Lw"] / (4 * B)) ** (1 / 3)
        / (1 + (4 * B * w / (np.pi * V)) ** 2)
    )
    pq = (w / V) ** 2 / (1 + (4 * B * w / (np.pi * V)) ** 2) * pw
    pr = (w / V) ** 2 / (1 + (3 * B * w / (np.pi * V)) ** 2) * pv
    return 2 * np.pi * np.array([pu, pv, pw, pp, pq, pr])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=5.8, help="simulated record length")
    ap.add_argument("--seed", type=int, default=20240611)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "img")
    a = ap.parse_args()
    n = int(a.hours * 3600 / TS)
    x, eff = run(n, a.seed)
    f, p = scipy.signal.welch(x, fs=1 / TS, nperseg=2**14, axis=0)
    fa = np.logspace(np.log10(f[1]), np.log10(f[-1]), 400)
    pa = analytic_psd(fa, eff)
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    for k, ax in enumerate(axes.flat):
        ax.loglog(f[1:], p[1:, k], lw=0.6, color="tab:blue", label="Turbulence.fmu (Welch)")
        ax.loglog(fa, pa[k], lw=1.6, color="k", label="MIL-F-8785C analytic")
        ax.axvline(0.2 * 0.5 / TS, color="tab:red", ls=":", lw=1, label="0.2 x Nyquist")
        ax.set_title(f"{GUSTS[k]}   sigma = {x[:, k].std():.4g} {UNITS[k]}")
        ax.set_ylabel(f"PSD ({UNITS[k]})$^2$/Hz")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("frequency (Hz)")
    axes[0, 0].legend(fontsize=8, loc="lower left")
    fig.suptitle(
        f"Dryden turbulence, moderate, h = {H:.0f} m, V = {V:.0f} m/s, b = {B} m, "
        f"Ts = {TS} s, {a.hours:g} h record (seed {a.seed})"
    )
    fig.tight_layout()
    a.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out / "turbulence_psd.png", dpi=110)
    fig2, axes2 = plt.subplots(6, 1, figsize=(11, 9), sharex=True)
    t = np.arange(1, n + 1) * TS
    m = t <= 120.0
    for k, ax in enumerate(axes2):
        ax.plot(t[m], x[m, k], lw=0.7)
        ax.set_ylabel(f"{GUSTS[k]}\n({UNITS[k]})", fontsize=8)
        ax.grid(True, alpha=0.3)
    axes2[-1].set_xlabel("time (s)")
    fig2.suptitle("First two minutes of the record (filters start at rest)")
    fig2.tight_layout()
    fig2.savefig(a.out / "turbulence_timeseries.png", dpi=100)
    print(f"wrote {a.out / 'turbulence_psd.png'} and {a.out / 'turbulence_timeseries.png'}")


if __name__ == "__main__":
    main()
