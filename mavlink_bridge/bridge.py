"""The MAVLink vehicle: an observer of the co-simulation and a source of commands for it.

Threads: the master's thread calls ``start/step/stop/log`` (``step`` only copies the row into a
lock-protected buffer and, rarely, posts an event); one background I/O thread owns the socket,
answers every protocol, paces the streams in wall-clock time and hands changes to the master as
callables on its CommandQueue. A command's outcome comes back through ``_events``; a command the
master has not picked up within ``command_timeout`` is withdrawn (it will not run later) and answered
as failed, so the GCS always gets its answer and the simulation never waits on the network.
"""

from __future__ import annotations

import collections
import logging
import math
import queue
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from . import commands as cmds
from .geo import GeoOrigin
from .link import Link, Received
from .missions import FENCE_COMMANDS, MISSION, RALLY_COMMANDS, MissionServer
from .params import CONTROLLERS, ParamSpec, check_value, default_table, from_fmu, param_id_text, to_fmu
from .plan4d import (AircraftState, Item, Limits, MissionRejected, PlanPoint, guidance_verdict, is_home_item,
                     items_from_plan, plan_from_items)
from .streams import DEFAULT_RATES, Schedule, Snapshot, View, build

log = logging.getLogger("mavlink_bridge")

WRITE_MESSAGES = {"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
                  "MISSION_WRITE_PARTIAL_LIST", "PARAM_SET", "PARAM_EXT_SET", "SET_MODE",
                  "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET"}
PLAN_COLUMNS = ("guidance.plan_status", "guidance.plan_revision_active", "guidance.plan_rejected_leg")


@dataclass
class BridgeOptions:
    """Bridge settings; every field has a working default (docs/mavlink.md)."""

    system_id: int = 1
    component_id: int = 1
    signing_key: bytes | None = None
    allow_remote: bool = False
    rates: dict[str, float] = field(default_factory=dict)      # stream name -> Hz overrides
    peer_timeout: float = 10.0        # s without traffic before a udpin peer is dropped
    command_timeout: float = 2.0      # s of wall time for the master to take a queued command
    verdict_timeout: float = 3.0      # s of wall time for the guidance to answer a new plan
    item_timeout: float = 0.5         # s before a mission item is requested again
    item_retries: int = 5
    home_item: int = 2                # seq 0 of an upload is home: 0 never, 1 always, 2 if within 50 m of home
    epoch_unix: float | None = None   # Unix time of simulation time 0 (SYSTEM_TIME); None = wall time at start
    close_on_stop: bool = True
    params_per_tick: int = 4          # PARAM_VALUEs per I/O tick while listing (paced, ~400/s)


class Pending:
    """A callable handed to the master. Exactly one of run (master thread) or cancel (I/O thread) wins."""

    def __init__(self, kind: str, fn: Callable[[Any], Any], on_done: Callable[["Pending"], None],
                 timeout: float, context: Any = None) -> None:
        self.kind, self.fn, self.on_done, self.context = kind, fn, on_done, context
        self.deadline = time.monotonic() + timeout
        self.state = "queued"
        self.result: Any = None
        self.error: str | None = None
        self._lock = threading.Lock()

    def take(self) -> bool:
        with self._lock:
            if self.state != "queued":
                return False
            self.state = "running"
            return True

    def cancel(self) -> bool:
        with self._lock:
            if self.state != "queued":
                return False
            self.state = "cancelled"
            return True


