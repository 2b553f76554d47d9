"""The co-simulation system: components, connections, parameter bindings; SSP 1.0 write and read.

:func:`system_from_scenario` builds the three-component system (aircraft, turbulence, guidance) of
``docs/architecture.md``: connections are found by matching variable names in the FMUs' model
descriptions, and every parameter binding is checked against the FMU that receives it.
:func:`write_ssp` writes it as SSP 1.0 that libcosim runs (literal ``ssd/ssc/ssv/osp`` prefixes, the
OSP fixed-step annotation); :func:`read_ssp` reads ours, and reasonable flat SSPs from other tools,
back into the same dataclasses so the master runs any such system.
"""

from __future__ import annotations

import math
import numbers
import shutil
import tempfile
import urllib.parse
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .scenario import limits_from_envelope

Value = float | int | bool | str

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
OSP_ANNOTATION = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSD_NAME = "SystemStructure.ssd"

# Where each of our components takes its inputs from, in order of preference (docs/architecture.md).
SOURCES: dict[str, tuple[str, ...]] = {
    "turbulence": ("aircraft",),
    "aircraft": ("turbulence", "guidance"),
    "guidance": ("aircraft",),
}
# Connections the system cannot fly without (design.md); every guidance input must be connected too.
REQUIRED_CONNECTIONS: tuple[tuple[str, str, str, str], ...] = (
    *(("aircraft", v, "turbulence", v) for v in ("airspeed", "altitude")),
    *(
        ("turbulence", v, "aircraft", v)
        for v in (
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
    ),
    *(("guidance", v, "aircraft", v) for v in ("elevator_cmd", "aileron_cmd", "rudder_cmd", "throttle_cmd")),
)
INITIAL_PARAMETERS = {
    "north": "north_0",
    "east": "east_0",
    "altitude": "altitude_0",
    "airspeed": "airspeed_0",
    "heading": "heading_0",
    "flight_path_angle": "flight_path_angle_0",
}
WINGSPAN_KEYS = ("wingspan", "b", "span")  # data-set names that may carry the wing span


class SystemSpecError(ValueError):
    """A system that cannot be built, written or read: one line saying what, where and what was expected."""


@dataclass
class Component:
    """One FMU instance: ``parameters`` are start values set before initialisation (FMU names)."""

    name: str
    fmu: Path
    parameters: dict[str, Value] = field(default_factory=dict)
    step_multiple: int = 1  # steps every step_multiple base steps


@dataclass(frozen=True)
class Connection:
    """output ``start_component.start_connector`` → input ``end_component.end_connector``.

    ``factor``/``offset`` are an SSP LinearTransformation (end = factor·start + offset); ours are 1/0."""

    start_component: str
    start_connector: str
    end_component: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class System:
    """Everything the master needs: components, connections, base step and experiment times (s)."""

    components: list[Component]
    connections: list[Connection]
    step_size: float
    start_time: float = 0.0
    stop_time: float | None = None
    name: str = "fourd_cosim"

    def component(self, name: str) -> Component:
        """The component called ``name`` (SystemSpecError listing the known names if absent)."""
        for c in self.components:
            if c.name == name:
                return c
        raise SystemSpecError(
            f"no component {name!r} in system {self.name!r} "
            f"(components: {', '.join(c.name for c in self.components)})"
        )


KINDS = ("Real", "Integer", "Boolean")  # the types that travel over connections


def transfer_kind(var: Any) -> str:
    """FMI type as transferred: Enumeration travels as Integer."""
    return "Integer" if var.type == "Enumeration" else var.type


def _article(word: str) -> str:
    """'an input', 'a parameter'."""
    return ("an " if word[:1] in "aeiou" else "a ") + word


@dataclass(frozen=True)
class CheckedComponent:
    """A component checked against its FMU: model description, variables, converted parameter values."""

    name: str
    fmu: Path  # resolved
    model: Any  # fmpy ModelDescription
    step_multiple: int
    variables: Mapping[str, Any]  # name → fmpy ScalarVariable
    parameters: tuple[tuple[Any, Value], ...]  # (variable, value) in binding order

    def variable(self, name: str) -> Any:
        """The model variable ``name`` (SystemSpecError naming the component and the variable if absent)."""
        try:
            return self.variables[name]
        except KeyError:
            raise SystemSpecError(
                f"component {self.name!r} ({self.fmu.name}) has no variable {name!r}"
            ) from None


@dataclass(frozen=True)
class CheckedConnection:
    """A connection whose ends are an output and an input of one transfer type (variables resolved)."""

    start_component: str
    start: Any  # fmpy ScalarVariable (an output)
    end_component: str
    end: Any  # fmpy ScalarVariable (an input)
    factor: float = 1.0
    offset: float = 0.0

    @property
    def source(self) -> str:
        """The driving output as "<component>.<variable>"."""
        return f"{self.start_component}.{self.start.name}"


@dataclass(frozen=True)
class CheckedSystem:
    """What :func:`check_system` returns and the master's only input: nothing in it can be refused."""

    name: str
    components: tuple[CheckedComponent, ...]
    connections: tuple[CheckedConnection, ...]
    step_size: float
    start_time: float
    stop_time: float | None

    def component(self, name: str) -> CheckedComponent:
        """The component ``name`` (SystemSpecError listing the components if absent)."""
        for c in self.components:
            if c.name == name:
                return c
        raise SystemSpecError(
            f"no component named {name!r} (have {', '.join(c.name for c in self.components)})"
        )

    def source_of(self, component: str, variable: str) -> str | None:
        """The output ("<component>.<variable>") that drives input ``component.variable``, or None."""
        for k in self.connections:
            if k.end_component == component and k.end.name == variable:
                return k.source
        return None


# ---- model descriptions -------------------------------------------------------------------------------


@lru_cache(maxsize=32)
def _md_cached(path: str, mtime: float, size: int):
    from fmpy import read_model_description

    return read_model_description(path, validate=False)


def model_description(fmu: Path):
    """fmpy's ModelDescription of an FMU (cached per file version)."""
    p = Path(fmu)
    if not p.exists():
        raise SystemSpecError(f"FMU {p} does not exist")
    st = p.stat()
    try:
        return _md_cached(str(p.resolve()), st.st_mtime, st.st_size)
    except Exception as exc:  # fmpy raises various types for broken archives
        raise SystemSpecError(f"cannot read the model description of {p}: {exc}") from None


def variables(fmu: Path) -> dict[str, Any]:
    """name → fmpy ScalarVariable of an FMU."""
    return {v.name: v for v in model_description(fmu).modelVariables}


# ---- connections ---------------------------------------------------------------------------------------


def compute_connections(fmus: Mapping[str, Path]) -> list[Connection]:
    """Connect every input to the same-named output of its source component (``SOURCES`` order; other
    components: any unique match). Fails on type mismatches, ambiguity and missing required links."""
    vars_of = {name: variables(path) for name, path in fmus.items()}
    out: list[Connection] = []
    for dst, dvars in vars_of.items():
        for vname, v in dvars.items():
            if v.causality != "input":
                continue
            order = SOURCES.get(dst)
            levels = [[s] for s in order if s in vars_of] if order else [[s for s in vars_of if s != dst]]
            for level in levels:
                found = [s for s in level if vname in vars_of[s] and vars_of[s][vname].causality == "output"]
                if len(found) > 1:
                    raise SystemSpecError(
                        f"input {dst}.{vname} could come from {', '.join(found)}: ambiguous; "
                        "connect it explicitly"
                    )
                if found:
                    src = found[0]
                    st = vars_of[src][vname].type
                    if st != v.type:
                        raise SystemSpecError(
                            f"connection {src}.{vname} -> {dst}.{vname}: output is {st}, "
                            f"input is {v.type}; expected the same type"
                        )
                    out.append(Connection(src, vname, dst, vname))
                    break
    have = {(c.start_component, c.start_connector, c.end_component, c.end_connector) for c in out}
    if {"aircraft", "turbulence", "guidance"} <= set(fmus):
        for src, sv, dst, dv in REQUIRED_CONNECTIONS:
            if (src, sv, dst, dv) not in have:
                why = (
                    f"{src} FMU {fmus[src]} declares no output {sv!r}"
                    if vars_of[src].get(sv) is None or vars_of[src][sv].causality != "output"
                    else f"{dst} FMU {fmus[dst]} declares no input {dv!r}"
                )
                raise SystemSpecError(f"expected connection {src}.{sv} -> {dst}.{dv} is missing: {why}")
        for vname, v in vars_of["guidance"].items():
            if v.causality == "input" and not any(
                c.end_component == "guidance" and c.end_connector == vname for c in out
            ):
                raise SystemSpecError(
                    f"guidance input {vname!r} has no source: the aircraft FMU "
                    f"{fmus['aircraft']} declares no output {vname!r}"
                )
    return out


# ---- parameter bindings ------------------------------------------------------------------------------


class VariableValueError(SystemSpecError):
    """A value an FMU variable cannot take: names where, the variable, the value and what was expected."""

    def __init__(self, where: str, variable: str, value: Any, expected: str):
        self.where, self.variable, self.value, self.expected = where, variable, value, expected
        super().__init__(f"{where}: {variable} = {value!r}: expected {expected}")


def coerce_value(var: Any, value: Any, where: str) -> Value:
    """``value`` as the Python type of FMU variable ``var`` (Real → float, ...), range-checked.

    The one conversion of the project, and a strict one: 3.0 is not an Integer, "true" or 1 not a
    Boolean, a bool not a number. Raises :class:`VariableValueError`."""
    name, vtype = var.name, var.type

    def bad(expected: str) -> VariableValueError:
        return VariableValueError(where, name, value, expected)

    if vtype == "Real":
        if (
            isinstance(value, (bool, np.bool_))
            or not isinstance(value, (numbers.Real, np.floating))
            or not math.isfinite(value)
        ):
            raise bad("a finite number (Real)")
        value = float(value)
    elif vtype in ("Integer", "Enumeration"):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, np.integer)):
            raise bad(f"an integer ({vtype})")
        value = int(value)
    elif vtype == "Boolean":
        if not isinstance(value, (bool, np.bool_)):
            raise bad("true or false (Boolean)")
        value = bool(value)
    elif vtype == "String":
        if not isinstance(value, str):
            raise bad("a string (String)")
    else:
        raise bad(f"a supported type (variable is {vtype})")
    if vtype in ("Real", "Integer", "Enumeration"):
        lo = float(var.min) if var.min not in (None, "") else -math.inf
        hi = float(var.max) if var.max not in (None, "") else math.inf
        if not lo <= value <= hi:
            unit = f" {var.unit}" if getattr(var, "unit", None) else ""
            rng = (
                f"a value in [{var.min}, {var.max}]{unit}"
                if lo > -math.inf and hi < math.inf
                else f"a value >= {var.min}{unit}"
                if lo > -math.inf
                else f"a value <= {var.max}{unit}"
            )
            raise bad(rng)
    return value


