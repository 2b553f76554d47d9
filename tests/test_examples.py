"""The shipped examples run as a user runs them: the script as a process, the notebook through a
Jupyter kernel (nbclient), both against the real master and FMUs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def test_quickstart_script_flies_reads_the_metrics_and_plots(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "quickstart.py"), str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "finished, 10000 steps" in proc.stdout
    assert "waypoint 2 (t = 125 s): passed, ETA error" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["metrics"]["eta_error"][1]["status"] == "passed"
    assert sorted(p.name for p in (out / "plots").iterdir()) == [
        "fig5a_trajectory.png",
        "fig5b_horizontal_error.png",
        "fig5c_vertical_error.png",
        "fig5d_pitch.png",
        "fig5e_roll.png",
        "fig5f_yaw.png",
    ]


def test_quickstart_notebook_runs_in_a_kernel(tmp_path):
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(EXAMPLES / "quickstart.ipynb", as_version=4)
    os.environ["QUICKSTART_OUT"] = str(tmp_path / "nb")
    try:
        NotebookClient(
            nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
        ).execute()
    finally:
        os.environ.pop("QUICKSTART_OUT")
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") + "".join(o.get("data", {}).get("text/plain", "")) for o in outputs)
    assert "('finished', 10000)" in text and "'passed'" in text
    assert any("image/png" in o.get("data", {}) for o in outputs)
    assert (tmp_path / "nb" / "plots" / "fig5f_yaw.png").is_file()
