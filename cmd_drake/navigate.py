"""``cmd-drake navigate MAP.yaml --start X,Y,PHI --goal X,Y,PHI --out DIR``.

Plans on the map (``reference: {type: map_plan}``, `cmd_drake.config.map_plan`:
IRIS-ZO regions cached per map, GCS, flat outputs with minimum-time timing)
and drives the plan in closed loop: the TVLQR of thesis 7.2 (the gap
navigation's weights) on the EKF's estimate from the simulated encoders,
gyroscope and accelerometer, the wheel torques saturated at the motor
controllers' 0.1845 N m.  Writes what ``cmd-drake run`` writes (logs, plots,
``replay.html`` with the map's boxes and the regions) plus ``regions.png``,
``plan.json``, ``plan.trj`` and, in ``summary.json``, ``success``,
``path_length_m``, ``plan_time_s``, ``duration_s``, ``min_clearance_m``,
``collision_free`` and ``rms_position_error_m``.  No path: one line
``cmd-drake: error: ...``, exit status 2, nothing written.
"""

import argparse
import math
from pathlib import Path

__all__ = ["add_parser", "navigation_scenario", "parse_pose", "run"]


def parse_pose(text):
    """``"X,Y,PHI"`` -> three floats (argparse type)."""
    parts = str(text).split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be X,Y,PHI (numbers), got {text!r}") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"must be X,Y,PHI (3 finite numbers), got {text!r}")
    return values


def add_parser(subparsers):
    """Add the ``navigate`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "navigate", help="plan on a map (IRIS regions, GCS, flat outputs) and drive it on the EKF",
        description="Plan from --start to --goal on MAP.yaml (a ROS map_server map or a box "
                    "list, see diagrams/maps/) and drive the plan with TVLQR on the EKF; "
                    "write the plan, regions.png, the run and summary.json to --out.")
    p.add_argument("map", metavar="MAP.yaml", help="the map")
    p.add_argument("--start", required=True, type=parse_pose, metavar="X,Y,PHI")
    p.add_argument("--goal", required=True, type=parse_pose, metavar="X,Y,PHI")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default out/navigate_<map>)")
    p.add_argument("--estimator", choices=("ekf", "none"), default="ekf",
                   help="close the loop on the EKF (default) or on the true state")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="the run's random seed")
    p.add_argument("--v-max", type=float, default=0.5, dest="v_max", metavar="M_S",
                   help="speed limit of the plan (m/s, default 0.5)")
    from cmd_drake.cli_common import add_file_options
    add_file_options(p)
    return p


def navigation_scenario(map_file, start, goal, estimator: str = "ekf", v_max: float = 0.5,
                        regions_dir: str = "", params=None):
    """The ``Scenario`` of a navigation run (planned once, here, so that a map
    without a path fails before anything is written)."""
    from cmd_drake.config import ESTIMATORS
    from cmd_drake.config.map_plan import MapPlanReference
    from cmd_drake.config.tvlqr import TvlqrControllerConfig
    from cmd_drake.errors import ScenarioError
    from cmd_drake.params import CmdParameters
    from cmd_drake.scenario import Scenario
    params = params if params is not None else CmdParameters.prototype()
    if not (math.isfinite(v_max) and v_max > 0):
        raise ScenarioError(f"--v-max: must be a positive number, got {v_max!r}")
    from cmd_drake.planning.gcs import check_separation
    check_separation(start, goal, "--start", "--goal")   # before the regions are computed
    reference = MapPlanReference(map=str(map_file), start=list(start), goal=list(goal),
                                 v_max=v_max, regions_dir=regions_dir)
    reference.validate()
    _regions_with_progress(reference, params)
    from cmd_drake.planning.gcs import NoPathError
    try:
        ref = reference.trajectory(params)
    except NoPathError as e:
        e.reference = reference   # what `draw_no_path` draws
        raise
    controller = TvlqrControllerConfig(Q=[1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0, 0, 0, 0, 0],
                                       R=100.0, method="finite_horizon", rate_hz=500.0,
                                       torque_limit=0.1845)
    x0 = [float(v) for v in ref.initial_state]
    name = "navigate_" + "".join(c if c.isalnum() or c in "-_" else "_"
                                 for c in Path(map_file).stem)
    return Scenario(name=name, description=f"navigate {map_file} from {list(start)} to "
                                           f"{list(goal)}",
                    duration=float(ref.duration + 0.5), initial_state=x0, plant=params,
                    plant_mode="discrete", controller=controller, reference=reference,
                    estimator=None if estimator == "none" else ESTIMATORS[estimator](),
                    random_seed=0)


def _regions_with_progress(reference, params):
    """Compute the map's regions with a progress bar unless they are cached."""
    from cmd_drake.navigation.regions import cache_path
    omap = reference.occupancy_map()
    if cache_path(omap, params, reference.settings(), reference.regions_dir or None).is_file():
        return
    from tqdm import tqdm
    settings = reference.settings()
    with tqdm(total=settings.max_regions, desc=f"IRIS regions of {omap.name}", unit="region",
              leave=False) as bar:
        def progress(n, left):
            bar.n = n
            bar.set_postfix(seeds_left=left)
            bar.refresh()
        reference.free_space(params, progress=progress)


