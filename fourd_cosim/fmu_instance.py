"""One FMU instance of a co-simulation: loading, logging, checked FMI calls and typed get/set.

The master (``fourd_cosim.master``) drives instances of this class; everything here is about a single
FMU: its FMU2Slave, its model description, its pre-allocated I/O arrays and the messages it logged.
"""

from __future__ import annotations

import ctypes
import itertools
import logging
import math
import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import freeLibrary as fmpy_free_library
from fmpy.fmi2 import (
    FMU2Slave,
    defaultCallbacks,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Integer,
    fmi2Real,
    fmi2String,
    fmi2ValueReference,
    printLogMessage,
)

log = logging.getLogger("fourd_cosim.master")

_STATUS_NAMES = ("ok", "warning", "discard", "error", "fatal", "pending")
_LEVELS = {0: "info", 1: "warning", 2: "warning", 3: "error", 4: "error", 5: "info"}


class FmuError(RuntimeError):
    """An FMU refused a call: carries the instance, the call, the status, the time and the FMU's own message."""

    def __init__(self, instance: str, call: str, status: int, time: float, message: str):
        self.instance, self.call, self.status, self.time, self.message = instance, call, status, time, message
        name = _STATUS_NAMES[status] if 0 <= status < len(_STATUS_NAMES) else str(status)
        super().__init__(f"{instance}: {call} returned {name} at t={time:.6g} s: {message}")


# ---- FMU logging ------------------------------------------------------------------------------------
# FMPy's native proxy (fmpy.logging.addLoggerProxy) formats the variadic message and forwards it to ONE
# process-wide Python logger, so that logger is this module-level function: it finds the instance by the
# componentEnvironment we gave it, and passes anything else (FMPy's default callbacks) to FMPy's printer.

_LOG_TARGETS: dict[int, "Instance"] = {}
_ENV_IDS = itertools.count(1)
_LOG_LOCK = threading.Lock()


def _fmu_logger(env, instance_name, status, category, message) -> None:
    """Receives every message an FMU logs (already formatted by the proxy)."""
    try:
        target = _LOG_TARGETS.get(env or 0)
        if target is None:
            printLogMessage(env, instance_name, status, category, message)
            return
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        target.on_log(int(status), cat, text)
    except Exception:  # never let an exception unwind into C
        log.exception("FMU logger failed")


_LOGGER_CB = fmi2CallbackLoggerTYPE(_fmu_logger)


def _make_callbacks(env_id: int) -> fmi2CallbackFunctions:
    """A callbacks struct whose logger reaches the instance registered under ``env_id``."""
    from fmpy.logging import addLoggerProxy

    cb = fmi2CallbackFunctions()
    cb.logger = _LOGGER_CB
    cb.allocateMemory = defaultCallbacks.allocateMemory
    cb.freeMemory = defaultCallbacks.freeMemory
    cb.componentEnvironment = env_id
    addLoggerProxy(ctypes.byref(cb))
    return cb


# ---- one FMU instance -------------------------------------------------------------------------------


@dataclass
class IoArrays:
    """Pre-allocated value references and values of one type of one component."""

    vrs: Any        # (fmi2ValueReference * n)
    values: Any     # (fmi2Real|fmi2Integer * n)
    view: np.ndarray  # numpy view of values
    n: int
    src: np.ndarray | None = None  # for inputs: row index of each connected source
    scale: np.ndarray | None = None  # for inputs: SSP LinearTransformation factor (None when all 1)
    shift: np.ndarray | None = None  # ... and offset (None when all 0)
    row: slice | None = None       # for outputs: where the values go in the row


