"""Scenario files (TOML) → a checked, SI-unit :class:`Scenario`; the built-in default scenario.

A scenario is everything a run needs besides the FMUs: the 4-D flight plan, the initial condition,
the aircraft data set, turbulence, controller and gains, step and stop time, raw parameter overrides.
Every problem is reported as one :class:`ScenarioError` naming the file, the field, the value and what
was expected, before anything runs. The file format is documented in ``docs/scenarios.md``.

Units inside a :class:`Scenario` are SI (m, s, rad, m/s). In the file, degrees are accepted only under
keys that say so (``lat_deg``, ``heading_deg``), and altitudes may be flight levels (``"FL200"``).
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from .geodesy import geodetic_to_local

Value = float | int | bool | str

DATA_DIR = Path(__file__).resolve().parent / "data"
AIRCRAFT_DIR = DATA_DIR / "aircraft"
SCENARIO_DIR = DATA_DIR / "scenarios"
DEFAULT_SCENARIO = SCENARIO_DIR / "default.toml"

FT = 0.3048                       # m per international foot (exact)
STOP_MARGIN = 25.0                # s flown after the last arrival when stop_time is not given
MAX_WAYPOINTS = 32                # the guidance FMU's wp_* arrays (fmu_sources/guidance/variables.h)
CONTROLLERS = ("NID", "MPC")
INTENSITIES = ("none", "light", "moderate", "severe")
INSTANCES = ("aircraft", "turbulence", "guidance")
MAX_FLIGHT_PATH_ANGLE = math.radians(20.0)   # |γ0| above this is not a transport-aircraft trim
STEP_RANGE = (1e-4, 0.5)          # s, plausible communication steps for this system

class ScenarioError(ValueError):
    """A bad scenario: one line naming the file, the field, the offending value and what was expected."""

    def __init__(self, file: str | Path, field: str, value: Any, expected: str) -> None:
        self.file, self.field, self.value, self.expected = str(file), field, value, expected
        super().__init__(f"{self.file}: {field} = {_show(value)}: expected {expected}")


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


# ---- dataclasses ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Waypoint:
    """One 4-D point: local NED position (north, east in m; altitude = -down in m) and arrival time (s)."""

    north: float
    east: float
    altitude: float
    time: float


@dataclass(frozen=True)
class InitialCondition:
    """Trim point of the plant at t = 0 (m, m/s, rad): the aircraft FMU's ``*_0`` parameters."""

    north: float
    east: float
    altitude: float
    airspeed: float
    heading: float
    flight_path_angle: float


@dataclass(frozen=True)
class TurbulenceSettings:
    """Dryden turbulence: ``intensity`` in none|light|moderate|severe, generator ``seed``, optional ``spec``."""

    intensity: str = "moderate"
    seed: int = 1
    spec: str | None = None       # "MIL-F-8785C" | "MIL-HDBK-1797"; None = the FMU's default


@dataclass(frozen=True)
class Envelope:
    """Airspeed (m/s, true) and altitude (m) range in which a data set is meant to be flown."""

    airspeed_min: float
    airspeed_max: float
    altitude_min: float
    altitude_max: float


# Used when a data set file has no [envelope] table: a B747-class transport (stall ≈ 80 m/s TAS in
# clean configuration at cruise weight, Mmo 0.92 ≈ 290 m/s TAS at 6000 m, ceiling 45 100 ft).
FALLBACK_ENVELOPE = Envelope(airspeed_min=80.0, airspeed_max=290.0, altitude_min=0.0, altitude_max=13700.0)


@dataclass(frozen=True)
class AircraftData:
    """An aircraft data set file: its FMU parameter values and its envelope."""

    name: str
    path: Path
    parameters: dict[str, Value]
    envelope: Envelope