class MavlinkBridge:
    """Observer + command source that shows the simulated aircraft to ground stations."""

    decimation = 1

    def __init__(self, link: Link, commands: Any, options: BridgeOptions | None = None) -> None:
        self.link = link
        self.commands = commands
        self.options = options or BridgeOptions()
        self.schedule = Schedule()
        for name, hz in self.options.rates.items():
            self.schedule.set_rate(name, hz)
        self.params: tuple[ParamSpec, ...] = default_table()
        self.param_values: dict[str, float] = {p.param_id: math.nan for p in self.params}
        self._param_index = {p.param_id: i for i, p in enumerate(self.params)}
        self.limits = Limits()
        self.param_values["MIS_HOME_ITEM"] = float(self.options.home_item)
        for name in DEFAULT_RATES:
            self._sync_rate_param(name)
        self.missions = MissionServer(link.mav, self.send, self._commit_mission, self.options.item_timeout,
                                      self.options.item_retries)
        self.stats: collections.Counter[str] = collections.Counter()
        # shared with the master thread
        self._lock = threading.Lock()
        self._row: np.ndarray | None = None
        self._row_time = math.nan
        self._events: queue.SimpleQueue = queue.SimpleQueue()
        self._watch: tuple | None = None              # (pending, t_apply, revision), master thread only
        self._arrivals: tuple[int, tuple[float, ...]] | None = None   # (plan id, times), set by I/O thread
        self._arrival_state = (-1, 0)                  # (plan id, next index), master thread only
        # I/O-thread state
        self.running = False
        self.finished = False
        self.run_info: Any = None
        self.index: dict[str, int] = {}
        self.origin = GeoOrigin(0.0, 0.0, 0.0)
        self.start_time = 0.0
        self.epoch_unix = 0.0
        self.plan: list[PlanPoint] = []
        self._plan_id = 0
        self._skip_home = False
        self._pending: list[Pending] = []
        self._param_queue: collections.deque[int] = collections.deque()
        self._statustext_id = 0
        self._last_snapshot: Snapshot | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavlink-bridge", daemon=True)
        self._thread.start()

    # ---- observer interface (master thread) --------------------------------------------------------
    def start(self, run: Any) -> None:
        """Learn the columns (here, so the very first step is understood) and hand the run to the I/O thread."""
        self.index = {c: i for i, c in enumerate(run.columns)}
        self._events.put(("start", run))

    def step(self, time_s: float, values: np.ndarray) -> None:
        """Copy the row (never blocks on I/O); note plan verdicts and waypoint arrivals."""
        with self._lock:
            if self._row is None or self._row.shape != np.shape(values):
                self._row = np.array(values, dtype=float)
            else:
                np.copyto(self._row, values)
            self._row_time = time_s
        watch = self._watch
        if watch is not None and time_s > watch[1]:
            self._watch = None
            self._events.put(("verdict", watch[0], watch[2], self._pick(values, PLAN_COLUMNS), time_s))
        arrivals = self._arrivals
        if arrivals is not None:
            pid, times = arrivals
            aid, k = self._arrival_state
            if aid != pid:
                k = 0
                while k < len(times) and times[k] < time_s - 1e-9:
                    k += 1
            while k < len(times) and time_s >= times[k] - 1e-9:
                self._events.put(("arrival", pid, k, time_s, self._pick(values, (
                    "aircraft.north", "aircraft.east", "aircraft.altitude", "guidance.eta_error"))))
                k += 1
            self._arrival_state = (pid, k)

    def _pick(self, values: np.ndarray, names: tuple[str, ...]) -> tuple[float, ...]:
        idx = self.index
        return tuple(float(values[idx[n]]) if n in idx else math.nan for n in names)

    def stop(self, reason: str) -> None:
        """End of the run: tell the GCS, then close (unless close_on_stop is False)."""
        self._events.put(("stop", reason))
        if self.options.close_on_stop:
            deadline = time.monotonic() + 2.0
            while self._thread.is_alive() and not self.finished and time.monotonic() < deadline:
                time.sleep(0.01)
            self.close()

    def log(self, time_s: float, instance: str, level: str, message: str) -> None:
        """FMU warnings and errors become STATUSTEXT."""
        if level in ("warning", "error"):
            self._events.put(("log", instance, level, message))

    def close(self) -> None:
        """Stop the I/O thread and close the socket (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self.link.close()

    # ---- I/O thread --------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._tick()
            except Exception:           # never let one bad message or bug end the vehicle
                self.stats["internal_errors"] += 1
                log.exception("mavlink bridge: error in the I/O loop (continuing)")
                time.sleep(0.01)

    def _tick(self) -> None:
        wait = min(0.01, self.schedule.seconds_to_next())
        for rx in self.link.recv(wait if not self._param_queue else 0.0):
            try:
                self._dispatch(rx)
            except Exception:
                self.stats["handler_errors"] += 1
                log.exception("mavlink bridge: error handling %s (ignored)", rx.msg.get_type())
        self._drain_events()
        self._expire_pending()
        self.missions.tick()
        self._send_params()
        self._send_streams()

    def send(self, msg: object) -> None:
        self.link.send(msg)

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT, split into 50-character chunks (MAVLink 2 id/chunk_seq) when longer."""
        data = text.encode("ascii", "replace")
        if len(data) <= 50:
            self.send(self.link.mav.statustext_encode(severity, data))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        for seq, chunk in enumerate(chunks):
            self.send(self.link.mav.statustext_encode(severity, chunk, self._statustext_id, seq))
        if len(chunks[-1]) == 50:
            self.send(self.link.mav.statustext_encode(severity, b"", self._statustext_id, len(chunks)))

    # ---- state -------------------------------------------------------------------------------------
    def snapshot(self) -> Snapshot | None:
        with self._lock:
            if self._row is None:
                return None
            row, t = self._row.copy(), self._row_time
        self._last_snapshot = Snapshot(t, row, self.index)
        return self._last_snapshot

    def view(self) -> View:
        snap = self.snapshot() if self.running or self.finished else None
        v = View(snap, self.origin, self.start_time, self.epoch_unix, self.running and not self.finished)
        total = len(self.missions.stores[MISSION])
        v.mission_total = total
        if not self.plan or snap is None:
            v.mission_state = mavlink.MISSION_STATE_NOT_STARTED if total else mavlink.MISSION_STATE_NO_MISSION
            return v
        k = self._target_index(snap)
        if k >= len(self.plan):
            v.mission_seq, v.mission_state = self.plan[-1].seq, mavlink.MISSION_STATE_COMPLETE
        else:
            p = self.plan[k]
            v.mission_seq, v.mission_state = p.seq, mavlink.MISSION_STATE_ACTIVE
            v.target = (p.north, p.east, p.altitude)
        return v

    def _target_index(self, snap: Snapshot) -> int:
        """0-based index into self.plan of the waypoint being flown to (len(plan) when all are passed)."""
        k = 0
        while k < len(self.plan) and self.plan[k].time <= snap.time:
            k += 1
        return k

    def can_build(self, name: str) -> bool:
        return name in ("HEARTBEAT", "SYS_STATUS", "HOME_POSITION", "MISSION_CURRENT", "EXTENDED_SYS_STATE") or (
            self.snapshot() is not None and self.running)

    def send_stream(self, name: str) -> None:
        for msg in build(name, self.link.mav, self.view()):
            self.send(msg)

    def _send_streams(self) -> None:
        due = self.schedule.due()
        if not due:
            return
        view = self.view()
        for name in due:
            for msg in build(name, self.link.mav, view):
                self.send(msg)
                self.stats[f"tx_{name}"] += 1

    def set_stream_rate_interval(self, name: str, interval_us: float) -> None:
        self.schedule.set_interval_us(name, interval_us)
        self._sync_rate_param(name)

    def _sync_rate_param(self, name: str) -> None:
        from .params import STREAM_PARAM_IDS
        self.param_values[STREAM_PARAM_IDS[name]] = self.schedule.rates.get(name, 0.0)

    # ---- events from the master thread -------------------------------------------------------------
    def _drain_events(self) -> None:
        while True:
            try:
                ev = self._events.get_nowait()
            except queue.Empty:
                return
            kind = ev[0]
            if kind == "start":
                self._on_start(ev[1])
            elif kind == "stop":
                self._on_stop(ev[1])
            elif kind == "done":
                pending: Pending = ev[1]
                pending.on_done(pending)
                if pending in self._pending and pending.kind != "plan":
                    self._pending.remove(pending)
            elif kind == "verdict":
                self._on_verdict(*ev[1:])
            elif kind == "arrival":
                self._on_arrival(*ev[1:])
            elif kind == "log":
                _, instance, level, message = ev
                sev = mavlink.MAV_SEVERITY_ERROR if level == "error" else mavlink.MAV_SEVERITY_WARNING
                self.statustext(sev, f"{instance}: {message}")

    def _on_start(self, run: Any) -> None:
        self.run_info = run
        self.start_time = float(run.start_time)
        self.epoch_unix = self.options.epoch_unix if self.options.epoch_unix is not None else time.time()
        sc = run.scenario
        if sc is not None:
            self.origin = GeoOrigin(float(sc.origin_lat), float(sc.origin_lon), float(sc.origin_alt))
            env = getattr(sc, "envelope", None)
            if env is not None:
                self.limits = Limits(env.airspeed_min, env.airspeed_max, env.altitude_min, env.altitude_max)
            wps = [(w.north, w.east, w.altitude, w.time) for w in sc.waypoints]
            items = items_from_plan(wps, self.origin)
            self.missions.stores[MISSION] = items
            self._set_plan([PlanPoint(n, e, a, t, i) for i, (n, e, a, t) in enumerate(wps)])
            ctrl = str(getattr(sc, "controller", "")).upper()
            if ctrl in CONTROLLERS:
                self.param_values["CONTROLLER"] = float(CONTROLLERS.index(ctrl))
            for pid, value in dict(getattr(sc, "gains", {}) or {}).items():
                if pid in self.param_values:
                    self.param_values[pid] = float(value)
        self.running = True
        self._submit("refresh", self._read_fmu_params, self._on_params_read, self.options.command_timeout * 5)
        self.statustext(mavlink.MAV_SEVERITY_INFO, "fourd-cosim: simulation started")

    def _on_stop(self, reason: str) -> None:
        self.statustext(mavlink.MAV_SEVERITY_NOTICE if reason == "finished" else mavlink.MAV_SEVERITY_ERROR,
                        f"fourd-cosim: simulation {reason}")
        self.running = False
        self.send_stream("HEARTBEAT")
        for p in list(self._pending):
            if p.cancel():
                self._pending.remove(p)
                self._fail_pending(p, "the simulation stopped")
            elif p.kind == "plan" and p.context.get("waiting"):
                self._pending.remove(p)
                p.context["waiting"] = False
                p.context["finish"](mavlink.MAV_MISSION_ERROR, "the simulation stopped")
        self.finished = True

    def _set_plan(self, points: list[PlanPoint]) -> None:
        self.plan = points
        self._plan_id += 1
        self._arrivals = (self._plan_id, tuple(p.time for p in points))

    def _on_arrival(self, plan_id: int, k: int, t: float, vals: tuple[float, ...]) -> None:
        if plan_id != self._plan_id or k >= len(self.plan):
            return
        p = self.plan[k]
        n, e, alt, eta = vals
        miss = math.dist((n, e, alt), (p.north, p.east, p.altitude)) if math.isfinite(n) else math.nan
        self.send(self.link.mav.mission_item_reached_encode(p.seq))
        eta_txt = f", ETA err {eta:+.1f} s" if math.isfinite(eta) else ""
        self.statustext(mavlink.MAV_SEVERITY_INFO, f"WP seq {p.seq} at t={t:.1f} s: {miss:.0f} m off{eta_txt}")
        self.stats["arrivals"] += 1

    # ---- commands to the master --------------------------------------------------------------------
    def _submit(self, kind: str, fn: Callable[[Any], Any], on_done: Callable[[Pending], None],
                timeout: float | None = None, context: Any = None) -> Pending:
        pending = Pending(kind, fn, on_done, timeout if timeout is not None else self.options.command_timeout,
                          context)

        def command(ctl: Any) -> None:
            if not pending.take():
                return
            try:
                pending.result = fn(ctl)
            except MissionRejected as exc:
                pending.error, pending.result = str(exc), exc
            except ValueError as exc:  # MasterControl.set: the FMU's reason
                pending.error = str(exc)
            except Exception as exc:
                pending.error = f"{type(exc).__name__}: {exc}"
            pending.state = "done"
            self._events.put(("done", pending))

        self._pending.append(pending)
        self.commands.put(command)
        return pending

    def _expire_pending(self) -> None:
        now = time.monotonic()
        for p in list(self._pending):
            if now < p.deadline:
                continue
            if p.state == "queued" and p.cancel():
                self._pending.remove(p)
                self._fail_pending(p, "the simulation did not take the command in time")
            elif p.kind == "plan" and p.state == "done" and p.context.get("waiting"):
                self._pending.remove(p)
                p.context["waiting"] = False
                p.context["finish"](mavlink.MAV_MISSION_ERROR, "the guidance did not answer the new plan in time")

    def _fail_pending(self, p: Pending, reason: str) -> None:
        p.error = reason
        self.stats["commands_timed_out"] += 1
        if p.kind == "plan":
            p.context["finish"](mavlink.MAV_MISSION_ERROR, reason)
        else:
            p.on_done(p)

    # ---- parameters --------------------------------------------------------------------------------
    def _read_fmu_params(self, ctl: Any) -> dict[str, float]:
        out = {}
        for spec in self.params:
            if spec.instance == "guidance":
                try:
                    out[spec.param_id] = from_fmu(spec, ctl.get(spec.instance, spec.variable))
                except Exception:
                    out[spec.param_id] = math.nan
        return out

    def _on_params_read(self, p: Pending) -> None:
        if isinstance(p.result, dict):
            self.param_values.update(p.result)

    def _send_param(self, i: int) -> None:
        spec = self.params[i]
        value = self.param_values.get(spec.param_id, math.nan)
        self.send(self.link.mav.param_value_encode(spec.param_id.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32,
                                                   len(self.params), i))

    def _send_params(self) -> None:
        for _ in range(min(self.options.params_per_tick, len(self._param_queue))):
            self._send_param(self._param_queue.popleft())

    def _param_lookup(self, msg: object) -> int | None:
        index = getattr(msg, "param_index", -1)
        if index is not None and index >= 0:
            return index if index < len(self.params) else None
        return self._param_index.get(param_id_text(msg.param_id))

    def _on_param_set(self, msg: object, allowed: bool) -> None:
        pid = param_id_text(msg.param_id)
        i = self._param_index.get(pid)
        if i is None:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"PARAM_SET {pid!r}: no such parameter")
            return
        spec = self.params[i]
        if not allowed:
            self._send_param(i)
            return
        try:
            value = check_value(spec, float(msg.param_value))
        except ValueError as exc:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, str(exc))
            self._send_param(i)
            return
        if spec.instance == "stream":
            self.schedule.set_rate(spec.variable, value)
            self._sync_rate_param(spec.variable)
            self._send_param(i)
        elif spec.instance == "bridge":
            self.param_values[pid] = value
            self._send_param(i)
        elif not self.running:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"{pid}: no simulation running")
            self._send_param(i)
        else:
            def write(ctl: Any) -> float:
                ctl.set(spec.instance, spec.variable, to_fmu(spec, value))
                return from_fmu(spec, ctl.get(spec.instance, spec.variable))

            def done(p: Pending) -> None:
                if p.error is None:
                    self.param_values[pid] = float(p.result)
                else:
                    self.statustext(mavlink.MAV_SEVERITY_WARNING, f"{pid} not set: {p.error}")
                self._send_param(i)

            self._submit("param", write, done)

    # ---- missions ----------------------------------------------------------------------------------
    def _commit_mission(self, mission_type: int, items: list[Item], partner: tuple[int, int]) -> int | None:
        if mission_type != MISSION:
            allowed = FENCE_COMMANDS if mission_type == mavlink.MAV_MISSION_TYPE_FENCE else RALLY_COMMANDS
            for it in items:
                if it.command not in allowed:
                    self.statustext(mavlink.MAV_SEVERITY_WARNING, f"item {it.seq}: command {it.command} is not a "
                                    f"{'fence' if mission_type == 1 else 'rally'} item")
                    return mavlink.MAV_MISSION_UNSUPPORTED
            return mavlink.MAV_MISSION_ACCEPTED
        if not items:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, "mission not cleared: the guidance always needs a plan")
            return mavlink.MAV_MISSION_DENIED
        if not self.running:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, "mission refused: no simulation running")
            return mavlink.MAV_MISSION_DENIED
        policy = int(self.param_values.get("MIS_HOME_ITEM", 2))
        skip_home = policy == 1 or (policy == 2 and is_home_item(items[0], self.origin))

        def finish(result: int, reason: str) -> None:
            if result == mavlink.MAV_MISSION_ACCEPTED:
                self._skip_home = skip_home
            else:
                self.statustext(mavlink.MAV_SEVERITY_WARNING, f"mission refused: {reason}")
            self.missions.finish(result)

        return self._submit_plan(items, skip_home, 0, finish)

    def plan_limits(self) -> Limits:
        """Pre-screen limits: the guidance's own airspeed envelope when read, else the scenario's."""
        lo, hi = self.param_values.get("PLAN_TAS_MIN", math.nan), self.param_values.get("PLAN_TAS_MAX", math.nan)
        lim = self.limits
        return replace(lim, airspeed_min=lo if math.isfinite(lo) else lim.airspeed_min,
                       airspeed_max=hi if math.isfinite(hi) else lim.airspeed_max)

    def _submit_plan(self, items: list[Item], skip_home: bool, start_seq: int,
                     finish: Callable[[int, str], None]) -> int | None:
        """Pre-screen with the latest row, then hand the plan to the master; None = answer later."""
        snap = self.snapshot()
        if snap is None:
            finish(mavlink.MAV_MISSION_DENIED, "no simulation state yet")
            return None
        limits = self.plan_limits()
        try:
            plan_from_items(items, self.origin, self._state_from_snapshot(snap), limits, skip_home, start_seq)
        except MissionRejected as exc:
            finish(exc.result, str(exc))
            return None
        context: dict[str, Any] = {"finish": finish, "waiting": False}

        def apply(ctl: Any) -> tuple[list[PlanPoint], int, float]:
            state = self._state_from_control(ctl)
            points = plan_from_items(items, self.origin, state, limits, skip_home, start_seq)
            # waypoint 1 = where the aircraft is now (the guidance treats it as passed and starts its
            # spline from the current state); the mission's waypoints follow.
            here = PlanPoint(state.north, state.east, state.altitude, state.time, -1)
            rev = int(ctl.get("guidance", "plan_revision")) + 1
            ctl.set("guidance", "n_waypoints", len(points) + 1)
            for i, p in enumerate([here] + points, 1):
                ctl.set("guidance", f"wp_north[{i}]", p.north)
                ctl.set("guidance", f"wp_east[{i}]", p.east)
                ctl.set("guidance", f"wp_altitude[{i}]", p.altitude)
                ctl.set("guidance", f"wp_time[{i}]", p.time)
            ctl.set("guidance", "plan_revision", rev)
            t_apply = float(ctl.time)
            self._watch = (pending, t_apply, rev)       # step() reports the guidance's answer
            return points, rev, t_apply

        def done(p: Pending) -> None:
            if p.error is not None:
                self._pending.remove(p) if p in self._pending else None
                result = p.result.result if isinstance(p.result, MissionRejected) else mavlink.MAV_MISSION_ERROR
                finish(result, p.error)
                return
            context["waiting"] = True
            p.deadline = time.monotonic() + self.options.verdict_timeout

        pending = self._submit("plan", apply, done, context=context)
        return None

    def _on_verdict(self, pending: Pending, revision: int, vals: tuple[float, ...], t: float) -> None:
        if pending in self._pending:
            self._pending.remove(pending)
        ctx = pending.context
        if not ctx.get("waiting"):
            return
        ctx["waiting"] = False
        status, active, bad_leg = vals
        points, rev, _ = pending.result
        if math.isfinite(status) and int(status) == 1 and math.isfinite(active) and int(active) == rev:
            self._set_plan(points)
            self.statustext(mavlink.MAV_SEVERITY_INFO, f"new 4-D plan r{rev}: {len(points)} waypoints, "
                            f"last ETA {points[-1].time:.1f} s")
            ctx["finish"](mavlink.MAV_MISSION_ACCEPTED, "accepted")
            return
        result, reason = guidance_verdict(int(status) if math.isfinite(status) else 0)
        if result == mavlink.MAV_MISSION_ACCEPTED:
            result, reason = mavlink.MAV_MISSION_ERROR, f"guidance kept revision {active:g}, not {rev}"
        leg = int(bad_leg) if math.isfinite(bad_leg) else 0
        if 2 <= leg <= len(points) + 1:
            reason += f" (leg to item {points[leg - 2].seq})"
        ctx["finish"](result, f"guidance: {reason}")

    def set_mission_current(self, seq: int, partner: tuple[int, int], command: int | None) -> int | None:
        """Fly to item ``seq`` next: re-plan from it on (ACK/MISSION_CURRENT when the guidance accepts)."""
        items = self.missions.stores[MISSION]
        if not 0 <= seq < len(items) or items[seq].command not in (16, 31000) or (self._skip_home and seq == 0):
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"set current: seq {seq} is not a waypoint of the mission")
            return mavlink.MAV_RESULT_DENIED
        if not self.running:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED

        def finish(result: int, reason: str) -> None:
            if result != mavlink.MAV_MISSION_ACCEPTED:
                self.statustext(mavlink.MAV_SEVERITY_WARNING, f"set current {seq} refused: {reason}")
            if command is not None:
                ack = mavlink.MAV_RESULT_ACCEPTED if result == mavlink.MAV_MISSION_ACCEPTED else mavlink.MAV_RESULT_FAILED
                self.send(self.link.mav.command_ack_encode(command, ack, 0, 0, partner[0], partner[1]))
            if result == mavlink.MAV_MISSION_ACCEPTED:
                self.send_stream("MISSION_CURRENT")

        self._submit_plan(items, self._skip_home, seq, finish)
        return None

    def _state_from_snapshot(self, s: Snapshot) -> AircraftState:
        alt = s["aircraft.altitude"]
        return AircraftState(s.time, s["aircraft.north"], s["aircraft.east"],
                             alt if math.isfinite(alt) else -s["aircraft.down"], s["aircraft.v_north"],
                             s["aircraft.v_east"], _zero(s["turbulence.wind_north"]), _zero(s["turbulence.wind_east"]))

    @staticmethod
    def _state_from_control(ctl: Any) -> AircraftState:
        def get(inst: str, var: str, default: float | None = None) -> float:
            try:
                return float(ctl.get(inst, var))
            except Exception:
                if default is None:
                    raise
                return default
        return AircraftState(float(ctl.time), get("aircraft", "north"), get("aircraft", "east"),
                             get("aircraft", "altitude"), get("aircraft", "v_north"), get("aircraft", "v_east"),
                             get("turbulence", "wind_north", 0.0), get("turbulence", "wind_east", 0.0))

    # ---- incoming messages -------------------------------------------------------------------------
    def _dispatch(self, rx: Received) -> None:
        msg = rx.msg
        kind = msg.get_type()
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        self.stats[f"rx_{kind}"] += 1
        ts, tc = getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)
        me = self.options.system_id, self.options.component_id
        if ts not in (0, me[0]) or tc not in (0, me[1]):
            return
        allowed = True
        if self.link.checker is not None:
            writes = kind in WRITE_MESSAGES or (
                kind in ("COMMAND_LONG", "COMMAND_INT") and msg.command not in cmds.READ_ONLY_COMMANDS)
            if writes and not rx.signed:
                allowed = False
                bad = msg.get_signed() if hasattr(msg, "get_signed") else False
                signed_flag = bool(msg.get_msgbuf()[0] == 0xFD and msg.get_msgbuf()[2] & 1)
                self.stats["rejected_bad_signature" if signed_flag or bad else "rejected_unsigned"] += 1
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._on_command(msg, kind, partner, allowed)
        elif kind == "PARAM_REQUEST_LIST":
            self._param_queue.extend(i for i in range(len(self.params)) if i not in self._param_queue)
        elif kind == "PARAM_REQUEST_READ":
            i = self._param_lookup(msg)
            if i is None:
                self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                f"PARAM_REQUEST_READ {param_id_text(msg.param_id)!r}/{msg.param_index}: no such parameter")
            else:
                self._send_param(i)
        elif kind == "PARAM_SET":
            self._on_param_set(msg, allowed)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                self.send(self.link.mav.timesync_encode(time.monotonic_ns(), msg.ts1))
        elif kind.startswith("MISSION_"):
            self._on_mission(msg, kind, partner, allowed)
        elif kind == "REQUEST_DATA_STREAM":
            pass        # legacy (MAVProxy, Mission Planner): accepted, per-message rates stay as they are

    def _on_command(self, msg: object, kind: str, partner: tuple[int, int], allowed: bool) -> None:
        if kind == "COMMAND_INT":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        else:
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        after: list[cmds.After] = []
        if not allowed:
            result: int | None = mavlink.MAV_RESULT_DENIED
        else:
            result = cmds.handle(self, msg.command, p, partner, after)
        if result is not None:
            self.send(self.link.mav.command_ack_encode(msg.command, result, 0, 0, partner[0], partner[1]))
        for fn in after:
            fn()

    def _on_mission(self, msg: object, kind: str, partner: tuple[int, int], allowed: bool) -> None:
        mtype = getattr(msg, "mission_type", MISSION)
        if not allowed:
            if kind != "MISSION_SET_CURRENT":
                self.send(self.link.mav.mission_ack_encode(partner[0], partner[1], mavlink.MAV_MISSION_DENIED, mtype))
            return
        if kind == "MISSION_COUNT":
            self.missions.on_count(msg, partner)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self.missions.on_item(msg, partner, kind == "MISSION_ITEM_INT")
        elif kind == "MISSION_REQUEST_LIST":
            self.missions.on_request_list(msg, partner)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            view = self.view()
            self.missions.on_request(msg, partner, view.mission_seq if self.plan else None)
        elif kind == "MISSION_CLEAR_ALL":
            self.missions.on_clear_all(msg, partner)
        elif kind == "MISSION_SET_CURRENT":
            self.set_mission_current(int(msg.seq), partner, None)
        elif kind == "MISSION_WRITE_PARTIAL_LIST":
            self.send(self.link.mav.mission_ack_encode(partner[0], partner[1], mavlink.MAV_MISSION_UNSUPPORTED, mtype))


def _zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0
