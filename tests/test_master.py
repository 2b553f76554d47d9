"""The master on a stand-in FMU whose coupled trajectory is known exactly (numpy recurrence oracle).

The stand-in ("Lag", C source below, compiled with gcc into the test's tmp dir) is x' = a (k u - x),
stepped exactly with u held over the step, so Jacobi, Gauss-Seidel and step multiples each have a
closed-form expected trajectory. These tests need no other part of the project.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
import numpy as np
import pytest

from fourd_cosim import master as master_mod
from fourd_cosim.master import FmuError, Master, run
from fourd_cosim.observer import CommandQueue

LAG_GUID = "{8c4e810f-3df3-4a00-8276-176fa3c9f000}"

LAG_C = r"""
/* lag.c -- a tiny FMI 2.0 Co-Simulation stand-in FMU used only by the master's tests.
 *
 * x' = a (k u - x), stepped exactly: x(t+h) = e^{-a h} x + (1 - e^{-a h}) k u (u held over the step),
 * so a test can compute the expected coupled trajectory with numpy. It also counts steps (Integer
 * output), echoes an Integer input, records the input seen when initialisation ends, fails on purpose
 * at `fail_at`, and logs an error if fmi2Terminate is called after an fmi2Error.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_k = 1, VR_a, VR_x0, VR_fail_at, VR_u, VR_y, VR_count, VR_ticks_in, VR_ticks_seen, VR_u_at_init, VR_label };

typedef struct {
    fmi2CallbackFunctions cb;
    char name[128];
    double k, a, x0, fail_at, u, x, ticks_seen, u_at_init, t, t0;
    int count, ticks_in, state; /* 0 instantiated, 1 init, 2 stepping, 3 error, 4 terminated */
    char label[64];
} Lag;