class Instance:
    """One component: its FMU2Slave, variables, pre-allocated I/O arrays and logged messages."""

    def __init__(self, name: str, unzip_dir: str, md, step_multiple: int, fmu_path: Path):
        self.name = name
        self.fmu_path = fmu_path
        self.md = md
        self.step_multiple = int(step_multiple)
        self.variables = {v.name: v for v in md.modelVariables}
        self.env_id = next(_ENV_IDS)
        self.messages: deque[tuple[int, str, str]] = deque(maxlen=64)
        self.unreported: deque[str] = deque(maxlen=16)  # error-level messages not yet quoted in an error
        self.sinks: list = []  # callables (instance, level, message)
        self.state = "loaded"  # loaded | instantiated | initializing | stepping | terminated | freed | failed
        self.slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.dll = self.slave.dll  # FMPy's functions (argtypes set): the slow path
        # The hot path calls the same functions through a second handle without argtypes, with every
        # argument a pre-built ctypes object: half the per-call cost (docs/performance.md).
        self.raw = ctypes.CDLL(self.slave.dll._name)
        self.cptr = None
        self.ptr = None
        self.callbacks = _make_callbacks(self.env_id)
        self.ins: dict[str, IoArrays] = {}   # kind (Real | Integer | Boolean) -> connected inputs
        self.outs: dict[str, IoArrays] = {}  # kind -> outputs (Real ones alias the master's row)

    def on_log(self, status: int, category: str, text: str) -> None:
        """Keep the message (error reports quote it) and hand it on."""
        self.messages.append((status, category, text))
        if status >= 2:
            self.unreported.append(text)
        level = _LEVELS.get(status, "info")
        log.log({"info": logging.INFO, "warning": logging.WARNING}.get(level, logging.ERROR),
                "[%s] %s: %s", self.name, category, text)
        for sink in self.sinks:
            sink(self.name, level, text)

    def last_message(self) -> str:
        """The FMU's own reason: the error messages it logged since the last report (root cause first)."""
        if self.unreported:
            msgs = list(self.unreported)[-4:]
            self.unreported.clear()
            return " / ".join(msgs)
        return self.messages[-1][2] if self.messages else "(the FMU logged no message)"

    def check(self, call: str, status: int, t: float) -> None:
        """Raise FmuError (with the FMU's message) when ``status`` is worse than warning."""
        if status > 1:
            if status >= 3:
                self.state = "failed" if status == 3 else "fatal"
            raise FmuError(self.name, call, status, t, self.last_message())

    def instantiate(self) -> None:
        """fmi2Instantiate with our callbacks (logging on so warnings reach us)."""
        with _LOG_LOCK:
            _LOG_TARGETS[self.env_id] = self
        try:
            self.slave.instantiate(callbacks=self.callbacks, loggingOn=True)
        except Exception:
            raise FmuError(self.name, "fmi2Instantiate", 3, 0.0, self.last_message()) from None
        self.ptr = self.slave.component
        self.cptr = ctypes.c_void_p(self.ptr)
        self.state = "instantiated"

    def variable(self, name: str):
        """The model variable ``name`` (ValueError naming the component and the variable if absent)."""
        try:
            return self.variables[name]
        except KeyError:
            raise ValueError(f"component {self.name!r} ({self.fmu_path.name}) has no variable {name!r}") from None

    def set_value(self, var, value, t: float, call_prefix: str = "fmi2Set") -> None:
        """Set one variable of any type (slow path: parameters, commands)."""
        vr = (fmi2ValueReference * 1)(var.valueReference)
        kind = var.type
        if kind == "Real":
            st = self.dll.fmi2SetReal(self.ptr, vr, 1, (fmi2Real * 1)(float(value)))
        elif kind in ("Integer", "Enumeration"):
            st = self.dll.fmi2SetInteger(self.ptr, vr, 1, (fmi2Integer * 1)(int(value)))
        elif kind == "Boolean":
            st = self.dll.fmi2SetBoolean(self.ptr, vr, 1, (fmi2Integer * 1)(1 if value else 0))
        elif kind == "String":
            st = self.dll.fmi2SetString(self.ptr, vr, 1, (fmi2String * 1)(str(value).encode("utf-8")))
        else:
            raise ValueError(f"{self.name}.{var.name}: cannot set a variable of type {kind}")
        self.check(f"{call_prefix}{kind if kind != 'Enumeration' else 'Integer'}({var.name}={value!r})", st, t)

    def get_value(self, var, t: float):
        """Read one variable of any type (slow path)."""
        vr = (fmi2ValueReference * 1)(var.valueReference)
        kind = var.type
        if kind == "Real":
            out = (fmi2Real * 1)()
            self.check(f"fmi2GetReal({var.name})", self.dll.fmi2GetReal(self.ptr, vr, 1, out), t)
            return float(out[0])
        if kind in ("Integer", "Enumeration", "Boolean"):
            out = (fmi2Integer * 1)()
            fn = self.dll.fmi2GetBoolean if kind == "Boolean" else self.dll.fmi2GetInteger
            self.check(f"fmi2Get{kind}({var.name})", fn(self.ptr, vr, 1, out), t)
            return bool(out[0]) if kind == "Boolean" else int(out[0])
        if kind == "String":
            out = (fmi2String * 1)()
            self.check(f"fmi2GetString({var.name})", self.dll.fmi2GetString(self.ptr, vr, 1, out), t)
            return (out[0] or b"").decode("utf-8", "replace")
        raise ValueError(f"{self.name}.{var.name}: cannot get a variable of type {kind}")

    def shutdown(self) -> None:
        """Terminate (only if healthy) and free; after fmi2Error the instance is freed, not terminated."""
        try:
            if self.state == "stepping":  # FMI 2.0: not allowed in initialisation mode nor after an error
                try:
                    st = self.dll.fmi2Terminate(self.ptr)
                    if st > 1:
                        log.warning("%s: fmi2Terminate returned %d: %s", self.name, st, self.last_message())
                except Exception as exc:  # pragma: no cover - defensive
                    log.warning("%s: fmi2Terminate failed: %s", self.name, exc)
            if self.ptr is not None and self.state != "fatal":  # FMI 2.0: no call at all after fmi2Fatal
                self.slave.freeInstance()  # fmi2FreeInstance + dlclose (reference counted)
            self.state = "freed"
            self.ptr = self.cptr = None
        finally:
            if self.raw is not None:
                fmpy_free_library(self.raw._handle)  # the second handle taken for the hot path
                self.raw = None
            with _LOG_LOCK:
                _LOG_TARGETS.pop(self.env_id, None)


