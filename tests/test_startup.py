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