@dataclass(frozen=True)
class Scenario:
    """A checked scenario, SI throughout. Dict fields are to be treated as read-only.

    ``parameters`` maps an instance name (aircraft | turbulence | guidance) to raw FMU parameter
    overrides, applied last by :func:`fourd_cosim.system.system_from_scenario`.
    """

    name: str
    source: str                                  # file path, or "<default>"
    waypoints: tuple[Waypoint, ...]
    initial: InitialCondition
    aircraft: str                                # data set name (or file) as written in the scenario
    aircraft_file: str                           # resolved data set file
    aircraft_parameters: dict[str, Value]        # the data set's values, FMU parameter names
    envelope: Envelope
    turbulence: TurbulenceSettings = TurbulenceSettings()
    controller: str = "NID"
    gains: dict[str, float] = field(default_factory=dict)
    step_size: float = 0.02
    stop_time: float = 420.0
    origin_lat: float = 0.0                      # rad, geodetic (WGS-84) latitude of the NED origin
    origin_lon: float = 0.0                      # rad
    origin_alt: float = 0.0                      # m, height of the NED origin (0 = mean sea level)
    parameters: dict[str, dict[str, Value]] = field(default_factory=dict)
    description: str = ""


def isa_density(altitude: float) -> float:
    """ICAO standard atmosphere density (kg/m^3), troposphere and lower stratosphere (to 20 km)."""
    g0, r_air = 9.80665, 287.05287
    if altitude <= 11000.0:
        temp = 288.15 - 0.0065 * altitude
        return 1.225 * (temp / 288.15) ** (g0 / (0.0065 * r_air) - 1.0)
    rho11 = 1.225 * (216.65 / 288.15) ** (g0 / (0.0065 * r_air) - 1.0)
    return rho11 * math.exp(-g0 * (altitude - 11000.0) / (r_air * 216.65))


def stall_speed(parameters: Mapping[str, Value], altitude: float) -> float | None:
    """1-g stall true airspeed sqrt(2 m g / (rho S CL_max)), when the data set has mass, wing_area, CL_max."""
    try:
        m, s, cl = (float(parameters[k]) for k in ("mass", "wing_area", "CL_max"))
    except (KeyError, TypeError, ValueError):
        return None
    if m <= 0 or s <= 0 or cl <= 0:
        return None
    return math.sqrt(2.0 * m * 9.80665 / (isa_density(altitude) * s * cl))


# ---- flight levels ----------------------------------------------------------------------------------

_FL = re.compile(r"^FL\s*(\d{1,3})$", re.IGNORECASE)


def flight_level_to_altitude(level: int) -> float:
    """Flight level (hundreds of feet of ISA pressure altitude) → m: FL200 = 20 000 ft = 6096 m.

    With the ISA standard day the model atmosphere uses, pressure altitude is the model's altitude."""
    return level * 100.0 * FT


# ---- the parser -------------------------------------------------------------------------------------

_MISSING = object()


class _Reader:
    """Typed access to one TOML table that reports errors with the file and a dotted field path."""

    def __init__(self, file: str, table: Mapping[str, Any], path: str = "") -> None:
        self.file, self.table, self.path = file, table, path
        self.used: set[str] = set()
        self.known: set[str] = set()      # alternatives worth listing in an unknown-key message

    def mention(self, *keys: str) -> None:
        self.known.update(keys)

    def name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, value: Any, expected: str) -> ScenarioError:
        return ScenarioError(self.file, self.name(key), value, expected)

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        self.used.add(key)
        if key not in self.table:
            if default is _MISSING:
                raise self.error(key, "<missing>", "a value (required field)")
            return default
        return self.table[key]

    def number(self, key: str, default: Any = _MISSING) -> float:
        if default is not _MISSING and key not in self.table:
            self.used.add(key)
            return default
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.error(key, v, "a finite number")
        return float(v)

    def integer(self, key: str, default: Any = _MISSING) -> int:
        if default is not _MISSING and key not in self.table:
            self.used.add(key)
            return default
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(key, v, "an integer")
        return v

    def string(self, key: str, default: Any = _MISSING) -> str:
        if default is not _MISSING and key not in self.table:
            self.used.add(key)
            return default
        v = self.raw(key)
        if not isinstance(v, str) or not v.strip():
            raise self.error(key, v, "a non-empty string")
        return v

    def sub(self, key: str, required: bool = False) -> "_Reader":
        v = self.raw(key, _MISSING if required else {})
        if not isinstance(v, dict):
            raise self.error(key, v, "a table")
        return _Reader(self.file, v, self.name(key))

    def angle(self, key: str, default: Any = _MISSING) -> float:
        """An angle given either as ``key`` (rad) or ``key_deg`` (degrees), not both."""
        deg = f"{key}_deg"
        self.mention(deg)
        if self.has(key) and self.has(deg):
            raise self.error(deg, self.table[deg], f"either {self.name(key)} (rad) or {self.name(deg)}, not both")
        if self.has(deg):
            return math.radians(self.number(deg))
        return self.number(key, default)

    def altitude(self, key: str = "altitude") -> float:
        """Altitude in m, or a flight level string such as "FL200"."""
        v = self.raw(key)
        if isinstance(v, str):
            m = _FL.match(v.strip())
            if not m:
                raise self.error(key, v, 'an altitude in metres or a flight level such as "FL200"')
            return flight_level_to_altitude(int(m.group(1)))
        return self.number(key)

    def check_unknown(self) -> None:
        for key in self.table:
            if key not in self.used:
                allowed = ", ".join(sorted(self.used | self.known)) or "nothing"
                raise self.error(key, self.table[key], f"a known key (one of: {allowed})")


