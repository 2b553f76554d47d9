"""Handing changes to the master: callables on its CommandQueue, each with a wall-clock deadline.

A command the master has not picked up by its deadline is withdrawn (exactly one of run, on the
master's thread, or cancel, on the I/O thread, wins: it will not run later) and answered as failed; a
plan the master applied waits for the guidance's verdict (submit.py) until ``verdict_timeout``. So
the GCS always gets its answer and the simulation never waits on the network. The outcome of a run
comes back to the I/O thread as a ("done", pending) event on the bridge's queue.
"""

from __future__ import annotations

import collections
import queue
import threading
import time
from typing import Any, Callable

from pymavlink.dialects.v20 import common as mavlink

from .plan4d import MissionRejected
from .submit import PlanSubmitter, Submission


class Pending:
    """A callable handed to the master. Exactly one of run (master thread) or cancel (I/O thread) wins."""

    def __init__(
        self,
        kind: str,
        fn: Callable[[Any], Any],
        on_done: Callable[["Pending"], None],
        timeout: float,
        context: Any = None,
    ) -> None:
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


class Handover:
    """The commands and plans on their way to the master (I/O thread, except the queued callables)."""

    def __init__(
        self,
        commands: Any,
        events: queue.SimpleQueue,
        submitter: PlanSubmitter,
        command_timeout: float,
        verdict_timeout: float,
        stats: collections.Counter[str],
    ) -> None:
        self.commands, self.events, self.submitter, self.stats = commands, events, submitter, stats
        self.command_timeout, self.verdict_timeout = command_timeout, verdict_timeout
        self._pending: list[Pending] = []

    def queue(
        self,
        kind: str,
        fn: Callable[[Any], Any],
        on_done: Callable[[Pending], None],
        timeout: float | None = None,
        context: Any = None,
    ) -> Pending:
        """Put ``fn(ctl)`` on the master's queue; ``on_done`` follows on the I/O thread (see done)."""
        pending = Pending(
            kind, fn, on_done, timeout if timeout is not None else self.command_timeout, context
        )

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
            self.events.put(("done", pending))

        self._pending.append(pending)
        self.commands.put(command)
        return pending

    def done(self, pending: Pending) -> None:
        """The master ran ``pending``: its on_done (a plan stays, waiting for its verdict)."""
        pending.on_done(pending)
        if pending in self._pending and pending.kind != "plan":
            self._pending.remove(pending)

    def expire(self) -> None:
        """Withdraw what the master did not take in time; fail plans whose verdict is late."""
        now = time.monotonic()
        for p in list(self._pending):
            if now < p.deadline:
                continue
            if p.state == "queued" and p.cancel():
                self._pending.remove(p)
                self._fail(p, "the simulation did not take the command in time")
            elif p.kind == "plan" and p.state == "done" and p.context.waiting:
                self._pending.remove(p)
                self.finish(
                    p.context, mavlink.MAV_MISSION_ERROR, "the guidance did not answer the new plan in time"
                )

    def stop(self, reason: str) -> None:
        """The run ended: everything still on its way fails with ``reason``."""
        for p in list(self._pending):
            if p.cancel():
                self._pending.remove(p)
                self._fail(p, reason)
            elif p.kind == "plan" and p.context.waiting:
                self._pending.remove(p)
                self.finish(p.context, mavlink.MAV_MISSION_ERROR, reason)

    def _fail(self, p: Pending, reason: str) -> None:
        p.error = reason
        self.stats["commands_timed_out"] += 1
        if p.kind == "plan":
            self.finish(p.context, mavlink.MAV_MISSION_ERROR, reason)
        else:
            p.on_done(p)

    # ---- plans: submission and verdict (submit.py) ---------------------------------------------
    def submit(self, sub: Submission) -> None:
        """Hand a pre-screened ``sub`` to the master; its finish() follows with the guidance's verdict."""

        def done(p: Pending) -> None:
            if p.error is not None:
                if p in self._pending:
                    self._pending.remove(p)
                result = (
                    p.result.result if isinstance(p.result, MissionRejected) else mavlink.MAV_MISSION_ERROR
                )
                self.finish(sub, result, p.error)
                return
            sub.waiting = True
            p.deadline = time.monotonic() + self.verdict_timeout

        self.queue("plan", lambda ctl: self.submitter.apply(sub, ctl), done, context=sub)

    def on_verdict(self, sub: Submission, result: int, reason: str) -> None:
        for p in [p for p in self._pending if p.context is sub]:
            self._pending.remove(p)
        if sub.waiting:
            self.finish(sub, result, reason)

    def finish(self, sub: Submission, result: int, reason: str) -> None:
        if sub.done:
            return
        sub.waiting, sub.done = False, True
        sub.finish(result, reason, sub)
