"""A second engine: libcosim (libcosimpy) runs our exported SSP and agrees with our master in Jacobi mode.

libcosim's fixed-step algorithm steps every simulator, then transfers (Jacobi), after N = number of
simulators set/get iterations in initialisation mode; our master's Jacobi mode follows the same
sequence and the same time arithmetic (integer-nanosecond time points, h_k = t_(k+1) - t_k), so the two
must agree value for value: the contract is <= 1e-9 relative per column scale, and in fact they are
bit-identical, which the tests also check (a difference there means the call sequences diverged). libcosim runs in
a subprocess: it dereferences unchecked NULL pointers on some errors (see docs/performance.md), and a
segfault there must fail a test, not end the test session. Times passed to libcosim are integer ns.

Run as a script, this file is that subprocess: ``python test_libcosim.py SSP_DIR N_STEPS H OUT.npz``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
RTOL = 1e-9
EVERY = 10  # the default flight is compared every 10th step (each sample carries the whole history)


def libcosim_outputs(ssp: str, n_steps: int, h: float, every: int = 1) -> dict[str, np.ndarray]:
    """Every Real/Integer/Boolean output of every slave after every ``every``-th of ``n_steps`` libcosim
    steps (rows for steps every, 2 every, ...; the values in between are not read)."""
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message

    log_output_level(CosimLogLevel.ERROR)  # hides FMIL's spurious message about the 'time' variable
    h_ns = round(h * 1e9)
    if h_ns <= 0 or abs(h_ns - h * 1e9) > 1e-3:
        raise ValueError(f"step {h!r} s is not a whole number of nanoseconds")
    ex = CosimExecution.from_ssp_file(ssp_path=str(ssp), step_size=h_ns)
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    readers = []
    for info in ex.slave_infos():
        name, idx = info.name.decode(), info.index
        by_type: dict[int, list] = {}
        for v in ex.slave_variables(idx):
            if v.causality == CosimVariableCausality.OUTPUT.value:
                by_type.setdefault(v.type, []).append(v)
        for vtype, fn in ((CosimVariableType.REAL.value, obs.last_real_values),
                          (CosimVariableType.INTEGER.value, obs.last_integer_values),
                          (CosimVariableType.BOOLEAN.value, obs.last_boolean_values)):
            vs = by_type.get(vtype, [])
            if vs:
                readers.append((fn, idx, [v.reference for v in vs], [f"{name}.{v.name.decode()}" for v in vs]))
    columns = [c for *_, cols in readers for c in cols]
    data = np.empty((n_steps // every, len(columns)))
    for k in range(n_steps // every):
        if not ex.step(step_count=every):
            raise RuntimeError(f"libcosim step {(k + 1) * every} failed: {get_last_error_message()}")
        j = 0
        for fn, idx, refs, cols in readers:
            data[k, j:j + len(refs)] = fn(slave_index=idx, variable_references=refs)
            j += len(refs)
    return {c: data[:, i] for i, c in enumerate(columns)}


def run_libcosim(ssp_dir: Path, n_steps: int, h: float, tmp: Path, every: int = 1) -> dict[str, np.ndarray]:
    """libcosim_outputs in a subprocess; a crash fails with libcosim's exit code and stderr."""
    out = tmp / "libcosim.npz"
    argv = [sys.executable, __file__, str(ssp_dir), str(n_steps), repr(h), str(out), str(every)]
    proc = subprocess.run(argv,
                          capture_output=True, text=True, timeout=600, cwd=tmp)
    assert proc.returncode == 0, f"libcosim run exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


class Recorder:
    """Observer keeping every row (the master's values after each step)."""

    decimation = 1

    def __init__(self):
        self.rows, self.info = [], None

    def start(self, info):
        self.info = info

    def step(self, t, values):
        self.rows.append(values.copy())

    def stop(self, reason):
        self.reason = reason


