"""The flight commands: what a GCS asks (a mission, set current, a mode, a speed, an altitude, a go-to)
turned into the 4-D plan the guidance flies, and the plan and mode in force.

commands.py decodes the messages, manoeuvres.py and plan4d.py build the waypoints, submit.py hands a
plan to the guidance; this module decides which plan a request means, keeps the mission to resume
after a hold, a return or a go-to, and keeps a hold going: an orbit is a finite list of timed knots,
so before the last turns are flown the same circle is submitted again, continued, as a new plan
revision (recorded in the run's PlanHistory like any other). It acts on a :class:`Host` (the bridge)
and does not import it.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable, Protocol

from pymavlink.dialects.v20 import common as mavlink

from . import commands as cmds
from .geo import GeoOrigin, lla_to_ned
from .manoeuvres import (
    KNOTS_PER_TURN,
    TurnLimits,
    change_altitude,
    continue_orbit,
    direct_to,
    ground_speed,
    hold,
    orbit_period,
    remaining,
    resume,
    retime,
    speed_schedule,
    then_orbit,
)
from .missions import FENCE_COMMANDS, MISSION, RALLY_COMMANDS, MissionServer
from .modes import Mode, custom_mode
from .params import ParamServer
from .plan4d import (
    MAX_WAYPOINTS,
    POSITIONAL,
    AircraftState,
    Item,
    Limits,
    MissionRejected,
    PlanPoint,
    is_home_item,
    plan_from_items,
)
from .streams import View
from .submit import Submission

HOLD_TURNS_AHEAD = 2  # a hold is continued when no more than this many turns of it are left to fly


class Host(Protocol):
    """What the flight commands need from the vehicle (the bridge implements it)."""

    running: bool
    origin: GeoOrigin
    limits: Limits
    params: ParamServer
    missions: MissionServer

    def statustext(self, severity: int, text: str) -> None: ...

    def send_stream(self, name: str) -> None: ...

    def submit(self, sub: Submission) -> None: ...

    def watch_arrivals(self, times: tuple[float, ...]) -> None: ...


class Pilot:
    """The plan in force, its mode, and the requests that change them (I/O thread only)."""

    def __init__(self, host: Host) -> None:
        self.host = host
        self.plan: list[PlanPoint] = []  # the plan the guidance flies (seq -1: not a mission item)
        self.mode = Mode.MISSION
        self._mission_ahead: list[PlanPoint] = []  # mission waypoints to resume after a hold, RTL, go-to
        self._skip_home = False
        self._outstanding = 0  # submissions not answered yet

    def set_plan(self, points: list[PlanPoint], mode: Mode) -> None:
        """``points`` are now flown in ``mode`` (the bridge reports their arrivals)."""
        self.plan = points
        self.mode = mode
        self.host.watch_arrivals(tuple(p.time for p in points))

    def show(self, v: View, now: float | None) -> None:
        """Fill ``v`` with the mode, the waypoint flown to and the mission's state at ``now`` (None: no row)."""
        v.custom_mode = custom_mode(self.mode)
        total = v.mission_total
        if not self.plan or now is None:
            v.mission_state = mavlink.MISSION_STATE_NOT_STARTED if total else mavlink.MISSION_STATE_NO_MISSION
            return
        k = self.target_index(now)
        if k < len(self.plan):
            p = self.plan[k]
            v.target = (p.north, p.east, p.altitude)
        if self.mode != Mode.MISSION:  # a paused mission resumes at the item that was next
            v.mission_seq = self._mission_ahead[0].seq if self._mission_ahead else max(0, total - 1)
            v.mission_state = mavlink.MISSION_STATE_PAUSED
        else:
            items = [p.seq for p in self.plan[k:] if p.seq >= 0]
            if items:
                v.mission_seq, v.mission_state = items[0], mavlink.MISSION_STATE_ACTIVE
            else:
                last = [p.seq for p in self.plan if p.seq >= 0]
                v.mission_seq, v.mission_state = (last[-1] if last else 0), mavlink.MISSION_STATE_COMPLETE

    def target_index(self, now: float) -> int:
        """0-based index into the plan of the waypoint being flown to (len(plan) when all are passed)."""
        k = 0
        while k < len(self.plan) and self.plan[k].time <= now:
            k += 1
        return k

    def _submit(self, sub: Submission) -> None:
        """Hand ``sub`` to the host, counting it until it is answered."""
        finish = sub.finish

        def answered(result: int, reason: str, s: Submission) -> None:
            self._outstanding -= 1
            finish(result, reason, s)

        self._outstanding += 1
        self.host.submit(replace(sub, finish=answered))

    def passed(self, k: int, now: float) -> None:
        """Waypoint ``k`` of the plan was reached at ``now``: continue a hold before it runs out."""
        left = len(self.plan) - 1 - k
        if self.mode == Mode.MISSION or self._outstanding or left > HOLD_TURNS_AHEAD * KNOTS_PER_TURN:
            return
        if orbit_period(self.plan) is None:
            return
        plan, mode = list(self.plan), self.mode

        def build(st: AircraftState) -> list[PlanPoint]:
            return continue_orbit(plan, st.time, MAX_WAYPOINTS - 1)

        def answer(result: int, reason: str) -> None:
            if result != mavlink.MAV_MISSION_ACCEPTED:  # tried again at the next knot
                self.host.statustext(mavlink.MAV_SEVERITY_WARNING, f"orbit not continued: {reason}")

        self._fly_plan("orbit continued", mode, build, answer)

    def plan_limits(self) -> Limits:
        """Pre-screen limits: the guidance's own airspeed envelope when read, else the scenario's."""
        lim = self.host.limits
        return replace(
            lim,
            airspeed_min=self.host.params.value("PLAN_TAS_MIN", lim.airspeed_min),
            airspeed_max=self.host.params.value("PLAN_TAS_MAX", lim.airspeed_max),
        )

    def _fly_plan(
        self,
        what: str,
        mode: Mode,
        build: Callable[[AircraftState], list[PlanPoint]],
        on_result: Callable[[int, str], None],
    ) -> None:
        """Submit a manoeuvre; on acceptance it becomes the flown plan in ``mode``."""
        leaving_mission = self.mode == Mode.MISSION and mode != Mode.MISSION

        def finish(result: int, reason: str, sub: Submission) -> None:
            if result == mavlink.MAV_MISSION_ACCEPTED and sub.points is not None:
                if leaving_mission:
                    self._mission_ahead = [p for p in self.plan if p.seq >= 0 and p.time > sub.t_apply]
                self.set_plan(sub.points, mode)
                self.host.statustext(
                    mavlink.MAV_SEVERITY_INFO,
                    f"{mode.value}: {what}, r{sub.revision}, "
                    f"{len(sub.points)} waypoints, last ETA {sub.points[-1].time:.1f} s",
                )
            on_result(result, reason)

        self._submit(Submission(what, build, finish))

    def commit_mission(self, mission_type: int, items: list[Item], partner: tuple[int, int]) -> int | None:
        if mission_type != MISSION:
            allowed = FENCE_COMMANDS if mission_type == mavlink.MAV_MISSION_TYPE_FENCE else RALLY_COMMANDS
            for it in items:
                if it.command not in allowed:
                    self.host.statustext(
                        mavlink.MAV_SEVERITY_WARNING,
                        f"item {it.seq}: command {it.command} is not a "
                        f"{'fence' if mission_type == 1 else 'rally'} item",
                    )
                    return mavlink.MAV_MISSION_UNSUPPORTED
            return mavlink.MAV_MISSION_ACCEPTED
        if not items:
            self.host.statustext(
                mavlink.MAV_SEVERITY_WARNING, "mission not cleared: the guidance always needs a plan"
            )
            return mavlink.MAV_MISSION_DENIED
        if not self.host.running:
            self.host.statustext(mavlink.MAV_SEVERITY_WARNING, "mission refused: no simulation running")
            return mavlink.MAV_MISSION_DENIED
        policy = int(self.host.params.value("MIS_HOME_ITEM", 2))
        skip_home = policy == 1 or (policy == 2 and is_home_item(items[0], self.host.origin))

        def finish(result: int, reason: str, sub: Submission) -> None:
            if result == mavlink.MAV_MISSION_ACCEPTED and sub.points is not None:
                self._skip_home = skip_home
                self.set_plan(sub.points, Mode.MISSION)
                self.host.statustext(
                    mavlink.MAV_SEVERITY_INFO,
                    f"new 4-D plan r{sub.revision}: {len(sub.points)} "
                    f"waypoints, last ETA {sub.points[-1].time:.1f} s",
                )
            else:
                self.host.statustext(mavlink.MAV_SEVERITY_WARNING, f"mission refused: {reason}")
            self.host.missions.finish(result)

        self._submit(
            Submission(f"mission of {len(items)} items", self._mission_builder(items, skip_home, 0), finish)
        )
        return None

    def _mission_builder(
        self, items: list[Item], skip_home: bool, start_seq: int
    ) -> Callable[[AircraftState], list[PlanPoint]]:
        limits = self.plan_limits()
        return lambda state: plan_from_items(items, self.host.origin, state, limits, skip_home, start_seq)

    def set_mission_current(self, seq: int, ack: cmds.Ack | None) -> int | None:
        """Fly to item ``seq`` next: re-plan from it on (ACK/MISSION_CURRENT when the guidance accepts)."""
        items = self.host.missions.stores[MISSION]
        if (
            not 0 <= seq < len(items)
            or items[seq].command not in POSITIONAL
            or (self._skip_home and seq == 0)
        ):
            self.host.statustext(
                mavlink.MAV_SEVERITY_WARNING, f"set current: seq {seq} is not a waypoint of the mission"
            )
            return mavlink.MAV_RESULT_DENIED
        if not self.host.running:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        mission = self._mission_builder(items, self._skip_home, seq)

        def retimed(state: AircraftState) -> list[PlanPoint]:
            """Direct-to the item at the present ground speed, later legs with the mission's durations."""
            whole = plan_from_items(
                items,
                self.host.origin,
                replace(state, time=-1e9),
                replace(self.plan_limits(), airspeed_min=0.0, airspeed_max=math.inf),
                self._skip_home,
                0,
            )
            return resume([p for p in whole if p.seq >= seq], state, self.turn_limits())

        def build(state: AircraftState) -> list[PlanPoint]:
            try:
                return mission(state)  # the mission's own times when they can be flown
            except MissionRejected as exc:  # past or unflyable times: re-timed from here
                if exc.result not in (mavlink.MAV_MISSION_INVALID_PARAM1, mavlink.MAV_MISSION_INVALID):
                    raise
                return retimed(state)

        def finish(result: int, reason: str, sub: Submission, again: bool = True) -> None:
            if result == mavlink.MAV_MISSION_ACCEPTED and sub.points is not None:
                self.set_plan(sub.points, Mode.MISSION)
                self.host.send_stream("MISSION_CURRENT")
            elif again and result not in (mavlink.MAV_MISSION_ERROR, mavlink.MAV_MISSION_DENIED):
                # the guidance cannot fly the mission's own times from here: the same items re-timed
                self.host.statustext(
                    mavlink.MAV_SEVERITY_INFO,
                    f"set current {seq}: the mission's times cannot be flown ({reason}); re-timed from here",
                )
                self._submit(
                    Submission(
                        f"fly to mission item {seq}, re-timed",
                        retimed,
                        lambda r, why, s: finish(r, why, s, again=False),
                    )
                )
                return
            else:
                self.host.statustext(mavlink.MAV_SEVERITY_WARNING, f"set current {seq} refused: {reason}")
            if ack is not None:
                ack(command_result(result))

        self._submit(Submission(f"fly to mission item {seq}", build, finish))
        return None

    def turn_limits(self) -> TurnLimits:
        """The guidance's turn limits as read from it (load factor; bank when the FMU has one)."""
        nz = self.host.params.value("PLAN_NZ_MAX")
        if not nz >= 1.0:
            raise MissionRejected(
                mavlink.MAV_MISSION_ERROR, None, "the guidance's load_factor_max is not known yet"
            )
        return TurnLimits(nz, self.host.params.value("PLAN_BANK_MAX", math.pi / 2))

    def fly(self, request: cmds.Request, ack: cmds.Ack) -> int | None:
        """Carry out a flight command as a new 4-D plan; ``ack`` gets ACCEPTED once the guidance took it."""
        lim = self.plan_limits()
        plan = list(self.plan)
        R = mavlink

        def answer(result: int, reason: str) -> None:
            if result != R.MAV_MISSION_ACCEPTED:
                self.host.statustext(R.MAV_SEVERITY_WARNING, f"{what} refused: {reason}")
            ack(command_result(result))

        if isinstance(request, cmds.ChangeSpeed):
            lo, hi = (
                (lim.airspeed_min, lim.airspeed_max) if request.airspeed else (1.0, lim.airspeed_max + 100.0)
            )
            what = f"change {'air' if request.airspeed else 'ground '}speed to {request.speed:g} m/s"
            if not lo <= request.speed <= hi:
                return _deny(self.host, f"{what}: expected {lo:g}..{hi:g} m/s")

            def build(st: AircraftState) -> list[PlanPoint]:
                return retime(
                    remaining(plan, st.time), st, speed_schedule(request.speed, request.airspeed, st)
                )

            mode = self.mode
        elif isinstance(request, cmds.ChangeAltitude):
            alt = request.altitude + (self.host.origin.alt if request.relative_alt else 0.0)
            what = f"change altitude to {alt:g} m"
            if not lim.altitude_min <= alt <= lim.altitude_max:
                return _deny(self.host, f"{what}: expected {lim.altitude_min:g}..{lim.altitude_max:g} m AMSL")

            def build(st: AircraftState) -> list[PlanPoint]:
                return change_altitude(remaining(plan, st.time), st, alt)

            mode = self.mode
        elif isinstance(request, cmds.GoTo):
            n, e, _ = lla_to_ned(self.host.origin, request.lat, request.lon, 0.0)
            what = f"go to {math.degrees(request.lat):.5f}, {math.degrees(request.lon):.5f}"
            if math.hypot(n, e) > lim.max_range:
                return _deny(
                    self.host,
                    f"{what}: {math.hypot(n, e) / 1e3:.0f} km from home, expected within "
                    f"{lim.max_range / 1e3:.0f} km",
                )
            alt_req = request.altitude + (self.host.origin.alt if request.relative_alt else 0.0)
            if math.isfinite(alt_req) and not lim.altitude_min <= alt_req <= lim.altitude_max:
                return _deny(
                    self.host,
                    f"{what}: altitude {alt_req:g} m, expected {lim.altitude_min:g}.."
                    f"{lim.altitude_max:g} m AMSL",
                )
            if request.speed is not None and not 1.0 < request.speed <= lim.airspeed_max + 100.0:
                return _deny(
                    self.host, f"{what}: ground speed {request.speed:g} m/s, expected 1..{lim.airspeed_max:g}"
                )

            def build(st: AircraftState) -> list[PlanPoint]:
                gs = request.speed if request.speed is not None else max(ground_speed(st), 1.0)
                alt = alt_req if math.isfinite(alt_req) else st.altitude
                arrival = st.time + request.arrival_after if request.arrival_after is not None else None
                leg = direct_to(st, (n, e, alt), lambda _t: gs, self.turn_limits(), arrival)
                return then_orbit(leg, gs, self.turn_limits())

            mode = Mode.GUIDED
        elif isinstance(request, cmds.SetMode):
            mode = request.mode
            what = f"mode {mode.value}"
            if mode == self.mode and request.first_item is None:
                return R.MAV_RESULT_ACCEPTED
            if mode == Mode.MISSION:
                ahead = self._mission_ahead if self.mode != Mode.MISSION else [p for p in plan if p.seq >= 0]
                if request.first_item is not None:
                    return self.set_mission_current(request.first_item, ack)
                if not ahead:
                    return _deny(self.host, "continue: no mission waypoint left to fly")

                def build(st: AircraftState) -> list[PlanPoint]:
                    return resume([p for p in ahead if p.seq >= ahead[0].seq], st, self.turn_limits())

                what = f"continue the mission at item {ahead[0].seq}"
            elif mode == Mode.RTL:

                def build(st: AircraftState) -> list[PlanPoint]:
                    gs = max(ground_speed(st), 1.0)
                    home = (0.0, 0.0, st.altitude)
                    return then_orbit(
                        direct_to(st, home, lambda _t: gs, self.turn_limits()), gs, self.turn_limits()
                    )

                what = "return to launch"
            else:

                def build(st: AircraftState) -> list[PlanPoint]:
                    return hold(st, self.turn_limits())

                what = "hold (orbit)" if mode == Mode.HOLD else "guided: orbit until a go-to"
        else:
            return R.MAV_RESULT_UNSUPPORTED
        self._fly_plan(what, mode, build, answer)
        return None


def command_result(mission_result: int) -> int:
    """MAV_RESULT for a re-plan's MAV_MISSION_RESULT: accepted, failed (no answer, stopped) or denied."""
    if mission_result == mavlink.MAV_MISSION_ACCEPTED:
        return mavlink.MAV_RESULT_ACCEPTED
    return (
        mavlink.MAV_RESULT_FAILED
        if mission_result == mavlink.MAV_MISSION_ERROR
        else mavlink.MAV_RESULT_DENIED
    )


def _deny(vehicle: Host, text: str) -> int:
    vehicle.statustext(mavlink.MAV_SEVERITY_WARNING, f"refused: {text}")
    return mavlink.MAV_RESULT_DENIED
