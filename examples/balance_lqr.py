"""Balance the CMD with a discrete LQR and step it 1 m sideways, through the Python API.

The closed loop of ``diagrams/balance.yaml``, wired by hand so that every step
is visible: the plant (3.2.34) as `CmdPlant`, the LQR designed from its
linearisation at upright, a constant reference, loggers, Drake's Simulator,
then the thesis-notation plots::

    python examples/balance_lqr.py                 # 10 s, plots into out/examples/balance_lqr
    python examples/balance_lqr.py --duration 3 --out /tmp/balance
    python examples/balance_lqr.py --smoke         # a very short headless run (tests)

The same run from the command line: ``cmd-drake run diagrams/balance.yaml``.
"""

import argparse
from pathlib import Path

import numpy as np

from cmd_drake.config.lqr import LqrControllerConfig
from cmd_drake.config.references import SetpointReference
from cmd_drake.diagram import build, simulate
from cmd_drake.scenario import Scenario
from cmd_drake.visualization.plots import plot_path, plot_states, plot_torques


def balance_scenario(theta0=0.3, target_xy=(0.0, 1.0), torque_limit=0.1, rate_hz=500.0,
                     duration=10.0):
    """The closed loop as data: the prototype, the LQR and a set point."""
    return Scenario(name="balance_lqr", duration=duration,
                    controller=LqrControllerConfig(rate_hz=rate_hz, torque_limit=torque_limit),
                    reference=SetpointReference(target=[target_xy[0], target_xy[1], 0.0]),
                    initial_state=[0.0, 0.0, 0.0, theta0, 0.0, 0.0, 0.0, 0.0])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time (s)")
    parser.add_argument("--theta0", type=float, default=0.3, help="initial lean theta_p (rad)")
    parser.add_argument("--out", default="out/examples/balance_lqr", help="folder for the plots")
    parser.add_argument("--smoke", "--headless", action="store_true", dest="smoke",
                        help="a very short run (0.2 s) for tests")
    args = parser.parse_args(argv)
    duration = 0.2 if args.smoke else args.duration

    built = build(balance_scenario(args.theta0, duration=duration))
    K = built.controller.K
    print(f"LQR at {1 / built.period:.0f} Hz, K =\n{np.array2string(K, precision=3)}")
    print(f"closed-loop |z|max = "
          f"{built.controller_info['closed_loop_max_abs_eigenvalue']:.5f}")
    # Fixed-step RK3, one step per control period (the scenario's default simulator).
    run = simulate(built)
    t, x, x_ref = run.times, run.states, run.references
    t_tau, tau = run.torque_times, run.torques   # tau[k] is held from t_tau[k]
    print(f"simulated {duration:g} s in {run.wall_s:.3f} s "
          f"({duration / run.wall_s:.1f}x real time)")
    print(f"final (x, y) = ({x[-1, 0]:.4f}, {x[-1, 1]:.4f}) m, theta_p = {x[-1, 3]:.5f} rad, "
          f"max |tau| = {np.max(np.abs(tau)):.4f} N m")

    out = Path(args.out)
    plot_states(t, x, out / "states.png", reference=x_ref, title="LQR balance (Python API)")
    plot_torques(t_tau, tau, out / "torques.png", limit=0.1)
    plot_path(x[:, 0], x[:, 1], out / "path.png", reference_xy=x_ref[-1, :2])
    print(f"plots in {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
