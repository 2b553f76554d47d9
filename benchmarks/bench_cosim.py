"""Speed of the co-simulation: our master, a raw-ctypes floor and libcosim on the same FMUs, one run.

    python benchmarks/bench_cosim.py                  # default scenario, NID (and MPC if available)
    python benchmarks/bench_cosim.py --repeat 7 --cpu 1 --no-write

Not a test. Every engine flies the built-in default scenario (420 s at h = 0.02 s = 21 000 steps) and
the variants are interleaved ``--repeat`` times in one process pinned to one CPU (libcosim's worker
threads inherit the pinning); minimum and median are reported. It also compares libcosim with our
master in Jacobi mode value for value over the full scenario (the CI test flies a shorter one), and
writes the figures into docs/performance.md unless --no-write.

* master:      fourd_cosim.master.Master.run_steps (the loop of every run; no observer)
* master+csv:  fourd_cosim.master.run with the ResultsWriter (what ``fourd-cosim fly`` pays)
* floor:       a hand-written loop over the same instantiated FMUs: per component one numpy gather,
               fmi2SetReal, fmi2DoStep, fmi2Get* with pre-built ctypes arguments; no checks, no
               observers, no time bookkeeping. The least a Python master can do per step.
* doStep only: the three fmi2DoStep calls alone, inputs frozen (the FMUs' own compute, roughly)
* libcosim:    libcosimpy on the exported SSP directory: ``execution.step(N)``, one native call
"""

from __future__ import annotations

import argparse
import ctypes
import datetime
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from fourd_cosim.build import build_all  # noqa: E402
from fourd_cosim.master import Master, run  # noqa: E402
from fourd_cosim.scenario import default_scenario, with_overrides  # noqa: E402
from fourd_cosim.system import read_ssp, system_from_scenario, write_ssp  # noqa: E402

DOC = ROOT / "docs" / "performance.md"
MARK_BEGIN = "<!-- bench_cosim: begin -->"
MARK_END = "<!-- bench_cosim: end -->"


# ---- the variants -----------------------------------------------------------------------------------


def time_master(system, coupling: str) -> float:
    """Seconds for the whole step loop of Master (set-up and initialisation excluded)."""
    m = Master(system, coupling=coupling)
    try:
        m.initialize()
        t0 = time.perf_counter()
        m.run_steps(m.n_steps)
        return time.perf_counter() - t0
    finally:
        m.close()


def time_run(system) -> float:
    """Seconds for run() without observers, set-up included (extract, load, instantiate, initialise)."""
    res = run(system, handle_signals=False)
    assert res.status == "finished", res.error
    return res.wall_time


def time_master_csv(system, tmp: Path) -> float:
    """Seconds for run() with the ResultsWriter, set-up included (what a user waits for)."""
    from fourd_cosim.results import ResultsWriter

    res = run(system, [ResultsWriter(tmp / "run")], handle_signals=False)
    assert res.status == "finished", res.error
    return res.wall_time


def time_floor(system, do_step_only: bool = False) -> float:
    """Seconds for the minimal raw-ctypes loop over the same FMUs (Gauss-Seidel order)."""
    m = Master(system)
    libs = []
    try:
        m.initialize()
        take, put = m.row.take, m.row.__setitem__
        h = ctypes.c_double(m.h)
        tc, one = ctypes.c_double(), ctypes.c_int(1)
        comps = []
        for name in m.order:
            inst = m.instances[name]
            lib = ctypes.CDLL(inst.slave.dll._name)  # own handle, no argtypes
            libs.append(lib)
            ptr = ctypes.c_void_p(inst.ptr)
            ins = [(io.src, io.view, getattr(lib, f"fmi2Set{k}"), io.vrs, ctypes.c_size_t(io.n), io.values,
                    k == "Real") for k, io in inst.ins.items()]
            outs = [(getattr(lib, f"fmi2Get{k}"), io.vrs, ctypes.c_size_t(io.n), io.values,
                     None if k == "Real" else (io.row, io.view)) for k, io in inst.outs.items()]
            comps.append((ptr, ins, lib.fmi2DoStep, outs))
        n, t0s, hs = m.n_steps, m.t0, m.h
        if do_step_only:
            steps = [(ptr, step) for ptr, _, step, _ in comps]
            t0 = time.perf_counter()
            for k in range(n):
                tc.value = t0s + k * hs
                for ptr, step in steps:
                    step(ptr, tc, h, one)
            return time.perf_counter() - t0
        t0 = time.perf_counter()
        for k in range(n):
            tc.value = t0s + k * hs
            for ptr, ins, step, outs in comps:
                for src, view, setf, vrs, nv, vals, real in ins:
                    if real:
                        take(src, None, view, "clip")
                    else:
                        view[:] = take(src)
                    setf(ptr, vrs, nv, vals)
                step(ptr, tc, h, one)
                for getf, vrs, nv, vals, to_row in outs:
                    getf(ptr, vrs, nv, vals)
                    if to_row is not None:
                        put(*to_row)
        return time.perf_counter() - t0
    finally:
        m.close()
        for lib in libs:
            from fmpy import freeLibrary

            freeLibrary(lib._handle)


