"""The public interface between the three FMUs: names, types and units line up, and an unconnected
guidance starts from the default plant's trimmed state (so it initialises alone in any tool)."""

from __future__ import annotations

import pytest
from fmpy import read_model_description

from support.fmu_driver import cleanup, drive


def _vars(path):
    return {v.name: v for v in read_model_description(str(path)).modelVariables}


def test_guidance_inputs_start_at_the_default_plants_trimmed_outputs(fmu_of):
    guidance = _vars(fmu_of("guidance"))
    d = drive(fmu_of("aircraft"))
    try:
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        for name, v in guidance.items():
            if v.causality == "input":
                assert float(v.start) == pytest.approx(d.get(name), rel=1e-9, abs=1e-9), name
    finally:
        cleanup(d)


def test_connected_variables_agree_in_type_and_unit(fmu_of):
    aircraft, turbulence, guidance = (_vars(fmu_of(m)) for m in ("aircraft", "turbulence", "guidance"))
    pairs = [(aircraft, guidance, n) for n, v in guidance.items() if v.causality == "input"]
    pairs += [(guidance, aircraft, n) for n in ("elevator_cmd", "aileron_cmd", "rudder_cmd", "throttle_cmd")]
    pairs += [
        (turbulence, aircraft, n)
        for n in (
            "gust_u",
            "gust_v",
            "gust_w",
            "gust_p",
            "gust_q",
            "gust_r",
            "wind_north",
            "wind_east",
            "wind_down",
        )
    ]
    pairs += [(aircraft, turbulence, n) for n in ("airspeed", "altitude")]
    for src, dst, name in pairs:
        assert src[name].causality == "output", name
        assert dst[name].causality == "input", name
        assert (src[name].type, src[name].unit) == (dst[name].type, dst[name].unit), name


def test_unconnected_guidance_initialises_and_steps(fmu_of):
    d = drive(fmu_of("guidance"))
    try:
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        d.slave.exitInitializationMode()
        for k in range(10):
            d.slave.doStep(k * 0.02, 0.02)
        assert d.errors() == []
    finally:
        cleanup(d)