class _Binder:
    """Collects checked parameter values for one component."""

    def __init__(self, name: str, fmu: Path) -> None:
        self.name, self.fmu = name, fmu
        self.vars = variables(fmu)
        self.values: dict[str, Value] = {}

    def declares(self, var: str) -> bool:
        v = self.vars.get(var)
        return v is not None and v.causality == "parameter"

    def set(self, var: str, value: Any, origin: str) -> None:
        v = self.vars.get(var)
        if v is None:
            raise SystemSpecError(
                f"{origin}: {var!r}: the {self.name} FMU {self.fmu} declares no such parameter"
            )
        if v.causality != "parameter":
            raise SystemSpecError(
                f"{origin}: {var!r} is an {v.causality} of the {self.name} FMU {self.fmu}, "
                "expected a parameter"
            )
        self.values[var] = coerce_value(v, value, f"{origin} ({self.name})")

    def set_if_declared(self, var: str, value: Any, origin: str) -> None:
        if self.declares(var):
            self.set(var, value, origin)

    def array_size(self, base: str) -> int:
        n = 0
        while f"{base}[{n + 1}]" in self.vars:
            n += 1
        return n


def system_from_scenario(scenario: Any, fmus: Mapping[str, Path]) -> System:
    """The aircraft/turbulence/guidance system of a :class:`fourd_cosim.scenario.Scenario`.

    ``fmus`` maps instance name → FMU file. Bindings, applied in this order (later wins): aircraft data
    set → aircraft (every key must be an aircraft parameter) and guidance (keys it declares); initial
    condition → aircraft ``*_0``; flight plan, ``plan_revision``, ``controller`` and gains → guidance;
    intensity, seed, spec (and the data set's wing span), the [wind] table (wind_*) → turbulence;
    ``scenario.parameters`` last."""
    missing = [n for n in ("aircraft", "turbulence", "guidance") if n not in fmus]
    if missing:
        raise SystemSpecError(f"system_from_scenario needs FMUs for {', '.join(missing)}")
    b = {name: _Binder(name, Path(fmus[name])) for name in ("aircraft", "turbulence", "guidance")}
    ac, tu, gd = b["aircraft"], b["turbulence"], b["guidance"]
    data_set = f"aircraft data set {scenario.aircraft_file}"
    for key, value in scenario.aircraft_parameters.items():
        ac.set(key, value, data_set)
        gd.set_if_declared(key, value, data_set)
    for attr, var in INITIAL_PARAMETERS.items():
        ac.set(var, getattr(scenario.initial, attr), f"{scenario.source}: initial.{attr}")

    plan = f"{scenario.source}: waypoints"
    size = gd.array_size("wp_north")
    if len(scenario.waypoints) > size:
        raise SystemSpecError(
            f"{plan}: {len(scenario.waypoints)} waypoints: expected at most {size} "
            f"(the guidance FMU's wp_north array)"
        )
    gd.set("n_waypoints", len(scenario.waypoints), plan)
    for i, w in enumerate(scenario.waypoints, start=1):
        gd.set(f"wp_north[{i}]", w.north, plan)
        gd.set(f"wp_east[{i}]", w.east, plan)
        gd.set(f"wp_altitude[{i}]", w.altitude, plan)
        gd.set(f"wp_time[{i}]", w.time, plan)
    gd.set_if_declared("plan_revision", 1, plan)
    # the plan check's lowest altitude is the envelope's (the monitor departs a run below it)
    envelope = getattr(scenario, "envelope", None)
    limits = getattr(scenario, "limits", None) or (limits_from_envelope(envelope) if envelope else None)
    if limits is not None:
        gd.set_if_declared("altitude_min", limits.altitude_min, f"{scenario.source}: limits.altitude_min")
    gd.set("controller", scenario.controller, f"{scenario.source}: controller")
    for key, value in scenario.gains.items():
        gd.set(key, value, f"{scenario.source}: gains")

    turb = f"{scenario.source}: turbulence"
    tu.set("intensity", scenario.turbulence.intensity, turb)
    tu.set("seed", scenario.turbulence.seed, turb)
    if scenario.turbulence.spec is not None:
        tu.set("spec", scenario.turbulence.spec, turb)
    span = next(
        (scenario.aircraft_parameters[k] for k in WINGSPAN_KEYS if k in scenario.aircraft_parameters), None
    )
    if span is not None:
        tu.set_if_declared("wingspan", span, data_set)
    wind = getattr(scenario, "wind", None)  # the [wind] table → the Turbulence FMU's steady wind
    if wind is not None:
        for key, value in wind.parameters().items():
            tu.set(key, value, f"{scenario.source}: wind")

    for inst, table in scenario.parameters.items():
        for key, value in table.items():
            b[inst].set(key, value, f"{scenario.source}: parameters.{inst}")

    components = [Component(name, bb.fmu, dict(bb.values)) for name, bb in b.items()]
    return System(
        components=components,
        connections=compute_connections(fmus),
        step_size=scenario.step_size,
        start_time=0.0,
        stop_time=scenario.stop_time,
        name=scenario.name,
    )


