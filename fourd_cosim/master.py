"""The co-simulation master: runs a :class:`fourd_cosim.system.System` of FMI 2.0 Co-Simulation FMUs.

Built on FMPy's low-level ``FMU2Slave`` (FMPy's ``simulate_ssp`` is example-level, see
docs/architecture.md). Fixed communication step h, one get and one set per type per component per step,
Gauss-Seidel (default) or Jacobi coupling, per-component step multiples, observers, a command queue,
real-time pacing and clean shutdown on SIGINT/SIGTERM.

Time: t_k is computed from the integer k, never accumulated. When t0 and h are whole nanoseconds
(0.02 s is) t_k = (t0_ns + k h_ns) / 1e9 and the step passed to fmi2DoStep is h_k = t_(k+1) - t_k, so
that t_k + h_k == t_(k+1) exactly; this is libcosim's arithmetic and makes Jacobi runs bit-identical
with it. Otherwise t_k = t0 + k h with the constant h.

Coupling (both documented in docs/cli.md):

* ``gauss-seidel`` steps the components one after the other in ``order`` and each one reads the newest
  outputs. The default order for our system is guidance -> turbulence -> aircraft: the guidance samples
  the aircraft's measured state at t_k (a sampled-data controller reads its sensors at the sample
  instant), the turbulence reads airspeed/altitude at t_k, and the plant then integrates over
  [t_k, t_k+h] with the commands and gusts computed for that very interval, so actuation has no extra
  delay. Other systems step in declaration order unless ``order`` is given.
* ``jacobi`` sets every input from the outputs at t_k, steps every component, then reads every
  output: libcosim's fixed-step algorithm (and its initialisation: N = number of components
  iterations of set/get in initialisation mode, then exit), so the two agree value for value.

A component with step multiple m steps over m*h at every k with k % m == 0 and publishes its outputs
when its macro step ends (k + 1 multiple of m): nobody sees a value from the future.
"""

from __future__ import annotations

import ctypes
import logging
import math
import shutil
import signal
import tempfile
import threading
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from fmpy import extract
from fmpy.fmi2 import fmi2Real
from fmpy.model_description import read_model_description

from .fmu_instance import (KINDS, FmuError, Instance, IoArrays, article, check_range, coerce, new_io, transfer_kind,
                           value_references)
from .observer import CommandQueue, Observer, RunInfo

log = logging.getLogger(__name__)

COUPLINGS = ("gauss-seidel", "jacobi")
DEFAULT_ORDER = ("guidance", "turbulence", "aircraft")
EXIT_CODES = {"finished": 0, "error": 1, "departed": 1, "interrupted": 130}
# Statuses an observer may end a run with through RunInfo.request_stop (envelope.py: "departed").
STOP_STATUSES = ("departed",)
# Gauss-Seidel set/get passes in initialisation mode: enough for the chain aircraft trim -> turbulence
# (airspeed, altitude) -> guidance (initial state, spline) -> aircraft (initial commands) to settle.
_GS_INIT_PASSES = 4


@dataclass
class RunResult:
    """How a run ended: status "finished" | "interrupted" | "error" | "departed", and what it cost.

    ``error`` is the message of an error, or the observer's one-line reason for a requested stop."""

    status: str
    steps: int
    final_time: float
    wall_time: float
    error: str | None = None
    start_time: float = 0.0
    max_lag: float = 0.0  # worst lag behind the real-time target, s (0 when not paced)

    @property
    def exit_code(self) -> int:
        """0 finished, 1 error or departed, 130 interrupted (SIGINT or SIGTERM)."""
        return EXIT_CODES[self.status]

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return (self.final_time - self.start_time) / self.wall_time if self.wall_time > 0 else math.inf


# ---- the master -------------------------------------------------------------------------------------


