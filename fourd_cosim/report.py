"""Comparison of runs (NID vs MPC): a metrics table beside the paper's figures, and the paper's Fig. 5a–f.

:func:`write_comparison` reads run directories written by :class:`fourd_cosim.results.ResultsWriter` and
writes ``comparison.md`` / ``comparison.json`` and six PNGs (matplotlib's Agg canvas, no pyplot state).
Angles are shown in degrees here: this module is display only; the data stay SI.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from fourd_cosim.results import SUMMARY_JSON, as_table, compute_metrics, read_results, wrap_angle, write_json

# The paper's reported tracking performance (Sec. VI, text under Fig. 5): the figures themselves are not
# legible in our copy, so only the numbers stated in the text are given. None = not stated.
PAPER = {
    "NID": {"vertical_max": 120.0, "theta_max_deg": 3.0, "phi_max_deg": 4.0, "psi_max_deg": 2.0},
    # "These values are 50% smaller in the case of the MPC control except for the pitch attitude" (4 deg).
    "MPC": {"vertical_max": 20.0, "theta_max_deg": 4.0, "phi_max_deg": 2.0, "psi_max_deg": 1.0},
}
PAPER_NOTE = ("Paper: Sec. VI text (max altitude error about 120 m NID / 20 m MPC; pitch within 3 deg NID / "
              "4 deg MPC; roll 4 deg and heading 2 deg NID, 50 % smaller with MPC). The horizontal error is "
              "only described (\"MPC decidedly better\"); no number is given.")


class Run:
    """One run loaded for reporting: its name → column table, summary and metrics."""

    def __init__(self, label: str, path: Path) -> None:
        path = Path(path)
        folder = path if path.is_dir() else path.parent
        columns, data = read_results(path)
        self.label, self.folder = label, folder
        self.color = "C0"
        self.table = as_table((columns, data))
        summary_file = folder / SUMMARY_JSON
        self.summary: dict[str, Any] = json.loads(summary_file.read_text()) if summary_file.is_file() else {}
        scen = self.summary.get("scenario") or {}
        self.waypoints = [tuple(w) for w in scen.get("waypoints", [])]
        self.empty = data.shape[0] == 0
        self.reason = self.summary.get("reason", "")
        if self.summary.get("metrics"):
            self.metrics = self.summary["metrics"]
        else:
            self.metrics = {} if self.empty else compute_metrics(self.table, self.waypoints or None)

    def col(self, name: str) -> np.ndarray | None:
        return self.table.get(name)


def _get(m: Mapping[str, Any], *keys: str) -> float | None:
    for k in keys:
        if not isinstance(m, Mapping) or k not in m:
            return None
        m = m[k]
    return m if isinstance(m, (int, float)) else None


def _deg(x: float | None) -> float | None:
    return None if x is None else math.degrees(x)


# (row label, unit, how to get it from a metrics dict, paper key)
ROWS: list[tuple[str, str, Callable[[Mapping[str, Any]], float | None], str | None]] = [
    ("max horizontal error", "m", lambda m: _get(m, "horizontal_error", "max"), None),
    ("RMS horizontal error", "m", lambda m: _get(m, "horizontal_error", "rms"), None),
    ("max abs vertical error", "m", lambda m: _get(m, "vertical_error", "max_abs"), "vertical_max"),
    ("RMS vertical error", "m", lambda m: _get(m, "vertical_error", "rms"), None),
    ("max abs pitch error (theta - theta_ref)", "deg", lambda m: _deg(_get(m, "attitude_error", "theta", "max_abs")), "theta_max_deg"),
    ("max abs roll error (phi - phi_ref)", "deg", lambda m: _deg(_get(m, "attitude_error", "phi", "max_abs")), "phi_max_deg"),
    ("max abs heading error (psi - psi_ref)", "deg", lambda m: _deg(_get(m, "attitude_error", "psi", "max_abs")), "psi_max_deg"),
    ("RMS pitch error", "deg", lambda m: _deg(_get(m, "attitude_error", "theta", "rms")), None),
    ("RMS roll error", "deg", lambda m: _deg(_get(m, "attitude_error", "phi", "rms")), None),
    ("RMS heading error", "deg", lambda m: _deg(_get(m, "attitude_error", "psi", "rms")), None),
    ("RMS elevator rate", "deg/s", lambda m: _deg(_get(m, "control_usage", "elevator", "rms_rate")), None),
    ("RMS aileron rate", "deg/s", lambda m: _deg(_get(m, "control_usage", "aileron", "rms_rate")), None),
    ("RMS rudder rate", "deg/s", lambda m: _deg(_get(m, "control_usage", "rudder", "rms_rate")), None),
    ("throttle total variation", "1", lambda m: _get(m, "control_usage", "throttle", "total_variation"), None),
]


def _fmt(x: float | None) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"


def metrics_table(metrics: Mapping[str, Mapping[str, Any]], paper: bool = True) -> str:
    """A Markdown table: one row per metric, one column per run (and the paper's NID/MPC figures)."""
    labels = list(metrics)
    head = ["metric", "unit", *labels] + (["paper NID", "paper MPC"] if paper else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for label, unit, get, key in ROWS:
        vals = [get(metrics[r]) for r in labels]
        if all(v is None for v in vals) and key is None:
            continue
        row = [label, unit, *(_fmt(v) for v in vals)]
        if paper:
            row += [_fmt(PAPER["NID"].get(key)) if key else "—", _fmt(PAPER["MPC"].get(key)) if key else "—"]
        lines.append("| " + " | ".join(row) + " |")
    etas = {r: metrics[r].get("eta_error") or [] for r in labels}
    n_wp = max((len(v) for v in etas.values()), default=0)
    for i in range(n_wp):
        row = [f"ETA error at waypoint {i + 1}", "s"]
        for r in labels:
            e = etas[r][i] if i < len(etas[r]) else {}
            row.append(_fmt(e.get("eta_error")))
        if paper:
            row += ["—", "—"]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


# ---- plots ------------------------------------------------------------------------------------------------

def _figure(size=(8.0, 4.5)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def _series(run: Run, name: str) -> np.ndarray | None:
    return run.col(name)


def plot_trajectory(runs: list[Run], path: Path) -> Path:
    """Fig. 5a: desired vs flown 3-D trajectory (east, north, altitude) with the waypoints."""
    fig = _figure((7.5, 6.0))
    ax = fig.add_subplot(projection="3d")
    ref = runs[0]
    nr, er, dr = (_series(ref, f"guidance.{v}") for v in ("north_ref", "east_ref", "down_ref"))
    if nr is not None and er is not None and dr is not None:
        ax.plot(er / 1000.0, nr / 1000.0, -dr, "k--", lw=1.5, label="desired")
    for run in runs:
        n, e, a = (_series(run, f"aircraft.{v}") for v in ("north", "east", "altitude"))
        if n is not None and e is not None and a is not None:
            ax.plot(e / 1000.0, n / 1000.0, a, lw=1.0, color=run.color, label=f"flown ({run.label})")
    if ref.waypoints:
        w = np.array(ref.waypoints)
        ax.scatter(w[:, 1] / 1000.0, w[:, 0] / 1000.0, w[:, 2], color="r", marker="o", label="waypoints")
    ax.set_xlabel("east [km]")
    ax.set_ylabel("north [km]")
    ax.set_zlabel("altitude [m]")
    ax.set_title("Fig. 5a  Desired four-dimensional test trajectory")
    ax.legend(loc="upper left", fontsize=8)
    return _save(fig, path)


def _time_plot(runs: list[Run], path: Path, title: str, ylabel: str,
               curves: Callable[[Run], list[tuple[np.ndarray, dict]]]) -> Path:
    fig = _figure()
    ax = fig.add_subplot()
    for run in runs:
        t = run.col("time")
        for y, style in curves(run):
            ax.plot(t, y, **style)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _horizontal(run: Run) -> list[tuple[np.ndarray, dict]]:
    cols = [run.col(c) for c in ("aircraft.north", "aircraft.east", "guidance.north_ref", "guidance.east_ref")]
    if any(c is None for c in cols):
        return []
    return [(np.hypot(cols[0] - cols[2], cols[1] - cols[3]), {"label": run.label, "lw": 1.0, "color": run.color})]


def _vertical(run: Run) -> list[tuple[np.ndarray, dict]]:
    a, d = run.col("aircraft.altitude"), run.col("guidance.down_ref")
    return [] if a is None or d is None else [(a + d, {"label": run.label, "lw": 1.0, "color": run.color})]


def _attitude(name: str) -> Callable[[Run], list[tuple[np.ndarray, dict]]]:
    def curves(run: Run) -> list[tuple[np.ndarray, dict]]:
        out = []
        ref, flown = run.col(f"guidance.{name}_ref"), run.col(f"aircraft.{name}")
        if ref is not None:
            r = np.unwrap(ref) if name == "psi" else ref
            out.append((np.degrees(r), {"label": f"desired ({run.label})", "lw": 1.2, "color": run.color}))
            if flown is not None:
                f = r + wrap_angle(flown - ref) if name == "psi" else flown
                out.append((np.degrees(f), {"label": f"flown ({run.label})", "lw": 0.7, "ls": "--",
                                            "color": run.color}))
        return out
    return curves


def write_comparison(runs: Mapping[str, Path], out_dir: str | Path) -> list[Path]:
    """Table (comparison.md, comparison.json) and Fig. 5a–f PNGs for runs given as label → run directory
    (or results.csv). Returns the written files."""
    if not runs:
        raise ValueError("write_comparison needs at least one run")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    loaded = [Run(label, Path(p)) for label, p in runs.items()]
    for i, run in enumerate(loaded):
        run.color = f"C{i}"
    metrics = {r.label: r.metrics for r in loaded}
    files = []
    md = out / "comparison.md"
    scen = (loaded[0].summary.get("scenario") or {}).get("name", "?")
    notes = "".join(f"Run {r.label} has no data ({r.reason or 'empty results'}).\n\n" for r in loaded if r.empty)
    md.write_text(f"# Tracking comparison: scenario {scen}\n\n" + metrics_table(metrics) + "\n" + notes
                  + PAPER_NOTE + "\n", encoding="utf-8")
    loaded = [r for r in loaded if not r.empty] or loaded[:1]
    files.append(md)
    js = out / "comparison.json"
    write_json(js, {"runs": {r.label: str(r.folder) for r in loaded}, "metrics": metrics, "paper": PAPER})
    files.append(js)
    files.append(plot_trajectory(loaded, out / "fig5a_trajectory.png"))
    files.append(_time_plot(loaded, out / "fig5b_horizontal_error.png", "Fig. 5b  Horizontal plane error",
                            "horizontal error [m]", _horizontal))
    files.append(_time_plot(loaded, out / "fig5c_vertical_error.png", "Fig. 5c  Vertical plane error",
                            "altitude - desired altitude [m]", _vertical))
    files.append(_time_plot(loaded, out / "fig5d_pitch.png", "Fig. 5d  Desired pitch attitude",
                            "theta [deg]", _attitude("theta")))
    files.append(_time_plot(loaded, out / "fig5e_roll.png", "Fig. 5e  Desired roll attitude",
                            "phi [deg]", _attitude("phi")))
    files.append(_time_plot(loaded, out / "fig5f_yaw.png", "Fig. 5f  Desired yaw attitude",
                            "psi [deg]", _attitude("psi")))
    return files
