"""Benchmark: the loops of issue 9, a baseline commit and the current code side
by side, in one run.

Printed, never asserted.  Simulated seconds per wall second and per CPU second
of the process (one core's time: steadier when other work shares the machine;
``AdvanceTo`` only, after a warm-up run that also loads the compiled kernels) of

* ground truth: ``diagrams/balance.yaml`` (plant, 500 Hz LQR), also with
  ``plant_mode: discrete``;
* ground truth + actuators: the same through the wheel motors (saturation,
  cogging, friction) and the thesis' compensation, fed the true state;
* backstepping: ``body_velocity.yaml``, ``inertial_velocity.yaml``,
  ``position.yaml``;
* TVLQR on the true state: ``gap_navigation.yaml`` with ``estimator: none``,
  ``pirouette.yaml``, ``square.yaml``;
* the estimation loops: ``balance_ekf.yaml`` and ``gap_navigation.yaml`` (on
  the EKF) as they ship, and the full loop ``balance_full.yaml`` (motors with
  compensation, sensors, EKF, LQR; in a baseline without that file:
  ``balance_ekf.yaml`` with the same actuators), each also with
  ``plant_mode: continuous``.  A baseline without ``plant_mode`` runs the
  scenario as it is there (its only, continuous, plant): the same job before.

The baseline (``--baseline REF``, default the commit the estimation work
started from; ``96ac450`` is where the work on the plant and the controllers
started, ``d93ed6c`` where part 3 -- the compiled trajectory hold, the bound
callbacks -- started: benchmarks/BENCHMARKS.md) is checked out into a temporary
``git worktree add --detach`` and
measured in a subprocess whose ``PYTHONPATH`` points at it, so no old code is
kept in the package; the worktree is removed afterwards.  Baseline and current
runs are interleaved round by round (``--rounds``, best kept), since the
machine is shared (each round: the best of two runs after the warm-up).  Both
run with ``OPENBLAS_NUM_THREADS=1``: OpenBLAS's worker threads spin for a while
after every BLAS call (the controllers' designs at build time), which would be
counted in the process's CPU time and take the second core (measured: 45 ->
34 us per simulated ms on balance_ekf.yaml).  ``--profile`` instead prints, for
the current code, the callbacks per simulated second and the own time per call
of the Python callbacks (cProfile; the profiler roughly doubles each call's
cost, compare them with each other).

Run::

    python benchmarks/bench_loops.py [--baseline REF] [--rounds 3] [--loops a,b] [--profile]
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# before numpy loads (this process's --profile; the workers get it in their environment)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
#: The commit the issue-9 work on the estimation loops started from (the
#: plant and the controllers: ``96ac450``).
DEFAULT_BASELINE = "c459466"
_FULL_FALLBACK = ("balance_ekf.yaml", {"actuators": True})

LOOPS = {  # key: (label, scenario file, overrides[, (file, overrides) where it is absent])
    "truth": ("ground truth (balance.yaml: plant, 500 Hz LQR)", "balance.yaml", {}),
    "truth_discrete": ("ground truth, plant_mode: discrete", "balance.yaml",
                       {"plant_mode": "discrete"}),
    "actuators": ("ground truth + actuators (motors, compensation)", "balance.yaml",
                  {"actuators": True}),
    "body": ("backstepping body velocity", "body_velocity.yaml", {}),
    "inertial": ("backstepping inertial velocity", "inertial_velocity.yaml", {}),
    "position": ("backstepping position", "position.yaml", {}),
    "gap": ("TVLQR gap navigation, true state", "gap_navigation.yaml", {"estimator": "none"}),
    "pirouette": ("TVLQR pirouette", "pirouette.yaml", {}),
    "square": ("TVLQR square", "square.yaml", {}),
    "ekf": ("balance on the EKF (balance_ekf.yaml: sensors, EKF at 1 kHz)", "balance_ekf.yaml",
            {}),
    "ekf_continuous": ("balance on the EKF, plant_mode: continuous", "balance_ekf.yaml",
                       {"plant_mode": "continuous"}),
    "gap_ekf": ("gap navigation on the EKF (gap_navigation.yaml)", "gap_navigation.yaml", {}),
    "gap_ekf_continuous": ("gap navigation on the EKF, plant_mode: continuous",
                           "gap_navigation.yaml", {"plant_mode": "continuous"}),
    "full": ("full: motors + compensation, sensors, EKF, LQR (balance_full.yaml)",
             "balance_full.yaml", {}, _FULL_FALLBACK),
    "full_continuous": ("full, plant_mode: continuous", "balance_full.yaml",
                        {"plant_mode": "continuous"}, _FULL_FALLBACK),
}


# ----------------------------------------------------------------------------
# worker: measures the loops of the cmd_drake on sys.path (baseline or current)
# ----------------------------------------------------------------------------
def _scenario(name):
    """The scenario of loop ``name`` in the tree on the path, and its plant mode."""
    import dataclasses

    from cmd_drake.scenario import Scenario, load_scenario, override_scenario
    file, overrides = LOOPS[name][1:3]
    diagrams = Path(os.environ.get("BENCH_DIAGRAMS", ROOT / "diagrams"))
    if not (diagrams / file).is_file():
        file, extra = LOOPS[name][3]
        overrides = {**extra, **overrides}
    scenario = load_scenario(diagrams / file)
    if overrides.get("estimator"):
        scenario = override_scenario(scenario, [f"estimator={overrides['estimator']}"])
    if overrides.get("actuators"):
        from cmd_drake.config.actuators import ActuatorsConfig
        scenario = scenario.replace(actuators=ActuatorsConfig(compensation=True))
    has_mode = "plant_mode" in {f.name for f in dataclasses.fields(Scenario)}
    if overrides.get("plant_mode") and has_mode:
        scenario = scenario.replace(plant_mode=overrides["plant_mode"])
    return scenario, (scenario.plant_mode if has_mode else "continuous")


def _simulator(scenario):
    from pydrake.common import RandomGenerator

    from cmd_drake.diagram import build, make_simulator
    built = build(scenario)
    simulator = make_simulator(built, RandomGenerator(scenario.random_seed))
    simulator.Initialize()
    return simulator


def run_once(name):
    """Simulated seconds per wall second and per CPU second (this process's, i.e.
    one core's: steadier when other work shares the machine) of one run of ``name``."""
    scenario, mode = _scenario(name)
    simulator = _simulator(scenario)
    t0, c0 = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(scenario.duration)
    return (scenario.duration / (time.perf_counter() - t0),
            scenario.duration / (time.process_time() - c0), mode)


def worker(names):
    out = {}
    for name in names:
        run_once(name)  # warm-up: imports, kernels loaded (or compiled) once
        a, b = run_once(name), run_once(name)
        out[name] = (max(a[0], b[0]), max(a[1], b[1]), a[2])
    print(json.dumps(out))


def profile(names, top):
    """Callbacks per simulated second and own time per call (cProfile)."""
    import cProfile
    import pstats
    for name in names:
        run_once(name)
        scenario = _scenario(name)[0]
        simulator = _simulator(scenario)
        prof = cProfile.Profile()
        prof.enable()
        simulator.AdvanceTo(scenario.duration)
        prof.disable()
        stats = pstats.Stats(prof).stats
        rows = sorted(stats.items(), key=lambda kv: -kv[1][2])[:top]
        total = sum(v[2] for v in stats.values())
        print(f"\n{LOOPS[name][0]} ({scenario.duration:g} s simulated; {total / scenario.duration * 1e3:.1f} "
              f"ms of profiled time per simulated s)")
        print(f"  {'function':58s} {'calls/sim s':>11s} {'us/call':>8s} {'ms/sim s':>9s}")
        for (file, line, func), (_cc, nc, tt, _ct, _) in rows:
            where = f"{Path(file).name}:{line}({func})" if line else func
            if nc == 1:  # AdvanceTo's own time: the framework (integrator, events, ports)
                print(f"  {where[:58]:58s} {'-':>11s} {'-':>8s} {tt / scenario.duration * 1e3:9.2f}")
                continue
            print(f"  {where[:58]:58s} {nc / scenario.duration:11.0f} {tt / nc * 1e6:8.2f} "
                  f"{tt / scenario.duration * 1e3:9.2f}")


# ----------------------------------------------------------------------------
# driver
# ----------------------------------------------------------------------------
def _measure(tree, names, extra_path=()):
    env = dict(os.environ)
    env["OPENBLAS_NUM_THREADS"] = "1"   # no spinning BLAS threads in the CPU time (docstring)
    env["PYTHONPATH"] = os.pathsep.join([str(tree), *extra_path])
    env["BENCH_DIAGRAMS"] = str(Path(tree) / "diagrams")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--loops", ",".join(names)]
    res = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"worker in {tree} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _python_path_rest():
    """PYTHONPATH entries other than this checkout (e.g. site directories)."""
    here = str(ROOT)
    return [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
            if p and os.path.realpath(p) != os.path.realpath(here)]


def compare(baseline, names, rounds):
    tmp = Path(tempfile.mkdtemp(prefix="cmd_drake_baseline_"))
    tree = tmp / "tree"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), baseline],
                   check=True, capture_output=True)
    try:
        rev = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True).stdout.strip()
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True).stdout.strip()
        best = {"baseline": {}, "current": {}}
        rest = _python_path_rest()
        for r in range(rounds):
            for label, where in (("baseline", tree), ("current", ROOT)):
                rates = _measure(where, names, rest)
                for name, (wall, cpu, mode) in rates.items():
                    old = best[label].get(name, (0.0, 0.0, mode))
                    best[label][name] = (max(old[0], wall), max(old[1], cpu), mode)
            print(f"round {r + 1}/{rounds} done", file=sys.stderr, flush=True)
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                       capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"simulated s per wall s and per CPU s, best of {rounds} (interleaved), baseline {rev} "
          f"vs current {head} (working tree):\n")
    print(f"| loop | plant (baseline / current) | baseline {rev} wall | current wall "
          f"| baseline {rev} CPU | current CPU | speed-up (CPU) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in names:
        (bw, bc, bm), (cw, cc, cm) = best["baseline"][name], best["current"][name]
        print(f"| {LOOPS[name][0]} | {bm} / {cm} | {bw:.1f} | {cw:.1f} | {bc:.1f} | {cc:.1f} "
              f"| {cc / bc:.2f}x |")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=DEFAULT_BASELINE, help="git ref of the baseline")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds (best kept)")
    parser.add_argument("--loops", default=None,
                        help=f"comma-separated subset of {','.join(LOOPS)} (default: all)")
    parser.add_argument("--profile", action="store_true",
                        help="profile the current code's loops instead of comparing")
    parser.add_argument("--top", type=int, default=12, help="rows per profile")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    names = list(LOOPS) if args.loops is None else [n.strip() for n in args.loops.split(",")]
    unknown = [n for n in names if n not in LOOPS]
    if unknown:
        parser.error(f"unknown loops {unknown}; choose from {list(LOOPS)}")
    if args.worker:
        worker(names)
    elif args.profile:
        profile(names, args.top)
    else:
        compare(args.baseline, names, args.rounds)


if __name__ == "__main__":
    main()
