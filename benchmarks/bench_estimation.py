"""Benchmark: the EKF (thesis 4.6) per step, and the closed loop on the estimate
next to the ground-truth loop, in one run.

Printed, never asserted:

1. The filter's update per step (us): the compiled update the loop runs
   (`cmd_drake.estimation.kernels.ekf_update`; the sensors' exact
   calibration, the model's acceleration compensation, the inertial velocity
   model, fault rules on) and the tests' Python oracle (tests/ekf_oracle.py), on the
   updates of a balance run replayed standalone, and the update timed inside
   the simulated loop.
2. Simulated seconds per wall second (and per CPU second, steadier on a
   shared machine) of diagrams/balance.yaml closed

   * on the true state (plant -> controller);
   * on the true state through the wheel motors (cogging, friction,
     saturation, compensation);
   * on the EKF (plant -> `SensorSuite` -> `CmdEkf` -> controller);
   * the full loop: plant, actuators with compensation, sensors, EKF,
     controller;
   * the last two also with ``plant_mode: discrete``;

   each the best of ``--repeat`` runs, with how many times slower than the
   ground truth it is (CPU rates).
3. ``--profile``: cProfile of the EKF loop, the top functions by own time.

Run::

    python benchmarks/bench_estimation.py [--duration 10] [--repeat 3] [--profile]
"""

import argparse
import time
from pathlib import Path

import numpy as np
from pydrake.common import RandomGenerator

from cmd_drake.config.actuators import ActuatorsConfig
from cmd_drake.config.ekf import EkfEstimatorConfig
from cmd_drake.diagram import build as build_diagram, make_simulator
from cmd_drake.scenario import load_scenario

BALANCE = Path(__file__).resolve().parents[1] / "diagrams" / "balance.yaml"


def loop_rates(scenario, repeat):
    """(simulated s per wall s, per CPU s, the built diagram) of the best run."""
    best_wall = best_cpu = float("inf")
    built = None
    for _ in range(repeat):
        built = build_diagram(scenario)
        simulator = make_simulator(built, RandomGenerator(scenario.random_seed))
        simulator.Initialize()
        w0, c0 = time.perf_counter(), time.process_time()
        simulator.AdvanceTo(scenario.duration)
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return scenario.duration / best_wall, scenario.duration / best_cpu, built


def recorded_readings(scenario):
    """What the filter's updates processed in a run (measurements, torque
    commands), the filter and its state at the first update: for a
    standalone replay of the compiled update and of the Python oracle."""
    import cmd_drake.systems.ekf as system
    calls, first = [], []
    update = system._ekf_update

    def spy(s, meas, tau, has_tau, t, period, kc, W, pack):
        if not first:
            first.append(s.copy())
        calls.append((meas.copy(), np.array(tau), bool(has_tau)))
        return update(s, meas, tau, has_tau, t, period, kc, W, pack)

    system._ekf_update = spy
    try:
        built = build_diagram(scenario)
        simulator = make_simulator(built, RandomGenerator(scenario.random_seed))
        simulator.Initialize()
        simulator.AdvanceTo(scenario.duration)
    finally:
        system._ekf_update = update
    return calls, built.estimation.ekf, first[0]


def step_time_standalone(calls, ekf, s0, repeat):
    """Best mean wall time (us) per update of the compiled update
    (`cmd_drake.estimation.kernels.ekf_update`) and of the
    Python oracle (tests/ekf_oracle.py), replaying ``calls`` from the state ``s0``."""
    import sys

    from cmd_drake.estimation.kernels import ekf_update
    sys.path.insert(0, str(BALANCE.parents[1]))      # the repository: tests/ekf_oracle.py
    from tests.ekf_oracle import ReferenceEkf
    core = ekf.core
    oracle = ReferenceEkf(core)
    n = core.n_w
    best = {"compiled": float("inf"), "reference": float("inf")}
    for _ in range(repeat):
        s = s0.copy()
        t0 = time.perf_counter()
        for meas, tau, has in calls:
            ekf_update(s, meas, tau, has, core._kc, core.W, core._pack)
        best["compiled"] = min(best["compiled"], (time.perf_counter() - t0) / len(calls))
        s = s0.copy()
        held = core.layout.tau
        t0 = time.perf_counter()
        for meas, tau, has in calls:
            old = s[held].tolist() if has else None
            if has:
                s[held] = tau
            oracle.step(s, float(meas[n + 6]), meas[:n], meas[n:n + 3],
                        meas[n + 3:n + 6], old, float(meas[n + 7]))
        best["reference"] = min(best["reference"], (time.perf_counter() - t0) / len(calls))
    return {k: v * 1e6 for k, v in best.items()}