static void lag_log(Lag *c, fmi2Status st, const char *fmt, double v) {
    char buf[256];
    snprintf(buf, sizeof buf, fmt, v);
    c->cb.logger(c->cb.componentEnvironment, c->name, st, st >= fmi2Error ? "logStatusError" : "logEvents", "%s", buf);
}
static fmi2Status lag_fail(Lag *c, const char *fmt, double v) { lag_log(c, fmi2Error, fmt, v); c->state = 3; return fmi2Error; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { (void)c; (void)on; (void)n; (void)cat; return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *f, fmi2Boolean vis, fmi2Boolean log) {
    (void)res; (void)vis; (void)log;
    if (!f || !f->logger || !name || type != fmi2CoSimulation) return NULL;
    if (!guid || strcmp(guid, "{8c4e810f-3df3-4a00-8276-176fa3c9f000}")) {
        f->logger(f->componentEnvironment, name, fmi2Error, "logStatusError", "%s", "Wrong GUID.");
        return NULL;
    }
    Lag *c = (Lag *)f->allocateMemory(1, sizeof(Lag));
    if (!c) return NULL;
    c->cb = *f;
    strncpy(c->name, name, sizeof c->name - 1);
    c->k = 1.0; c->a = 1.0; c->x0 = 0.0; c->fail_at = -1.0; c->u = 0.0;
    strcpy(c->label, "none");
    return c;
}
void fmi2FreeInstance(fmi2Component c) { if (c) ((Lag *)c)->cb.freeMemory(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real stop) {
    (void)td; (void)tol; (void)sd; (void)stop; ((Lag *)c)->t0 = ((Lag *)c)->t = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { Lag *l = c; l->state = 1; l->x = l->x0; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { Lag *l = c; l->state = 2; l->x = l->x0; l->u_at_init = l->u; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) {
    Lag *l = c;
    if (l->state == 3) { lag_log(l, fmi2Error, "fmi2Terminate called after fmi2Error (illegal) %g", 0); return fmi2Error; }
    l->state = 4; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Lag *l = c;
    if (l->state == 3) return fmi2Error;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case VR_k: v[i] = l->k; break; case VR_a: v[i] = l->a; break; case VR_x0: v[i] = l->x0; break;
        case VR_fail_at: v[i] = l->fail_at; break; case VR_u: v[i] = l->u; break;
        case VR_y: v[i] = l->state >= 1 ? l->x : l->x0; break;
        case VR_ticks_seen: v[i] = l->ticks_seen; break; case VR_u_at_init: v[i] = l->u_at_init; break;
        default: return lag_fail(l, "fmi2GetReal: bad value reference %g", vr[i]);
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Lag *l = c;
    if (l->state == 3) return fmi2Error;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case VR_k:
            if (v[i] < -10 || v[i] > 10) return lag_fail(l, "k = %g is outside [-10, 10]", v[i]);
            if (v[i] == 7.0) { lag_log(l, fmi2Error, "k = %g is refused by the model (a rule the XML cannot express)", v[i]); return fmi2Error; }
            l->k = v[i]; break;
        case VR_a: case VR_x0: case VR_fail_at:
            if (l->state >= 2) return lag_fail(l, "fixed parameter (vr %g) set after initialisation", vr[i]);
            if (vr[i] == VR_a) l->a = v[i]; else if (vr[i] == VR_x0) l->x0 = v[i]; else l->fail_at = v[i];
            break;
        case VR_u: l->u = v[i]; break;
        default: return lag_fail(l, "fmi2SetReal: bad value reference %g", vr[i]);
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Lag *l = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_count) v[i] = l->count; else if (vr[i] == VR_ticks_in) v[i] = l->ticks_in;
        else return lag_fail(l, "fmi2GetInteger: bad value reference %g", vr[i]);
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Lag *l = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_ticks_in) l->ticks_in = v[i];
        else return lag_fail(l, "fmi2SetInteger: bad value reference %g", vr[i]);
    }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)vr; (void)v; return n ? lag_fail(c, "no booleans %g", 0) : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)vr; (void)v; return n ? lag_fail(c, "no booleans %g", 0) : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    Lag *l = c;
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_label) return lag_fail(l, "bad string vr %g", vr[i]); v[i] = l->label; }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    Lag *l = c;
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_label) return lag_fail(l, "bad string vr %g", vr[i]);
        strncpy(l->label, v[i], sizeof l->label - 1); }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noset) {
    Lag *l = c;
    (void)noset;
    if (l->state != 2) return lag_fail(l, "fmi2DoStep: illegal call sequence (state %g)", l->state);
    if (fabs(t - l->t) > 1e-9 * (1.0 + fabs(t))) return lag_fail(l, "fmi2DoStep: expected t = %.17g", l->t);
    if (l->fail_at >= 0 && t + h > l->fail_at + 1e-12) return lag_fail(l, "planned failure at t = %g s", t + h);
    double e = exp(-l->a * h);
    l->x = e * l->x + (1.0 - e) * l->k * l->u;
    l->ticks_seen = l->ticks_in;
    l->count++;
    l->t = t + h;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)c; (void)s; (void)n; return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]) {
    (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du; return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)c; (void)s; (void)v; return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { (void)c; (void)s; (void)v; return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)c; (void)s; (void)v; return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { (void)c; (void)s; (void)v; return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)c; (void)s; (void)v; return fmi2Error; }
