"""Cost of the envelope monitor: the default flight run side by side with and without it (one process).

    python benchmarks/bench_envelope.py [--repeats N]

Prints the wall time of each run and the ratio (docs/scenarios.md, "Departure limits").
"""

from __future__ import annotations

import argparse
import statistics
import time

from fourd_cosim.build import build_all
from fourd_cosim.envelope import EnvelopeMonitor
from fourd_cosim.master import run
from fourd_cosim.scenario import default_scenario
from fourd_cosim.system import system_from_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    scn = default_scenario()
    system = system_from_scenario(scn, build_all())
    times: dict[str, list[float]] = {"without": [], "with": []}
    for _ in range(args.repeats):
        for label in ("without", "with"):
            observers = [EnvelopeMonitor.for_scenario(scn)] if label == "with" else []
            t0 = time.perf_counter()
            res = run(system, observers, scenario=scn, handle_signals=False)
            times[label].append(time.perf_counter() - t0)
            assert res.status == "finished", res
    steps = res.steps
    for label, ts in times.items():
        print(
            f"{label:>7} monitor: median {statistics.median(ts):.3f} s for {steps} steps "
            f"({statistics.median(ts) / steps * 1e6:.1f} us/step)"
        )
    ratio = statistics.median(times["with"]) / statistics.median(times["without"])
    extra = (statistics.median(times["with"]) - statistics.median(times["without"])) / steps * 1e6
    print(f"ratio with/without: {ratio:.3f} ({extra:+.1f} us/step)")


if __name__ == "__main__":
    main()