# ---- SSP write ------------------------------------------------------------------------------------------


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _register_prefixes() -> None:
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)


def _ssv_type(value: Value) -> tuple[str, str]:
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, int):
        return "Integer", str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SystemSpecError(
                f"parameter value {value!r} cannot be written to an .ssv: expected a finite number"
            )
        return "Real", repr(value)
    if isinstance(value, str):
        return "String", value
    raise SystemSpecError(
        f"parameter value {value!r} ({type(value).__name__}): expected float, int, bool or str"
    )


def ssv_xml(name: str, parameters: Mapping[str, Value]) -> bytes:
    """One SSP 1.0 parameter set (``ssv:ParameterSet``), values at full precision."""
    _register_prefixes()
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": name})
    ps = ET.SubElement(root, _q("ssv", "Parameters"))
    for pname, value in parameters.items():
        tag, text = _ssv_type(value)
        p = ET.SubElement(ps, _q("ssv", "Parameter"), {"name": pname})
        ET.SubElement(p, _q("ssv", tag), {"value": text})
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def _resource_names(system: System) -> dict[str, str]:
    """component → archive path of its FMU under resources/ (one copy per distinct FMU file)."""
    by_file: dict[Path, str] = {}
    used: set[str] = set()
    out: dict[str, str] = {}
    for c in system.components:
        key = Path(c.fmu).resolve()
        if key not in by_file:
            base = Path(c.fmu).name
            arc = f"resources/{base}" if f"resources/{base}" not in used else f"resources/{c.name}_{base}"
            by_file[key] = arc
            used.add(arc)
        out[c.name] = by_file[key]
    return out


