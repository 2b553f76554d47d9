"""The shared FMI 2.0 layer, checked through FMPy on every model: state machine, argument checks,
independence of instances, reset, FMU state and serialization (also into a fresh process)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2CoSimulation, fmi2ModelExchange

from support.fmu_driver import cleanup, drive
from support.models import REPO, models_with_sources

MODELS = models_with_sources()
H = 0.02


def _init(d, stop=None):
    d.slave.setupExperiment(startTime=0.0, stopTime=stop)
    d.slave.enterInitializationMode()
    d.slave.exitInitializationMode()


def _outputs(d):
    return [v for v in d.md.modelVariables if v.causality == "output" and v.type == "Real"]


def _run(d, n, t0=0.0):
    """n steps of H from t0; returns the Real outputs after each step as an array."""
    vrs = [v.valueReference for v in _outputs(d)]
    rows = []
    for k in range(n):
        d.slave.doStep(t0 + k * H, H)
        rows.append(d.slave.getReal(vrs))
    return np.array(rows)


def _expect_error(d, fn, *args, contains: str | None = None):
    before = len(d.logs)
    with pytest.raises(FMICallException) as e:
        fn(*args)
    assert e.value.status == 3
    new = [m for s, _, m in d.logs[before:] if s >= 3]
    assert new, "an fmi2Error must come with a logged reason"
    if contains:
        assert any(contains in m for m in new), new
    return new


@pytest.fixture(params=MODELS)
def model(request):
    return request.param


def test_library_exports_every_fmi2_function_and_nothing_else(model, fmu_of, tmp_path):
    import zipfile

    fmu = fmu_of(model)
    with zipfile.ZipFile(fmu) as z:
        so = [n for n in z.namelist() if n.startswith("binaries/linux64/") and n.endswith(".so")]
        assert len(so) == 1
        z.extract(so[0], tmp_path)
    out = subprocess.run(
        ["nm", "-D", "--defined-only", str(tmp_path / so[0])], capture_output=True, text=True, check=True
    ).stdout
    symbols = {line.split()[-1] for line in out.splitlines() if line.split()[1] in "TtDdBbRr"}
    # All 44 functions of FMI 2.0 (common, CS and ME) so that every importer can bind them.
    expected = {
        "fmi2GetTypesPlatform",
        "fmi2GetVersion",
        "fmi2SetDebugLogging",
        "fmi2Instantiate",
        "fmi2FreeInstance",
        "fmi2SetupExperiment",
        "fmi2EnterInitializationMode",
        "fmi2ExitInitializationMode",
        "fmi2Terminate",
        "fmi2Reset",
        "fmi2GetReal",
        "fmi2GetInteger",
        "fmi2GetBoolean",
        "fmi2GetString",
        "fmi2SetReal",
        "fmi2SetInteger",
        "fmi2SetBoolean",
        "fmi2SetString",
        "fmi2GetFMUstate",
        "fmi2SetFMUstate",
        "fmi2FreeFMUstate",
        "fmi2SerializedFMUstateSize",
        "fmi2SerializeFMUstate",
        "fmi2DeSerializeFMUstate",
        "fmi2GetDirectionalDerivative",
        "fmi2EnterEventMode",
        "fmi2NewDiscreteStates",
        "fmi2EnterContinuousTimeMode",
        "fmi2CompletedIntegratorStep",
        "fmi2SetTime",
        "fmi2SetContinuousStates",
        "fmi2GetDerivatives",
        "fmi2GetEventIndicators",
        "fmi2GetContinuousStates",
        "fmi2GetNominalsOfContinuousStates",
        "fmi2SetRealInputDerivatives",
        "fmi2GetRealOutputDerivatives",
        "fmi2DoStep",
        "fmi2CancelStep",
        "fmi2GetStatus",
        "fmi2GetRealStatus",
        "fmi2GetIntegerStatus",
        "fmi2GetBooleanStatus",
        "fmi2GetStringStatus",
    }
    assert len(expected) == 44
    assert symbols == expected
    libs = subprocess.run(["ldd", str(tmp_path / so[0])], capture_output=True, text=True).stdout
    needed = {line.split()[0] for line in libs.splitlines() if "=>" in line}
    assert needed <= {"libm.so.6", "libc.so.6"}, needed


def test_fmpy_validate_finds_no_problem(model, fmu_of):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_of(model))) == []


def test_every_declared_variable_reads_back_its_xml_start_value(model, fmu_of):
    """The model description and the C table agree value reference by value reference."""
    d = drive(fmu_of(model))
    try:
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        for v in d.md.modelVariables:
            got = d.get(v.name)
            if v.causality in ("parameter", "input"):
                start = {
                    "Real": float,
                    "Integer": int,
                    "Boolean": lambda s: s in ("true", "1", True),
                    "String": str,
                }[v.type](v.start)
                assert got == start, f"{v.name}: C start {got!r} != XML start {start!r}"
        top = max(v.valueReference for v in d.md.modelVariables)
        _expect_error(d, d.slave.getReal, [top + 1], contains=f"unknown value reference {top + 1}")
        real = next(v for v in d.md.modelVariables if v.type == "Real")
        _expect_error(d, d.slave.getInteger, [real.valueReference], contains="not Integer")
    finally:
        cleanup(d)


def test_illegal_call_sequences_are_rejected_with_a_reason(model, fmu_of):
    d = drive(fmu_of(model))
    try:
        out = _outputs(d)[0].valueReference
        _expect_error(d, d.slave.doStep, 0.0, H, contains="illegal call sequence")
        _expect_error(d, d.slave.exitInitializationMode, contains="illegal call sequence")
        _expect_error(d, d.slave.getReal, [out], contains="illegal call sequence")
        _expect_error(d, d.slave.terminate, contains="illegal call sequence")
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        _expect_error(d, d.slave.enterInitializationMode, contains="illegal call sequence")
        _expect_error(d, d.slave.doStep, 0.0, H, contains="illegal call sequence")
        d.slave.exitInitializationMode()
        _expect_error(d, d.slave.setupExperiment, None, 0.0, None, contains="illegal call sequence")
        # The rejected calls changed nothing: the instance still steps.
        d.slave.doStep(0.0, H)
        d.slave.terminate()
        _expect_error(d, d.slave.doStep, H, H, contains="illegal call sequence")
    finally:
        cleanup(d)


def test_nan_inf_and_out_of_range_values_are_rejected_and_change_nothing(model, fmu_of):
    d = drive(fmu_of(model))
    try:
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        real_inputs = [v for v in d.md.modelVariables if v.causality == "input" and v.type == "Real"]
        bounded = [
            v
            for v in d.md.modelVariables
            if v.causality == "parameter" and v.type == "Real" and v.max is not None
        ]
        for v in real_inputs[:1] + bounded[:1]:
            before = d.get(v.name)
            for bad in (math.nan, math.inf, -math.inf):
                _expect_error(d, d.set, v.name, bad, contains=v.name)
            assert d.get(v.name) == before
        if bounded:
            v = bounded[0]
            msg = _expect_error(d, d.set, v.name, float(v.max) * 2 + 1, contains=v.name)
            assert "out of range" in msg[0]
    finally:
        cleanup(d)


def test_only_inputs_and_tunable_parameters_may_be_set_after_initialization(model, fmu_of):
    d = drive(fmu_of(model))
    try:
        _init(d)
        fixed = [v for v in d.md.modelVariables if v.causality == "parameter" and v.variability == "fixed"]
        outputs = _outputs(d)
        if fixed:
            v = fixed[0]
            _expect_error(d, d.set, v.name, d.get(v.name), contains="fixed parameter")
        _expect_error(d, d.slave.setReal, [outputs[0].valueReference], [0.0], contains="read-only")
        inputs = [v for v in d.md.modelVariables if v.causality == "input"]
        for v in inputs:
            d.set(v.name, d.get(v.name))  # accepted
        d.slave.doStep(0.0, H)
    finally:
        cleanup(d)


def test_do_step_checks_its_arguments_and_stop_time(model, fmu_of):
    d = drive(fmu_of(model))
    try:
        _init(d, stop=3 * H)
        _expect_error(d, d.slave.doStep, 1.0, H, contains="expected currentCommunicationPoint")
        _expect_error(d, d.slave.doStep, 0.0, 0.0, contains="communicationStepSize > 0")
        _expect_error(d, d.slave.doStep, 0.0, -H, contains="communicationStepSize > 0")
        _expect_error(d, d.slave.doStep, 0.0, math.nan, contains="finite")
        _expect_error(d, d.slave.doStep, 0.0, 1.0, contains="past stopTime")
        for k in range(3):
            d.slave.doStep(k * H, H)
        assert d.slave.getRealStatus(2) == pytest.approx(3 * H, abs=0)  # fmi2LastSuccessfulTime
        _expect_error(d, d.slave.doStep, 3 * H, H, contains="past stopTime")
    finally:
        cleanup(d)


def test_time_is_kept_as_start_plus_n_times_h(model, fmu_of):
    d = drive(fmu_of(model))
    try:
        _init(d)
        h = 0.1
        for k in range(1000):
            d.slave.doStep(k * h, h)  # the master's t = k*h, not an accumulated sum
        assert d.slave.getRealStatus(2) == 1000 * h
    finally:
        cleanup(d)


def test_two_instances_in_one_process_do_not_interfere(model, fmu_of, tmp_path):
    a = drive(fmu_of(model), unzip_dir=tmp_path / "a", name="a")
    b = drive(fmu_of(model), unzip_dir=tmp_path / "b", name="b")
    solo = drive(fmu_of(model), unzip_dir=tmp_path / "c", name="c")
    try:
        for d in (a, b, solo):
            _init(d)
        inputs = [v for v in a.md.modelVariables if v.causality == "input" and v.type == "Real"]
        # Drive b differently from a, interleaving the calls; a must equal a solo run.
        ra, rs = [], []
        vrs = [v.valueReference for v in _outputs(a)]
        for k in range(50):
            if inputs:
                b.set(inputs[0].name, 0.001 * k)
            b.slave.doStep(k * H, H)
            a.slave.doStep(k * H, H)
            solo.slave.doStep(k * H, H)
            ra.append(a.slave.getReal(vrs))
            rs.append(solo.slave.getReal(vrs))
        assert np.array_equal(np.array(ra), np.array(rs))
        b.slave.freeInstance()  # freeing one leaves the other usable
        b.slave = None
        a.slave.doStep(50 * H, H)
    finally:
        cleanup(a)
        cleanup(solo)


def test_reset_then_rerun_is_bit_identical(model, fmu_of):
    d = drive(fmu_of(model))
    try:
        _init(d)
        first = _run(d, 100)
        d.slave.reset()
        _init(d)
        second = _run(d, 100)
        assert np.array_equal(first, second)
    finally:
        cleanup(d)


def test_state_saved_mid_run_replays_bit_identically(model, fmu_of):
    d = drive(fmu_of(model))
    try:
        _init(d)
        _run(d, 40)
        state = d.slave.getFMUstate()
        ref = _run(d, 60, t0=40 * H)
        d.slave.setFMUstate(state)
        again = _run(d, 60, t0=40 * H)
        assert np.array_equal(ref, again)
        blob = d.slave.serializeFMUstate(state)
        state2 = d.slave.deSerializeFMUstate(blob)
        d.slave.setFMUstate(state2)
        assert np.array_equal(ref, _run(d, 60, t0=40 * H))
        d.slave.freeFMUstate(state)
        d.slave.freeFMUstate(state2)
        # A corrupted blob is refused, not trusted.
        bad = bytearray(blob)
        bad[0] ^= 0xFF
        _expect_error(d, d.slave.deSerializeFMUstate, bytes(bad))
        _expect_error(d, d.slave.deSerializeFMUstate, bytes(blob[:-8]))
    finally:
        cleanup(d)


_FRESH = textwrap.dedent("""
    import json, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from support.fmu_driver import cleanup, drive
    from pathlib import Path
    d = drive(Path({fmu!r}))
    vrs = [v.valueReference for v in d.md.modelVariables if v.causality == "output" and v.type == "Real"]
    state = d.slave.deSerializeFMUstate(Path({blob!r}).read_bytes())
    d.slave.setFMUstate(state)
    rows = []
    for k in range(60):
        d.slave.doStep((40 + k) * {h!r}, {h!r})
        rows.append(d.slave.getReal(vrs))
    print(json.dumps(np.array(rows).tolist()))
    cleanup(d)
