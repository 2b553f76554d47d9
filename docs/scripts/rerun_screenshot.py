"""Render a .rrd recording in a headless Rerun viewer and save a PNG (the screenshot in docs/rerun.md).

    fourd-cosim fly -q --out run --rerun run/flight.rrd       # a real flight (or --synthetic below)
    python docs/scripts/rerun_screenshot.py run/flight.rrd docs/img/rerun_flight.png --time 250 --quantize

Needs a Vulkan driver; without a GPU, Mesa's lavapipe: ``apt-get install mesa-vulkan-drivers libvulkan1``.
The viewer is the rerun-sdk wheel's own binary (same version as the file), bound to 127.0.0.1 only,
started in its own process group and killed by that group's id at the end.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def synthetic_flight(path: Path, rows: int = 9000) -> None:
    """The tests' coordinated-turn flight (tests/test_rerun_log.py), for when no real flight is at hand."""
    sys.path[:0] = [str(ROOT), str(ROOT / "tests")]
    from test_rerun_log import drive  # noqa: PLC0415

    drive(path, n=rows)


def screenshot(
    rrd: Path, png: Path, at_time: float | None, size: str = "1920x1080", settle: float = 4.0
) -> None:
    """Open ``rrd`` in a headless viewer, move the time cursor to ``at_time`` s and save ``png``."""
    import rerun_cli
    import rerun.experimental as rx

    exe = Path(rerun_cli.__file__).with_name("rerun")  # the real binary, not the Python wrapper
    port = free_port()
    env = dict(os.environ)
    env.setdefault("WGPU_BACKEND", "vulkan")
    log = open(png.with_suffix(".viewer.log"), "w")
    proc = subprocess.Popen(
        [str(exe), "--headless", "--bind", "127.0.0.1", "--port", str(port), "--window-size", size, str(rrd)],
        start_new_session=True,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        deadline = time.monotonic() + 60
        while True:
            try:
                client = rx.ViewerClient(url)
                client.get_state()
                break
            except Exception as exc:  # viewer still starting
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise SystemExit(f"headless viewer did not start ({exc}); see {log.name}") from None
                time.sleep(0.5)
        time.sleep(settle)  # let it load the file and lay out the blueprint
        if at_time is not None:
            client.set_time("sim_time", duration=float(at_time), play_state="paused")
            time.sleep(settle)
        png.parent.mkdir(parents=True, exist_ok=True)
        client.save_screenshot(str(png))
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        log.close()
        os.unlink(log.name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", type=Path, help="recording to render (written first with --synthetic)")
    ap.add_argument("png", type=Path)
    ap.add_argument("--time", type=float, default=None, help="sim_time of the cursor, s (default: the end)")
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument(
        "--synthetic", action="store_true", help="write the tests' coordinated-turn flight to RRD first"
    )
    ap.add_argument(
        "--quantize", action="store_true", help="256-colour PNG (about 1/4 of the size, for docs/)"
    )
    a = ap.parse_args()
    if a.synthetic:
        synthetic_flight(a.rrd)
    screenshot(a.rrd, a.png, a.time, a.size)
    if a.quantize:
        from PIL import Image

        img = Image.open(a.png).convert("RGB")
        img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(a.png, optimize=True)
    print(f"wrote {a.png}")


if __name__ == "__main__":
    main()