class _Control:
    """The MasterControl handed to commands: get/set by instance and variable name, between steps."""

    def __init__(self, master: "Master"):
        self._m = master
        self.time = master.time

    def get(self, instance: str, variable: str):
        inst = self._m.instance(instance)
        return inst.get_value(inst.variable(variable), self.time)

    def set(self, instance: str, variable: str, value) -> None:
        m = self._m
        inst = m.instance(instance)
        var = inst.variable(variable)
        if var.causality == "input":
            src = m.input_sources.get((instance, variable))
            if src is not None:
                raise ValueError(f"{instance}.{variable} is connected from {src}; set the source instead")
        elif not (var.causality == "parameter" and var.variability == "tunable"):
            raise ValueError(f"{instance}.{variable} is a {var.variability} {var.causality}: "
                             "only inputs and tunable parameters can be set during a run")
        check_range(instance, var, coerce(instance, var, value))
        state = inst.state
        try:
            inst.set_value(var, coerce(instance, var, value), self.time)
        except FmuError as exc:
            # Our FMI layer guarantees that a rejected set changes nothing, so the run goes on; should
            # a foreign FMU really be broken, its next fmi2DoStep fails and ends the run.
            if exc.status == 3:
                inst.state = state
            raise ValueError(f"{instance}.{variable} = {value!r} refused: {exc.message}") from None


