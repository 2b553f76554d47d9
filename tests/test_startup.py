"""`fourd-cosim fly` imports only what it uses: no plotting, Rerun, MAVLink or SciPy unless asked for.

Start-up is most of a short `fly` (docs/performance.md); these libraries cost tenths of a second each.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("matplotlib", "rerun", "pymavlink", "scipy", "control", "mavlink_bridge", "pandas", "polars")

PROBE = """
import json, sys
from fourd_cosim.cli import main
code = main(sys.argv[2:])
print(json.dumps({"code": code, "modules": sorted({m.split('.')[0] for m in sys.modules})}))
"""


def loaded(tmp_path: Path, *argv: str) -> tuple[int, set[str]]:
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, "-", *argv], capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    return out["code"], set(out["modules"])


def test_fly_imports_no_plotting_rerun_mavlink_or_scipy(tmp_path):
    code, modules = loaded(tmp_path, "fly", "--stop-time", "2", "-q", "--out", str(tmp_path / "run"))
    assert code == 0 and (tmp_path / "run" / "results.csv").is_file()
    assert "numpy" in modules and "fmpy" in modules  # the probe sees real imports
    assert not modules & set(HEAVY), sorted(modules & set(HEAVY))


def test_fly_with_parquet_results_imports_no_pandas_or_plotting(tmp_path):
    code, modules = loaded(
        tmp_path, "fly", "--stop-time", "2", "-q", "--format", "parquet", "--out", str(tmp_path / "run")
    )
    assert code == 0 and (tmp_path / "run" / "results.parquet").is_dir()
    assert "pyarrow" in modules and not modules & set(HEAVY), sorted(modules & set(HEAVY))


def test_export_and_fly_ssp_import_no_plotting_rerun_mavlink_or_scipy(tmp_path):
    code, modules = loaded(tmp_path, "export", str(tmp_path / "x"), "--stop-time", "2")
    assert code == 0 and not modules & set(HEAVY), sorted(modules & set(HEAVY))
    code, modules = loaded(tmp_path, "fly", str(tmp_path / "x" / "ssp"), "-q", "--out", str(tmp_path / "r"))
    assert code == 0 and not modules & set(HEAVY), sorted(modules & set(HEAVY))


THREADS_PROBE = """
import os, sys
from fourd_cosim.cli import main
code = main(sys.argv[2:])
tasks = len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else None
print(code, os.environ.get("OPENBLAS_NUM_THREADS"), tasks)
"""


def _fly_threads(tmp_path: Path, env: dict[str, str]) -> tuple[str, str, str]:
    tmp_path.mkdir()
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            THREADS_PROBE,
            "-",
            "fly",
            "--stop-time",
            "2",
            "-q",
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    code, blas, tasks = proc.stdout.split()[-3:]
    assert code == "0"
    return code, blas, tasks


def test_fly_runs_numpy_blas_on_one_thread_unless_the_user_sets_it(tmp_path):
    """OpenBLAS's idle pool spins on the other CPU after numpy's import (docs/performance.md): the
    command asks for one thread; a user's own OPENBLAS_NUM_THREADS wins."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    _, blas, tasks = _fly_threads(tmp_path / "default", env)
    assert blas == "1"
    if tasks != "None":  # Linux: after the run only the main thread is left (the writer's has ended)
        assert tasks == "1"
    _, blas, _ = _fly_threads(tmp_path / "user", {**env, "OPENBLAS_NUM_THREADS": "2"})
    assert blas == "2"
