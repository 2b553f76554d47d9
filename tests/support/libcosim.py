"""libcosim (libcosimpy) as a second co-simulation engine: its outputs step by step, run in a subprocess.

Run as a script, this file is that subprocess: ``python libcosim.py SSP_DIR N_STEPS H OUT.npz``
(libcosim dereferences unchecked NULL pointers on some errors: a segfault must fail a test, not end
the test session).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

RTOL = 1e-9  # the agreement contract, relative to each column's scale (in fact they are bit-identical)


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
        for vtype, fn in (
            (CosimVariableType.REAL.value, obs.last_real_values),
            (CosimVariableType.INTEGER.value, obs.last_integer_values),
            (CosimVariableType.BOOLEAN.value, obs.last_boolean_values),
        ):
            vs = by_type.get(vtype, [])
            if vs:
                readers.append(
                    (fn, idx, [v.reference for v in vs], [f"{name}.{v.name.decode()}" for v in vs])
                )
    columns = [c for *_, cols in readers for c in cols]
    data = np.empty((n_steps // every, len(columns)))
    for k in range(n_steps // every):
        if not ex.step(step_count=every):
            raise RuntimeError(f"libcosim step {(k + 1) * every} failed: {get_last_error_message()}")
        j = 0
        for fn, idx, refs, _ in readers:
            data[k, j : j + len(refs)] = fn(slave_index=idx, variable_references=refs)
            j += len(refs)
    return {c: data[:, i] for i, c in enumerate(columns)}


def run_libcosim(ssp_dir: Path, n_steps: int, h: float, tmp: Path, every: int = 1) -> dict[str, np.ndarray]:
    """libcosim_outputs in a subprocess; a crash fails with libcosim's exit code and stderr."""
    from support.engine_process import run_saving_npz  # (this file also runs as the child)

    out = tmp / "libcosim.npz"
    args = [str(ssp_dir), str(n_steps), repr(h), str(out), str(every)]
    return run_saving_npz(__file__, args, out, tmp, "libcosim", timeout=600)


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


def assert_agree(
    ours: Recorder, theirs: dict[str, np.ndarray], n_steps: int, every: int = 1
) -> tuple[int, float]:
    """Every column equal to RTOL relative to the column's scale; returns (columns, worst relative error)."""
    rows = np.array(ours.rows[every : n_steps + 1 : every])  # our row k: after step k (row 0 is t0)
    common = [c for c in ours.info.columns if c in theirs]
    assert len(common) == len(ours.info.columns), set(ours.info.columns) - set(theirs)
    worst = []
    for c in common:
        a, b = rows[:, ours.info.index(c)], theirs[c][: n_steps // every]
        scale = max(np.max(np.abs(b)), 1e-300)
        err = np.max(np.abs(a - b)) / scale
        worst.append((err, c))
    worst.sort(reverse=True)
    assert worst[0][0] <= RTOL, f"largest relative differences: {worst[:5]}"
    return len(common), worst[0][0]


if __name__ == "__main__":
    ssp_dir, n_steps, h, out = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    values = libcosim_outputs(ssp_dir, n_steps, h, int(sys.argv[5]) if len(sys.argv) > 5 else 1)
    np.savez(out, **values)