def _position(r: _Reader, origin: tuple[float, float, float] | None) -> tuple[float, float]:
    """(north, east) from ``north``/``east`` (m) or ``lat_deg``/``lon_deg`` with the scenario origin."""
    r.mention("north", "east", "lat_deg", "lon_deg")
    metric = r.has("north") or r.has("east")
    geodetic = r.has("lat_deg") or r.has("lon_deg")
    if metric and geodetic:
        raise r.error("lat_deg", r.table.get("lat_deg"), "either north/east (m) or lat_deg/lon_deg, not both")
    if geodetic:
        lat, lon = r.number("lat_deg"), r.number("lon_deg")
        if origin is None:
            raise r.error("lat_deg", lat, "an [origin] table in the scenario (needed for latitude/longitude)")
        if not -90.0 <= lat <= 90.0:
            raise r.error("lat_deg", lat, "a latitude in [-90, 90] degrees")
        if not -180.0 <= lon <= 360.0:
            raise r.error("lon_deg", lon, "a longitude in [-180, 360] degrees")
        n, e = geodetic_to_local(math.radians(lat), math.radians(lon), origin)
        if math.hypot(n, e) > 1.0e6:
            raise r.error("lat_deg", lat, "a point within 1000 km of the origin (flat-Earth model)")
        return n, e
    return r.number("north"), r.number("east")


def _resolve_aircraft(file: str, name: str, base: Path, aircraft_dir: Path) -> Path:
    if name.endswith(".toml"):
        path = Path(name) if Path(name).is_absolute() else base / name
        if not path.is_file():
            raise ScenarioError(file, "aircraft", name, f"an existing data set file (looked for {path})")
        return path
    if not re.fullmatch(r"[A-Za-z0-9_\-]+", name):
        raise ScenarioError(file, "aircraft", name, "a data set name (letters, digits, _ and -) or a .toml file")
    path = aircraft_dir / f"{name}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in aircraft_dir.glob("*.toml")) if aircraft_dir.is_dir() else []
        raise ScenarioError(file, "aircraft", name, f"a known data set (one of: {', '.join(known) or 'none found'})")
    return path


