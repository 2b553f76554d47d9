"""Throughput of campaigns on Dask: flights per second with 1 and 2 workers, and Dask's cost per flight.

    python benchmarks/bench_campaign.py                        # 200 default flights (NID, 420 s, metrics only)
    python benchmarks/bench_campaign.py --flights 6 --stop-time 60    # a quick check that it works

Not a test. Every variant flies the same runs (the built-in default scenario, NID, seeds 1..N, metrics
only: no traces, no results.csv), one variant after the other in this script:

* in-process:  ``fourd_cosim.campaign.fly`` called in a loop in this process: the same flight, metrics
               observer included, without Dask (the reference);
* 1 worker:    ``run_campaign`` on a LocalCluster of one single-threaded worker process;
* 2 workers:   the same with two.

Dask's overhead per flight is measured in pairs, so that a change of the machine's load between the
variants cancels: each of ``--pairs`` flights is flown in-process, then submitted to the 1-worker
cluster and waited for (submission, scheduling, the flight in the worker, the row back: everything a
campaign adds); overhead = median over the pairs of (Dask time / in-process time) - 1. Throughput:
``run_campaign`` over all flights with 1 and with 2 workers (clusters started before the clock starts,
no report written), flights per second = flights / (first submission .. last row); scaling = the ratio.
Both need an idle machine: on a shared one the scaling figure is meaningless.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]

from fourd_cosim import campaign as cp  # noqa: E402


def _spec(flights: int, stop_time: float) -> cp.CampaignSpec:
    return cp.parse_spec(
        {
            "name": "bench",
            "set": {"controller": "NID", "stop_time": stop_time},
            "axes": {"seed": {"range": [1, flights]}},
        },
        "<bench>",
    )


def in_process(runs, fmus, spec) -> list[float]:
    """Wall seconds of each flight flown by fly() in this process."""
    out = []
    for r in runs:
        t0 = time.perf_counter()
        row = cp.fly(cp.Task(r, spec.coupling, None, {}), fmus)
        out.append(time.perf_counter() - t0)
        assert row["status"] == "finished", row
    return out


def _noop(i: int) -> int:
    return i


def paired(runs, fmus, spec, pairs: int) -> list[tuple[float, float]]:
    """(in-process s, through a 1-worker cluster s) per flight, flown one after the other."""
    import distributed

    cluster = cp.local_cluster(1)
    client = distributed.Client(cluster)
    try:
        blobs = cp.fmu_blobs(fmus)
        client.register_plugin(cp._fmu_plugin_class()(blobs), name="fourd-cosim-fmus")
        manifest = {m: (name, sha) for m, (name, sha, _) in blobs.items()}
        client.submit(cp.fly, cp.Task(runs[0], spec.coupling, None, manifest), pure=False).result()  # warm-up
        noop = []
        for i in range(50):
            t0 = time.perf_counter()
            client.submit(_noop, i, pure=False).result()
            noop.append(time.perf_counter() - t0)
        print(
            f"no-op task round trip (submit .. result, 1 worker): median {1000 * statistics.median(noop):.1f} ms"
        )
        out = []
        for r in (runs * (1 + pairs // max(1, len(runs))))[:pairs]:
            t0 = time.perf_counter()
            cp.fly(cp.Task(r, spec.coupling, None, {}), fmus)
            t1 = time.perf_counter()
            row = client.submit(cp.fly, cp.Task(r, spec.coupling, None, manifest), pure=False).result()
            out.append((t1 - t0, time.perf_counter() - t1))
            assert row["status"] == "finished", row
        return out
    finally:
        client.close()
        cluster.close()


def on_dask(spec, prepared, workers: int) -> tuple[float, float, list[float]]:
    """(cluster start-up s, campaign wall s, per-flight wall s measured inside the workers)."""
    import distributed

    t0 = time.perf_counter()
    cluster = cp.local_cluster(workers)
    client = distributed.Client(cluster)
    client.wait_for_workers(workers)
    startup = time.perf_counter() - t0
    try:
        with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
            t1 = time.perf_counter()
            res = cp.run_campaign(spec, tmp, client=client, progress=False, prepared=prepared, report=False)
            wall = time.perf_counter() - t1
            assert res.complete and res.counts["finished"] == res.total, res
            inner = [w for w in cp.read_table(tmp)["wall_time"] if w is not None]
    finally:
        client.close()
        cluster.close()
    return startup, wall, inner


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=200)
    ap.add_argument("--stop-time", type=float, default=420.0, help="s of simulated flight (default 420)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--pairs", type=int, default=40, help="flights of the paired overhead measurement")
    args = ap.parse_args(argv)
    spec = _spec(args.flights, args.stop_time)
    prepared = cp.prepare(spec)
    runs, fmus = prepared
    print(
        f"# bench_campaign: {len(runs)} flights of {args.stop_time:g} s (default scenario, NID, metrics only)"
    )
    print(
        f"# {platform.node()}, {os.cpu_count()} CPUs, python {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.1f} at start"
    )
    in_process(runs[:1], fmus, spec)  # warm-up (imports, first FMU load), as a worker's first flight
    ref = in_process(runs, fmus, spec)
    per_flight = statistics.fmean(ref)
    print(
        f"in-process      {len(ref) / sum(ref):7.3f} flights/s   {per_flight:7.3f} s per flight "
        f"(median {statistics.median(ref):.3f})"
    )
    fps = {}
    for w in args.workers:
        startup, wall, inner = on_dask(spec, prepared, w)
        fps[w] = len(runs) / wall
        line = (
            f"{w} worker(s)     {fps[w]:7.3f} flights/s   {wall / len(runs) * w:7.3f} s per flight per worker "
            f"(in the worker {statistics.fmean(inner):.3f}); cluster start {startup:.1f} s"
        )
        print(line)
    pairs = paired(runs, fmus, spec, args.pairs)
    ratios = [d / p for p, d in pairs]
    extra = [d - p for p, d in pairs]
    print(
        f"paired, {len(pairs)} flights: Dask overhead per flight {100.0 * (statistics.median(ratios) - 1.0):+.1f} % "
        f"(median of the ratios; quartiles {100.0 * (statistics.quantiles(ratios, n=4)[0] - 1.0):+.1f} % .. "
        f"{100.0 * (statistics.quantiles(ratios, n=4)[2] - 1.0):+.1f} %), "
        f"median {1000.0 * statistics.median(extra):+.0f} ms per flight"
    )
    if 1 in fps and 2 in fps:
        print(f"scaling 2 workers / 1 worker: {fps[2] / fps[1]:.2f}x")
    print(f"# load average {os.getloadavg()[0]:.1f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