""")


def test_serialized_state_restores_in_a_fresh_process(model, fmu_of, tmp_path):
    fmu = fmu_of(model)
    d = drive(fmu)
    try:
        _init(d)
        _run(d, 40)
        state = d.slave.getFMUstate()
        (tmp_path / "state.bin").write_bytes(d.slave.serializeFMUstate(state))
        ref = _run(d, 60, t0=40 * H)
    finally:
        cleanup(d)
    code = _FRESH.format(tests=str(REPO / "tests"), fmu=str(fmu), blob=str(tmp_path / "state.bin"), h=H)
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 0, out.stderr
    again = np.array(json.loads(out.stdout))
    assert np.array_equal(ref, again)


def test_instantiate_refuses_wrong_guid_type_and_name(model, fmu_of):
    d = drive(fmu_of(model))
    try:
        s = d.slave
        uri = Path(s.unzipDirectory, "resources").as_uri().encode()
        from ctypes import byref

        assert not s.fmi2Instantiate(
            b"x", fmi2CoSimulation, b"{00000000-0000-0000-0000-000000000000}", uri, byref(s.callbacks), 0, 0
        )
        assert not s.fmi2Instantiate(b"x", fmi2ModelExchange, s.guid.encode(), uri, byref(s.callbacks), 0, 0)
        assert not s.fmi2Instantiate(b"", fmi2CoSimulation, s.guid.encode(), uri, byref(s.callbacks), 0, 0)
        messages = [m for _, _, m in d.logs]
        assert any("wrong GUID" in m for m in messages)
        assert any("Co-Simulation only" in m for m in messages)
        assert any("missing instance name" in m for m in messages)
    finally:
        cleanup(d)


@pytest.mark.parametrize("form", ["file:///{p}", "file:/{p}", "file://localhost/{p}"])
def test_resource_uri_forms_and_percent_encoding_are_decoded(form, fmu_of, tmp_path):
    """The layer logs the decoded resource folder; spaces arrive as %20 from FMPy and others."""
    from ctypes import byref

    where = tmp_path / "dir with space"
    d = drive(fmu_of("selftest"), unzip_dir=where, logging_on=True)
    try:
        s = d.slave
        path = str(Path(s.unzipDirectory, "resources"))
        uri = form.format(p=path.lstrip("/").replace(" ", "%20")).encode()
        comp = s.fmi2Instantiate(b"uri", fmi2CoSimulation, s.guid.encode(), uri, byref(s.callbacks), 0, 1)
        assert comp
        s.fmi2FreeInstance(comp)
        assert any(f"resources at '{path}'" in m for _, _, m in d.logs), d.logs
    finally:
        cleanup(d)


def test_log_messages_with_percent_signs_reach_the_host_verbatim(fmu_of):
    d = drive(fmu_of("selftest"))
    try:
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        d.set("label", "100%s %d")
        _expect_error(d, d.get, "y", contains="label = '100%s %d' is not valid")
    finally:
        cleanup(d)


def test_failed_initialization_leaves_the_instance_in_error_state_until_reset(fmu_of):
    d = drive(fmu_of("selftest"))
    try:
        d.set("mode", 3)
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        _expect_error(d, d.slave.exitInitializationMode, contains="mode = 3")
        _expect_error(d, d.slave.doStep, 0.0, H, contains="state Error")
        d.slave.reset()
        _init(d)
        d.slave.doStep(0.0, H)
    finally:
        cleanup(d)


def test_tunable_parameter_change_takes_effect_at_the_next_step(fmu_of):
    d = drive(fmu_of("selftest"))
    try:
        d.set("u", 1.0)
        _init(d)
        d.slave.doStep(0.0, H)
        d.set("weights[3]", 1.0)  # array element, tunable
        d.set("flag", True)
        d.slave.doStep(H, H)
        y = d.get("y")
        assert d.get("y_out") == -y
        assert d.get("y_sum") == pytest.approx(y * 1.75, rel=1e-15)
    finally:
        cleanup(d)


def test_selftest_lag_matches_the_analytic_solution(fmu_of):
    """A sanity anchor for the layer's time keeping: y(t) = 1 - (1 - y0) exp(-t/tau)."""
    d = drive(fmu_of("selftest"))
    try:
        d.set("u", 1.0)
        _init(d)
        for k in range(100):
            d.slave.doStep(k * H, H)
        assert d.get("y") == pytest.approx(1 - 0.5 * math.exp(-2.0 / 2.0), rel=1e-9)
        assert d.get("steps") == 100
    finally:
        cleanup(d)


def test_each_instance_logs_through_its_own_component_environment(fmu_of, tmp_path):
    """fmi2CallbackFunctions.componentEnvironment is passed back unchanged with every message."""
    a = drive(fmu_of("selftest"), unzip_dir=tmp_path / "a", name="a")
    b = drive(fmu_of("selftest"), unzip_dir=tmp_path / "b", name="b")
    try:
        _expect_error(a, a.slave.doStep, 0.0, H)
        assert a.errors() and not b.errors()
        _expect_error(b, b.slave.terminate)
        assert len(a.errors()) == 1 and len(b.errors()) == 1
    finally:
        cleanup(a)
        cleanup(b)
