"""Real ground-station clients against the real master and FMUs (default scenario at 15x real time):
MAVSDK's Action and MissionRaw plugins and MAVProxy's commands change the 4-D flight as they claim.

Every check reads the flight from the simulation (a recorder observer on the master, the run's
PlanHistory) and compares it with an independent expectation: the new leg speeds from the recorded
waypoints, the turn rate of a steady turn from the guidance's load factor, the arrival position at the
planned time. Loopback only; every wait bounded; the flights end at their stop time.
"""

from __future__ import annotations

import math
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action, ActionError  # noqa: E402
from mavsdk.plugins.mission_raw import MissionRaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

from mavlink_bridge.geo import ned_to_lla  # noqa: E402
from mavlink_bridge.modes import Mode  # noqa: E402
from mavlink_rig import RealFlight  # noqa: E402

G = 9.80665
REALTIME = 15.0


def latest(flight: RealFlight):
    """The newest plan the bridge submitted (PlanHistory record)."""
    rev = 1
    while flight.history.get(rev + 1) is not None:
        rev += 1
    return flight.history.get(rev)


def ground_speed(row: dict) -> float:
    return math.hypot(row["aircraft.v_north"], row["aircraft.v_east"])


def track(row: dict) -> float:
    return math.atan2(row["aircraft.v_east"], row["aircraft.v_north"])


