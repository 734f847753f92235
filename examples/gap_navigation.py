"""Gap navigation (thesis Figs 7.16-7.18): exactly ``cmd-drake run diagrams/gap_navigation.yaml``.

The CMD drives 2 m in 3 s through a 0.2 m gap, narrower than its width (0.334 m)
but wider than its depth (0.109 m), by turning 90 deg and driving along its wheel
axis.  This script loads ``diagrams/gap_navigation.yaml`` and runs it with the
function the command line uses (`cmd_drake.runner.run_scenario`), so it runs the
same scenario and writes the same files; it only shows the steps of chapter 7 on
the way through the Python API:

1. the scenario's four flat-output waypoints (phi = 90 deg held at the middle
   two) are planned into optimally smooth nonics (7.3, closed form) with
   segment durations from (7.3.16);
2. the flat map (7.1) gives the reference states and feed-forward torques
   (printed: lean, torques and the unactuated residual);
3. `run_scenario` designs the TVLQR (7.2) along it with the scenario's weights,
   wires plant, sensors, EKF (the scenario closes the loop on the estimate) and
   controller, and simulates;
4. the footprint's clearance from the walls is in the summary, and the outputs
   are written: log.npz, log.csv, states/torques/path PNGs (path.png with the
   walls), tracking.png (Fig 7.18), top_view.png (Fig 7.16), replay.html and
   summary.json.

    python examples/gap_navigation.py                # into out/examples/gap_navigation
    python examples/gap_navigation.py --meshcat      # live view at real time
    python examples/gap_navigation.py --smoke        # a very short headless run (tests)

``--torque-limit`` and ``--smoke`` change the scenario exactly as editing its
``controller.torque_limit`` or passing ``cmd-drake run --duration 0.3`` would.
"""

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from cmd_drake.cli_common import format_summary
from cmd_drake.diagram import build
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario

SCENARIO = Path(__file__).resolve().parents[1] / "diagrams" / "gap_navigation.yaml"
SMOKE_DURATION = 0.3


def load(torque_limit=None, smoke=False):
    """The scenario of ``diagrams/gap_navigation.yaml``, with the script's options."""
    scenario = load_scenario(SCENARIO)
    if torque_limit is not None:
        scenario = scenario.replace(
            controller=dataclasses.replace(scenario.controller, torque_limit=torque_limit))
    if smoke:
        scenario = scenario.replace(duration=SMOKE_DURATION)
    return scenario


def main(argv=None):
    parser = argparse.ArgumentParser(
        description="Gap navigation (thesis Figs 7.16-7.18): runs diagrams/gap_navigation.yaml "
                    "exactly as 'cmd-drake run diagrams/gap_navigation.yaml --out DIR' does "
                    "(same scenario, same run function, same output files), printing the "
                    "plan on the way.")
    parser.add_argument("--out", default="out/examples/gap_navigation", help="output folder")
    parser.add_argument("--meshcat", action="store_true",
                        help="serve a live Meshcat and run at real time (as cmd-drake run "
                             "--meshcat)")
    parser.add_argument("--torque-limit", type=float, default=None,
                        help="wheel torque saturation in N m (default: the scenario's "
                             "controller.torque_limit, 0.1845, the 5 A motor controllers)")
    parser.add_argument("--smoke", "--headless", action="store_true", dest="smoke",
                        help=f"a very short run ({SMOKE_DURATION} s) for tests")
    args = parser.parse_args(argv)
    out = Path(args.out)
    scenario = load(args.torque_limit, args.smoke)
    params = scenario.plant

    wall = time.perf_counter()
    reference = scenario.reference.trajectory(params)   # 7.3 and 7.1 (cached for the run)
    durations = np.diff([w.t for w in reference.waypoints])
    print(f"planned {SCENARIO.name} in {time.perf_counter() - wall:.2f} s: segment durations "
          f"{np.array2string(durations, precision=3)} s (7.3.16 at 3 s total), "
          f"max |theta_p| = {np.max(np.abs(reference.states[:, 3])):.3f} rad, "
          f"max |tau_ff| = {np.max(np.abs(reference.tau)):.4f} N m, unactuated residual "
          f"<= {np.max(np.abs(reference.unactuated_residual(params))):.2e} N m")
    print(f"controller: {scenario.controller.type}, R = {scenario.controller.R:g}, "
          f"torque limit {scenario.torque_limit:g} N m; estimator: {scenario.estimator_name}")

    meshcat, realtime = None, None
    if args.meshcat:
        build(scenario)  # a scenario that cannot be wired fails before serving
        from pydrake.geometry import Meshcat, MeshcatParams
        meshcat = Meshcat(MeshcatParams(host="localhost"))
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
        realtime = 1.0
    result = run_scenario(scenario, out_dir=out, meshcat=meshcat, realtime_rate=realtime)
    print(format_summary(result.summary))
    clearance = result.summary.get("min_clearance_m")
    if clearance is not None:
        print(f"  min clearance to the walls: {1000 * clearance:.1f} mm "
              f"({'no contact' if clearance > 0 else 'COLLISION'})")
    print(f"wrote {out}/: {', '.join(Path(p).name for p in result.files.values())}")
    if meshcat is not None and sys.stdin.isatty():
        input("Press Enter to quit. ")
    return 0


if __name__ == "__main__":
    from cmd_drake.errors import CmdError
    try:
        raise SystemExit(main())
    except CmdError as e:  # e.g. --torque-limit 0: one line, as cmd-drake prints it
        print(f"{Path(sys.argv[0]).name}: error: {' '.join(str(e).split())}", file=sys.stderr)
        raise SystemExit(2) from None