def assert_agree(ours: Recorder, theirs: dict[str, np.ndarray], n_steps: int,
                 every: int = 1) -> tuple[int, float]:
    """Every column equal to RTOL relative to the column's scale; returns (columns, worst relative error)."""
    rows = np.array(ours.rows[every:n_steps + 1:every])  # our row k: after step k (row 0 is t0)
    common = [c for c in ours.info.columns if c in theirs]
    assert len(common) == len(ours.info.columns), set(ours.info.columns) - set(theirs)
    worst = []
    for c in common:
        a, b = rows[:, ours.info.index(c)], theirs[c][:n_steps // every]
        scale = max(np.max(np.abs(b)), 1e-300)
        err = np.max(np.abs(a - b)) / scale
        worst.append((err, c))
    worst.sort(reverse=True)
    assert worst[0][0] <= RTOL, f"largest relative differences: {worst[:5]}"
    return len(common), worst[0][0]


def test_stand_in_feedback_loop_with_step_multiple_and_integer_link_agrees_with_libcosim(tmp_path):
    sys.path.insert(0, str(REPO / "tests"))
    from test_master import PA, PB, build_lag_fmu

    from fourd_cosim.master import run
    from fourd_cosim.system import Component, Connection, System, read_ssp, write_ssp

    fmu = build_lag_fmu(tmp_path / "lag")
    h, n = 0.05, 60
    comps = [Component("A", fmu, dict(PA)), Component("B", fmu, dict(PB), step_multiple=2)]
    conns = [Connection("B", "y", "A", "u"), Connection("A", "y", "B", "u"),
             Connection("A", "count", "B", "ticks_in")]
    ssp = write_ssp(System(comps, conns, h, 0.0, n * h, name="lags"), tmp_path / "ssp")
    rec = Recorder()
    assert run(read_ssp(ssp), [rec], coupling="jacobi").status == "finished"
    theirs = run_libcosim(ssp, n, h, tmp_path)
    assert assert_agree(rec, theirs, n) == (8, 0.0)  # bit-identical
    # libcosim propagated initial outputs to inputs during initialisation exactly as we did
    assert theirs["A.u_at_init"][0] == PB["x0"] and theirs["B.u_at_init"][0] == PA["x0"]
    # the comparison is sharp: Gauss-Seidel (a different scheme) is far from libcosim
    gs = Recorder()
    run(read_ssp(ssp), [gs], coupling="gauss-seidel", order=["A", "B"])
    with pytest.raises(AssertionError):
        assert_agree(gs, theirs, n)


@pytest.mark.parametrize("controller", ["NID", "MPC"])
def test_default_scenario_exported_ssp_runs_in_libcosim_and_agrees_with_jacobi_value_for_value(
        controller, tmp_path):
    from fourd_cosim.build import build_all
    from fourd_cosim.master import run
    from fourd_cosim.scenario import default_scenario, with_overrides
    from fourd_cosim.system import read_ssp, system_from_scenario, write_ssp

    scn = with_overrides(default_scenario(), controller=controller)
    system = system_from_scenario(scn, build_all())
    ssp = write_ssp(system, tmp_path / "ssp")
    ours = Recorder()
    res = run(read_ssp(ssp), [ours], coupling="jacobi")
    assert res.status == "finished", res.error
    n = res.steps
    assert n == round(scn.stop_time / system.step_size) == 21000  # the whole default flight
    theirs = run_libcosim(ssp, n, system.step_size, tmp_path, every=EVERY)
    compared, worst = assert_agree(ours, theirs, n, every=EVERY)
    assert compared > 30  # every output of all three components
    assert worst == 0.0  # bit-identical: same calls, same values, same time arithmetic
    # the aircraft really flew (a frozen system would also "agree"): ~200 m/s for 420 s, guidance active
    rows = np.array(ours.rows)
    track = np.hypot(rows[-1, ours.info.index("aircraft.north")], rows[-1, ours.info.index("aircraft.east")])
    assert track > 50_000.0
    assert np.ptp(rows[:, ours.info.index("guidance.elevator_cmd")]) > 1e-4

if __name__ == "__main__":
    ssp_dir, n_steps, h, out = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    values = libcosim_outputs(ssp_dir, n_steps, h, int(sys.argv[5]) if len(sys.argv) > 5 else 1)
    np.savez(out, **values)