def step_time_in_loop(scenario):
    """Mean wall time (us) of the compiled filter update, of the filter's
    whole event and of the sensors' sample inside the simulated loop (timers
    around each call)."""
    import cmd_drake.systems.ekf as system
    from cmd_drake.systems.ekf import CmdEkf
    from cmd_drake.systems.sensor_suite import SensorSuite
    acc = {"step": [0.0, 0], "event": [0.0, 0], "sample": [0.0, 0]}
    step, event, sample = system._ekf_update, CmdEkf._on_update, SensorSuite._store

    def timed(name, f):
        def g(*a, **k):
            t0 = time.perf_counter()
            out = f(*a, **k)
            acc[name][0] += time.perf_counter() - t0
            acc[name][1] += 1
            return out
        return g

    system._ekf_update, CmdEkf._on_update = timed("step", step), timed("event", event)
    SensorSuite._store = timed("sample", sample)
    try:
        loop_rates(scenario, 1)
    finally:
        system._ekf_update, CmdEkf._on_update, SensorSuite._store = step, event, sample
    return {k: v[0] / max(v[1], 1) * 1e6 for k, v in acc.items()}


def profile(scenario, top):
    import cProfile
    import pstats
    built = build_diagram(scenario)
    simulator = make_simulator(built, RandomGenerator(scenario.random_seed))
    simulator.Initialize()
    prof = cProfile.Profile()
    prof.enable()
    simulator.AdvanceTo(scenario.duration)
    prof.disable()
    pstats.Stats(prof).sort_stats("tottime").print_stats(top)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time (s)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per loop (best kept)")
    parser.add_argument("--profile", action="store_true", help="cProfile the EKF loop")
    args = parser.parse_args(argv)

    base = load_scenario(BALANCE).replace(duration=args.duration)
    ekf = base.replace(estimator=EkfEstimatorConfig())
    actuators = ActuatorsConfig(compensation=True)
    full = ekf.replace(actuators=actuators)
    loops = {
        "ground truth (plant, controller)": base,
        "ground truth + actuators": base.replace(actuators=actuators),
        "EKF (SensorSuite -> CmdEkf)": ekf,
        "EKF, plant_mode: discrete": ekf.replace(plant_mode="discrete"),
        "full (plant, actuators, sensors, EKF, controller)": full,
        "full, plant_mode: discrete": full.replace(plant_mode="discrete"),
    }

    calls, filt, s0 = recorded_readings(ekf)
    print(f"EKF update ({len(calls)} updates of a balance run replayed, loop configuration):")
    standalone = step_time_standalone(calls, filt, s0, args.repeat)
    print(f"  standalone, compiled       {standalone['compiled']:7.1f} us  "
          f"(the Python oracle: {standalone['reference']:.1f} us)")
    inside = step_time_in_loop(ekf)
    print(f"  inside the simulated loop  {inside['step']:7.1f} us  "
          f"(the filter's whole event: {inside['event']:.1f} us; the sensors' sample: "
          f"{inside['sample']:.1f} us)")

    print(f"\nclosed loops, {args.duration:g} s of diagrams/balance.yaml, best of {args.repeat}:")
    print(f"  {'loop':52s} {'sim s / wall s':>14s} {'sim s / CPU s':>14s} {'slower':>8s}")
    truth = None
    for name, scenario in loops.items():
        wall, cpu, _ = loop_rates(scenario, args.repeat)
        truth = truth or cpu
        print(f"  {name:52s} {wall:14.1f} {cpu:14.1f} {truth / cpu:7.2f}x")
    if args.profile:
        print("\ncProfile of the EKF loop (own time):")
        profile(ekf, 25)


if __name__ == "__main__":
    main()
