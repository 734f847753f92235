"""Benchmark: the EKF (thesis 4.6) per step, and the closed loop on the estimate
next to the ground-truth loop, in one run.

Printed, never asserted:

1. `EkfCore.step` per step (us): the filter as the loop configures it (the
   sensors' exact calibration, the model's acceleration compensation, the
   inertial velocity model, fault rules on), on readings of a balance run
   replayed standalone, and the same step timed inside the simulated loop.
2. Simulated seconds per wall second (and per CPU second, steadier on a
   shared machine) of diagrams/balance.yaml closed

   * on the true state (plant -> controller);
   * on the true state through the wheel motors (cogging, friction,
     saturation, compensation);
   * on the EKF (plant -> `SensorSuite` -> `CmdEkf` -> controller);
   * the full loop: plant, actuators with compensation, sensors, EKF,
     controller;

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

from cmd_drake.diagram import build as build_diagram, make_simulator
from cmd_drake.config.actuators import ActuatorsConfig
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
    """Readings, time stamps and torques the filter processed in a run,
    the filter it ran and the run's calibration (its state's ``calibration``
    block; for a standalone replay of `EkfCore.step`)."""
    from cmd_drake.estimation.ekf import EkfCore
    calls, calibration = [], []
    step = EkfCore.step

    def spy(self, s, t, theta_e, gyro, accel, tau=None, t_encoder=None):
        if not calibration:
            calibration.append(s[self.layout.calibration].copy())
        calls.append((t, list(theta_e), np.array(gyro), np.array(accel),
                      None if tau is None else list(tau), t_encoder))
        return step(self, s, t, theta_e, gyro, accel, tau, t_encoder)

    EkfCore.step = spy
    try:
        built = build_diagram(scenario)
        simulator = make_simulator(built, RandomGenerator(scenario.random_seed))
        simulator.Initialize()
        simulator.AdvanceTo(scenario.duration)
    finally:
        EkfCore.step = step
    return calls, built.estimation.ekf, calibration[0]


def step_time_standalone(calls, ekf, calibration, repeat):
    """Best mean wall time (us) of `EkfCore.step` replaying ``calls``."""
    core = ekf.core
    best = float("inf")
    for _ in range(repeat):
        s = core.initial_state()
        s[core.layout.calibration] = calibration
        t0 = time.perf_counter()
        for c in calls:
            core.step(s, *c)
        best = min(best, (time.perf_counter() - t0) / len(calls))
    return best * 1e6


def step_time_in_loop(scenario):
    """Mean wall time (us) of `EkfCore.step`, of the filter's whole event
    and of the sensors' sample inside the simulated loop (timers around each
    call)."""
    from cmd_drake.estimation.ekf import EkfCore
    from cmd_drake.systems.ekf import CmdEkf
    from cmd_drake.systems.sensor_suite import SensorSuite
    acc = {"step": [0.0, 0], "event": [0.0, 0], "sample": [0.0, 0]}
    step, event, sample = EkfCore.step, CmdEkf._on_update, SensorSuite._store

    def timed(name, f):
        def g(*a, **k):
            t0 = time.perf_counter()
            out = f(*a, **k)
            acc[name][0] += time.perf_counter() - t0
            acc[name][1] += 1
            return out
        return g

    EkfCore.step, CmdEkf._on_update = timed("step", step), timed("event", event)
    SensorSuite._store = timed("sample", sample)
    try:
        loop_rates(scenario, 1)
    finally:
        EkfCore.step, CmdEkf._on_update, SensorSuite._store = step, event, sample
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
    ekf = base.replace(estimator="ekf")
    actuators = ActuatorsConfig(compensation=True)
    loops = {
        "ground truth (plant, controller)": base,
        "ground truth + actuators": base.replace(actuators=actuators),
        "EKF (SensorSuite -> CmdEkf)": ekf,
        "full (plant, actuators, sensors, EKF, controller)": ekf.replace(actuators=actuators),
    }

    calls, filt, calibration = recorded_readings(ekf)
    print(f"EKF step ({len(calls)} steps of a balance run replayed, loop configuration):")
    standalone = step_time_standalone(calls, filt, calibration, args.repeat)
    print(f"  standalone                 {standalone:7.1f} us")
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