def ssd_xml(system: System, sources: Mapping[str, str], ssv_sources: Mapping[str, str]) -> bytes:
    """``SystemStructure.ssd`` of ``system``: typed connectors for every FMU input/output, connections,
    one parameter binding per component, the default experiment with the OSP fixed-step annotation."""
    _register_prefixes()
    names = [c.name for c in system.components]
    if len(set(names)) != len(names):
        raise SystemSpecError(f"component names must be unique: {names}")
    if not system.step_size > 0:
        raise SystemSpecError(
            f"system step_size = {system.step_size!r}: expected a positive number of seconds"
        )
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": system.name})
    sysel = ET.SubElement(root, _q("ssd", "System"), {"name": system.name})
    elements = ET.SubElement(sysel, _q("ssd", "Elements"))
    for c in system.components:
        comp = ET.SubElement(
            elements,
            _q("ssd", "Component"),
            {"name": c.name, "source": sources[c.name], "type": FMU_TYPE, "implementation": "CoSimulation"},
        )
        cvars = [v for v in model_description(c.fmu).modelVariables if v.causality in ("input", "output")]
        if cvars:
            conns = ET.SubElement(comp, _q("ssd", "Connectors"))
            for v in cvars:
                if v.type not in ("Real", "Integer", "Boolean", "String"):
                    continue  # libcosim cannot type Enumeration connectors
                ce = ET.SubElement(conns, _q("ssd", "Connector"), {"name": v.name, "kind": v.causality})
                ET.SubElement(ce, _q("ssc", v.type))
        if c.name in ssv_sources:
            pbs = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            ET.SubElement(pbs, _q("ssd", "ParameterBinding"), {"source": ssv_sources[c.name]})
        if c.step_multiple != 1:
            if not isinstance(c.step_multiple, int) or c.step_multiple < 1:
                raise SystemSpecError(
                    f"component {c.name}: step_multiple = {c.step_multiple!r}: expected an integer >= 1"
                )
            anns = ET.SubElement(comp, _q("ssd", "Annotations"))
            ann = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
            ET.SubElement(ann, _q("osp", "StepSizeHint"), {"value": repr(system.step_size * c.step_multiple)})
    if system.connections:
        conns = ET.SubElement(sysel, _q("ssd", "Connections"))
        for k in system.connections:
            ce = ET.SubElement(
                conns,
                _q("ssd", "Connection"),
                {
                    "startElement": k.start_component,
                    "startConnector": k.start_connector,
                    "endElement": k.end_component,
                    "endConnector": k.end_connector,
                },
            )
            if k.factor != 1.0 or k.offset != 0.0:
                ET.SubElement(
                    ce,
                    _q("ssc", "LinearTransformation"),
                    {"factor": repr(float(k.factor)), "offset": repr(float(k.offset))},
                )
    attrs = {"startTime": repr(float(system.start_time))}
    if system.stop_time is not None:
        attrs["stopTime"] = repr(float(system.stop_time))
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"), attrs)
    anns = ET.SubElement(de, _q("ssd", "Annotations"))
    ann = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
    alg = ET.SubElement(ann, _q("osp", "Algorithm"))
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(float(system.step_size))})
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def write_ssp(system: System, path: str | Path, parameter_set: str | None = None) -> Path:
    """Write ``system`` as SSP 1.0: a ``.ssp`` zip when ``path`` ends in .ssp, else a directory holding
    ``SystemStructure.ssd``, ``resources/<FMU>`` and ``resources/<component>.ssv``. Returns ``path``.

    Every component's .ssv is one ``ssv:ParameterSet`` named ``parameter_set`` (default: the system's
    name): one system-wide set, which Ecos applies with ``init(parameter_set=NAME)`` and libcosim and
    FMPy apply as bound."""
    path = Path(path)
    set_name = parameter_set or system.name
    sources = _resource_names(system)
    ssv_sources = {c.name: f"resources/{c.name}.ssv" for c in system.components if c.parameters}
    files: dict[str, bytes | Path] = {SSD_NAME: ssd_xml(system, sources, ssv_sources)}
    for c in system.components:
        files[sources[c.name]] = Path(c.fmu)
        if c.name in ssv_sources:
            files[ssv_sources[c.name]] = ssv_xml(set_name, c.parameters)
    if path.suffix.lower() == ".ssp":
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for arc, content in files.items():
                if isinstance(content, Path):
                    z.write(content, arc, compress_type=zipfile.ZIP_STORED)  # FMUs are zips already
                else:
                    z.writestr(arc, content)
        tmp.replace(path)
        return path
    for arc, content in files.items():
        target = path / arc
        target.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, Path):
            if not target.exists() or target.resolve() != content.resolve():
                shutil.copyfile(content, target)
        else:
            target.write_bytes(content)
    return path


