"""Benchmark: the pure-math controller designs (cmd_drake.control).

1. TVLQR (`cmd_drake.control.tvlqr`): one AutoDiffXd linearisation of the
   error dynamics (7.2.4) per design point, and `design_tvlqr` for every TVLQR
   scenario in diagrams/ (its own weights, rates and method: the finite-horizon
   discrete recursion), plus the ``frozen`` design of gap_navigation.yaml.
2. The steady lean of the backstepping laws: `SteadyStateModel` (fitted
   coefficients, `cmd_drake.control.backstepping_laws`) against the reference
   functions of `cmd_drake.control.steady_state` (the model evaluated each
   call), for one lean and for one step of `body_velocity_law`.

Printed, never asserted.  Run::

    python benchmarks/bench_control.py [--repeat 3]
"""

import argparse
import time
from pathlib import Path

import numpy as np

from cmd_drake.control.backstepping_laws import BodyVelocityGains, SteadyStateModel, body_velocity_law
from cmd_drake.control.pfl import PartialFeedbackLinearization
from cmd_drake.control.steady_state import steady_lean
from cmd_drake.control.tvlqr import design_tvlqr, linearize_error_dynamics
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
TVLQR_SCENARIOS = ("gap_navigation", "nine_waypoints", "pirouette", "square", "track_trj")


def best_of(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def tvlqr(repeat):
    print("1. TVLQR design (cmd_drake.control.tvlqr), best of", repeat)
    gap = load_scenario(DIAGRAMS / "gap_navigation.yaml")
    ref = gap.reference.trajectory(gap.plant)
    model = CmdModel(gap.plant)
    xs, dvs, taus = ref.sample(np.linspace(ref.start_time, ref.end_time, 200))
    wall, _ = best_of(lambda: [linearize_error_dynamics(model, xs[k], dvs[k], taus[k])
                               for k in range(len(xs))], repeat)
    print(f"   linearize_error_dynamics: {1e3 * wall / len(xs):.3f} ms a design point")
    print(f"   {'scenario':>15} {'method':>15} {'duration s':>10} {'design s':>9}")
    for name in TVLQR_SCENARIOS:
        path = DIAGRAMS / f"{name}.yaml"
        try:
            sc = load_scenario(path)
            ref = sc.reference.trajectory(sc.plant)
        except Exception as e:  # e.g. track_trj without ../shared
            print(f"   {name:>15}: skipped ({' '.join(str(e).split())})")
            continue
        c = sc.controller
        for method in ([c.method, "frozen"] if name == "gap_navigation" else [c.method]):
            wall, _ = best_of(lambda: design_tvlqr(ref, sc.plant, np.asarray(c.Q), c.R,
                                                   rate_hz=c.rate_hz, method=method,
                                                   design_rate_hz=c.design_rate_hz), repeat)
            print(f"   {name:>15} {method:>15} {ref.duration:>10.2f} {wall:>9.3f}")


def steady_state(repeat, n=200):
    print("2. Steady lean of the backstepping laws, best of", repeat)
    pfl = PartialFeedbackLinearization()
    ss = SteadyStateModel(pfl)
    gains = BodyVelocityGains()
    rng = np.random.default_rng(0)
    xs = np.zeros((n, 8))
    xs[:, 4:7] = rng.uniform(-0.3, 0.3, (n, 3))
    rows = (("steady_lean (one lean)", lambda: [steady_lean(pfl, x) for x in xs],
             lambda: [ss.lean(x) for x in xs]),
            ("body_velocity_law (one step)",
             lambda: [body_velocity_law(pfl, x, np.zeros(3), 0.0, (0.2, 0.0, 0.0), gains)
                      for x in xs],
             lambda: [body_velocity_law(pfl, x, np.zeros(3), 0.0, (0.2, 0.0, 0.0), gains,
                                        ss_model=ss) for x in xs]))
    print(f"   {'':>30} {'steady_state us':>15} {'SteadyStateModel us':>19} {'ratio':>6}")
    for name, exact, fitted in rows:
        t_exact, _ = best_of(exact, repeat)
        t_fit, _ = best_of(fitted, repeat)
        print(f"   {name:>30} {1e6 * t_exact / n:>15.1f} {1e6 * t_fit / n:>19.1f} "
              f"{t_exact / t_fit:>5.1f}x")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    tvlqr(args.repeat)
    steady_state(args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