class Master:
    """Loads a System, initialises it and advances it one communication step at a time."""

    def __init__(self, system, coupling: str = "gauss-seidel", order: Sequence[str] | None = None,
                 stop_time: float | None = None):
        if coupling not in COUPLINGS:
            raise ValueError(f"coupling: expected one of {', '.join(COUPLINGS)}, got {coupling!r}")
        h = float(system.step_size)
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"step_size: expected a positive number of seconds, got {system.step_size!r}")
        self.system = system
        self.coupling = coupling
        self.h = h
        self.t0 = float(system.start_time)
        stop = system.stop_time if stop_time is None else stop_time
        if stop is None:
            raise ValueError("stop_time: the system has none and none was given; expected a time in s")
        self.n_steps = _count_steps(self.t0, float(stop), h)
        self.grid = _ns_grid(self.t0, h)
        self.k = 0
        self.time = self.t0
        self._tmp = tempfile.mkdtemp(prefix="fourd_cosim_")
        self.instances: dict[str, Instance] = {}
        self.input_sources: dict[tuple[str, str], str] = {}
        self.sinks: list = []
        try:
            self._load()
            self.order = self._resolve_order(order)
            self._allocate()
            self.parameters = self._check_parameters()
        except BaseException:
            self.close()
            raise

    # -- set-up ----------------------------------------------------------------------------------

    def _load(self) -> None:
        unzipped: dict[Path, tuple[str, Any]] = {}
        names = [c.name for c in self.system.components]
        if len(set(names)) != len(names):
            raise ValueError(f"components: instance names must be unique, got {names}")
        for comp in self.system.components:
            path = Path(comp.fmu).resolve()
            if not path.is_file():
                raise ValueError(f"component {comp.name!r}: FMU file {str(comp.fmu)!r} does not exist")
            m = int(getattr(comp, "step_multiple", 1) or 1)
            if m < 1:
                raise ValueError(f"component {comp.name!r}: step_multiple must be >= 1, got {m}")
            if path not in unzipped:
                try:
                    unzip_dir = extract(str(path), unzipdir=tempfile.mkdtemp(dir=self._tmp))
                    md = read_model_description(unzip_dir, validate=False)
                except OSError as exc:   # the temporary location is full or unwritable, not the FMU
                    raise ValueError(f"component {comp.name!r}: cannot unpack {path.name} into {self._tmp} "
                                     f"({exc.strerror}): expected a writable temporary directory") from None
                except Exception as exc:
                    raise ValueError(f"component {comp.name!r}: {path} is not a readable FMU ({exc})") from None
                if md.fmiVersion != "2.0" or md.coSimulation is None:
                    raise ValueError(f"component {comp.name!r}: {path.name} is FMI {md.fmiVersion} "
                                     f"{'CS' if md.coSimulation else 'without Co-Simulation'}: expected an "
                                     "FMI 2.0 Co-Simulation FMU")
                unzipped[path] = (unzip_dir, md)
            unzip_dir, md = unzipped[path]
            try:
                self.instances[comp.name] = Instance(comp.name, unzip_dir, md, m, path)
            except Exception as exc:
                raise ValueError(f"component {comp.name!r}: cannot load the binary of {path.name} ({exc})") from None

    def _resolve_order(self, order: Sequence[str] | None) -> list[str]:
        names = list(self.instances)
        if order is None:
            preferred = [n for n in DEFAULT_ORDER if n in self.instances]
            return preferred + [n for n in names if n not in preferred]
        order = list(order)
        if sorted(order) != sorted(names):
            raise ValueError(f"order: expected a permutation of {names}, got {order}")
        return order

    def _allocate(self) -> None:
        """Columns, the shared values row, and per-component, per-type ctypes arrays (Real outputs alias the row)."""
        columns: list[str] = []
        layout: dict[str, dict[str, list]] = {}
        for name in self.order:
            inst = self.instances[name]
            by_kind = {k: [] for k in KINDS}
            for v in inst.md.modelVariables:
                if v.causality == "output" and transfer_kind(v) in by_kind:
                    by_kind[transfer_kind(v)].append(v)
            layout[name] = by_kind
            columns += [f"{name}.{v.name}" for k in KINDS for v in by_kind[k]]
        self.columns = columns
        self.row = np.zeros(len(columns))
        col_index = {c: i for i, c in enumerate(columns)}
        offset = 0
        for name in self.order:
            inst = self.instances[name]
            for kind in KINDS:
                vs = layout[name][kind]
                if not vs:
                    continue
                sl = slice(offset, offset + len(vs))
                if kind == "Real":
                    vals = (fmi2Real * len(vs)).from_buffer(self.row, offset * 8)
                    inst.outs[kind] = IoArrays(value_references(vs), vals, np.frombuffer(vals), len(vs), row=sl)
                else:
                    inst.outs[kind] = new_io(kind, vs, row=sl)
                offset += len(vs)
        # connections: every connected input gathers from the row
        per_inst: dict[str, list[tuple[Any, int]]] = {n: [] for n in self.instances}
        for c in self.system.connections:
            src_inst = self._inst_for(c.start_component, "start_component")
            dst_inst = self._inst_for(c.end_component, "end_component")
            sv = src_inst.variable(c.start_connector)
            dv = dst_inst.variable(c.end_connector)
            where = f"connection {c.start_component}.{c.start_connector} -> {c.end_component}.{c.end_connector}"
            if sv.causality != "output":
                raise ValueError(f"{where}: the start connector is {article(sv.causality)}, expected an output")
            if dv.causality != "input":
                raise ValueError(f"{where}: the end connector is {article(dv.causality)}, expected an input")
            if transfer_kind(sv) != transfer_kind(dv) or transfer_kind(sv) not in KINDS:
                raise ValueError(f"{where}: types differ or are unsupported ({sv.type} -> {dv.type}); "
                                 "expected Real, Integer or Boolean on both ends")
            factor, offset = float(getattr(c, "factor", 1.0)), float(getattr(c, "offset", 0.0))
            if (factor, offset) != (1.0, 0.0) and transfer_kind(dv) != "Real":
                raise ValueError(f"{where}: a linear transformation (factor {factor:g}, offset {offset:g}) "
                                 "applies to Real connections only")
            key = (c.end_component, c.end_connector)
            if key in self.input_sources:
                raise ValueError(f"{where}: the input is already connected from {self.input_sources[key]}")
            self.input_sources[key] = f"{c.start_component}.{c.start_connector}"
            per_inst[c.end_component].append((dv, col_index[f"{c.start_component}.{c.start_connector}"],
                                              factor, offset))
        for name, conns in per_inst.items():
            inst = self.instances[name]
            for kind in KINDS:
                sel = [x for x in conns if transfer_kind(x[0]) == kind]
                if sel:
                    io = new_io(kind, [x[0] for x in sel], src=np.array([x[1] for x in sel], dtype=np.intp))
                    factors, offsets = np.array([x[2] for x in sel]), np.array([x[3] for x in sel])
                    io.scale = factors if np.any(factors != 1.0) else None
                    io.shift = offsets if np.any(offsets != 0.0) else None
                    inst.ins[kind] = io

    def _check_parameters(self) -> list[tuple[Instance, Any, Any]]:
        """Every parameter binding checked and converted now, so that nothing runs on a bad one."""
        out = []
        for comp in self.system.components:
            inst = self.instances[comp.name]
            for pname, value in (getattr(comp, "parameters", None) or {}).items():
                var = inst.variable(pname)
                if var.causality not in ("parameter", "input") or var.variability == "constant":
                    raise ValueError(f"parameter {comp.name}.{pname}: a {var.variability} {var.causality} "
                                     "cannot be set (expected a parameter or an input)")
                value = coerce(comp.name, var, value)
                check_range(comp.name, var, value)
                out.append((inst, var, value))
        return out

    def _inst_for(self, name: str, field_name: str) -> Instance:
        try:
            return self.instances[name]
        except KeyError:
            raise ValueError(f"{field_name}: no component named {name!r} (have {', '.join(self.instances)})") from None

    def instance(self, name: str) -> Instance:
        """The loaded component ``name`` (ValueError listing the components if absent)."""
        return self._inst_for(name, "instance")

    # -- initialisation ----------------------------------------------------------------------------

    def initialize(self) -> None:
        """Instantiate, set parameters, propagate outputs to inputs in initialisation mode, exit it."""
        for inst in self.instances.values():
            inst.sinks = self.sinks
            inst.instantiate()
        for inst, var, value in self.parameters:
            inst.set_value(var, value, self.t0)
        stop = self.time_at(self.n_steps)
        for name in self.order:
            inst = self.instances[name]
            inst.check("fmi2SetupExperiment",
                       inst.dll.fmi2SetupExperiment(inst.ptr, 0, 0.0, self.t0, 1, stop), self.t0)
            inst.check("fmi2EnterInitializationMode", inst.dll.fmi2EnterInitializationMode(inst.ptr), self.t0)
            inst.state = "initializing"
        insts = [self.instances[n] for n in self.order]
        if self.coupling == "jacobi":
            # libcosim: get after setup, then N iterations (set pending, get; transfer), then exit.
            for inst in insts:
                self._get_outputs(inst, self.t0)
            for i in range(len(insts)):
                if i > 0:
                    for inst in insts:
                        self._set_inputs(inst, self.t0)
                for inst in insts:
                    self._get_outputs(inst, self.t0)
            for inst in insts:
                self._set_inputs(inst, self.t0)
        else:
            for _ in range(_GS_INIT_PASSES):
                for inst in insts:
                    self._set_inputs(inst, self.t0)
                    self._get_outputs(inst, self.t0)
            for inst in insts:
                self._set_inputs(inst, self.t0)
        for inst in insts:
            inst.check("fmi2ExitInitializationMode", inst.dll.fmi2ExitInitializationMode(inst.ptr), self.t0)
            inst.state = "stepping"
        for inst in insts:
            self._get_outputs(inst, self.t0)

    def _set_inputs(self, inst: Instance, t: float) -> None:
        """Gather every connected input from the row and set it (one call per type)."""
        for kind, io in inst.ins.items():
            if kind == "Real":
                self.row.take(io.src, None, io.view, "clip")
                if io.scale is not None:
                    np.multiply(io.view, io.scale, io.view)
                if io.shift is not None:
                    np.add(io.view, io.shift, io.view)
            else:
                io.view[:] = self.row.take(io.src)
            inst.check(f"fmi2Set{kind}", getattr(inst.dll, f"fmi2Set{kind}")(inst.ptr, io.vrs, io.n, io.values), t)

    def _get_outputs(self, inst: Instance, t: float) -> None:
        """Get every output (one call per type); Real ones land in the row directly."""
        for kind, io in inst.outs.items():
            inst.check(f"fmi2Get{kind}", getattr(inst.dll, f"fmi2Get{kind}")(inst.ptr, io.vrs, io.n, io.values), t)
            if kind != "Real":
                self.row[io.row] = io.view

    # -- stepping ----------------------------------------------------------------------------------

    def time_at(self, k: int) -> float:
        """t_k: (t0_ns + k h_ns) / 1e9 on a whole-nanosecond grid (libcosim's arithmetic), else t0 + k h."""
        if self.grid is None:
            return self.t0 + k * self.h
        t0_ns, h_ns = self.grid
        return (t0_ns + k * h_ns) / 1e9

    def _actions(self, k: int) -> list[tuple]:
        """(instance, steps now, publishes now, its step size) at base step k, in coupling order.

        A component steps at k % m == 0 (unless its macro step would pass the stop time) and publishes
        its outputs at the end of that macro step, (k + 1) % m == 0."""
        acts = []
        for name in self.order:
            inst = self.instances[name]
            m = inst.step_multiple
            acts.append((inst, k % m == 0 and k + m <= self.n_steps, (k + 1) % m == 0,
                         self.time_at(k + m) - self.time_at(k)))
        return acts

    def run_steps(self, k_end: int, stop_flag: list | None = None, after_step=None,
                  observers: Sequence[tuple] = ()) -> int:
        """Advance from step self.k to k_end (exclusive). Returns the steps done; raises FmuError.

        After step k: every ``(fn, decimation)`` of ``observers`` with k % decimation == 0 gets
        fn(t_k, row), then ``after_step(k, t_k)``; ``stop_flag[0]`` true ends the loop."""
        observers = tuple(observers)
        flag = stop_flag if stop_flag is not None else [False]
        k_start = self.k
        # the generated loop covers every step whose macro steps all end by the stop time
        k_fast = min(k_end, self.n_steps - max(i.step_multiple for i in self.instances.values()) + 1)
        if self.k < k_fast:
            self._run_compiled(k_fast, flag, after_step, observers)
        while self.k < k_end and not flag[0]:  # the last few steps of a multi-rate system
            self._step_general(self._actions(self.k))
            self.k += 1
            self.time = self.time_at(self.k)
            for fn, dec in observers:
                if self.k % dec == 0:
                    fn(self.time, self.row)
            if after_step is not None:
                after_step(self.k, self.time)
        return self.k - k_start

    def _step_general(self, acts) -> None:
        t, t_next = self.time_at(self.k), self.time_at(self.k + 1)
        if self.coupling == "jacobi":
            for inst, stepping, _, _ in acts:
                if stepping:
                    self._set_inputs(inst, t)
            for inst, stepping, _, hc in acts:
                if stepping:
                    inst.check("fmi2DoStep", inst.dll.fmi2DoStep(inst.ptr, t, hc, 1), t)
            for inst, _, finishing, _ in acts:
                if finishing:
                    self._get_outputs(inst, t_next)
        else:
            for inst, stepping, finishing, hc in acts:
                if stepping:
                    self._set_inputs(inst, t)
                    inst.check("fmi2DoStep", inst.dll.fmi2DoStep(inst.ptr, t, hc, 1), t)
                if finishing:
                    self._get_outputs(inst, t_next)

    def _run_compiled(self, k_end: int, flag: list, after_step, observers: tuple = ()) -> int:
        """Run the generated loop (see :meth:`_compile_loop`) from self.k to k_end."""
        key = tuple((id(fn), dec) for fn, dec in observers)
        if getattr(self, "_loop_key", None) != key:
            self._loop = self._compile_loop(observers)
            self._loop_key = key
        k_start = self.k
        box = [k_start]
        try:
            self._loop(k_start, k_end, flag, after_step, box)
        finally:
            self.k = box[0]
            self.time = self.time_at(self.k)
        return self.k - k_start

    def _compile_loop(self, observers: tuple = ()):
        """Generate the step loop for this system: unrolled per component, every name a fast local.

        This is the project's hot path: per component and step it does one numpy gather, one
        fmi2SetReal, one fmi2DoStep and one fmi2GetReal (straight into the shared row) and three status
        compares, nothing else. Integer/Boolean I/O, when present, adds one call each way. With step
        multiples the body has one branch per phase of their least common multiple (see _actions).
        """
        env: dict[str, Any] = {"take": self.row.take, "put": self.row.__setitem__, "t0": self.t0, "h": self.h,
                               "tc": ctypes.c_double(), "one": ctypes.c_int(1), "hc": ctypes.c_double(self.h)}
        if self.grid is not None:
            env["T0"], env["HN"] = self.grid

        def time_of(expr: str) -> str:
            """Source of t at base step ``expr`` (see time_at)."""
            return f"(T0 + ({expr}) * HN) / 1e9" if self.grid is not None else f"t0 + ({expr}) * h"

        sets, steps, gets = [], [], []
        for i, name in enumerate(self.order):
            inst = self.instances[name]
            env[f"inst{i}"] = inst
            env[f"ptr{i}"] = inst.cptr
            env[f"step{i}"] = inst.raw.fmi2DoStep
            m = inst.step_multiple
            env[f"hc{i}"] = ctypes.c_double(m * self.h)
            code = []
            for j, (kind, io) in enumerate(inst.ins.items()):
                v = f"{i}_{j}"
                env.update({f"src{v}": io.src, f"view{v}": io.view, f"set{v}": getattr(inst.raw, f"fmi2Set{kind}"),
                            f"ivr{v}": io.vrs, f"nin{v}": ctypes.c_size_t(io.n), f"ival{v}": io.values})
                if kind == "Real":
                    code.append(f"take(src{v}, None, view{v}, 'clip')")
                    if io.scale is not None:
                        env[f"scale{v}"], env["mul"] = io.scale, np.multiply
                        code.append(f"mul(view{v}, scale{v}, view{v})")
                    if io.shift is not None:
                        env[f"shift{v}"], env["add"] = io.shift, np.add
                        code.append(f"add(view{v}, shift{v}, view{v})")
                else:
                    code.append(f"view{v}[:] = take(src{v})")
                code += [f"st = set{v}(ptr{i}, ivr{v}, nin{v}, ival{v})",
                         f"if st > 1: inst{i}.check('fmi2Set{kind}', st, t)"]
            sets.append(code)
            if m == 1:  # the shared step size, updated once per step
                steps.append([f"st = step{i}(ptr{i}, tc, hc, one)"])
            else:
                steps.append(([f"hc{i}.value = {time_of(f'k + {m}')} - t"] if self.grid is not None else [])
                             + [f"st = step{i}(ptr{i}, tc, hc{i}, one)"])
            steps[-1].append(f"if st > 1: inst{i}.check('fmi2DoStep', st, t)")
            code = []
            for j, (kind, io) in enumerate(inst.outs.items()):
                v = f"{i}_{j}"
                env.update({f"get{v}": getattr(inst.raw, f"fmi2Get{kind}"), f"ovr{v}": io.vrs,
                            f"nout{v}": ctypes.c_size_t(io.n), f"oval{v}": io.values, f"oview{v}": io.view,
                            f"orow{v}": io.row})
                code += [f"st = get{v}(ptr{i}, ovr{v}, nout{v}, oval{v})",
                         f"if st > 1: inst{i}.check('fmi2Get{kind}', st, t + h)"]
                if kind != "Real":
                    code.append(f"put(orow{v}, oview{v})")
            gets.append(code)
        obs_lines = []
        for j, (fn, dec) in enumerate(observers):
            env[f"obs{j}"] = fn
            env["row"] = self.row
            call = f"obs{j}(tk, row)"
            obs_lines.append(call if dec == 1 else f"if k % {int(dec)} == 0: {call}")
        ms = [self.instances[n].step_multiple for n in self.order]
        period = math.lcm(*ms)

        def phase(p: int) -> list[str]:
            on = [p % m == 0 for m in ms]
            end = [(p + 1) % m == 0 for m in ms]
            if self.coupling == "jacobi":
                lines = [ln for i, c in enumerate(sets) if on[i] for ln in c]
                lines += [ln for i, c in enumerate(steps) if on[i] for ln in c]
                lines += [ln for i, c in enumerate(gets) if end[i] for ln in c]
            else:
                lines = [ln for i in range(len(ms))
                         for ln in (sets[i] + steps[i] if on[i] else []) + (gets[i] if end[i] else [])]
            return lines or ["pass"]

        if period == 1:
            body = phase(0)
        else:
            body = ["ph = k % " + str(period)]
            for p in range(period):
                body.append(("if" if p == 0 else "elif") + f" ph == {p}:")
                body += [f"    {ln}" for ln in phase(p)]
        defaults = ", ".join(f"{n}={n}" for n in env)
        src = "\n".join(
            [f"def loop(k, k_end, flag, after, box, {defaults}):",
             "    while k < k_end:",
             f"        t = {time_of('k')}",
             "        tc.value = t"]
            + ([f"        tk = {time_of('k + 1')}", "        hc.value = tk - t"] if self.grid is not None
               else ["        tk = t + h"])
            + [f"        {ln}" for ln in body]
            + ["        k += 1",
               "        box[0] = k"]
            + [f"        {ln}" for ln in obs_lines]
            + ["        if after is not None:",
               "            after(k, tk)",
               "        if flag[0]:",
               "            break"])
        scope: dict[str, Any] = {}
        exec(compile(src, f"<fourd_cosim step loop {self.coupling}>", "exec"), dict(env), scope)
        self.loop_source = src
        return scope["loop"]

    # -- shutdown ----------------------------------------------------------------------------------

    def close(self) -> None:
        """Terminate healthy instances, free all, remove the extracted FMUs. Safe to call twice."""
        for inst in list(self.instances.values()):
            try:
                inst.shutdown()
            except Exception as exc:
                log.warning("%s: shutdown failed: %s", inst.name, exc)
        self.instances.clear()
        if self._tmp:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self) -> "Master":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _ns_grid(t0: float, h: float) -> tuple[int, int] | None:
    """(t0, h) in whole nanoseconds when both are exactly that (0.02 s is), else None.

    On that grid t_k = (t0_ns + k h_ns) / 1e9 is the double nearest the exact time, and the step passed
    to the FMUs is h_k = t_(k+1) - t_k, so that t_k + h_k == t_(k+1) exactly: libcosim's arithmetic
    (integer-nanosecond time points converted by one division), hence bit-identical results with it.
    """
    t0_ns, h_ns = round(t0 * 1e9), round(h * 1e9)
    if h_ns > 0 and h_ns / 1e9 == h and t0_ns / 1e9 == t0 and abs(t0_ns) + h_ns < 2**52:
        return t0_ns, h_ns
    return None