"""

LAG_XML = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Lag" guid="{LAG_GUID}" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Lag" canHandleVariableCommunicationStepSize="true"/>
  <LogCategories><Category name="logEvents"/><Category name="logStatusError"/></LogCategories>
  <ModelVariables>
    <ScalarVariable name="k" valueReference="1" causality="parameter" variability="tunable"><Real start="1" min="-10" max="10"/></ScalarVariable>
    <ScalarVariable name="a" valueReference="2" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="3" causality="parameter" variability="fixed"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="fail_at" valueReference="4" causality="parameter" variability="fixed"><Real start="-1"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="5" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="6" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="count" valueReference="7" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <ScalarVariable name="ticks_in" valueReference="8" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="ticks_seen" valueReference="9" causality="output" variability="discrete" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="u_at_init" valueReference="10" causality="output" variability="discrete" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="label" valueReference="11" causality="parameter" variability="fixed"><String start="none"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="6"/><Unknown index="7"/><Unknown index="9"/><Unknown index="10"/></Outputs>
    <InitialUnknowns><Unknown index="6"/><Unknown index="7"/><Unknown index="9"/><Unknown index="10"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def build_lag_fmu(out_dir: Path) -> Path:
    """Compile the stand-in with gcc (-Wall -Wextra -Werror) and zip it as Lag.fmu."""
    out_dir.mkdir(parents=True, exist_ok=True)
    c_file = out_dir / "lag.c"
    c_file.write_text(LAG_C)
    so = out_dir / "Lag.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC",
                    f"-I{headers}", str(c_file), "-o", str(so), "-lm"], check=True)
    fmu = out_dir / "Lag.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", LAG_XML)
        z.write(so, "binaries/linux64/Lag.so")
    return fmu


# ---- a System stand-in with the fourd_cosim.system field names --------------------------------------


@dataclass
class Component:
    name: str
    fmu: Path
    parameters: dict = field(default_factory=dict)
    step_multiple: int = 1


@dataclass
class Connection:
    start_component: str
    start_connector: str
    end_component: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class System:
    components: list
    connections: list
    step_size: float
    start_time: float
    stop_time: float
    name: str = "test"


class Recorder:
    """An observer that keeps every row it sees, its start info, its stop reason and every log line."""

    def __init__(self, decimation: int = 1):
        self.decimation = decimation
        self.times: list[float] = []
        self.rows: list[np.ndarray] = []
        self.info = None
        self.reason = None
        self.logs: list[tuple[float, str, str, str]] = []

    def start(self, run_info):
        self.info = run_info

    def step(self, time, values):
        self.times.append(time)
        self.rows.append(values.copy())

    def stop(self, reason):
        self.reason = reason

    def log(self, time, instance, level, message):
        self.logs.append((time, instance, level, message))

    def col(self, name: str) -> np.ndarray:
        return np.array([r[self.info.index(name)] for r in self.rows])


@pytest.fixture(scope="session")
def lag_fmu(tmp_path_factory) -> Path:
    return build_lag_fmu(tmp_path_factory.mktemp("lag"))


PA = dict(k=2.0, a=1.5, x0=1.0)
PB = dict(k=-0.5, a=3.0, x0=0.2)
H = 0.05


def two_lags(fmu: Path, n: int = 40, pa=None, pb=None, mb: int = 1, extra_conn=()) -> System:
    """A.u <- B.y and B.u <- A.y (a feedback loop, so the coupling scheme shows in every value)."""
    comps = [Component("A", fmu, dict(pa or PA)), Component("B", fmu, dict(pb or PB), step_multiple=mb)]
    conns = [Connection("B", "y", "A", "u"), Connection("A", "y", "B", "u"), *extra_conn]
    return System(comps, conns, H, 0.0, n * H)


def lag_oracle(n: int, scheme: str, order=("A", "B"), mb: int = 1, ka_change: tuple[int, float] | None = None):
    """Expected y of A and B at t_0..t_n for the coupling scheme (independent of the master's code)."""
    eA, eB = math.exp(-PA["a"] * H), math.exp(-PB["a"] * H * mb)
    kA, kB = PA["k"], PB["k"]
    xA, xB = PA["x0"], PB["x0"]
    pubB = xB  # B's published output (changes only when its macro step ends)
    ya, yb = [xA], [pubB]
    for k in range(n):
        if ka_change and k == ka_change[0]:
            kA = ka_change[1]
        if scheme == "jacobi":
            uA, uB = pubB, xA
            xA = eA * xA + (1 - eA) * kA * uA
            if k % mb == 0:
                xB = eB * xB + (1 - eB) * kB * uB
        elif order == ("A", "B"):
            xA = eA * xA + (1 - eA) * kA * pubB
            if k % mb == 0:
                xB = eB * xB + (1 - eB) * kB * xA
        else:
            if k % mb == 0:
                xB = eB * xB + (1 - eB) * kB * xA
            if (k + 1) % mb == 0:
                pubB = xB
            xA = eA * xA + (1 - eA) * kA * pubB
        if (k + 1) % mb == 0:
            pubB = xB
        ya.append(xA)
        yb.append(pubB)
    return np.array(ya), np.array(yb)


# ---- coupling ----------------------------------------------------------------------------------


def test_jacobi_feedback_loop_matches_the_step_all_then_transfer_recurrence(lag_fmu):
    rec = Recorder()
    res = run(two_lags(lag_fmu), [rec], coupling="jacobi")
    assert res.status == "finished" and res.steps == 40 and res.error is None
    assert res.final_time == pytest.approx(40 * H, abs=1e-12)
    ya, yb = lag_oracle(40, "jacobi")
    np.testing.assert_allclose(rec.col("A.y"), ya, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(rec.col("B.y"), yb, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(rec.times, np.arange(41) * H, rtol=0, atol=1e-12)
    assert rec.reason == "finished"


@pytest.mark.parametrize("order", [("A", "B"), ("B", "A")])
def test_gauss_seidel_feeds_each_component_the_newest_outputs_in_order(lag_fmu, order):
    rec = Recorder()
    res = run(two_lags(lag_fmu), [rec], coupling="gauss-seidel", order=order)
    assert res.status == "finished"
    ya, yb = lag_oracle(40, "gs", order=order)
    np.testing.assert_allclose(rec.col("A.y"), ya, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(rec.col("B.y"), yb, rtol=1e-13, atol=1e-15)
    # and it really differs from Jacobi (the test could fail if the scheme were ignored)
    assert np.max(np.abs(ya - lag_oracle(40, "jacobi")[0])) > 1e-3


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("n", [40, 41])
def test_step_multiple_steps_over_m_h_and_publishes_when_its_macro_step_ends(lag_fmu, scheme, n):
    rec = Recorder()
    res = run(two_lags(lag_fmu, n=n, mb=2), [rec], coupling=scheme, order=("A", "B"))
    assert res.status == "finished" and res.steps == n
    ya, yb = lag_oracle(n, "jacobi" if scheme == "jacobi" else "gs", mb=2)
    np.testing.assert_allclose(rec.col("A.y"), ya, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(rec.col("B.y"), yb, rtol=1e-13, atol=1e-15)
    # with n = 41, B's macro step from t_40 would end past the stop time: it is not taken
    assert rec.col("B.count")[-1] == 20 and rec.col("A.count")[-1] == n


def test_initialisation_propagates_outputs_to_inputs_before_the_first_step(lag_fmu):
    for scheme in ("jacobi", "gauss-seidel"):
        rec = Recorder()
        run(two_lags(lag_fmu, n=2), [rec], coupling=scheme)
        assert rec.col("A.u_at_init")[0] == PB["x0"] and rec.col("B.u_at_init")[0] == PA["x0"]


def test_integer_outputs_reach_integer_inputs_and_the_row(lag_fmu):
    rec = Recorder()
    sysm = two_lags(lag_fmu, n=10, extra_conn=[Connection("A", "count", "B", "ticks_in")])
    run(sysm, [rec], coupling="jacobi")
    np.testing.assert_array_equal(rec.col("A.count"), np.arange(11))
    # Jacobi: during step k, B's input holds A.count after step k-1 (= k); B records it in its step
    np.testing.assert_array_equal(rec.col("B.ticks_seen"), np.r_[0, np.arange(10)])


def test_linear_transformation_of_a_connection_is_applied_to_the_input(lag_fmu):
    comps = [Component("A", lag_fmu, dict(PA)), Component("B", lag_fmu, dict(PB))]
    sysm = System(comps, [Connection("A", "y", "B", "u", factor=2.0, offset=0.5)], H, 0.0, 20 * H)
    rec = Recorder()
    assert run(sysm, [rec], coupling="jacobi").status == "finished"
    eA, eB = math.exp(-PA["a"] * H), math.exp(-PB["a"] * H)
    xa = PA["x0"] * eA ** np.arange(21)
    xb = [PB["x0"]]
    for k in range(20):
        xb.append(eB * xb[-1] + (1 - eB) * PB["k"] * (2.0 * xa[k] + 0.5))
    np.testing.assert_allclose(rec.col("A.y"), xa, rtol=1e-13)
    np.testing.assert_allclose(rec.col("B.y"), xb, rtol=1e-13)


def test_observer_decimation_and_run_info_columns(lag_fmu):
    rec = Recorder(decimation=3)
    run(two_lags(lag_fmu, n=10), [rec])
    np.testing.assert_allclose(rec.times, [0, 3 * H, 6 * H, 9 * H], atol=1e-12)
    assert set(rec.info.columns) == {f"{c}.{v}" for c in "AB" for v in ("y", "count", "ticks_seen", "u_at_init")}
    assert rec.info.step_size == H and rec.info.stop_time == pytest.approx(10 * H)


# ---- errors ------------------------------------------------------------------------------------


def test_fmu_error_stops_the_run_with_the_fmus_message_and_time_and_frees_without_terminate(lag_fmu):
    rec = Recorder()
    pb = dict(PB, fail_at=0.5)
    res = run(two_lags(lag_fmu, n=40, pb=pb), [rec], coupling="jacobi")
    assert res.status == "error" and res.exit_code == 1
    # the step from 0.5 s would pass fail_at: the FMU's own message and the step's start time
    assert res.error == "B: fmi2DoStep returned error at t=0.5 s: planned failure at t = 0.55 s"
    assert res.steps == 10 and len(rec.rows) == 11  # rows up to the last completed step
    assert rec.reason.startswith("error: ") and "planned failure" in rec.reason
    messages = [m for _, _, _, m in rec.logs]
    assert any("planned failure" in m for m in messages)
    assert not any("fmi2Terminate called after fmi2Error" in m for m in messages)


def test_unknown_parameter_wrong_type_and_out_of_range_are_refused_before_anything_runs(lag_fmu):
    rec = Recorder()
    with pytest.raises(ValueError, match=r"'A'.*no variable 'kk'"):
        run(two_lags(lag_fmu, pa=dict(PA, kk=1.0)), [rec])
    with pytest.raises(ValueError, match=r"A\.k: expected a real number, got 'fast'"):
        run(two_lags(lag_fmu, pa=dict(PA, k="fast")), [rec])
    with pytest.raises(ValueError, match=r"A\.k = 20.0 is outside its range \[-10, 10\]"):
        run(two_lags(lag_fmu, pa=dict(PA, k=20.0)), [rec])
    with pytest.raises(ValueError, match=r"parameter A\.y: .*output cannot be set"):
        run(two_lags(lag_fmu, pa=dict(PA, y=1.0)), [rec])
    assert rec.info is None  # no observer was started


def test_unreadable_or_unloadable_fmus_are_value_errors_naming_the_component(lag_fmu, tmp_path):
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=r"component 'A': .*junk.fmu is not a readable FMU"):
        Master(System([Component("A", junk)], [], H, 0.0, 1.0))
    nobin = tmp_path / "nobin.fmu"
    with zipfile.ZipFile(lag_fmu) as src, zipfile.ZipFile(nobin, "w") as dst:
        dst.writestr("modelDescription.xml", src.read("modelDescription.xml"))
    with pytest.raises(ValueError, match=r"component 'A': cannot load the binary of nobin.fmu"):
        Master(System([Component("A", nobin)], [], H, 0.0, 1.0))
    with pytest.raises(ValueError, match="stop_time: the system has none"):
        Master(System([Component("A", lag_fmu)], [], H, 0.0, None))


def test_bad_connections_and_settings_name_what_is_wrong(lag_fmu):
    bad = two_lags(lag_fmu, extra_conn=[Connection("A", "nope", "B", "ticks_in")])
    with pytest.raises(ValueError, match="'A'.*no variable 'nope'"):
        Master(bad)
    bad = two_lags(lag_fmu, extra_conn=[Connection("C", "y", "B", "ticks_in")])
    with pytest.raises(ValueError, match="no component named 'C'"):
        Master(bad)
    bad = two_lags(lag_fmu, extra_conn=[Connection("A", "u", "B", "ticks_in")])
    with pytest.raises(ValueError, match="start connector is an input, expected an output"):
        Master(bad)
    bad = two_lags(lag_fmu, extra_conn=[Connection("A", "ticks_seen", "B", "u")])
    with pytest.raises(ValueError, match="already connected from A.y"):
        Master(bad)
    with pytest.raises(ValueError, match="coupling: expected one of gauss-seidel, jacobi, got 'newton'"):
        Master(two_lags(lag_fmu), coupling="newton")
    with pytest.raises(ValueError, match="realtime: expected a positive factor"):
        run(two_lags(lag_fmu), realtime=0)


# ---- commands, pacing, signals -----------------------------------------------------------------


def test_commands_run_between_steps_and_refusals_raise_value_error_with_the_reason(lag_fmu):
    q = CommandQueue()
    outcomes = []

    def cmd(ctl):
        outcomes.append(("time", ctl.time))
        ctl.set("A", "k", 3.0)  # tunable: takes effect from the next step
        outcomes.append(("k", ctl.get("A", "k")))
        for inst, var, value in (("A", "k", 50.0), ("A", "u", 1.0), ("A", "a", 2.0), ("A", "k", 7.0)):
            try:
                ctl.set(inst, var, value)
            except ValueError as exc:
                outcomes.append(("refused", str(exc)))

    q.put(cmd)
    rec = Recorder()
    res = run(two_lags(lag_fmu), [rec], coupling="jacobi", commands=q)
    assert res.status == "finished"
    assert outcomes[0] == ("time", pytest.approx(H)) and outcomes[1] == ("k", 3.0)
    refusals = [m for kind, m in outcomes if kind == "refused"]
    assert "A.k = 50.0 is outside its range [-10, 10]" in refusals[0]
    assert "A.u is connected from B.y" in refusals[1]
    assert "A.a is a fixed parameter" in refusals[2]
    # refused by the FMU itself: its own reason, and the run goes on (k stays 3)
    assert refusals[3] == "A.k = 7.0 refused: k = 7 is refused by the model (a rule the XML cannot express)"
    ya, _ = lag_oracle(40, "jacobi", ka_change=(1, 3.0))
    np.testing.assert_allclose(rec.col("A.y"), ya, rtol=1e-13, atol=1e-15)


def test_realtime_pacing_never_runs_ahead_of_the_factor(lag_fmu):
    """A lower bound only: a loaded machine makes a run slower, never faster, so this cannot flake."""
    sysm = two_lags(lag_fmu, n=40)  # 2 s of simulated time
    res = run(sysm, realtime=10.0)
    assert res.status == "finished" and res.steps == 40
    assert res.wall_time >= 0.19, res.wall_time  # 2 s at 10x = 0.2 s


@pytest.mark.timing
def test_realtime_pacing_holds_the_factor_without_busy_waiting(lag_fmu):
    import time

    sysm = two_lags(lag_fmu, n=40)  # 2 s of simulated time
    c0 = time.process_time()
    res = run(sysm, realtime=10.0)
    cpu = time.process_time() - c0
    assert res.status == "finished"
    assert 0.19 <= res.wall_time < 1.0, res.wall_time  # 2 s at 10x = 0.2 s (+ set-up)
    assert cpu < 0.5 * res.wall_time  # sleeping, not spinning
    assert res.max_lag < 0.2


def test_sigint_finishes_the_current_step_and_reports_interrupted(lag_fmu):
    import os
    import signal
    import threading

    rec = Recorder()
    sysm = two_lags(lag_fmu, n=100000)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        res = run(sysm, [rec], realtime=50.0)
    finally:
        timer.cancel()
    assert res.status == "interrupted" and res.exit_code == 130
    assert 0 < res.steps < 100000 and rec.reason == "interrupted"
    assert len(rec.rows) == res.steps + 1  # every completed step was observed
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handlers restored


# ---- the real system ---------------------------------------------------------------------------


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_both_couplings_fly_the_default_scenario_through_every_waypoint_on_time(coupling):
    """4-D tracking: at each waypoint's time of arrival the aircraft is within 50 m of it (whole run)."""
    from fourd_cosim.build import build_all
    from fourd_cosim.scenario import default_scenario
    from fourd_cosim.system import system_from_scenario

    scn = default_scenario()
    rec = Recorder()
    res = run(system_from_scenario(scn, build_all()), [rec], coupling=coupling)
    assert res.status == "finished", res.error
    assert res.steps == round(scn.stop_time / scn.step_size) and len(rec.rows) == res.steps + 1
    north, east, alt = rec.col("aircraft.north"), rec.col("aircraft.east"), rec.col("aircraft.altitude")
    for w in scn.waypoints:
        k = round((w.time - rec.info.start_time) / scn.step_size)
        miss = math.dist((north[k], east[k], alt[k]), (w.north, w.east, w.altitude))
        assert miss < 50.0, f"{coupling}: {miss:.1f} m from the waypoint due at {w.time} s"
    assert rec.col("guidance.plan_status")[-1] == 1


def test_failure_in_initialisation_quotes_the_fmu_and_makes_no_illegal_calls(lag_fmu):
    """The shared FMI layer's selftest model fails initialisation with mode = 3 (by design)."""
    from fourd_cosim.build import build_fmu

    selftest = build_fmu("selftest")
    comps = [Component("lag", lag_fmu, dict(PA)), Component("st", selftest, {"mode": 3})]
    rec = Recorder()
    res = run(System(comps, [Connection("lag", "y", "st", "u")], H, 0.0, 10 * H), [rec])
    assert res.status == "error" and res.steps == 0
    assert res.error.startswith("st: ") and "mode = 3 makes initialization fail" in res.error
    logged = " | ".join(m for *_, m in rec.logs)
    assert "illegal call sequence" not in logged.lower() and "fmi2Terminate called" not in logged
    assert rec.reason.startswith("error: st: ")


def test_gauss_seidel_initialisation_passes_reach_a_fixed_point_on_the_real_system(monkeypatch):
    """More passes change nothing (4 vs 8: identical first 10 s); none at all does."""
    from fourd_cosim.build import build_all
    from fourd_cosim.scenario import default_scenario, with_overrides
    from fourd_cosim.system import system_from_scenario

    system = system_from_scenario(with_overrides(default_scenario(), stop_time=10.0), build_all())
    rows = {}
    for passes in (0, 4, 8):
        monkeypatch.setattr(master_mod, "_GS_INIT_PASSES", passes)
        rec = Recorder()
        res = run(system, [rec])
        rows[passes] = np.array(rec.rows) if res.status == "finished" else None
    np.testing.assert_array_equal(rows[4], rows[8])
    # without propagation the guidance would start from an all-zero aircraft state: the test is sharp
    assert rows[0] is None or not np.array_equal(rows[0], rows[4])