def wait_mode(tel: Telemetry, mode: FlightMode, timeout: float = 5.0) -> bool:
    """Until MAVSDK decodes ``mode`` from the vehicle's HEARTBEAT."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if tel.flight_mode() == mode:
            return True
        time.sleep(0.05)
    return False


def assert_flies_the_new_times(flight: RealFlight, rec, speed: str) -> None:
    """At the new time of the next waypoint the aircraft is there (within one second of flight), and once
    the speed change is done (at 0.5 m/s^2) the mean ``speed`` is the commanded 230 m/s (was 200;
    turbulence: +-3 m/s)."""
    n1, e1, a1, t1 = rec.waypoints[1]
    flight.wait_until(t1 + 1.0, timeout=90.0)
    at = flight.recorder.at(t1)
    assert at["guidance.plan_revision_active"] == rec.revision
    miss = math.dist((at["aircraft.north"], at["aircraft.east"], at["aircraft.altitude"]), (n1, e1, a1))
    assert miss < 230.0 * 1.0
    ramp_end = rec.submitted_at + abs(230.0 - ground_speed(flight.recorder.at(rec.submitted_at))) / 0.5
    assert ramp_end + 10.0 < t1
    assert flight.recorder.mean(speed, ramp_end + 5.0, t1) == pytest.approx(230.0, abs=3.0)


@pytest.fixture(scope="module")
def mavsdk_flight():
    flight = RealFlight(realtime=REALTIME, stop_time=900.0)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpout://127.0.0.1:{flight.port}")
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no autopilot"
        yield flight, system
    finally:
        sdk.destroy()
        result = flight.close()
        assert result is not None and result.status == "finished", result


def test_mavsdk_set_current_speed_retimes_the_plan_and_the_aircraft_flies_it(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    flight.wait_until(20.0)
    Action(system).set_current_speed(230.0)                 # DO_CHANGE_SPEED, ground speed
    rec = latest(flight)
    assert rec.source == "mavlink" and rec.revision >= 1
    legs = list(zip(rec.waypoints, rec.waypoints[1:]))
    assert len(legs) == 3                                    # present position + the three waypoints left
    # first leg: from the ground speed of the moment to 230 m/s at 0.5 m/s^2 (docs/mavlink.md), then 230 m/s
    v0 = ground_speed(flight.recorder.at(rec.submitted_at))
    (n0, e0, _, t0), (n1, e1, _, t1) = legs[0]
    ramp_time = (230.0 - v0) / 0.5
    ramp_length = (v0 + 230.0) / 2 * ramp_time
    assert t1 - t0 == pytest.approx(ramp_time + (math.hypot(n1 - n0, e1 - e0) - ramp_length) / 230.0, rel=1e-9)
    for (n0, e0, _, t0), (n1, e1, _, t1) in legs[1:]:       # every later leg at 230 m/s over the ground
        assert math.hypot(n1 - n0, e1 - e0) / (t1 - t0) == pytest.approx(230.0, rel=1e-9)
    assert [w[:3] for w in rec.waypoints[1:]] == [(w.north, w.east, w.altitude) for w in flight.sc.waypoints[1:]]
    assert_flies_the_new_times(flight, rec, "ground_speed")
    # the re-plan is an event at its simulation time, the same the guidance FMU gives in its own message
    events = [(t, m) for t, inst, _, m in flight.recorder.logs if inst == "mavlink" and f"revision {rec.revision} "
              in m and "submitted" in m]
    fmu = [own for _, own in flight.recorder.fmu_message_times(f"plan revision {rec.revision} accepted")]
    assert events and fmu and events[0][0] == pytest.approx(fmu[0], abs=5e-4)
    assert events[0][0] == rec.submitted_at


def test_mavsdk_refused_speed_is_denied_and_the_plan_kept(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    before = latest(flight).revision
    with pytest.raises(ActionError, match="DENIED"):
        Action(system).set_current_speed(900.0)             # beyond the envelope
    assert latest(flight).revision == before


def test_mavsdk_hold_flies_an_orbit_at_the_turn_rate_of_the_load_factor_limit(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    tel = Telemetry(system)
    Action(system).hold()                                   # DO_SET_MODE AUTO/LOITER
    rec = latest(flight)
    assert flight.bridge.mode == Mode.HOLD and wait_mode(tel, FlightMode.HOLD)
    t0 = rec.submitted_at
    flight.wait_until(t0 + 80.0)
    a, b = flight.recorder.at(t0 + 30.0), flight.recorder.at(t0 + 70.0)
    nz = flight.bridge.param_values["PLAN_NZ_MAX"]
    v = ground_speed(a)
    omega = 0.5 * G * math.sqrt(nz * nz - 1.0) / v          # level turn at half the admissible lateral load
    turned = (track(b) - track(a)) % (2 * math.pi)
    assert turned == pytest.approx(omega * 40.0, rel=0.15)  # to the right, at the holding turn rate


def test_mavsdk_start_mission_continues_the_mission_retimed_from_here(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    tel = Telemetry(system)
    MissionRaw(system).start_mission()                      # DO_SET_MODE AUTO/MISSION: no MissionRawError
    rec = latest(flight)
    assert flight.bridge.mode == Mode.MISSION and wait_mode(tel, FlightMode.MISSION)
    last, prev = flight.sc.waypoints[-1], flight.sc.waypoints[-2]
    assert [w[:3] for w in rec.waypoints[-2:]] == [(p.north, p.east, p.altitude) for p in (prev, last)]
    # the mission's later legs keep the durations they had (flown at the 230 m/s set before the hold)
    leg = math.hypot(last.north - prev.north, last.east - prev.east)
    assert rec.waypoints[-1][3] - rec.waypoints[-2][3] == pytest.approx(leg / 230.0, rel=1e-9)
    MissionRaw(system).pause_mission()                      # back to HOLD
    assert flight.bridge.mode == Mode.HOLD and wait_mode(tel, FlightMode.HOLD)
    MissionRaw(system).start_mission()
    assert flight.bridge.mode == Mode.MISSION


def test_mavsdk_goto_location_flies_to_the_point_and_arrives_at_the_planned_time(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    tel = Telemetry(system)
    row = flight.recorder.at(flight.now())
    v, psi = ground_speed(row), track(row)
    n = row["aircraft.north"] + 30000 * math.cos(psi + 0.3)
    e = row["aircraft.east"] + 30000 * math.sin(psi + 0.3)
    alt = 5400.0
    lat, lon, _ = ned_to_lla(flight.bridge.origin, n, e, alt)
    Action(system).goto_location(math.degrees(lat), math.degrees(lon), alt, float("nan"))   # DO_REPOSITION
    rec = latest(flight)
    assert flight.bridge.mode == Mode.GUIDED and wait_mode(tel, FlightMode.OFFBOARD)
    target = next(w for w in rec.waypoints if math.hypot(w[0] - n, w[1] - e) < 0.5)
    assert target[2] == alt
    flight.wait_until(target[3] + 1.0, timeout=90.0)
    at = flight.recorder.at(target[3])
    miss = math.dist((at["aircraft.north"], at["aircraft.east"], at["aircraft.altitude"]), (n, e, alt))
    assert miss < 1.0 * v                                   # within one second of flight of the point


def test_mavsdk_return_to_launch_flies_home(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    tel = Telemetry(system)
    Action(system).return_to_launch()                       # DO_SET_MODE AUTO/RTL
    rec = latest(flight)
    assert flight.bridge.mode == Mode.RTL and wait_mode(tel, FlightMode.RETURN_TO_LAUNCH)
    home = next(i for i, w in enumerate(rec.waypoints) if math.hypot(w[0], w[1]) < 0.5)
    t_home = rec.waypoints[home][3]
    t_straight = rec.waypoints[home - 1][3] if home > 1 else rec.submitted_at   # the turn ends here
    t1 = min(t_straight + 20.0, t_home - 40.0)
    flight.wait_until(t1 + 20.0, timeout=90.0)
    a, b = flight.recorder.at(t1), flight.recorder.at(t1 + 20.0)
    closing = (math.hypot(a["aircraft.north"], a["aircraft.east"]) - math.hypot(b["aircraft.north"],
                                                                               b["aircraft.east"])) / 20.0
    assert closing == pytest.approx(ground_speed(a), rel=0.05)   # straight at home


# ---- MAVProxy, headless through its stdin --------------------------------------------------------------


class MavProxy:
    """mavproxy.py on a pipe: lines out through a reader thread, commands in through stdin."""

    def __init__(self, port: int, home: Path) -> None:
        exe = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
        env = dict(os.environ, HOME=str(home), MAVLINK20="1")
        self.proc = subprocess.Popen(
            [sys.executable, exe, f"--master=udpout:127.0.0.1:{port}", "--no-state", "--streamrate=-1",
             "--default-modules=link,wp,param,cmdlong,mode,misc", "--source-system=250", "--nowait"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=home)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip())

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, text: str, timeout: float = 10.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"MAVProxy never printed {text!r}; last lines: {self.seen[-15:]}")

    def close(self) -> None:
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=10)
        except Exception:
            self.proc.kill()
            self.proc.wait(timeout=10)


@pytest.fixture(scope="module")
def mavproxy_flight(tmp_path_factory):
    pytest.importorskip("MAVProxy")
    flight = RealFlight(realtime=REALTIME, stop_time=600.0)
    mp = MavProxy(flight.port, tmp_path_factory.mktemp("mavproxy"))
    try:
        mp.expect("Detected vehicle 1:1", timeout=20.0)
        yield flight, mp
    finally:
        mp.close()
        result = flight.close()
        assert result is not None and result.status == "finished", result


def test_mavproxy_setspeed_retimes_the_plan_at_that_airspeed_and_the_aircraft_flies_it(mavproxy_flight) -> None:
    flight, mp = mavproxy_flight
    flight.wait_until(20.0)
    mp.send("setspeed 230")                                   # DO_CHANGE_SPEED, airspeed (param1 = 0)
    mp.expect("DO_CHANGE_SPEED: ACCEPTED")
    rec = latest(flight)
    # the default scenario has no steady wind: 230 m/s true airspeed is 230 m/s over the ground on every leg
    # (the wind triangle of a true-airspeed change is tested in test_mavlink_units.py)
    assert_flies_the_new_times(flight, rec, "ground_speed")


def test_mavproxy_wp_set_makes_that_item_the_next_waypoint(mavproxy_flight) -> None:
    flight, mp = mavproxy_flight
    mp.send("wp set 3")                                       # skip item 2
    deadline = time.monotonic() + 10.0
    while flight.bridge.plan[0].seq != 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    rec = latest(flight)
    last = flight.sc.waypoints[3]
    assert len(rec.waypoints) == 2                            # present position, then item 3 (degE7: 1 cm)
    assert rec.waypoints[1][:3] == pytest.approx((last.north, last.east, last.altitude), abs=0.02)
    assert flight.bridge.plan[0].seq == 3


def test_mavproxy_changealt_and_guided_change_the_plan(mavproxy_flight) -> None:
    flight, mp = mavproxy_flight
    before = latest(flight).revision
    # DO_CHANGE_ALTITUDE, 6200 m above home; MAVProxy also sends ArduPilot's guided altitude item (current 3)
    # until it has seen the command accepted: two re-plans to the same altitude
    mp.send("changealt 6200")
    deadline = time.monotonic() + 10.0
    while latest(flight).revision < before + 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    rec = latest(flight)
    assert rec.revision == before + 2
    assert all(w[2] == flight.sc.origin_alt + 6200.0 for w in rec.waypoints[1:])
    assert [w[3] for w in rec.waypoints[2:]] == [p.time for p in flight.bridge.plan[1:]]   # times kept
    row = flight.recorder.at(flight.now())
    n = row["aircraft.north"] + 30000 * math.cos(track(row) - 0.2)
    e = row["aircraft.east"] + 30000 * math.sin(track(row) - 0.2)
    lat, lon, _ = ned_to_lla(flight.bridge.origin, n, e, 0.0)
    mp.send(f"guided {math.degrees(lat):.7f} {math.degrees(lon):.7f} 5500")   # ArduPilot guided item
    deadline = time.monotonic() + 10.0
    while flight.bridge.mode != Mode.GUIDED and time.monotonic() < deadline:
        time.sleep(0.05)
    rec = latest(flight)
    assert flight.bridge.mode == Mode.GUIDED
    target = [w for w in rec.waypoints if math.hypot(w[0] - n, w[1] - e) < 2.0]
    assert target and target[0][2] == pytest.approx(flight.sc.origin_alt + 5500.0)     # MAVProxy: above home


def test_mavproxy_mode_switches_hold_mission_and_rtl(mavproxy_flight) -> None:
    flight, mp = mavproxy_flight
    for name, mode in (("LOITER", Mode.HOLD), ("AUTO", Mode.MISSION), ("RTL", Mode.RTL)):
        mp.send(f"mode {name}")                               # DO_SET_MODE with the ArduPlane number
        mp.expect("DO_SET_MODE: ACCEPTED")
        assert flight.bridge.mode == mode, name
    rec = latest(flight)
    assert any(math.hypot(w[0], w[1]) < 0.5 for w in rec.waypoints)   # RTL: a plan through home