def _count_steps(t0: float, stop: float, h: float) -> int:
    """Number of whole communication steps in [t0, stop] (never beyond stop; 1e-9 relative slack)."""
    if not (math.isfinite(t0) and math.isfinite(stop)) or stop <= t0:
        raise ValueError(f"stop_time: expected a time after start_time {t0!r} s, got {stop!r}")
    n = math.floor((stop - t0) / h * (1 + 1e-12) + 1e-9)
    if n < 1:
        raise ValueError(f"stop_time: {stop!r} s leaves no whole step of {h!r} s after start_time {t0!r} s")
    return n


# ---- running a system with observers, commands, pacing and signals ------------------------------


class _Pacer:
    """Keeps sim time at ``factor`` x wall time by sleeping when ahead; records the worst lag."""

    def __init__(self, factor: float, t0: float):
        if not (factor > 0 and math.isfinite(factor)):
            raise ValueError(f"realtime: expected a positive factor, got {factor!r}")
        self.factor, self.t0 = factor, t0
        self.wall0 = _time.perf_counter()
        self.max_lag = 0.0

    def __call__(self, sim_time: float) -> float:
        """Sleep until ``sim_time`` is due; returns the current lag (s, >= 0)."""
        due = self.wall0 + (sim_time - self.t0) / self.factor
        ahead = due - _time.perf_counter()
        if ahead > 0.001:
            _time.sleep(ahead)
            return 0.0
        lag = max(0.0, -ahead)
        if lag > self.max_lag:
            self.max_lag = lag
        return lag