def load_aircraft(name: str, aircraft_dir: Path | None = None, *, scenario_file: str = "<aircraft>",
                  base: Path | None = None) -> AircraftData:
    """Read a data set: every scalar is an FMU parameter (tables only group them), except the reserved
    ``[envelope]`` (airspeed_min/max m/s, altitude_min/max m) and ``[meta]`` tables."""
    path = _resolve_aircraft(scenario_file, name, base or Path.cwd(), aircraft_dir or AIRCRAFT_DIR)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, "<toml syntax>", str(exc), "a valid TOML data set") from None
    params: dict[str, Value] = {}

    def walk(table: Mapping[str, Any], prefix: str) -> None:
        for key, v in table.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{key}.")
            elif isinstance(v, (bool, int, float, str)):
                if key in params:
                    raise ScenarioError(path, prefix + key, v, "each parameter defined once in the data set")
                params[key] = v
            else:
                raise ScenarioError(path, prefix + key, v, "a number, boolean or string parameter value")

    walk({k: v for k, v in data.items() if k not in ("envelope", "meta")}, "")
    envelope = FALLBACK_ENVELOPE
    if "envelope" in data:
        r = _Reader(str(path), data["envelope"], "envelope") if isinstance(data["envelope"], dict) else None
        if r is None:
            raise ScenarioError(path, "envelope", data["envelope"], "a table")
        envelope = Envelope(r.number("airspeed_min"), r.number("airspeed_max"),
                            r.number("altitude_min"), r.number("altitude_max"))
        r.check_unknown()
        if not (0 < envelope.airspeed_min < envelope.airspeed_max and envelope.altitude_min < envelope.altitude_max):
            raise ScenarioError(path, "envelope", data["envelope"], "0 < airspeed_min < airspeed_max, altitude_min < altitude_max")
    return AircraftData(name=path.stem, path=path, parameters=params, envelope=envelope)


def _parameter_tables(r: _Reader) -> dict[str, dict[str, Value]]:
    out: dict[str, dict[str, Value]] = {}
    for inst, table in r.table.items():
        r.used.add(inst)
        if inst not in INSTANCES:
            raise r.error(inst, table, f"an instance name ({', '.join(INSTANCES)})")
        if not isinstance(table, dict):
            raise r.error(inst, table, "a table of FMU parameter = value")
        for key, v in table.items():
            if isinstance(v, dict) or isinstance(v, list):
                raise ScenarioError(r.file, f"{r.name(inst)}.{key}", v, "a number, boolean or string")
            if isinstance(v, float) and not math.isfinite(v):
                raise ScenarioError(r.file, f"{r.name(inst)}.{key}", v, "a finite number")
        out[inst] = dict(table)
    return out


