"""FMI runtime conformance fuzz campaign (issue 9): N random call sequences per FMU in child processes.

    python benchmarks/fuzz_fmi.py [--sequences 10000] [--seed 1]

Prints one line per FMU (sequences, calls, rejected calls, rejections without a reason, host crashes,
legal-run mismatches) and exits non-zero if any FMU crashed the host or rejected silently.
"""

from __future__ import annotations

import argparse
import sys
import time

from fourd_cosim.build import build_all
from fourd_cosim.testing.fmi_fuzz import fuzz_fmu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--batch", type=int, default=500)
    args = ap.parse_args()
    bad = False
    print(f"{'FMU':<12} {'sequences':>9} {'calls':>9} {'rejected':>9} {'no reason':>9} {'crashes':>7} "
          f"{'mismatch':>8} {'seconds':>8}")
    for fmu in build_all().values():
        t0 = time.perf_counter()
        r = fuzz_fmu(fmu, args.sequences, seed=args.seed, batch=args.batch)
        dt = time.perf_counter() - t0
        print(f"{fmu.stem:<12} {r.sequences:>9} {r.calls:>9} {r.rejected:>9} {r.rejected_without_reason:>9} "
              f"{r.crashes:>7} {r.reference_mismatches:>8} {dt:>8.1f}", flush=True)
        for f in r.failures[:10]:
            print("   ", f)
        bad |= not r.ok()
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
