"""Benchmark: campaigns (cmd_drake.campaign) -- memory per built diagram and runs per second.

1. Memory: the resident set size of this process after each of ``--builds``
   builds + short simulations of ``diagrams/balance_ekf.yaml`` and of
   ``diagrams/balance.yaml`` (garbage collected after each).  A Python
   LeafSystem with an input port is never freed in pydrake 1.51.1, so the
   growth per build is what a worker process accumulates; it decides
   ``--recycle-every``.
2. Throughput: a campaign of ``--runs`` runs of the balance robustness spec
   (EKF, 8 s simulated) on K = 1 and K = 2 local worker processes, wall
   time including the pool's start.

Printed, never asserted.  Run::

    python benchmarks/bench_campaign.py [--builds 20] [--runs 8]
"""

import argparse
import gc
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    import os
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def memory(builds: int):
    from cmd_drake.diagram import build, simulate
    from cmd_drake.scenario import load_scenario
    for name in ("balance_ekf", "balance"):
        scenario = load_scenario(REPO / "diagrams" / f"{name}.yaml")
        simulate(build(scenario), duration=0.2)          # imports, caches
        gc.collect()
        start = rss_mb()
        for k in range(builds):
            result = simulate(build(scenario), duration=0.5, seed=k)
            del result
            gc.collect()
        grown = rss_mb() - start
        print(f"| {name}.yaml | {builds} | {grown:.1f} | {grown / builds:.2f} |")


def throughput(runs: int, workers):
    from cmd_drake.campaign.execute import run_campaign
    from cmd_drake.campaign.spec import load_campaign
    spec = load_campaign(REPO / "diagrams" / "campaigns" / "balance_robustness.yaml", runs=runs)
    for k in workers:
        records = []
        t0 = time.perf_counter()
        run_campaign(spec, range(runs), records.append, workers=k, progress=False)
        wall = time.perf_counter() - t0
        per_run = sum(r["wall_s"] for r in records) / len(records)
        print(f"| {k} | {runs} | {wall:.1f} | {runs / wall:.3f} | {per_run:.2f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--builds", type=int, default=20)
    parser.add_argument("--runs", type=int, default=8)
    args = parser.parse_args()
    print("| scenario | builds | RSS growth (MB) | MB per build |\n|---|---:|---:|---:|")
    memory(args.builds)
    print()
    print("| workers K | runs | wall (s) | runs/s | s per run in a worker |\n"
          "|---:|---:|---:|---:|---:|")
    throughput(args.runs, (1, 2))


if __name__ == "__main__":      # the pool's spawned workers import this file: keep the guard
    main()