def parse_scenario(data: Mapping[str, Any], file: str, base: Path, aircraft_dir: Path | None = None) -> Scenario:
    """Check a parsed TOML document and build the :class:`Scenario` (all errors are ScenarioError)."""
    top = _Reader(file, data)
    name = top.string("name", Path(file).stem if file != "<default>" else "default")
    description = top.raw("description", "")
    if not isinstance(description, str):
        raise top.error("description", description, "a string")

    origin: tuple[float, float, float] | None = None
    top.mention("origin")
    if top.has("origin"):
        o = top.sub("origin")
        lat, lon = o.number("lat_deg"), o.number("lon_deg")
        if not -90.0 < lat < 90.0:
            raise o.error("lat_deg", lat, "a latitude in (-90, 90) degrees")
        if not -180.0 <= lon <= 360.0:
            raise o.error("lon_deg", lon, "a longitude in [-180, 360] degrees")
        origin = (math.radians(lat), math.radians(lon), o.number("altitude", 0.0))
        o.check_unknown()

    aircraft_name = top.string("aircraft", "b747_cruise_low")
    data_set = load_aircraft(aircraft_name, aircraft_dir, scenario_file=file, base=base)
    env = data_set.envelope

    ini = top.sub("initial", required=True)
    n0, e0 = _position(ini, origin)
    initial = InitialCondition(north=n0, east=e0, altitude=ini.altitude(), airspeed=ini.number("airspeed"),
                               heading=ini.angle("heading"), flight_path_angle=ini.angle("flight_path_angle", 0.0))
    ini.check_unknown()
    if not env.airspeed_min <= initial.airspeed <= env.airspeed_max:
        raise ini.error("airspeed", initial.airspeed,
                        f"an airspeed within the envelope of data set {data_set.name!r} "
                        f"[{env.airspeed_min:g}, {env.airspeed_max:g}] m/s")
    if not env.altitude_min <= initial.altitude <= env.altitude_max:
        raise ini.error("altitude", initial.altitude,
                        f"an altitude within the envelope of data set {data_set.name!r} "
                        f"[{env.altitude_min:g}, {env.altitude_max:g}] m")
    v_stall = stall_speed(data_set.parameters, initial.altitude)
    if v_stall is not None and initial.airspeed < v_stall:
        raise ini.error("airspeed", initial.airspeed,
                        f"an airspeed above the 1-g stall speed of data set {data_set.name!r} at "
                        f"{initial.altitude:g} m: {v_stall:.1f} m/s (from mass, wing_area, CL_max)")
    if abs(initial.flight_path_angle) > MAX_FLIGHT_PATH_ANGLE:
        raise ini.error("flight_path_angle", initial.flight_path_angle,
                        f"|flight path angle| <= {MAX_FLIGHT_PATH_ANGLE:.4f} rad (20 deg)")

    waypoints = _waypoints(top, origin, data_set)

    turb = top.sub("turbulence")
    intensity = turb.string("intensity", "moderate").lower()
    if intensity not in INTENSITIES:
        raise turb.error("intensity", intensity, f"one of {', '.join(INTENSITIES)}")
    seed = turb.integer("seed", 1)
    if not 0 <= seed <= 2**31 - 1:
        raise turb.error("seed", seed, "an integer in [0, 2147483647]")
    spec = turb.raw("spec", None)
    if spec is not None and spec not in ("MIL-F-8785C", "MIL-HDBK-1797"):
        raise turb.error("spec", spec, "MIL-F-8785C or MIL-HDBK-1797")
    turb.check_unknown()

    controller = top.string("controller", "NID").upper()
    if controller not in CONTROLLERS:
        raise top.error("controller", top.table["controller"], f"one of {', '.join(CONTROLLERS)}")
    g = top.sub("gains")
    gains = {k: g.number(k) for k in list(g.table)}

    sim = top.sub("simulation")
    step = sim.number("step_size", 0.02)
    if not STEP_RANGE[0] <= step <= STEP_RANGE[1]:
        raise sim.error("step_size", step, f"a communication step in [{STEP_RANGE[0]:g}, {STEP_RANGE[1]:g}] s")
    stop = sim.number("stop_time", waypoints[-1].time + STOP_MARGIN)
    if stop < step:
        raise sim.error("stop_time", stop, f"a stop time of at least one step ({step:g} s)")
    sim.check_unknown()

    params = _parameter_tables(top.sub("parameters"))
    top.check_unknown()
    lat0, lon0, alt0 = origin if origin is not None else (0.0, 0.0, 0.0)
    return Scenario(name=name, source=file, description=description, waypoints=waypoints, initial=initial,
                    aircraft=aircraft_name, aircraft_file=str(data_set.path),
                    aircraft_parameters=dict(data_set.parameters), envelope=env,
                    turbulence=TurbulenceSettings(intensity, seed, spec), controller=controller, gains=gains,
                    step_size=step, stop_time=stop, origin_lat=lat0, origin_lon=lon0, origin_alt=alt0,
                    parameters=params)


