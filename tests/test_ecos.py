"""A third engine: Ecos (ecospy) runs our exported SSP and agrees with our master in Jacobi mode.

Ecos applies parameter sets by name, only the one named at ``init(parameter_set=NAME)``; the export
gives every component's set one system-wide name (the scenario's), so that one name applies all of
them. Ecos's fixed-step algorithm sets, steps and gets every instance, then transfers (Jacobi), with
the same N-pass initialisation as libcosim, and keeps time as t_(k+1) = t_k + h: our master's
``time_arithmetic="sum"`` does the same, and the two are bit-identical; with our default clock (libcosim's
integer nanoseconds) the contract is <= 1e-9 relative per column scale. Ecos runs in a subprocess (it
is blind to FMU errors and crashes on some), reading every output every ``EVERY`` steps.

Run as a script, this file is that subprocess: ``python test_ecos.py SSP N_STEPS H SET EVERY OUT.npz``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_libcosim import Recorder

RTOL = 1e-9
EVERY = 10  # compare every 10th step (0.2 s) and the last one: each sample carries the whole history


def ecos_outputs(ssp: str, n_steps: int, h: float, parameter_set: str, every: int) -> dict[str, np.ndarray]:
    """Every Real/Integer/Boolean output of every component after steps every, 2 every, ... and n_steps."""
    from ecospy import EcosLib, EcosSimulation

    from fourd_cosim.system import read_ssp, variables

    EcosLib.set_log_level("warn")
    system = read_ssp(ssp, check=False)
    readers = []
    sim = EcosSimulation(ssp_path=str(ssp), step_size=h)
    get = {
        "Real": sim.get_real,
        "Integer": sim.get_integer,
        "Enumeration": sim.get_integer,
        "Boolean": sim.get_bool,
    }
    for comp in system.components:
        for name, v in variables(comp.fmu).items():
            if v.causality == "output" and v.type in get:
                readers.append((f"{comp.name}.{name}", get[v.type], f"{comp.name}::{name}"))
    if not sim.init(parameter_set=parameter_set):
        raise RuntimeError("Ecos init failed")
    marks = sorted(set(range(every, n_steps + 1, every)) | {n_steps})
    data = np.empty((len(marks), len(readers) + 1))
    k = 0
    for i, mark in enumerate(marks):
        sim.step(mark - k)
        k = mark
        data[i, 0] = mark
        data[i, 1:] = [float(fn(ident)) for _, fn, ident in readers]
    sim.terminate()
    return {"step": data[:, 0].astype(int), **{c: data[:, j + 1] for j, (c, _, _) in enumerate(readers)}}


def run_ecos(ssp: Path, n_steps: int, h: float, parameter_set: str, tmp: Path) -> dict[str, np.ndarray]:
    """ecos_outputs in a subprocess; a crash fails with Ecos's exit code and stderr."""
    out = tmp / "ecos.npz"
    proc = subprocess.run(
        [sys.executable, __file__, str(ssp), str(n_steps), repr(h), parameter_set, str(EVERY), str(out)],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=tmp,
    )
    assert proc.returncode == 0, f"Ecos run exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def worst_difference(ours: Recorder, theirs: dict[str, np.ndarray]) -> tuple[float, str]:
    """Largest |ours - Ecos| relative to the column's largest magnitude, over the sampled steps."""
    rows = np.array(ours.rows)[theirs["step"]]  # our row k is the state after step k (row 0: t0)
    worst = (0.0, "")
    assert set(ours.info.columns) <= set(theirs), set(ours.info.columns) - set(theirs)
    for c in ours.info.columns:
        a, b = rows[:, ours.info.index(c)], theirs[c]
        worst = max(worst, (float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)), c))
    return worst


@pytest.mark.parametrize("controller", ["NID", "MPC"])
def test_default_flight_exported_ssp_runs_in_ecos_with_one_parameter_set_and_agrees_with_jacobi(
    controller, tmp_path
):
    from fourd_cosim.build import build_all
    from fourd_cosim.master import run
    from fourd_cosim.scenario import default_scenario, with_overrides
    from fourd_cosim.system import read_ssp, system_from_scenario, write_ssp

    scn = with_overrides(default_scenario(), controller=controller)
    system = system_from_scenario(scn, build_all())
    ssp = write_ssp(system, tmp_path / f"{system.name}.ssp")  # the zip, as `fourd-cosim export` writes it
    theirs = run_ecos(ssp, round(scn.stop_time / scn.step_size), system.step_size, system.name, tmp_path)
    exact, close = Recorder(), Recorder()
    assert run(read_ssp(ssp), [exact], coupling="jacobi", time_arithmetic="sum").status == "finished"
    assert run(read_ssp(ssp), [close], coupling="jacobi").status == "finished"
    assert len(exact.rows) == 21001 and theirs["step"][-1] == 21000
    assert worst_difference(exact, theirs)[0] == 0.0  # bit-identical: same calls, same clock
    # With libcosim's clock (our default) the h_k differ in the last bit from step 2 on; NID stays within
    # the 1e-9 contract, MPC amplifies it (its optimiser) to ~2e-7 by the end: the clock, not the coupling.
    err, col = worst_difference(close, theirs)
    assert 0.0 < err <= (RTOL if controller == "NID" else 1e-6), (err, col)
    # Ecos applied the whole parameter set: the aircraft flew the plan (an empty plan flies north 86 km)
    wp = scn.waypoints[-1]
    i = int(np.searchsorted(theirs["step"], round(wp.time / scn.step_size)))
    assert np.hypot(theirs["aircraft.north"][i] - wp.north, theirs["aircraft.east"][i] - wp.east) < 50.0
    assert theirs["guidance.plan_status"][-1] == 1


def test_ecos_without_the_parameter_set_name_does_not_fly_the_plan(tmp_path):
    """The reason for one system-wide name: Ecos's plain init() applies no parameter set at all."""
    from fourd_cosim.build import build_all
    from fourd_cosim.scenario import default_scenario, with_overrides
    from fourd_cosim.system import system_from_scenario, write_ssp

    scn = with_overrides(default_scenario(), stop_time=20.0)
    system = system_from_scenario(scn, build_all())
    ssp = write_ssp(system, tmp_path / "ssp")
    named = run_ecos(ssp, 1000, system.step_size, system.name, tmp_path)
    other = run_ecos(ssp, 1000, system.step_size, "no-such-set", tmp_path)
    assert named["guidance.plan_status"][-1] == 1 and other["guidance.plan_status"][-1] == 0  # no plan
    # without the set the aircraft flies the FMU's default trim: north, at another altitude
    assert abs(other["aircraft.east"][-1]) < 10.0 < named["aircraft.east"][-1]
    assert abs(other["aircraft.altitude"][-1] - named["aircraft.altitude"][-1]) > 500.0


if __name__ == "__main__":
    ssp_arg, n_arg, h_arg, set_arg, every_arg, out_arg = sys.argv[1:7]
    np.savez(out_arg, **ecos_outputs(ssp_arg, int(n_arg), float(h_arg), set_arg, int(every_arg)))