def check_range(instance: str, var, value) -> None:
    """ValueError naming the variable, the value and its declared range if ``value`` is outside it."""
    if var.type not in ("Real", "Integer", "Enumeration"):
        return
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{instance}.{var.name}: expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{instance}.{var.name} = {value!r}: expected a finite number")
    lo = float(var.min) if var.min not in (None, "") else -math.inf
    hi = float(var.max) if var.max not in (None, "") else math.inf
    if not (lo <= x <= hi):
        raise ValueError(f"{instance}.{var.name} = {value!r} is outside its range [{lo:g}, {hi:g}]"
                         + (f" {var.unit}" if getattr(var, "unit", None) else ""))


def coerce(instance: str, var, value):
    """Parameter value converted to the variable's type, or ValueError naming field, value and type."""
    kind = var.type
    where = f"{instance}.{var.name}"
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise ValueError(f"{where}: expected a real number, got {value!r}")
        return float(value)
    if kind in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not (isinstance(value, (int, np.integer)) or
                                           (isinstance(value, float) and value.is_integer())):
            raise ValueError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if kind == "Boolean":
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
            return value.lower() in ("true", "1")
        if isinstance(value, (bool, np.bool_)) or value in (0, 1):
            return bool(value)
        raise ValueError(f"{where}: expected a boolean, got {value!r}")
    if kind == "String":
        if not isinstance(value, str):
            raise ValueError(f"{where}: expected a string, got {value!r}")
        return value
    raise ValueError(f"{where}: variables of type {kind} cannot be parameters")


def article(word: str) -> str:
    """'an input', 'a parameter'."""
    return ("an " if word[:1] in "aeiou" else "a ") + word


def value_references(variables) -> Any:
    return (fmi2ValueReference * len(variables))(*[v.valueReference for v in variables])


KINDS = ("Real", "Integer", "Boolean")


def transfer_kind(var) -> str:
    """FMI type as transferred: Enumeration travels as Integer."""
    return "Integer" if var.type == "Enumeration" else var.type


def new_io(kind: str, variables, src=None, row=None) -> IoArrays:
    """Fresh ctypes arrays for ``variables`` of ``kind`` (fmi2Integer also carries fmi2Boolean)."""
    ctype, dtype = (fmi2Real, np.float64) if kind == "Real" else (fmi2Integer, np.int32)
    vals = (ctype * len(variables))()
    return IoArrays(value_references(variables), vals, np.frombuffer(vals, dtype=dtype), len(variables), src=src, row=row)
