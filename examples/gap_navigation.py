"""Gap navigation (thesis Figs 7.16-7.18) through the Python API.

The CMD drives 2 m in 3 s through a 0.2 m gap, narrower than its width (0.334 m)
but wider than its depth (0.109 m), by turning 90 deg and driving along its wheel
axis.  Every step of chapter 7 is visible here:

1. four flat-output waypoints, phi = 90 deg held at the middle two; optimally
   smooth nonics (7.3, closed form) with durations from (7.3.16);
2. the flat map (7.1) gives the reference states and feed-forward torques;
3. the TVLQR (7.2) is designed along it (11 error states, the author's weights);
4. plant + controller + trajectory source are wired and simulated, drawn in
   Meshcat with the waypoints, the planned path and the walls;
5. the footprint's clearance from the walls is checked and the thesis-style
   figures are written.

    python examples/gap_navigation.py                # into out/examples/gap_navigation
    python examples/gap_navigation.py --meshcat      # live view at real time
    python examples/gap_navigation.py --smoke        # a very short headless run (tests)

The same run from the command line: ``cmd-drake run diagrams/gap_navigation.yaml --out out/gap_navigation``.
"""

import argparse
import math
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from cmd_drake import CmdParameters
from cmd_drake.control.tvlqr import AUTHOR_Q_DIAG, AUTHOR_R, design_tvlqr
from cmd_drake.planning.trajectory import (ReferenceTrajectory, Waypoint, clearance,
                                           footprint_size, plan_waypoints)
from cmd_drake.systems.plant import CmdPlant
from cmd_drake.systems.trajectory_source import TrajectoryReferenceSource
from cmd_drake.systems.tvlqr import TvlqrController
from cmd_drake.visualization.tracking import plot_top_view, plot_tracking

H = math.pi / 2
WAYPOINTS = [Waypoint(0.0, 0.0, 0.0, 0.0, at_rest=True),
             Waypoint(1.0, 0.0, 2 / 3, H, yaw_at_rest=True),
             Waypoint(2.0, 0.0, 4 / 3, H, yaw_at_rest=True),
             Waypoint(3.0, 0.0, 2.0, 0.0, at_rest=True)]
#: Two walls across the path at y = 1 m leaving a 0.2 m gap: (center_xy, size_xy).
WALLS = [((-0.35, 1.0), (0.5, 0.1)), ((0.35, 1.0), (0.5, 0.1))]
WALL_HEIGHT = 0.3


def plan(params):
    """Waypoints -> flat outputs (7.3, 7.3.16) -> reference (7.1)."""
    S, info = plan_waypoints(WAYPOINTS, timing="optimize")
    return ReferenceTrajectory.from_flat(S, params, waypoints=info["waypoints"], name="gap"), info