# ---- SSP read -------------------------------------------------------------------------------------------


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _parse_value(where: str, el: ET.Element) -> Value:
    kind, text = _local(el.tag), el.get("value")
    if text is None:
        raise SystemSpecError(f"{where}: {kind} without a value attribute")
    try:
        if kind == "Real":
            return float(text)
        if kind in ("Integer", "Enumeration"):
            return int(text)
        if kind == "Boolean":
            if text.strip().lower() not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return text.strip().lower() in ("true", "1")
        if kind == "String":
            return text
    except ValueError:
        raise SystemSpecError(f"{where}: {kind} value {text!r} is not a valid {kind}") from None
    raise SystemSpecError(
        f"{where}: parameter type {kind} is not supported (expected Real, Integer, Boolean, String)"
    )


def _parameter_set(el: ET.Element, where: str) -> dict[str, Value]:
    out: dict[str, Value] = {}
    for p in el.findall(f"{_q('ssv', 'Parameters')}/{_q('ssv', 'Parameter')}"):
        name = p.get("name")
        typed = [
            c for c in p if _local(c.tag) in ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
        ]
        if not name or len(typed) != 1:
            raise SystemSpecError(f"{where}: parameter {name!r} needs a name and exactly one typed value")
        out[name] = _parse_value(f"{where}: {name}", typed[0])
    return out


