"""A real ground-station client against the real master and FMUs (default scenario at 15x real time):
MAVSDK's Action and MissionRaw plugins change the 4-D flight as they claim (MAVProxy:
test_mavlink_mavproxy.py).

Every check reads the flight from the simulation (a recorder observer on the master, the run's
PlanHistory) and compares it with an independent expectation: the new leg speeds from the recorded
waypoints, the turn rate of a steady turn from the guidance's load factor, the arrival position at the
planned time. Loopback only; every wait bounded; the flights end at their stop time.
"""

from __future__ import annotations

import math
import time

import pytest

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action, ActionError
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.telemetry import FlightMode, Telemetry

from mavlink_bridge.geo import ned_to_lla
from mavlink_bridge.modes import Mode
from mavlink_bridge.manoeuvres import SPEED_CHANGE_ACCEL
from support.mavlink_rig import (
    RealFlight,
    assert_flies_the_new_times,
    ground_speed,
    latest,
    ramp_times,
    track,
)

G = 9.80665
REALTIME = 15.0
STOP_TIME = 720.0  # s: the last check (RTL's first knot) ends before 680 s


def wait_mode(tel: Telemetry, mode: FlightMode, timeout: float = 5.0) -> bool:
    """Until MAVSDK decodes ``mode`` from the vehicle's HEARTBEAT."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if tel.flight_mode() == mode:
            return True
        time.sleep(0.05)
    return False


@pytest.fixture(scope="module")
def mavsdk_flight():
    flight = RealFlight(realtime=REALTIME, stop_time=STOP_TIME)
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
    Action(system).set_current_speed(230.0)  # DO_CHANGE_SPEED, ground speed
    rec = latest(flight)
    assert rec.source == "mavlink" and rec.revision >= 1
    legs = list(zip(rec.waypoints, rec.waypoints[1:]))
    assert len(legs) == 3  # present position + the three waypoints left
    # every leg re-timed for a ground speed changing from that of the moment to 230 m/s at the documented
    # rate (docs/mavlink.md), then holding 230 m/s: the kinematics integrated independently
    v0 = ground_speed(flight.recorder.at(rec.submitted_at))
    expected = ramp_times(rec.waypoints, v0, 230.0, SPEED_CHANGE_ACCEL)
    assert [w[3] for w in rec.waypoints[1:]] == pytest.approx(expected, abs=0.02)
    assert [w[:3] for w in rec.waypoints[1:]] == [
        (w.north, w.east, w.altitude) for w in flight.sc.waypoints[1:]
    ]
    assert_flies_the_new_times(flight, rec, "ground_speed")
    # the re-plan is an event at its simulation time, the same the guidance FMU gives in its own message
    events = [
        (t, m)
        for t, inst, _, m in flight.recorder.logs
        if inst == "mavlink" and f"revision {rec.revision} " in m and "submitted" in m
    ]
    fmu = [own for _, own in flight.recorder.fmu_message_times(f"plan revision {rec.revision} accepted")]
    assert events and fmu and events[0][0] == pytest.approx(fmu[0], abs=5e-4)
    assert events[0][0] == rec.submitted_at


def test_mavsdk_refused_speed_is_denied_and_the_plan_kept(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    before = latest(flight).revision
    with pytest.raises(ActionError, match="DENIED"):
        Action(system).set_current_speed(900.0)  # beyond the envelope
    assert latest(flight).revision == before


def test_mavsdk_hold_flies_an_orbit_at_half_the_turn_rate_the_guidance_limits_allow(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    tel = Telemetry(system)
    Action(system).hold()  # DO_SET_MODE AUTO/LOITER
    rec = latest(flight)
    assert flight.bridge.mode == Mode.HOLD and wait_mode(tel, FlightMode.HOLD)
    t0 = rec.submitted_at
    flight.wait_until(t0 + 80.0)
    a, b = flight.recorder.at(t0 + 30.0), flight.recorder.at(t0 + 70.0)
    nz, bank = flight.bridge.param_values["PLAN_NZ_MAX"], flight.bridge.param_values["PLAN_BANK_MAX"]
    v = ground_speed(a)
    tan_phi = min(math.tan(math.acos(1.0 / nz)), math.tan(bank))  # n = 1 / cos(phi), bank limit
    omega = 0.5 * G * tan_phi / v  # level turn at half the admissible lateral acceleration
    turned = (track(b) - track(a)) % (2 * math.pi)
    assert turned == pytest.approx(omega * 40.0, rel=0.15)  # to the right, at the holding turn rate


def test_mavsdk_start_mission_continues_the_mission_retimed_from_here(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    tel = Telemetry(system)
    held = latest(flight)  # the hold, and the mission plan flown before it
    mission = flight.history.get(held.revision - 1)
    ahead = [w for w in mission.waypoints[1:] if w[3] > held.submitted_at]
    assert ahead
    MissionRaw(system).start_mission()  # DO_SET_MODE AUTO/MISSION: no MissionRawError
    rec = latest(flight)
    assert flight.bridge.mode == Mode.MISSION and wait_mode(tel, FlightMode.MISSION)
    # back onto the waypoints that were still ahead, the later legs with the durations they had
    assert [w[:3] for w in rec.waypoints[-len(ahead) :]] == [w[:3] for w in ahead]
    for (a, b), (c, d) in zip(
        zip(ahead, ahead[1:]), zip(rec.waypoints[-len(ahead) :], rec.waypoints[1 - len(ahead) :])
    ):
        assert d[3] - c[3] == pytest.approx(b[3] - a[3], abs=1e-9)
    assert rec.waypoints[-len(ahead)][3] > rec.submitted_at  # the first of them: direct-to from here
    MissionRaw(system).pause_mission()  # back to HOLD
    assert flight.bridge.mode == Mode.HOLD and wait_mode(tel, FlightMode.HOLD)
    flight.wait_until(latest(flight).submitted_at + 30.0)  # established in the orbit (reversing the turn at
    MissionRaw(system).start_mission()  # once can need more than the load-factor limit)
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
    Action(system).goto_location(math.degrees(lat), math.degrees(lon), alt, float("nan"))  # DO_REPOSITION
    rec = latest(flight)
    assert flight.bridge.mode == Mode.GUIDED and wait_mode(tel, FlightMode.OFFBOARD)
    target = next(w for w in rec.waypoints if math.hypot(w[0] - n, w[1] - e) < 0.5)
    assert target[2] == alt
    flight.wait_until(target[3] + 1.0, timeout=90.0)
    at = flight.recorder.at(target[3])
    miss = math.dist((at["aircraft.north"], at["aircraft.east"], at["aircraft.altitude"]), (n, e, alt))
    assert miss < 1.0 * v  # within one second of flight of the point


def test_mavsdk_uploaded_4d_mission_is_flown_by_the_real_guidance_on_time(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    row = flight.recorder.at(flight.now())
    psi, v = track(row), ground_speed(row)
    items, targets = [], []
    for seq, (turn, rta) in enumerate(((0.05, 100.0), (0.1, 170.0))):  # ahead, at about the present speed
        dist = v * rta
        n = row["aircraft.north"] + dist * math.cos(psi + turn)
        e = row["aircraft.east"] + dist * math.sin(psi + turn)
        lat, lon, _ = ned_to_lla(flight.bridge.origin, n, e, 0.0)
        targets.append((n, e, 5300.0))
        items.append(
            MissionItem(
                seq=seq,
                frame=5,
                command=31000,
                current=int(seq == 0),
                autocontinue=1,
                param1=rta,
                param2=1.0,
                param3=0.0,
                param4=0.0,
                x=int(round(math.degrees(lat) * 1e7)),
                y=int(round(math.degrees(lon) * 1e7)),
                z=5300.0,
                mission_type=0,
            )
        )
    MissionRaw(system).upload_mission(items)  # MISSION_ACK after the guidance's verdict
    rec = latest(flight)
    assert flight.bridge.mode == Mode.MISSION and len(rec.waypoints) == 3
    for (n, e, alt), w, it in zip(targets, rec.waypoints[1:], items):
        assert w[:3] == pytest.approx((n, e, alt), abs=0.02)  # degE7: 1 cm
        assert w[3] == pytest.approx(rec.submitted_at + it.param1)  # time base 1: after acceptance
    t_last = rec.waypoints[-1][3]
    flight.wait_until(t_last + 1.0, timeout=90.0)
    for w in rec.waypoints[1:]:
        at = flight.recorder.at(w[3])
        assert at["guidance.plan_revision_active"] == rec.revision
        miss = math.dist((at["aircraft.north"], at["aircraft.east"], at["aircraft.altitude"]), w[:3])
        assert miss < ground_speed(at) * 1.0  # within one second of flight, at the time


def test_mavsdk_return_to_launch_turns_for_home_and_flies_that_plan(mavsdk_flight) -> None:
    flight, system = mavsdk_flight
    tel = Telemetry(system)
    Action(system).return_to_launch()  # DO_SET_MODE AUTO/RTL
    rec = latest(flight)
    assert flight.bridge.mode == Mode.RTL and wait_mode(tel, FlightMode.RETURN_TO_LAUNCH)
    home = next(i for i, w in enumerate(rec.waypoints) if math.hypot(w[0], w[1]) < 0.5)
    # the leg into home is straight from the end of the turn: the track at that knot points home
    if home >= 2:
        (n0, e0, _, _), (n1, e1, _, _) = rec.waypoints[home - 2], rec.waypoints[home - 1]
        turn_end_track = math.atan2(e1 - e0, n1 - n0)
        bearing = math.atan2(-e1, -n1)
        assert abs((bearing - turn_end_track + math.pi) % (2 * math.pi) - math.pi) < math.radians(40)
    # the guidance flies it: at the first knot's time the aircraft is there, within one second of flight
    n, e, alt, t = rec.waypoints[1]
    flight.wait_until(t + 1.0, timeout=90.0)
    at = flight.recorder.at(t)
    assert at["guidance.plan_revision_active"] == rec.revision
    assert math.dist(
        (at["aircraft.north"], at["aircraft.east"], at["aircraft.altitude"]), (n, e, alt)
    ) < ground_speed(at)