def libcosim_execution(ssp_dir: Path, h: float):
    """A libcosim execution of the exported SSP (integer nanosecond step; NULL checked)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    return CosimExecution.from_ssp_file(ssp_path=str(ssp_dir), step_size=round(h * 1e9))


def time_libcosim(ssp_dir: Path, h: float, n: int) -> tuple[float, float]:
    """(set-up seconds, seconds for execution.step(n)) on the exported SSP."""
    from libcosimpy._internal import get_last_error_message

    t0 = time.perf_counter()
    ex = libcosim_execution(ssp_dir, h)
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    ok = ex.step(step_count=n)
    dt = time.perf_counter() - t0
    if not ok:
        raise RuntimeError(f"libcosim failed: {get_last_error_message()}")
    return setup, dt


def full_length_agreement(system, ssp_dir: Path) -> tuple[float, str, int]:
    """Worst relative difference (per column scale) of libcosim vs our Jacobi over the whole run."""
    from support.libcosim import Recorder, libcosim_outputs

    rec = Recorder()
    res = run(read_ssp(ssp_dir), [rec], coupling="jacobi", handle_signals=False)
    assert res.status == "finished", res.error
    theirs = libcosim_outputs(str(ssp_dir), res.steps, system.step_size)
    rows = np.array(rec.rows[1:])
    worst = (0.0, "")
    for c in rec.info.columns:
        a, b = rows[:, rec.info.index(c)], theirs[c]
        err = float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))
        worst = max(worst, (err, c))
    return worst[0], worst[1], res.steps


# ---- driver -----------------------------------------------------------------------------------------


def stats(samples: list[float], n: int, sim_s: float) -> dict:
    lo, med = min(samples), statistics.median(samples)
    return {"us_min": lo / n * 1e6, "us_med": med / n * 1e6, "rtf_min": sim_s / med, "rtf_max": sim_s / lo}


def bench_controller(controller: str, repeat: int, tmp: Path) -> dict:
    scn = with_overrides(default_scenario(), controller=controller)
    system = system_from_scenario(scn, build_all())
    probe = run(system, handle_signals=False)
    if probe.status != "finished":
        return {"controller": controller, "unavailable": probe.error}
    ssp_dir = write_ssp(system, tmp / f"ssp_{controller}")
    n = probe.steps
    sim_s = n * system.step_size
    samples: dict[str, list[float]] = {k: [] for k in
                                       ("master", "master_jacobi", "master_run", "master_csv", "floor", "dostep",
                                                 "libcosim")}
    lc_setup = []
    for r in range(repeat):
        samples["master"].append(time_master(system, "gauss-seidel"))
        samples["floor"].append(time_floor(system))
        samples["master_jacobi"].append(time_master(system, "jacobi"))
        s, dt = time_libcosim(ssp_dir, system.step_size, n)
        lc_setup.append(s)
        samples["libcosim"].append(dt)
        samples["master_run"].append(time_run(system))
        samples["master_csv"].append(time_master_csv(system, tmp / f"csv{r}"))
        samples["dostep"].append(time_floor(system, do_step_only=True))
        print(f"  {controller} repeat {r + 1}/{repeat}: " + ", ".join(
            f"{k} {v[-1] / n * 1e6:.2f}" for k, v in samples.items()) + " us/step", file=sys.stderr)
    out = {"controller": controller, "steps": n, "sim_s": sim_s, "h": system.step_size,
           "libcosim_setup_ms": min(lc_setup) * 1e3}
    out.update({k: stats(v, n, sim_s) for k, v in samples.items()})
    err, col, steps = full_length_agreement(system, ssp_dir)
    out["agreement"] = {"max_rel": err, "column": col, "steps": steps}
    return out


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import fmpy
    import libcosimpy.__about__ as lc

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return (f"{cpu}, {os.cpu_count()} logical CPUs, load average {load} at the start; Python "
            f"{platform.python_version()}, FMPy {fmpy.__version__}, libcosimpy {getattr(lc, '__version__', '?')}")


def render(results: list[dict], cpu: int, repeat: int) -> str:
    lines = [MARK_BEGIN, "",
             f"Measured {datetime.date.today().isoformat()} with `python benchmarks/bench_cosim.py --repeat {repeat}"
             f" --cpu {cpu}` (pinned to CPU {cpu}): {machine()}.", ""]
    for r in results:
        c = r["controller"]
        if "unavailable" in r:
            lines += [f"**{c}**: not measured: the run fails ({r['unavailable']}).", ""]
            continue
        lines += [f"**{c}**, default scenario: {r['steps']} steps of {r['h']:g} s ({r['sim_s']:g} s simulated).", "",
                  "| engine | µs per step (min / median) | real-time factor (median / best) |",
                  "|---|---|---|"]
        names = [("master", "our master, Gauss-Seidel (loop only)"),
                 ("master_jacobi", "our master, Jacobi (loop only)"),
                 ("master_run", "our master, `run()` without observers (set-up included)"),
                 ("master_csv", "our master + ResultsWriter (`run()`, set-up included)"),
                 ("floor", "raw-ctypes floor (same FMUs, same data, no checks)"),
                 ("dostep", "fmi2DoStep calls only (FMU compute, inputs frozen)"),
                 ("libcosim", "libcosim on the exported SSP (`step(N)`, initialisation included)")]
        for key, label in names:
            s = r[key]
            lines.append(f"| {label} | {s['us_min']:.2f} / {s['us_med']:.2f} | "
                         f"{s['rtf_min']:.0f}× / {s['rtf_max']:.0f}× |")
        m, f, lc = r["master"]["us_min"], r["floor"]["us_min"], r["libcosim"]["us_min"]
        mm, fm = r["master"]["us_med"], r["floor"]["us_med"]
        a = r["agreement"]
        target = 1000 if c == "NID" else 300
        lines += ["",
                  f"* master / floor: **{m / f:.2f}** on the minima ({mm / fm:.2f} on the medians; target ≤ 1.5); "
                  f"master vs libcosim: **{lc / m:.2f}×** faster on the minima (target > 1); real-time factor "
                  f"**{r['master']['rtf_min']:.0f}×** on the median (target ≥ {target}×).",
                  f"* libcosim set-up (load, instantiate): {r['libcosim_setup_ms']:.1f} ms.",
                  (f"* Full-length agreement, libcosim vs our Jacobi: {a['steps']} steps, "
                   + ("**bit-identical** (every output of every component, every step)" if a["max_rel"] == 0 else
                      f"largest relative difference {a['max_rel']:.2e} (column `{a['column']}`, relative to "
                      "the column's largest magnitude)")
                   + "; the CI test checks the first 40 s."), ""]
    lines.append(MARK_END)
    return "\n".join(lines)


def write_doc(block: str) -> None:
    text = DOC.read_text(encoding="utf-8") if DOC.is_file() else ""
    if MARK_BEGIN in text and MARK_END in text:
        head, rest = text.split(MARK_BEGIN, 1)
        tail = rest.split(MARK_END, 1)[1]
        text = head + block + tail
    else:
        text = (text.rstrip() + "\n\n" if text else "# Performance\n\n") + block + "\n"
    DOC.write_text(text, encoding="utf-8")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="interleaved repetitions (default 5)")
    ap.add_argument("--cpu", type=int, default=0, help="CPU to pin to (default 0)")
    ap.add_argument("--controllers", default="NID,MPC", help="comma-separated (default NID,MPC)")
    ap.add_argument("--no-write", action="store_true", help="print only; leave docs/performance.md alone")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.cpu})
    import logging

    logging.getLogger("fourd_cosim.master").setLevel(logging.ERROR)  # FMU warnings are not the point here
    with tempfile.TemporaryDirectory(prefix="bench_cosim_") as tmp:
        results = [bench_controller(c.strip().upper(), args.repeat, Path(tmp))
                   for c in args.controllers.split(",") if c.strip()]
    block = render(results, args.cpu, args.repeat)
    print(block)
    if not args.no_write:
        write_doc(block)
        print(f"written to {DOC}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