@dataclass
class _Signals:
    """SIGINT/SIGTERM handlers that ask the loop to stop after the current step."""

    flag: list = field(default_factory=lambda: [False])
    signum: int | None = None
    _old: dict = field(default_factory=dict)

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)

    def _handler(self, signum, frame) -> None:
        self.signum = signum
        self.flag[0] = True

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()


def run(system, observers: Iterable[Observer] = (), *, coupling: str = "gauss-seidel",
        order: Sequence[str] | None = None, commands: CommandQueue | None = None,
        realtime: float | None = None, out_dir: str | None = None, scenario: Any = None,
        handle_signals: bool = True, extra: dict | None = None, stop_time: float | None = None) -> RunResult:
    """Run ``system`` from start to stop time. Never raises for an FMU failure: see RunResult.status.

    Bad arguments or a bad system (unknown connector, unknown parameter, wrong type) raise ValueError
    before anything runs. SIGINT/SIGTERM finish the current step and end with status "interrupted".
    """
    observers = list(observers)
    for obs in observers:
        dec = getattr(obs, "decimation", 1)
        if not isinstance(dec, int) or dec < 1:
            raise ValueError(f"observer {type(obs).__name__}: decimation must be an integer >= 1, got {dec!r}")
    pacer_factor = realtime
    if realtime is not None and not (realtime > 0 and math.isfinite(realtime)):
        raise ValueError(f"realtime: expected a positive factor, got {realtime!r}")
    wall0 = _time.perf_counter()
    master = Master(system, coupling=coupling, order=order, stop_time=stop_time)
    log_sinks = [obs.log for obs in observers if callable(getattr(obs, "log", None))]

    def sink(instance: str, level: str, message: str) -> None:
        for fn in log_sinks:
            try:
                fn(master.time, instance, level, message)
            except Exception:
                log.exception("observer log() failed")

    master.sinks.append(sink)
    signals = _Signals()
    if handle_signals:
        signals.install()
    status, error, started = "finished", None, []
    pacer = None
    requested: list[tuple[str, str]] = []

    def request_stop(req_status: str, reason: str) -> None:
        """RunInfo.request_stop: end after the current step with ``req_status`` (the first request wins)."""
        if req_status not in STOP_STATUSES:
            raise ValueError(f"request_stop: status {req_status!r}, expected one of "
                             f"{', '.join(STOP_STATUSES)}")
        if not requested:
            requested.append((req_status, str(reason)))
            signals.flag[0] = True

    try:
        info = RunInfo(columns=tuple(master.columns), step_size=master.h, start_time=master.t0,
                       stop_time=master.time_at(master.n_steps), out_dir=out_dir, scenario=scenario,
                       extra={"coupling": coupling, "order": list(master.order), "realtime": realtime,
                              "components": {n: str(i.fmu_path) for n, i in master.instances.items()},
                              **(extra or {})}, stop_request=request_stop)
        for obs in observers:
            obs.start(info)
            started.append(obs)
        master.initialize()
        row = master.row
        steppers = tuple((obs.step, obs.decimation) for obs in observers)
        for fn, _ in steppers:
            fn(master.t0, row)
        if pacer_factor is not None:
            pacer = _Pacer(pacer_factor, master.t0)
        after = _make_after_step(master, commands, pacer, sink)
        if not requested:
            master.run_steps(master.n_steps, signals.flag, after, steppers)
        if requested:
            status, error = requested[0]
            sink("master", "error", f"{status}: {error}")
        elif signals.flag[0] and master.k < master.n_steps:  # a signal during the last step changes nothing
            status = "interrupted"
            sink("master", "warning", f"interrupted by signal {signals.signum} at t={master.time:.6g} s")
    except FmuError as exc:
        status, error = "error", str(exc)
        sink("master", "error", error)
    except KeyboardInterrupt:
        status = "interrupted"
    except OSError as exc:  # an output could not be written (disk full ...): a clean stop, said in one line
        status, error = "error", f"{type(exc).__name__}: {exc}"
        sink("master", "error", error)
    except Exception as exc:
        status, error = "error", f"{type(exc).__name__}: {exc}"
        log.exception("run failed")
    finally:
        master.close()
        reason = status if status in ("finished", "interrupted") else f"{status}: {error}"
        for obs in started:
            try:
                obs.stop(reason)
            except Exception:
                log.exception("observer %s stop() failed", type(obs).__name__)
        signals.restore()
    return RunResult(status=status, steps=master.k, final_time=master.time_at(master.k),
                     wall_time=_time.perf_counter() - wall0, error=error, start_time=master.t0,
                     max_lag=pacer.max_lag if pacer else 0.0)


def _make_after_step(master: Master, commands: CommandQueue | None, pacer, sink):
    """The per-step callback (commands, pacing), or None when there is nothing to do."""
    if commands is None and pacer is None:
        return None
    control = _Control(master)
    warn = [1.0]

    def after(k: int, t: float) -> None:
        if commands is not None:
            pending = commands.drain()
            if pending:
                control.time = t
                for cmd in pending:
                    try:
                        cmd(control)
                    except Exception as exc:
                        sink("master", "warning", f"command failed at t={t:.6g} s: {exc}")
        if pacer is not None:
            lag = pacer(t)
            if lag > warn[0]:
                sink("master", "warning", f"running {lag:.2f} s behind real time at t={t:.6g} s")
                warn[0] = lag * 2

    return after
