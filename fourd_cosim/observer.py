"""The one small interface between the master and everything that watches or steers a run.

Observers (results writer, Rerun logger, MAVLink bridge, progress bar) all see the same per-step
values through ``start / step / stop``. Command sources (the MAVLink bridge) never touch an FMU:
they put callables on the master's :class:`CommandQueue`, and the master runs them between steps.
"""

from __future__ import annotations

import queue
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, Sequence

import numpy as np


@dataclass(frozen=True)
class RunInfo:
    """What an observer learns at start: the column layout of every ``values`` row and the run set-up."""

    columns: Sequence[str]            # "<instance>.<variable>", same order as the values row (no "time")
    step_size: float                  # communication step, s
    start_time: float
    stop_time: float
    out_dir: str | None = None
    scenario: Any = None              # fourd_cosim.scenario.Scenario when run from a scenario
    extra: dict = field(default_factory=dict)
    stop_request: Callable[[str, str], None] | None = field(default=None, repr=False, compare=False)

    def request_stop(self, status: str, reason: str) -> None:
        """Ask the master to end the run after this step with ``status`` ("departed") and a reason."""
        if self.stop_request is None:
            raise RuntimeError("this run takes no stop requests (RunInfo not made by fourd_cosim.master.run)")
        self.stop_request(status, reason)

    def index(self, column: str) -> int:
        """Position of ``column`` in the values row (KeyError names the column when absent)."""
        try:
            return list(self.columns).index(column)
        except ValueError:
            raise KeyError(f"no column {column!r} in this run") from None


class Observer(Protocol):
    """Sees every (or every n-th) communication step. Must not block: the step loop is the hot path."""

    decimation: int  # called every `decimation` steps (1 = every step)

    def start(self, run: RunInfo) -> None: ...

    def step(self, time: float, values: np.ndarray) -> None:
        """``values`` is the master's row buffer: read it or copy it, never keep a reference."""

    def stop(self, reason: str) -> None:
        """``reason`` is "finished", "interrupted", "error: <message>" or "departed: <message>"."""

    # Optional: an observer that defines ``log(time, instance, level, message)`` also receives every
    # message an FMU logged (level "info" | "warning" | "error") and the master's own events
    # (instance "master"). The master checks with hasattr, so plain observers need not define it.


class MasterControl(Protocol):
    """What a command may do to a running system, between two steps."""

    time: float

    def get(self, instance: str, variable: str) -> float | int | bool | str: ...

    def set(self, instance: str, variable: str, value: float | int | bool | str) -> None:
        """Set an input or tunable parameter; raises ValueError (with the FMU's reason) if refused."""


Command = Callable[[MasterControl], None]


class CommandQueue:
    """Thread-safe hand-over of commands from another thread to the master loop."""

    def __init__(self) -> None:
        self._q: queue.SimpleQueue[Command] = queue.SimpleQueue()

    def put(self, command: Command) -> None:
        self._q.put(command)

    def drain(self) -> list[Command]:
        """All commands queued so far, oldest first (non-blocking)."""
        out: list[Command] = []
        while True:
            try:
                out.append(self._q.get_nowait())
            except queue.Empty:
                return out
