"""The bound on the work of one fmi2DoStep (issue 18), the same rule in every FMU: a call covers at most
FMU_MAX_STEPS_PER_CALL of the model's internal steps (fmu_sources/common/fmu_model.h); a longer
communication step is refused with fmi2Error and a logged message naming the limit, and the instance
is left as it was. The durations themselves are measured by benchmarks/fuzz_fmi.py, not asserted here."""

from __future__ import annotations

import re
from ctypes import c_double

import pytest

from support.fmu_driver import cleanup, drive
from support.models import models_with_sources
from fourd_cosim.build import sources_dir

# the parameter that sets each model's internal step (model_internal_step in its model.c)
INTERNAL_STEP = {
    "aircraft": "dt_internal",
    "turbulence": "sample_time",
    "guidance": "fast_period",
    "selftest": "dt_internal",
}


def max_steps_per_call() -> int:
    text = (sources_dir() / "common" / "fmu_model.h").read_text()
    return int(re.search(r"#define FMU_MAX_STEPS_PER_CALL (\d+)", text).group(1))


def _initialised(fmu):
    drv = drive(fmu)
    drv.slave.setupExperiment(startTime=0.0)
    drv.slave.enterInitializationMode()
    drv.slave.exitInitializationMode()
    return drv


def _do_step(drv, t: float, h: float) -> int:
    return drv.slave.dll.fmi2DoStep(drv.slave.component, c_double(t), c_double(h), 1)


@pytest.mark.parametrize("model", models_with_sources())
def test_a_step_beyond_the_bound_is_refused_naming_the_limit_and_the_instance_goes_on(model, fmu_of):
    drv = _initialised(fmu_of(model))
    try:
        name = INTERNAL_STEP[model]
        dt = drv.get(name)
        if model == "guidance":
            dt = min(dt, drv.get("slow_period"))
        bound = max_steps_per_call() * dt
        for h in (bound * 1.001, 1e6, 1e300):
            assert _do_step(drv, 0.0, h) == 3, f"h = {h:g} s accepted"
            msg = drv.errors()[-1]
            assert f"at most {max_steps_per_call()} internal steps per call" in msg and name in msg, msg
        # refused before it did anything: the time is still 0 and a legal step works
        assert drv.slave.getRealStatus(2) == 0.0
        assert _do_step(drv, 0.0, 0.02) == 0
    finally:
        cleanup(drv)


@pytest.mark.parametrize("model", ["aircraft", "turbulence"])
def test_a_step_of_exactly_the_bound_is_taken(model, fmu_of):
    drv = _initialised(fmu_of(model))
    try:
        bound = max_steps_per_call() * drv.get(INTERNAL_STEP[model])
        assert _do_step(drv, 0.0, bound) == 0, drv.errors()
        assert drv.slave.getRealStatus(2) == pytest.approx(bound)
    finally:
        cleanup(drv)