def _bindings(
    el: ET.Element, base: Path, where: str, parameter_set: str | None = None, seen: set[str] | None = None
) -> dict[str, Value]:
    """The parameter values bound to ``el``: every set, or only those named ``parameter_set`` (names
    of all sets met are added to ``seen``)."""
    values: dict[str, Value] = {}
    for b in el.findall(f"{_q('ssd', 'ParameterBindings')}/{_q('ssd', 'ParameterBinding')}"):
        if b.find(_q("ssd", "ParameterMapping")) is not None:
            raise SystemSpecError(
                f"{where}: ParameterMapping (.ssm) is not supported; expected plain parameter sets"
            )
        if b.get("type", "application/x-ssp-parameter-set") != "application/x-ssp-parameter-set":
            raise SystemSpecError(
                f"{where}: ParameterBinding type {b.get('type')!r}: expected application/x-ssp-parameter-set"
            )
        if b.get("sourceBase", "SSD") != "SSD":
            raise SystemSpecError(
                f"{where}: ParameterBinding sourceBase {b.get('sourceBase')!r}: expected SSD"
            )
        prefix = b.get("prefix", "")
        sets: list[tuple[str | None, dict[str, Value]]] = []
        if b.get("source"):
            ssv = base / urllib.parse.unquote(b.get("source", ""))
            if not ssv.is_file():
                raise SystemSpecError(
                    f"{where}: parameter set {b.get('source')!r} not found (looked for {ssv})"
                )
            try:
                root = ET.parse(ssv).getroot()
            except ET.ParseError as exc:
                raise SystemSpecError(f"{ssv}: not valid XML: {exc}") from None
            if root.tag != _q("ssv", "ParameterSet"):
                raise SystemSpecError(f"{ssv}: root element {_local(root.tag)!r}: expected ssv:ParameterSet")
            sets.append((root.get("name"), _parameter_set(root, str(ssv))))
        for inline in b.findall(f"{_q('ssd', 'ParameterValues')}/{_q('ssv', 'ParameterSet')}"):
            sets.append((inline.get("name"), _parameter_set(inline, where)))
        for name, s in sets:
            if seen is not None and name:
                seen.add(name)
            if parameter_set is None or name == parameter_set:
                values.update({prefix + k: v for k, v in s.items()})
    return values


def _step_from_annotations(el: ET.Element | None) -> float | None:
    """baseStepSize of an OSP FixedStepAlgorithm, or an OMSimulator FixedStepMaster stepSize."""
    if el is None:
        return None
    for ann in el.findall(f"{_q('ssd', 'Annotations')}/{_q('ssc', 'Annotation')}"):
        for node in ann.iter():
            if _local(node.tag) == "FixedStepAlgorithm" and node.get("baseStepSize"):
                return float(node.get("baseStepSize", ""))
            if _local(node.tag) == "FixedStepMaster" and node.get("stepSize"):
                return float(node.get("stepSize", ""))
    return None


def _step_hint(el: ET.Element) -> float | None:
    for ann in el.findall(f"{_q('ssd', 'Annotations')}/{_q('ssc', 'Annotation')}"):
        for node in ann.iter():
            if _local(node.tag) == "StepSizeHint" and node.get("value"):
                return float(node.get("value", ""))
    return None


def _resolve_source(source: str, base: Path, where: str) -> Path:
    parsed = urllib.parse.urlparse(source)
    if parsed.scheme == "file":
        return Path(urllib.parse.unquote(parsed.path))
    if parsed.scheme and len(parsed.scheme) > 1:
        raise SystemSpecError(f"{where}: source {source!r}: expected a relative path or a file: URI")
    return base / urllib.parse.unquote(source)


def _open_ssp(path: Path, extract_dir: Path | None) -> tuple[Path, Path]:
    """(SSD file, directory its relative sources resolve against)."""
    if path.is_dir():
        ssd = path / SSD_NAME
    elif path.suffix.lower() == ".ssd":
        ssd = path
    elif zipfile.is_zipfile(path):
        target = Path(extract_dir) if extract_dir else Path(tempfile.mkdtemp(prefix="fourd-ssp-"))
        with zipfile.ZipFile(path) as z:
            for info in z.infolist():
                if info.filename.startswith(("/", "..")) or ".." in Path(info.filename).parts:
                    raise SystemSpecError(f"{path}: unsafe member path {info.filename!r} in the archive")
            if SSD_NAME not in z.namelist():
                raise SystemSpecError(f"{path}: no {SSD_NAME} at the root of the archive")
            z.extractall(target)
        ssd = target / SSD_NAME
    else:
        raise SystemSpecError(
            f"{path}: expected a .ssp archive, a .ssd file or a directory holding {SSD_NAME}"
        )
    if not ssd.is_file():
        raise SystemSpecError(f"{path}: {ssd} not found")
    return ssd, ssd.parent


