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
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cmd_drake import CmdParameters
from cmd_drake.control.lqr import DEFAULT_Q_DIAG, DEFAULT_R
from cmd_drake.systems.lqr import make_lqr_controller
from cmd_drake.systems.plant import CmdPlant
from cmd_drake.visualization.plots import plot_path, plot_states, plot_torques


def build(params, target_xy=(0.0, 1.0), torque_limit=0.1, rate_hz=500.0):
    """The closed loop: plant, LQR controller, reference and loggers."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("cmd_plant", CmdPlant(params))
    controller, design = make_lqr_controller(params, Q=DEFAULT_Q_DIAG, R=DEFAULT_R,
                                             rate_hz=rate_hz, torque_limit=torque_limit)
    builder.AddNamedSystem("lqr_controller", controller)
    x_ref = np.zeros(8)
    x_ref[:2] = target_xy
    reference = builder.AddNamedSystem("reference", ConstantVectorSource(x_ref))
    builder.Connect(plant.GetOutputPort("state"), controller.GetInputPort("state"))
    builder.Connect(reference.get_output_port(), controller.GetInputPort("reference"))
    builder.Connect(controller.GetOutputPort("wheel_torques"), plant.GetInputPort("wheel_torques"))
    state_log = LogVectorOutput(plant.GetOutputPort("state"), builder, 0.01)
    torque_log = LogVectorOutput(controller.GetOutputPort("wheel_torques"), builder,
                                 controller.period)
    diagram = builder.Build()
    return diagram, plant, design, state_log, torque_log, x_ref


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time (s)")
    parser.add_argument("--theta0", type=float, default=0.3, help="initial lean theta_p (rad)")
    parser.add_argument("--out", default="out/examples/balance_lqr", help="folder for the plots")
    parser.add_argument("--smoke", "--headless", action="store_true", dest="smoke",
                        help="a very short run (0.2 s) for tests")
    args = parser.parse_args(argv)
    duration = 0.2 if args.smoke else args.duration

    params = CmdParameters.prototype()
    diagram, plant, design, state_log, torque_log, x_ref = build(params)
    print(f"LQR at {1 / design.dt:.0f} Hz, K =\n{np.array2string(design.K, precision=3)}")
    print(f"closed-loop |z|max = {np.max(np.abs(design.closed_loop_eigenvalues)):.5f}")

    simulator = Simulator(diagram)
    # Fixed-step RK3, one step per control period (see cmd_drake.runner).
    integrator = simulator.get_mutable_integrator()
    integrator.set_maximum_step_size(design.dt)
    integrator.set_fixed_step_mode(True)
    context = simulator.get_mutable_context()
    x0 = np.array([0.0, 0.0, 0.0, args.theta0, 0.0, 0.0, 0.0, 0.0])
    plant.SetState(plant.GetMyContextFromRoot(context), x0)
    simulator.Initialize()
    wall = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - wall

    log = state_log.FindLog(context)
    t, x = log.sample_times(), log.data().T
    tlog = torque_log.FindLog(context)
    # The torque logged at t_k+1 is the one held on [t_k, t_k+1) (cmd_drake.runner).
    t_tau, tau = tlog.sample_times()[1:] - design.dt, tlog.data().T[1:]
    print(f"simulated {duration:g} s in {wall:.3f} s ({duration / wall:.1f}x real time)")
    print(f"final (x, y) = ({x[-1, 0]:.4f}, {x[-1, 1]:.4f}) m, theta_p = {x[-1, 3]:.5f} rad, "
          f"max |tau| = {np.max(np.abs(tau)):.4f} N m")

    out = Path(args.out)
    plot_states(t, x, out / "states.png", reference=np.tile(x_ref, (len(t), 1)),
                title="LQR balance (Python API)")
    plot_torques(t_tau, tau, out / "torques.png", limit=0.1)
    plot_path(x[:, 0], x[:, 1], out / "path.png", reference_xy=x_ref[:2])
    print(f"plots in {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