def build(params, reference, design, torque_limit, meshcat=None):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("cmd_plant", CmdPlant(params))
    controller = builder.AddNamedSystem("tvlqr_controller",
                                        TvlqrController(design, torque_limit=torque_limit))
    source = builder.AddNamedSystem("reference", TrajectoryReferenceSource(reference))
    builder.Connect(plant.GetOutputPort("state"), controller.GetInputPort("state"))
    builder.Connect(source.GetOutputPort("reference"), controller.GetInputPort("reference"))
    builder.Connect(source.GetOutputPort("feedforward"), controller.GetInputPort("feedforward"))
    builder.Connect(controller.GetOutputPort("wheel_torques"), plant.GetInputPort("wheel_torques"))
    logs = dict(state=LogVectorOutput(plant.GetOutputPort("state"), builder, 0.01),
                torque=LogVectorOutput(controller.GetOutputPort("wheel_torques"), builder,
                                       controller.period))
    if meshcat is not None:
        from cmd_drake.visualization.meshcat_viz import add_cmd_visualizer
        add_cmd_visualizer(builder, plant, meshcat, params)
    return builder.Build(), plant, controller, logs


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/examples/gap_navigation", help="output folder")
    parser.add_argument("--meshcat", action="store_true", help="serve a live Meshcat")
    parser.add_argument("--torque-limit", type=float, default=0.1845,
                        help="wheel torque saturation (N m; default: the 5 A motor controllers)")
    parser.add_argument("--smoke", "--headless", action="store_true", dest="smoke",
                        help="a very short run (0.3 s) for tests")
    args = parser.parse_args(argv)
    out = Path(args.out)
    params = CmdParameters.prototype()

    wall = time.perf_counter()
    reference, info = plan(params)
    print(f"planned in {time.perf_counter() - wall:.2f} s: durations "
          f"{np.array2string(info['durations'], precision=3)} s (7.3.16 at 3 s total), "
          f"max |theta_p| = {np.max(np.abs(reference.states[:, 3])):.3f} rad, "
          f"max |tau_ff| = {np.max(np.abs(reference.tau)):.4f} N m, unactuated residual "
          f"<= {np.max(np.abs(reference.unactuated_residual(params))):.2e} N m")
    wall = time.perf_counter()
    design = design_tvlqr(reference, params, AUTHOR_Q_DIAG, AUTHOR_R)
    print(f"TVLQR ({design.method}, {len(design.times)} gains at 500 Hz) in "
          f"{time.perf_counter() - wall:.2f} s; max |K| = {np.max(np.abs(design.K)):.3f}")

    if args.meshcat:
        from pydrake.geometry import Meshcat, MeshcatParams
        meshcat = Meshcat(MeshcatParams(host="localhost"))
        print(f"Meshcat: {meshcat.web_url()}")
    else:
        from cmd_drake.runner import _recording_meshcat
        meshcat = _recording_meshcat()
        meshcat.Delete()
    from cmd_drake.visualization import meshcat_viz as viz
    diagram, plant, controller, logs = build(params, reference, design, args.torque_limit,
                                             meshcat)
    viz.draw_planned_path(meshcat, reference.path_xy())
    viz.draw_waypoints(meshcat, [[w.x, w.y] for w in reference.waypoints])
    viz.draw_walls(meshcat, [([c[0], c[1], WALL_HEIGHT / 2], [s[0], s[1], WALL_HEIGHT])
                             for c, s in WALLS])
    viz.look_at(meshcat, target_xyz=(0.0, 1.0, 0.1), offset_xyz=(1.6, -1.2, 1.2))

    simulator = Simulator(diagram)
    integrator = simulator.get_mutable_integrator()
    integrator.set_maximum_step_size(controller.period)   # RK3, one step per control period
    integrator.set_fixed_step_mode(True)
    if args.meshcat:
        simulator.set_target_realtime_rate(1.0)
    context = simulator.get_mutable_context()
    plant.SetState(plant.GetMyContextFromRoot(context), reference.initial_state)
    duration = 0.3 if args.smoke else reference.end_time + 0.5
    viz.start_recording(meshcat)
    simulator.Initialize()
    wall = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - wall
    viz.finish_recording(meshcat)

    slog, tlog = logs["state"].FindLog(context), logs["torque"].FindLog(context)
    t, x = slog.sample_times(), slog.data().T
    t_tau, tau = tlog.sample_times()[1:] - controller.period, tlog.data().T[1:]
    x_ref = reference.sample(t)[0]
    err = np.linalg.norm(x[:, :2] - x_ref[:, :2], axis=1)
    c = clearance(x, WALLS, footprint_size(params))
    print(f"simulated {duration:g} s in {wall:.2f} s: rms position error "
          f"{1000 * np.sqrt(np.mean(err ** 2)):.2f} mm (max {1000 * err.max():.2f} mm), "
          f"max |theta_p| = {np.max(np.abs(x[:, 3])):.3f} rad, max |tau| = "
          f"{np.max(np.abs(tau)):.4f} N m, min clearance = {1000 * c.min():.1f} mm "
          f"({'no contact' if c.min() > 0 else 'COLLISION'})")

    result = SimpleNamespace(times=t, states=x, torque_times=t_tau, torques=tau,
                             scenario=SimpleNamespace(name="gap_navigation", plant=params))
    plot_tracking(result, reference, out / "tracking.png")
    plot_top_view(result, reference, WALLS, out / "top_view.png")
    viz.save_replay_html(meshcat, out / "replay.html")
    print(f"wrote {out}/: tracking.png (Fig 7.18), top_view.png (Fig 7.16), replay.html")
    if args.meshcat:
        input("Press Enter to quit. ")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