def draw_no_path(reference, out: Path, message: str):
    """Write ``out/regions.png`` for a query the map leaves no path for (the
    regions grown, start, goal and the passability oracle's bottleneck,
    `plot_no_path`); returns its path, or None: no figure when the query was
    refused as bad input (a pose in collision or outside the map: nothing is
    written then), when the oracle did not run, or when it cannot be written."""
    from cmd_drake.config.map_plan import region_outlines
    from cmd_drake.navigation.plots import plot_no_path
    space = None if reference is None else reference.computed_free_space()
    oracle = None if space is None else (space.query or {}).get("oracle")
    if oracle is None or not message.startswith("no collision-free path"):
        return None
    try:
        out.mkdir(parents=True, exist_ok=True)
        return plot_no_path(reference.occupancy_map(), region_outlines(space.regions),
                            reference.start, reference.goal,
                            None if oracle is None else oracle.bottleneck, message,
                            out / "regions.png")
    except OSError:
        return None


def run(args) -> int:
    """Run ``cmd-drake navigate``; returns the exit status."""
    from cmd_drake.cli_common import (
        file_options,
        first_run_notice,
        format_summary,
        run_with_progress,
    )
    from cmd_drake.fileio import check_output_dir
    first_run_notice(args)
    out = Path(args.out) if args.out is not None else Path("out") / f"navigate_{Path(args.map).stem}"
    check_output_dir(out, "--out" if args.out is not None else "output folder")
    from cmd_drake.planning.gcs import NoPathError
    try:
        scenario = navigation_scenario(args.map, args.start, args.goal, args.estimator,
                                       args.v_max)
    except NoPathError as e:
        drawn = draw_no_path(getattr(e, "reference", None), out, str(e))
        raise NoPathError(f"{e} (drawn in {drawn})" if drawn else str(e)) from None
    result = run_with_progress(scenario, out_dir=out, seed=args.seed,
                               quiet=getattr(args, "quiet", False), **file_options(args))
    s = result.summary
    print(format_summary(s))
    print(f"plan: {s['plan_time_s']:.2f} s CPU ({s['n_regions']} regions "
          f"{'read from the cache' if s['regions_cached'] else 'computed'} in "
          f"{s['regions_time_s']:.1f} s CPU), path {s['path_length_m']:.2f} m; "
          f"min clearance {s['min_clearance_m'] * 1000:.1f} mm; "
          f"{'success' if s['success'] else 'FAILED'}")
    print(f"wrote {out}/: {', '.join(Path(p).name for p in result.files.values())}")
    return 0 if s["success"] else 1
