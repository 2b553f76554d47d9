"""Run results: ``results.csv`` (every communication step), ``summary.json`` and the tracking metrics.

:class:`ResultsWriter` is an observer (``fourd_cosim.observer``). It writes rows in blocks, each block
flushed to the OS, so after an interrupt the file holds complete lines up to the last written block
and, once the master calls ``stop("interrupted")``, up to the last completed step. ``summary.json`` is
written at start (``"completed": false``) and rewritten at stop with the metrics of
:func:`compute_metrics`, defined in ``docs/scenarios.md``.
"""

from __future__ import annotations

import json
import math
import os
import queue
import threading
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

RESULTS_CSV = "results.csv"
SUMMARY_JSON = "summary.json"
EVENTS_LOG = "events.log"
CONTROLS = ("elevator", "aileron", "rudder", "throttle")
ATTITUDES = ("phi", "theta", "psi")

Table = Mapping[str, np.ndarray]


def _format_python(block: np.ndarray) -> bytes:
    """CSV lines of a block with ``repr`` (shortest round-trip form)."""
    return "".join(",".join(map(repr, r)) + "\n" for r in block.tolist()).encode()


def _format_arrow(block: np.ndarray) -> bytes:
    """The same shortest round-trip text, formatted by Arrow's C++ CSV writer (GIL released)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    cols = np.ascontiguousarray(block.T)
    table = pa.Table.from_arrays([pa.array(c) for c in cols], names=[f"c{i}" for i in range(len(cols))])
    sink = pa.BufferOutputStream()
    pacsv.write_csv(table, sink, pacsv.WriteOptions(include_header=False, quoting_style="none",
                                                    batch_size=max(1, len(block))))
    return sink.getvalue().to_pybytes()


def _formatter():
    try:
        import pyarrow.csv  # noqa: F401  (rerun-sdk depends on pyarrow)
        return _format_arrow
    except ImportError:
        return _format_python


class ResultsWriteError(OSError):
    """results.csv could not be written (disk full, file too large): the run stops, the rows before stay."""


class ResultsWriter:
    """Observer writing ``results.csv`` (``time`` then ``<instance>.<variable>``, full float precision)
    and ``summary.json`` into ``out_dir`` (default: the run's ``RunInfo.out_dir``).

    The step loop only copies the row into a block; full blocks are formatted and written by a
    background thread (Arrow's formatter releases the GIL), so the master is not slowed down."""

    def __init__(self, out_dir: str | Path | None = None, scenario: Any = None, decimation: int = 1,
                 block_rows: int = 2000) -> None:
        if decimation < 1 or block_rows < 1:
            raise ValueError(f"decimation = {decimation}, block_rows = {block_rows}: expected integers >= 1")
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.scenario = scenario
        self.decimation = decimation
        self.block_rows = block_rows
        self._file = None
        self._blocks: list[np.ndarray] = []
        self._messages: list[dict[str, Any]] = []
        self._events = None
        self._format = _formatter()

    # -- observer protocol --
    def start(self, run: Any) -> None:
        """Open the files, write the header and a provisional summary, start the writer thread."""
        out = self.out_dir or (Path(run.out_dir) if run.out_dir else None)
        if out is None:
            raise ValueError("ResultsWriter needs an output directory (out_dir or RunInfo.out_dir)")
        out.mkdir(parents=True, exist_ok=True)
        self.out_dir = out
        if self.scenario is None:
            self.scenario = run.scenario
        self.run = run
        self.columns = ["time", *run.columns]
        self._block = np.empty((self.block_rows, len(self.columns)))
        self._n = 0
        self._rows = 0
        self._blocks = []
        self._messages = []
        self._error: BaseException | None = None
        self._file = open(out / RESULTS_CSV, "wb")
        header = (",".join(self.columns) + "\n").encode()
        self._file.write(header)
        self._file.flush()
        self._good_bytes, self._good_rows = len(header), 0  # what is on disk in complete lines
        self._events = open(out / EVENTS_LOG, "w", encoding="utf-8")
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._writer, name="results-writer", daemon=True)
        self._thread.start()
        self._write_summary(completed=False, reason="running", metrics=None, metrics_error=None)

    def step(self, time: float, values: np.ndarray) -> None:
        """Copy one row into the current block; hand the block to the writer thread when it is full."""
        row = self._block[self._n]
        row[0] = time
        row[1:] = values
        self._n += 1
        if self._n == self.block_rows:
            self._hand_over()

    def log(self, time: float, instance: str, level: str, message: str) -> None:
        """FMU and master messages: one line each in events.log; warnings and errors also in the summary."""
        if self._events is not None:
            self._events.write(f"{time!r}\t{instance}\t{level}\t{message}\n")
            self._events.flush()
        if level in ("warning", "error") and len(self._messages) < 200:
            self._messages.append({"time": time, "instance": instance, "level": level, "message": message})

    def stop(self, reason: str) -> None:
        """Write the last rows, close the CSV and write the final summary with the metrics."""
        if self._file is None:
            return
        self._hand_over(check=False)
        self._queue.put(None)
        self._thread.join()
        try:
            self._file.close()
        except OSError:  # the buffer of a failed write: dropped, the file is cut back below
            pass
        self._file = None
        if self._error is not None:  # keep, and summarise, only the rows on disk
            os.truncate(self.out_dir / RESULTS_CSV, self._good_bytes)
            self._rows = self._good_rows
            self._blocks = [np.concatenate(self._blocks)[: self._good_rows]] if self._blocks else []
        if self._events is not None:
            self._events.close()
            self._events = None
        data = np.concatenate(self._blocks) if self._blocks else np.empty((0, len(self.columns)))
        metrics, error = None, None
        try:
            metrics = compute_metrics((self.columns, data), self.scenario)
        except (KeyError, ValueError) as exc:
            error = f"{type(exc).__name__}: {exc}"
        if self._error is not None:
            error = f"writing {RESULTS_CSV} failed: {self._error}"
        self._write_summary(completed=(reason == "finished" and self._error is None), reason=reason,
                            metrics=metrics, metrics_error=error)

    # -- internals --
    def _hand_over(self, check: bool = True) -> None:
        if check and self._error is not None:  # stop the run cleanly: the master ends it with status "error"
            raise ResultsWriteError(f"writing {self.out_dir / RESULTS_CSV} failed ({self._error}); "
                                    f"the first {self._good_rows} rows are kept")
        if self._n == 0:
            return
        block = self._block[: self._n]
        self._blocks.append(block)
        self._rows += self._n
        self._queue.put(block)
        self._block = np.empty((self.block_rows, len(self.columns)))
        self._n = 0

    def _writer(self) -> None:
        while True:
            block = self._queue.get()
            if block is None:
                return
            if self._error is not None:
                continue
            try:
                data = self._format(block)
                self._file.write(data)
                self._file.flush()
                self._good_bytes += len(data)
                self._good_rows += len(block)
            except BaseException as exc:      # the next hand-over stops the run; stop() cuts the file back
                self._error = exc
                try:
                    os.ftruncate(self._file.fileno(), self._good_bytes)  # no partial line, even if killed now
                except OSError:
                    pass

    def _write_summary(self, completed: bool, reason: str, metrics: Any, metrics_error: str | None) -> None:
        s = self.scenario
        last = float(self._blocks[-1][-1, 0]) if self._blocks else None
        summary = {
            "completed": completed,
            "reason": reason,
            "steps": self._rows,
            "final_time": last,
            "start_time": self.run.start_time,
            "stop_time": self.run.stop_time,
            "step_size": self.run.step_size,
            "columns": len(self.columns),
            "scenario": None if s is None else {
                "name": s.name, "source": s.source, "controller": s.controller, "aircraft": s.aircraft,
                "turbulence": {"intensity": s.turbulence.intensity, "seed": s.turbulence.seed},
                "wind": None if getattr(s, "wind", None) is None else s.wind.parameters(),   # [wind], SI
                "waypoints": [[w.north, w.east, w.altitude, w.time] for w in s.waypoints],
            },
            "departure": (getattr(self.run, "extra", None) or {}).get("departure"),  # envelope.py
            "metrics": metrics,
            "metrics_error": metrics_error,
            "messages": self._messages,
        }
        write_json(self.out_dir / SUMMARY_JSON, summary)

def _clean(obj: Any) -> Any:
    """JSON-safe copy: NaN/inf → null, numpy scalars → Python numbers."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_json(path: Path, obj: Any) -> None:
    """Write atomically (temporary file + rename), so a reader never sees half a file."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


# ---- reading ---------------------------------------------------------------------------------------------

def read_results(path: str | Path) -> tuple[list[str], np.ndarray]:
    """``results.csv`` (or its directory) → (columns including "time", array of shape (rows, columns)).

    A last line without its newline (a writer killed mid-line) is ignored."""
    p = Path(path)
    if p.is_dir():
        p = p / RESULTS_CSV
    raw = p.read_bytes()
    head, sep, rest = raw.partition(b"\n")
    if not sep:
        raise ValueError(f"{p}: no complete header line")
    columns = head.decode("utf-8").split(",")
    body = rest[: rest.rfind(b"\n") + 1]            # drop an unterminated last line
    if not body.strip():
        return columns, np.empty((0, len(columns)))
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:
        data = np.loadtxt(body.decode().splitlines(), delimiter=",", ndmin=2)
    else:
        names = [f"c{i}" for i in range(len(columns))]
        opts = pacsv.ConvertOptions(column_types={n: pa.float64() for n in names})
        try:
            table = pacsv.read_csv(pa.BufferReader(body), read_options=pacsv.ReadOptions(column_names=names),
                                   convert_options=opts)
        except pa.ArrowInvalid as exc:
            raise ValueError(f"{p}: {exc}") from None
        data = np.column_stack([table.column(i).to_numpy() for i in range(len(names))])
    if data.shape[1] != len(columns):
        raise ValueError(f"{p}: {data.shape[1]} values per row, expected {len(columns)} (header)")
    return columns, data


def as_table(table: Table | tuple[Sequence[str], np.ndarray]) -> dict[str, np.ndarray]:
    """A name → column mapping from a mapping or a (columns, data) pair."""
    if isinstance(table, tuple):
        columns, data = table
        return {c: data[:, i] for i, c in enumerate(columns)}
    return {k: np.asarray(v, dtype=float) for k, v in table.items()}


# ---- metrics -----------------------------------------------------------------------------------------------

def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def wrap_angle(x: np.ndarray) -> np.ndarray:
    """Angles folded into [-pi, pi)."""
    return (np.asarray(x) + np.pi) % (2.0 * np.pi) - np.pi


def _waypoints(scenario: Any) -> list[tuple[float, float, float, float]]:
    if scenario is None:
        return []
    wps = getattr(scenario, "waypoints", scenario)
    return [(w.north, w.east, w.altitude, w.time) if hasattr(w, "north") else tuple(w) for w in wps]


def eta_errors(t: np.ndarray, pos: np.ndarray, waypoints: Sequence[tuple[float, float, float, float]]) -> list[dict]:
    """Per waypoint: the time of closest 3-D approach within the waypoint's window (midpoints between
    neighbouring arrival times; between samples by a parabola through the squared distances) and its
    difference from the planned time (positive = late). ``None`` when the run ended before the window closed."""
    out = []
    times = [w[3] for w in waypoints]
    for i, (n, e, alt, tp) in enumerate(waypoints):
        lo = -math.inf if i == 0 else 0.5 * (times[i - 1] + tp)
        hi = math.inf if i == len(waypoints) - 1 else 0.5 * (tp + times[i + 1])
        entry: dict[str, Any] = {"waypoint": i + 1, "planned_time": tp, "passage_time": None,
                                 "eta_error": None, "miss_distance": None}
        reached = t.size and (t[-1] >= hi if math.isfinite(hi) else t[-1] > tp)
        mask = (t >= lo) & (t <= hi)
        if reached and mask.any():
            tw = t[mask]
            d2 = np.sum((pos[mask] - np.array([n, e, alt])) ** 2, axis=1)
            k = int(np.argmin(d2))
            tk, dk2 = float(tw[k]), float(d2[k])
            if 0 < k < len(tw) - 1:
                # d^2 is quadratic in t for locally straight flight: the parabola through k-1, k, k+1
                # gives the closest approach between samples (exact for uniform straight motion)
                (t0, t1, t2), (y0, y1, y2) = tw[k - 1:k + 2], d2[k - 1:k + 2]
                den = (t0 - t1) * (t0 - t2) * (t1 - t2)
                a = (t2 * (y1 - y0) + t1 * (y0 - y2) + t0 * (y2 - y1)) / den
                b = (t2 * t2 * (y0 - y1) + t1 * t1 * (y2 - y0) + t0 * t0 * (y1 - y2)) / den
                if a > 0:
                    tv = -b / (2 * a)
                    if t0 <= tv <= t2:
                        c = y1 - a * t1 * t1 - b * t1
                        tk, dk2 = float(tv), max(0.0, float(c - b * b / (4 * a)))
            entry.update(passage_time=tk, eta_error=tk - tp, miss_distance=math.sqrt(dk2))
        out.append(entry)
    return out


def compute_metrics(table: Table | tuple[Sequence[str], np.ndarray], scenario: Any = None,
                    aircraft: str = "aircraft", guidance: str = "guidance") -> dict[str, Any]:
    """Tracking metrics of one run (SI: m, s, rad), each section present when its columns are.

    horizontal error e_h = |(n, e) - (n_ref, e_ref)|; vertical e_v = altitude - (-down_ref);
    attitude errors φ - φ_ref, θ - θ_ref, wrap(ψ - ψ_ref); ETA errors from :func:`eta_errors`;
    control usage of the actual surface/throttle positions about their initial (trim) values."""
    tab = as_table(table)
    if "time" not in tab:
        raise KeyError("no 'time' column")
    t = tab["time"]
    if t.size == 0:
        raise ValueError("no samples")
    col = lambda inst, var: tab.get(f"{inst}.{var}")        # noqa: E731
    m: dict[str, Any] = {"samples": int(t.size), "duration": float(t[-1] - t[0])}
    n, e, alt = col(aircraft, "north"), col(aircraft, "east"), col(aircraft, "altitude")
    nr, er, dr = col(guidance, "north_ref"), col(guidance, "east_ref"), col(guidance, "down_ref")
    if n is not None and e is not None and nr is not None and er is not None:
        eh = np.hypot(n - nr, e - er)
        m["horizontal_error"] = {"max": float(eh.max()), "rms": _rms(eh), "final": float(eh[-1])}
    if alt is not None and dr is not None:
        ev = alt + dr
        m["vertical_error"] = {"max_abs": float(np.abs(ev).max()), "rms": _rms(ev), "mean": float(ev.mean()),
                               "final": float(ev[-1])}
    att = {}
    for a in ATTITUDES:
        x, xr = col(aircraft, a), col(guidance, f"{a}_ref")
        if x is not None and xr is not None:
            err = wrap_angle(x - xr) if a == "psi" else x - xr
            att[a] = {"max_abs": float(np.abs(err).max()), "rms": _rms(err)}
    if att:
        m["attitude_error"] = att
    wps = _waypoints(scenario)
    if wps and n is not None and e is not None and alt is not None:
        m["eta_error"] = eta_errors(t, np.column_stack([n, e, alt]), wps)
    usage = {}
    for c in CONTROLS:
        u = col(aircraft, c)
        if u is None:
            continue
        dev = u - u[0]
        rate = np.diff(u) / np.diff(t) if t.size > 1 else np.empty(0)
        usage[c] = {"max_abs_deviation": float(np.abs(dev).max()), "rms_deviation": _rms(dev),
                    "rms_rate": _rms(rate) if rate.size else 0.0, "total_variation": float(np.abs(np.diff(u)).sum())}
    if usage:
        m["control_usage"] = usage
    return m
