"""Wall time of the main job as a user meets it: the first run on a machine (an
empty numba cache) and the runs after it, and when its first line appears.

    python benchmarks/bench_first_run.py [--cold 2] [--warm 5] [--scenario NAME]
        [--disk-cache on|off|both] [--run-args "..."] [TREE ...]

Each TREE (default: this checkout) is a source tree of cmd_drake, put first on
``PYTHONPATH`` (e.g. a baseline unpacked with ``git archive REV | tar -x -C
DIR``); the trees' runs are interleaved, so that the machine's load falls on
each alike.  A cold run gets a new empty ``NUMBA_CACHE_DIR`` and
``CMD_DRAKE_CACHE``; the warm runs share ones that a first run has filled.
``--disk-cache off`` runs with ``CMD_DRAKE_CACHE=off`` (plans and designs
computed every time, `cmd_drake.disk_cache`), ``both`` each tree both ways.
Printed: the wall time of ``cmd-drake run diagrams/NAME.yaml --out DIR
[RUN-ARGS]`` (default the main job, ``gap_navigation``) as a process (start to
exit), its CPU time (user + system, children included) and the time of its
first line on stderr or stdout.  Numbers are printed, never asserted.
"""

import argparse
import os
import resource
import select
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run_once(tree: Path, cache: Path, out: Path, disk_cache: bool = True,
             scenario: str = "gap_navigation", run_args=()):
    """(wall s, CPU s, first line s) of one run (default the main job)."""
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache), MPLBACKEND="Agg",
               CMD_DRAKE_CACHE=str(cache / "cmd_drake") if disk_cache else "off")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "cmd_drake", "run",
                             str(tree / "diagrams" / f"{scenario}.yaml"), "--out", str(out),
                             *run_args],
                            cwd=tree, env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = None
    fds = [proc.stdout.fileno(), proc.stderr.fileno()]
    while fds:
        ready, _, _ = select.select(fds, [], [])
        for fd in ready:
            if not os.read(fd, 65536):
                fds.remove(fd)
            elif first is None:
                first = time.monotonic() - t0
    code = proc.wait()
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if code != 0:
        raise SystemExit(f"{tree}: exit status {code}")
    return wall, cpu, first


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="*", type=Path, default=[REPO])
    parser.add_argument("--cold", type=int, default=2, help="cold runs per tree")
    parser.add_argument("--warm", type=int, default=5, help="warm runs per tree")
    parser.add_argument("--scenario", default="gap_navigation",
                        help="diagrams/NAME.yaml (default: the main job)")
    parser.add_argument("--disk-cache", choices=("on", "off", "both"), default="on",
                        help="CMD_DRAKE_CACHE per run: a folder (on), off, or each tree both ways")
    parser.add_argument("--run-args", default="", help="more arguments of cmd-drake run")
    args = parser.parse_args()
    modes = {"on": (True,), "off": (False,), "both": (True, False)}[args.disk_cache]
    variants = [(tree, on) for tree in args.trees for on in modes]
    results = {v: {"cold": [], "warm": []} for v in variants}
    extra = dict(scenario=args.scenario, run_args=args.run_args.split())
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for i in range(args.cold):
            for k, (tree, on) in enumerate(variants):
                cache = d / f"cold{k}_{i}"
                results[tree, on]["cold"].append(run_once(tree, cache, d / "out", on, **extra))
        for k, (tree, on) in enumerate(variants):
            run_once(tree, d / f"warm{k}", d / "out", on, **extra)   # fills the shared caches
        for _ in range(args.warm):
            for k, (tree, on) in enumerate(variants):
                results[tree, on]["warm"].append(
                    run_once(tree, d / f"warm{k}", d / "out", on, **extra))
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    print("| tree | run | wall (s), median [min-max] | CPU (s), median | first line (s) |")
    print("|---|---|---:|---:|---:|")
    for (tree, on), r in results.items():
        label = tree if len(modes) == 1 and on else f"{tree} (disk cache {'on' if on else 'off'})"
        for kind in ("cold", "warm"):
            if not r[kind]:
                continue
            walls = [w for w, _, _ in r[kind]]
            cpus = [c for _, c, _ in r[kind]]
            firsts = [f for _, _, f in r[kind] if f is not None]
            print(f"| {label} | {kind} x{len(walls)} | {statistics.median(walls):.2f} "
                  f"[{min(walls):.2f}-{max(walls):.2f}] | {statistics.median(cpus):.2f} | "
                  f"{statistics.median(firsts):.2f} |")


if __name__ == "__main__":
    main()