def read_ssp(
    path: str | Path,
    step_size: float | None = None,
    extract_dir: str | Path | None = None,
    check: bool = True,
    parameter_set: str | None = None,
) -> System:
    """Read a flat SSP 1.0 system (.ssp zip, .ssd or directory) into a :class:`System`.

    The base step comes from the OSP (or OMSimulator) annotation, else ``step_size``; components'
    StepSizeHint become step multiples. With ``check``, connections are verified against the FMUs.
    Every parameter binding applies, or with ``parameter_set`` only the sets of that name (as Ecos's
    ``init(parameter_set=NAME)``; SystemSpecError listing the names if the SSP has none of it)."""
    ssd, base = _open_ssp(Path(path), Path(extract_dir) if extract_dir else None)
    try:
        root = ET.parse(ssd).getroot()
    except ET.ParseError as exc:
        raise SystemSpecError(f"{ssd}: not valid XML: {exc}") from None
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise SystemSpecError(
            f"{ssd}: root element {root.tag!r}: expected ssd:SystemStructureDescription (SSP 1.0)"
        )
    sysel = root.find(_q("ssd", "System"))
    if sysel is None:
        raise SystemSpecError(f"{ssd}: no ssd:System element")
    de = root.find(_q("ssd", "DefaultExperiment"))
    h = _step_from_annotations(de) or step_size
    if not h or h <= 0:
        raise SystemSpecError(
            f"{ssd}: no base step size (no OSP FixedStepAlgorithm annotation): pass step_size"
        )
    start = float(de.get("startTime", 0.0)) if de is not None else 0.0
    stop = float(de.get("stopTime", "")) if de is not None and de.get("stopTime") else None

    seen: set[str] = set()
    system_values = _bindings(sysel, base, f"{ssd}: system {sysel.get('name')!r}", parameter_set, seen)
    components: list[Component] = []
    elements = sysel.find(_q("ssd", "Elements"))
    for el in list(elements) if elements is not None else []:
        kind = _local(el.tag)
        if kind != "Component":
            raise SystemSpecError(
                f"{ssd}: element {el.get('name')!r} is a {kind}: only a flat system of "
                "FMU components is supported"
            )
        name = el.get("name")
        where = f"{ssd}: component {name!r}"
        if not name:
            raise SystemSpecError(f"{where}: no name attribute")
        if el.get("type", FMU_TYPE) != FMU_TYPE:
            raise SystemSpecError(f"{where}: type {el.get('type')!r}: expected {FMU_TYPE}")
        if el.get("implementation", "any") not in ("any", "CoSimulation"):
            raise SystemSpecError(
                f"{where}: implementation {el.get('implementation')!r}: expected CoSimulation"
            )
        if not el.get("source"):
            raise SystemSpecError(f"{where}: no source attribute")
        fmu = _resolve_source(el.get("source", ""), base, where)
        if not fmu.exists():
            raise SystemSpecError(f"{where}: FMU {el.get('source')!r} not found (looked for {fmu})")
        params = _bindings(el, base, where, parameter_set, seen)
        multiple = 1
        hint = _step_hint(el)
        if hint is not None:
            multiple = max(1, round(hint / h))
            if abs(multiple * h - hint) > 1e-9 * hint:
                raise SystemSpecError(
                    f"{where}: StepSizeHint {hint!r} is not a multiple of the base step {h!r}"
                )
        components.append(Component(name, fmu, params, multiple))
    if parameter_set is not None and parameter_set not in seen:
        raise SystemSpecError(
            f"{ssd}: parameter set {parameter_set!r} not found: expected one of "
            f"{', '.join(sorted(seen)) or '(the SSP binds no named parameter set)'}"
        )
    names = {c.name for c in components}
    for key, value in system_values.items():
        comp, _, var = key.partition(".")
        if comp not in names or not var:
            raise SystemSpecError(f"{ssd}: system parameter {key!r}: expected '<component>.<variable>'")
        next(c for c in components if c.name == comp).parameters.setdefault(var, value)

    connections: list[Connection] = []
    conns = sysel.find(_q("ssd", "Connections"))
    for k in list(conns) if conns is not None else []:
        se, sc_, ee, ec = (k.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector"))
        if not sc_ or not ec:
            raise SystemSpecError(
                f"{ssd}: connection {se}.{sc_} -> {ee}.{ec}: expected startConnector and endConnector"
            )
        if not se or not ee:
            raise SystemSpecError(
                f"{ssd}: connection {sc_!r} -> {ec!r} uses system-level connectors; "
                "expected startElement and endElement"
            )
        for comp in (se, ee):
            if comp not in names:
                raise SystemSpecError(f"{ssd}: connection {se}.{sc_} -> {ee}.{ec}: no component {comp!r}")
        lt = k.find(_q("ssc", "LinearTransformation"))
        if lt is None:
            lt = k.find(_q("ssd", "LinearTransformation"))
        factor = float(lt.get("factor", 1.0)) if lt is not None else 1.0
        offset = float(lt.get("offset", 0.0)) if lt is not None else 0.0
        connections.append(Connection(se, sc_, ee, ec, factor, offset))
    system = System(
        components, connections, float(h), start, stop, root.get("name") or sysel.get("name") or ssd.stem
    )
    if check:
        check_system(system)
    return system


def check_system(system: System) -> CheckedSystem:
    """The one validator: every component, connection and parameter binding of ``system`` checked
    against its FMU, values converted by :func:`coerce_value`. The master runs nothing else."""
    names = [c.name for c in system.components]
    if len(set(names)) != len(names):
        raise SystemSpecError(f"components: instance names must be unique, got {names}")
    h = system.step_size
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not (h > 0 and math.isfinite(h)):
        raise SystemSpecError(f"step_size: expected a positive number of seconds, got {h!r}")
    if (
        isinstance(system.start_time, bool)
        or not isinstance(system.start_time, (int, float))
        or not math.isfinite(system.start_time)
    ):
        raise SystemSpecError(f"start_time: expected a finite time in s, got {system.start_time!r}")
    components: dict[str, CheckedComponent] = {}
    for c in system.components:
        components[c.name] = _check_component(c)
    inputs: dict[tuple[str, str], str] = {}
    connections = []
    for k in system.connections:
        connections.append(_check_connection(k, components, inputs))
    stop = None if system.stop_time is None else float(system.stop_time)
    return CheckedSystem(
        system.name, tuple(components.values()), tuple(connections), float(h), float(system.start_time), stop
    )


def _check_component(c: Component) -> CheckedComponent:
    path = Path(c.fmu)
    if not path.is_file():
        raise SystemSpecError(f"component {c.name!r}: FMU file {str(c.fmu)!r} does not exist")
    try:
        md = model_description(path)
    except SystemSpecError as exc:
        raise SystemSpecError(f"component {c.name!r}: {path} is not a readable FMU ({exc})") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise SystemSpecError(
            f"component {c.name!r}: {path.name} is FMI {md.fmiVersion} "
            f"{'CS' if md.coSimulation else 'without Co-Simulation'}: expected an FMI 2.0 "
            "Co-Simulation FMU"
        )
    m = c.step_multiple
    if isinstance(m, bool) or not isinstance(m, int) or m < 1:
        raise SystemSpecError(f"component {c.name!r}: step_multiple = {m!r}: expected an integer >= 1")
    found = {v.name: v for v in md.modelVariables}
    params = []
    for name, value in c.parameters.items():
        var = found.get(name)
        if var is None:
            raise SystemSpecError(
                f"parameter {c.name}.{name}: component {c.name!r} ({path.name}) has no variable {name!r}"
            )
        if var.causality not in ("parameter", "input") or var.variability == "constant":
            raise SystemSpecError(
                f"parameter {c.name}.{name}: a {var.variability} {var.causality} cannot be "
                "set (expected a parameter or an input)"
            )
        params.append((var, coerce_value(var, value, f"component {c.name}")))
    return CheckedComponent(c.name, path.resolve(), md, m, found, tuple(params))


def _check_connection(
    k: Connection, components: Mapping[str, CheckedComponent], inputs: dict[tuple[str, str], str]
) -> CheckedConnection:
    label = f"connection {k.start_component}.{k.start_connector} -> {k.end_component}.{k.end_connector}"
    ends = []
    for comp, var, role, causality in (
        (k.start_component, k.start_connector, "start", "output"),
        (k.end_component, k.end_connector, "end", "input"),
    ):
        cc = components.get(comp)
        if cc is None:
            raise SystemSpecError(f"{label}: no component named {comp!r} (have {', '.join(components)})")
        v = cc.variables.get(var)
        if v is None:
            raise SystemSpecError(f"{label}: component {comp!r} ({cc.fmu.name}) has no variable {var!r}")
        if v.causality != causality:
            raise SystemSpecError(
                f"{label}: the {role} connector is {_article(v.causality)}, expected {_article(causality)}"
            )
        ends.append(v)
    sv, ev = ends
    if transfer_kind(sv) != transfer_kind(ev) or transfer_kind(sv) not in KINDS:
        raise SystemSpecError(
            f"{label}: {sv.type} output to {ev.type} input; expected Real, Integer or Boolean on both ends"
        )
    factor, offset = k.factor, k.offset
    for what, x in (("factor", factor), ("offset", offset)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise SystemSpecError(f"{label}: LinearTransformation {what} = {x!r}: expected a finite number")
    if (factor, offset) != (1.0, 0.0) and transfer_kind(ev) != "Real":
        raise SystemSpecError(
            f"{label}: a LinearTransformation (factor {factor:g}, offset {offset:g}) needs Real connectors"
        )
    key = (k.end_component, k.end_connector)
    if key in inputs:
        raise SystemSpecError(f"{label}: the input is already connected from {inputs[key]}")
    inputs[key] = f"{k.start_component}.{k.start_connector}"
    return CheckedConnection(k.start_component, sv, k.end_component, ev, float(factor), float(offset))