def _waypoints(top: _Reader, origin: tuple[float, float, float] | None, data_set: AircraftData) -> tuple[Waypoint, ...]:
    raw = top.raw("waypoints")
    if not isinstance(raw, list) or not all(isinstance(w, dict) for w in raw):
        raise top.error("waypoints", raw, "an array of tables ([[waypoints]])")
    if len(raw) < 2:
        raise top.error("waypoints", f"{len(raw)} waypoint(s)", "at least two waypoints")
    if len(raw) > MAX_WAYPOINTS:
        raise top.error("waypoints", f"{len(raw)} waypoints", f"at most {MAX_WAYPOINTS} waypoints")
    env = data_set.envelope
    out: list[Waypoint] = []
    for i, table in enumerate(raw, start=1):
        r = _Reader(top.file, table, f"waypoints[{i}]")
        n, e = _position(r, origin)
        wp = Waypoint(north=n, east=e, altitude=r.altitude(), time=r.number("time"))
        r.check_unknown()
        if not env.altitude_min <= wp.altitude <= env.altitude_max:
            raise r.error("altitude", wp.altitude, f"an altitude within the envelope of data set {data_set.name!r} "
                                                   f"[{env.altitude_min:g}, {env.altitude_max:g}] m")
        if i == 1 and wp.time < 0.0:
            raise r.error("time", wp.time, "a time of arrival >= 0 s (seconds from start)")
        if out:
            prev = out[-1]
            if wp.time <= prev.time:
                raise r.error("time", wp.time, f"a time later than waypoints[{i - 1}].time = {prev.time:g} s")
            dist = math.dist((prev.north, prev.east, prev.altitude), (wp.north, wp.east, wp.altitude))
            speed = dist / (wp.time - prev.time)
            if not env.airspeed_min <= speed <= env.airspeed_max:
                raise r.error("time", wp.time,
                              f"a time of arrival giving a leg speed within the envelope of data set {data_set.name!r} "
                              f"[{env.airspeed_min:g}, {env.airspeed_max:g}] m/s (leg {i - 1}->{i} needs "
                              f"{speed:.1f} m/s over {dist:.0f} m)")
        out.append(wp)
    return tuple(out)


def load_scenario(path: str | Path, aircraft_dir: Path | None = None) -> Scenario:
    """Read and check a scenario TOML file (ScenarioError on any problem; nothing is run)."""
    p = Path(path)
    file = str(path)
    if not p.is_file():
        raise ScenarioError(file, "<file>", file, "an existing scenario file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(file, "<file>", str(exc), "a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(file, "<toml syntax>", str(exc), "valid TOML") from None
    except RecursionError:  # tomllib recurses per nesting level of arrays / inline tables
        raise ScenarioError(file, "<toml syntax>", "arrays or tables nested too deep", "valid TOML") from None
    return parse_scenario(data, file, p.resolve().parent, aircraft_dir)


def default_scenario(aircraft_dir: Path | None = None) -> Scenario:
    """The paper's Fig. 5 test case (data/scenarios/default.toml), read through the same parser."""
    data = tomllib.loads(DEFAULT_SCENARIO.read_text(encoding="utf-8"))
    return parse_scenario(data, "<default>", DEFAULT_SCENARIO.parent, aircraft_dir)


def with_overrides(scenario: Scenario, controller: str | None = None, turbulence: str | None = None,
                   seed: int | None = None, stop_time: float | None = None,
                   step_size: float | None = None) -> Scenario:
    """A copy with command-line overrides applied and checked (errors name the option's field)."""
    file = scenario.source
    changes: dict[str, Any] = {}
    if controller is not None:
        if not isinstance(controller, str) or controller.upper() not in CONTROLLERS:
            raise ScenarioError(file, "controller", controller, f"one of {', '.join(CONTROLLERS)}")
        changes["controller"] = controller.upper()
    turb = scenario.turbulence
    if turbulence is not None:
        if not isinstance(turbulence, str) or turbulence.lower() not in INTENSITIES:
            raise ScenarioError(file, "turbulence.intensity", turbulence, f"one of {', '.join(INTENSITIES)}")
        turb = replace(turb, intensity=turbulence.lower())
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= 2**31 - 1:
            raise ScenarioError(file, "turbulence.seed", seed, "an integer in [0, 2147483647]")
        turb = replace(turb, seed=seed)
    changes["turbulence"] = turb
    step = scenario.step_size if step_size is None else step_size
    if step_size is not None:
        if isinstance(step, bool) or not isinstance(step, (int, float)) or not STEP_RANGE[0] <= step <= STEP_RANGE[1]:
            raise ScenarioError(file, "simulation.step_size", step_size,
                                f"a communication step in [{STEP_RANGE[0]:g}, {STEP_RANGE[1]:g}] s")
        changes["step_size"] = float(step)
    if stop_time is not None:
        if isinstance(stop_time, bool) or not isinstance(stop_time, (int, float)) or not stop_time >= step:
            raise ScenarioError(file, "simulation.stop_time", stop_time, f"a stop time of at least one step ({step:g} s)")
        changes["stop_time"] = float(stop_time)
    return replace(scenario, **changes)
