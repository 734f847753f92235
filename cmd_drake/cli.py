"""The ``cmd-drake`` command line (also ``python -m cmd_drake``).

Subcommands::

    cmd-drake --version
    cmd-drake scenarios
    cmd-drake run SCENARIO.yaml|NAME [--out DIR] [--duration T] [--meshcat] [--estimator ekf|none]
                  [--seed N] [--set KEY=VALUE] [--foxglove [--foxglove-port PORT]]
                  [--no-plots] [--no-replay] [--no-mcap]
    cmd-drake track FILE.trj [--out DIR] [--duration T] [--meshcat] [--estimator ekf|none]
    cmd-drake calibrate accelerometer|pendulum CSV --out FILE.yaml
    cmd-drake graph SCENARIO.yaml [--out FILE.svg]
    cmd-drake teleop [--controller mpc|backstepping] [--duration T]
    cmd-drake params show [--yaml FILE]
    cmd-drake analyze controllability [--params FILE]
    cmd-drake campaign SPEC.yaml --out DIR [--runs N] [--workers K] [--scheduler ADDRESS] [--only k]
    cmd-drake design report [--params FILE] --out DIR | design optimize SPEC.yaml --out DIR
    cmd-drake navigate MAP.yaml --start X,Y,PHI --goal X,Y,PHI [--out DIR]
    cmd-drake compare SPEC.yaml --out DIR [--runs N] [--workers K] [--scheduler ADDRESS]
    cmd-drake export SCENARIO.yaml|NAME --out DIR [--set KEY=VALUE]
    cmd-drake replay LOG.mcap|LOG.csv --out DIR [--scenario FILE.yaml] [--rate HZ] [--pendulum]
    cmd-drake identify LOG.npz|LOG.csv|run.mcap --out DIR [--model FILE.yaml] [--window S]

While ``run``, ``track``, ``navigate`` and ``design optimize`` work they show
their progress on stderr (`cmd_drake.progress`: a bar on a terminal, plain
lines in a pipe or a log; ``-q`` silences it): on a machine's first run the
compilation of the simulation's kernels, one step per kernel
(`cmd_drake.kernel_cache`), then the simulated time.  Drake's INFO log is
shown only with ``-v``; the simulating commands run with one BLAS thread
(`cmd_drake.runtime`).

Every user error (bad or missing scenario file, unknown controller, missing
field, invalid parameter, a run too long to finish or to hold in memory, bad
option, an output location that cannot be
written) exits with status 2 and one line ``cmd-drake: error: ...`` on
stderr, without a traceback and without writing anything.  Ctrl-C (SIGINT)
exits with status 130 and the one line ``cmd-drake: interrupted``, also
without writing anything; SIGTERM (``kill``, a batch scheduler ending a job)
takes the same path and exits with status 143 (a campaign keeps the runs it
recorded and ends its worker processes).
"""

import argparse
import sys
from pathlib import Path

from cmd_drake.cli_common import (
    PROGRAM,
    add_file_options,
    file_options,
    first_run_notice,
    format_summary,
    freeze_if_program,
    load_params,
    run_with_progress,
)
from cmd_drake.progress import PROG, add_output_options
from cmd_drake.validation import positive_int_argument

#: Exit status after Ctrl-C (128 + SIGINT, as shells report it).
EXIT_INTERRUPTED = 130
#: Exit status after SIGTERM (128 + SIGTERM).
EXIT_TERMINATED = 143


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2)."""

    def error(self, message):
        raise _UsageError(f"{message} (see '{self.prog} --help')")


class _UsageError(Exception):
    pass


def _fail(message) -> int:
    print(f"{PROG}: error: {' '.join(str(message).split())}", file=sys.stderr)
    return 2


def _positive_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The ``cmd-drake`` argument parser (every subcommand)."""
    parser = _Parser(
        prog=PROG,
        description="The Collinear Mecanum Drive (CMD) in Drake: run scenarios, show the "
                    "parameters, analyse the model.")
    from cmd_drake import __version__
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    run = sub.add_parser(
        "run", help="simulate a scenario and write its logs, plots, replay and summary",
        description="Simulate SCENARIO.yaml (see diagrams/balance.yaml), print a summary and "
                    "write log.npz, log.csv, states/torques/path PNG plots (trajectory "
                    "scenarios also tracking.png and top_view.png), replay.html and "
                    "summary.json into DIR. Nothing is written if the run fails or is "
                    "interrupted (Ctrl-C: exit status 130).")
    run.add_argument("scenario", metavar="SCENARIO.yaml",
                     help="the scenario file, or a bundled scenario's name (cmd-drake scenarios)")
    run.add_argument("--out", metavar="DIR", default=None,
                     help="output folder (default: out/<scenario name>)")
    run.add_argument("--duration", metavar="T", type=_positive_float, default=None,
                     help="simulated time in s (overrides the scenario's duration)")
    run.add_argument("--meshcat", action="store_true",
                     help="serve a live Meshcat on localhost, print its URL and run at real "
                          "time (in a terminal it then waits for Enter before quitting)")
    run.add_argument("--foxglove", action="store_true",
                     help="serve the run's ROS 2 topics on a Foxglove WebSocket on 127.0.0.1, "
                          "print its URL and run at real time (docs/api/guide/robot.md)")
    run.add_argument("--foxglove-port", metavar="PORT", type=_port, default=8765,
                     help="the Foxglove WebSocket's port (default 8765; 0: any free port)")
    add_file_options(run)
    _add_estimator_option(run)
    add_output_options(run)

    track = sub.add_parser(
        "track", help="track a planned .trj trajectory with the TVLQR (thesis 7.2)",
        description="Track FILE.trj (CSV at 1 kHz: x, y, phi, theta_p, vx, vy, dphi, "
                    "dtheta_p, tau_1..tau_n; the author's planner format) in closed loop with "
                    "the TVLQR of thesis 7.2 (the author's weights, 500 Hz), starting at the "
                    "file's first state, and write the same outputs as 'run' into DIR; "
                    "summary.json's rms_position_error_m is against the file's path.")
    track.add_argument("trajectory", metavar="FILE.trj", help="the trajectory file")
    track.add_argument("--out", metavar="DIR", default=None,
                       help="output folder (default: out/track_<file stem>)")
    track.add_argument("--duration", metavar="T", type=_positive_float, default=None,
                       help="simulated time in s (default: the file's duration + 0.5 s)")
    track.add_argument("--meshcat", action="store_true",
                       help="serve a live Meshcat on localhost (as for 'run')")
    add_file_options(track)
    _add_estimator_option(track)
    add_output_options(track)

    teleop = sub.add_parser(
        "teleop", help="drive the CMD live from the Meshcat browser viewer",
        description="Serve Meshcat on localhost, print its URL and drive the simulated CMD at "
                    "real time with the sliders vx, vy (m/s, body frame) and dphi (rad/s), or "
                    "the keys A/D, S/W, E/Q (X zeroes them); the Stop button (Escape) ends it. "
                    "The MPC (default: the thesis' preset) follows a pose moved by the "
                    "command; the body-velocity backstepping controller follows the velocity.")
    teleop.add_argument("--controller", choices=("mpc", "backstepping"), default="mpc",
                        help="the controller that keeps the CMD upright (default: mpc)")
    teleop.add_argument("--duration", metavar="T", type=_positive_float, default=None,
                        help="stop after T simulated seconds (default: at the Stop button)")

    calibrate = sub.add_parser(
        "calibrate", help="sensor calibration from the prototype's logs (thesis 4.4-4.5)",
        description="Fit a calibration to a logged CSV, print a short report and write a YAML "
                    "that the sensor and estimator systems accept.")
    csub = calibrate.add_subparsers(dest="calibrate_command", metavar="SENSOR",
                                    parser_class=_Parser)
    csub.required = True
    for name, text in (
            ("accelerometer", "bias, scale and misalignment by an ellipsoid fit of slow "
                              "rotations (CSV with columns x,y,z in g; 4.5.3, Fig 4.19)"),
            ("pendulum", "pendulum inertia and damping from a free swing with the wheels held, "
                         "and the gyro's scale about the wheel axis (CSV p,q,r,theta_1..n at "
                         "1 kHz; 4.4.7, Fig 4.15)")):
        c = csub.add_parser(name, help=text, description=f"Calibrate: {text}.")
        c.add_argument("csv", metavar="CSV", help="the log")
        c.add_argument("--out", metavar="FILE.yaml", required=True,
                       help="where to write the calibration (written only on success)")

    graph = sub.add_parser(
        "graph", help="render a scenario's diagram graph as SVG (graphviz dot)",
        description="Build the scenario's closed loop and render Diagram.GetGraphvizString() "
                    "with graphviz 'dot -Tsvg'.")
    graph.add_argument("scenario", metavar="SCENARIO.yaml", help="a file or a bundled name")
    graph.add_argument("--out", metavar="FILE.svg", default=None,
                       help="output file (default: the scenario path with .svg)")

    params = sub.add_parser("params", help="robot parameters",
                            description="Show the robot parameters.")
    psub = params.add_subparsers(dest="params_command", metavar="ACTION", parser_class=_Parser)
    psub.required = True
    show = psub.add_parser("show", help="print the parameters as YAML",
                           description="Print the parameters as YAML (the prototype of "
                                       "Appendix B, or FILE with missing fields filled in).")
    show.add_argument("--yaml", metavar="FILE", default=None,
                      help="a parameter YAML (missing fields take the prototype's values)")

    analyze = sub.add_parser("analyze", help="model analysis",
                             description="Analyse the linearised model.")
    asub = analyze.add_subparsers(dest="analyze_command", metavar="ANALYSIS",
                                  parser_class=_Parser)
    asub.required = True
    ctrb = asub.add_parser(
        "controllability",
        help="linearisation at upright: Kalman rank, eigenvalues, accessibility rank",
        description="Print the controllability report of the upright linearisation "
                    "(thesis 3.2.2).")
    ctrb.add_argument("--params", metavar="FILE", default=None,
                      help="a parameter YAML (default: the prototype)")

    campaign = sub.add_parser(
        "campaign", help="many seeded runs of a scenario: ledger, report, plots",
        description="Run the campaign SPEC.yaml (diagrams/campaigns/) on local worker "
                    "processes or a Dask cluster, append one record per run to "
                    "DIR/results.jsonl as it finishes, then write DIR/report.md, plots and "
                    "results.parquet. The same command resumes an interrupted campaign; a "
                    "larger --runs extends it.")
    from cmd_drake.campaign.command import add_arguments
    add_arguments(campaign, positive_int_argument)
    from cmd_drake.design.command import add_parser as add_design
    add_design(sub)  # cmd-drake design report|optimize (thesis 3.3)
    from cmd_drake.scenarios_index import add_parser as add_scenarios_parser
    add_scenarios_parser(sub)
    from cmd_drake import navigate
    add_output_options(navigate.add_parser(sub))
    from cmd_drake.campaign.compare_command import add_parser as add_compare
    add_compare(sub)
    export = sub.add_parser(
        "export", help="write the scenario's designed controller as C99 with a test harness",
        description="Design SCENARIO's controller (lqr, velocity_lqr, tvlqr with its plan, "
                    "mpc: its QP for DAQP) and write cmd_controller.h, cmd_controller.c "
                    "(C99, no allocation) and the CSV test harness main.c into DIR. Nothing "
                    "is written if it fails.")
    export.add_argument("scenario", metavar="SCENARIO.yaml",
                        help="the scenario file, or a bundled scenario's name")
    export.add_argument("--out", metavar="DIR", required=True, help="output folder")
    export.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                        dest="overrides", help="override a scenario field (as for 'run')")
    export.add_argument("--scenario-text", metavar="YAML", default=None,
                        help="YAML merged over the scenario's fields (as for 'run')")
    from cmd_drake.rosbridge.replay import add_parser as add_replay
    add_replay(sub)  # cmd-drake replay LOG --out DIR
    from cmd_drake.identify import add_parser as add_identify
    add_identify(sub)  # cmd-drake identify LOG --out DIR
    return parser




def _add_scenario_options(parser):
    parser.add_argument("--seed", metavar="N", type=_seed, default=None,
                        help="the run's random seed (sensor errors and noise; default: the "
                             "scenario's random_seed); the same seed gives the same run")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                        dest="overrides",
                        help="override a scenario field, typed and checked like the file "
                             "(e.g. --set controller.R=10 --set duration=3); repeatable")
    parser.add_argument("--scenario-text", metavar="YAML", default=None,
                        help="YAML merged over the scenario's fields, e.g. "
                             "'{controller: {R: 10}}'")


def _port(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be in 0..65535, got {value}")
    return value


def _seed(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 0 <= value < 2 ** 32:
        raise argparse.ArgumentTypeError(f"must be in [0, 2^32), got {value}")
    return value


def _add_estimator_option(parser):
    _add_scenario_options(parser)
    parser.add_argument("--estimator", choices=("ekf", "none"), default=None,
                        help="close the loop on the EKF's estimate (plant -> sensors -> EKF -> "
                             "controller, thesis 4.6) or on the true state (default: the "
                             "scenario's 'estimator')")


# ----------------------------------------------------------------------------
def _cmd_run(args) -> int:
    first_run_notice(args)
    from cmd_drake.scenario import load_scenario
    from cmd_drake.scenarios_index import resolve_scenario
    scenario = load_scenario(resolve_scenario(args.scenario), overrides=args.overrides,
                             scenario_text=args.scenario_text)
    if args.duration is not None:
        scenario = scenario.replace(duration=args.duration)
    return _run(scenario, args)


def _cmd_track(args) -> int:
    first_run_notice(args)
    from cmd_drake.config.trajectories import TrajectoryFileReference
    from cmd_drake.config.tvlqr import TvlqrControllerConfig
    from cmd_drake.params import CmdParameters
    from cmd_drake.scenario import Scenario, override_scenario
    path = Path(args.trajectory)
    reference = TrajectoryFileReference(file=str(path.resolve()))
    params = CmdParameters.prototype()
    trajectory = reference.trajectory(params)   # one-line ScenarioError if malformed
    name = "track_" + "".join(c if c.isalnum() or c in "-_" else "_" for c in path.stem)
    scenario = Scenario(name=name, duration=args.duration or trajectory.duration + 0.5,
                        controller=TvlqrControllerConfig(), reference=reference,
                        description=f"TVLQR tracking of {path}", plant=params,
                        initial_state=[float(v) for v in trajectory.initial_state])
    scenario = override_scenario(scenario, args.overrides, args.scenario_text, name)
    return _run(scenario, args)


def _run(scenario, args) -> int:
    """Build, simulate and write a scenario's outputs (``run`` and ``track``)."""
    from cmd_drake.diagram import build
    from cmd_drake.fileio import check_output_dir
    if getattr(args, "estimator", None) is not None:
        from cmd_drake.scenario import override_scenario
        scenario = override_scenario(scenario, [f"estimator={args.estimator}"], source="--estimator")
    out = Path(args.out) if args.out is not None else Path("out") / scenario.name
    # Before simulating: a run that cannot write its outputs is not started.
    check_output_dir(out, "--out" if args.out is not None else "output folder")
    meshcat = None
    realtime = None
    if args.meshcat:
        # Build once before serving anything: a scenario that cannot be wired
        # fails here.  (run_scenario builds before it writes anything.)
        build(scenario)
        from pydrake.geometry import Meshcat, MeshcatParams
        meshcat = Meshcat(MeshcatParams(host="localhost"))
        print(f"Meshcat: {meshcat.web_url()}  (open it in a browser; running at real time)",
              flush=True)
        realtime = 1.0
    live = None
    if getattr(args, "foxglove", False):
        build(scenario)   # as for --meshcat: a scenario that cannot be wired fails first
        from cmd_drake.rosbridge.live import LiveView
        live = LiveView.serve(port=args.foxglove_port, scenario=scenario)
        print(f"Foxglove: {live.url}  (open it in Foxglove: Open connection, Foxglove "
              f"WebSocket; running at real time)", flush=True)
        realtime = 1.0
    try:
        result = run_with_progress(scenario, out_dir=out, meshcat=meshcat,
                                   realtime_rate=realtime, seed=getattr(args, "seed", None),
                                   quiet=getattr(args, "quiet", False),
                                   live=live, **file_options(args))
    except BaseException:
        if live is not None:
            live.stop()
        raise
    print(format_summary(result.summary))
    print(f"wrote {out}/: {', '.join(Path(p).name for p in result.files.values())}")
    if live is not None:
        live.finish(wait=sys.stdin.isatty())
    if meshcat is not None and sys.stdin.isatty():
        try:
            input(f"Meshcat keeps serving the replay at {meshcat.web_url()}; press Enter to quit. ")
        except (EOFError, KeyboardInterrupt):  # the outputs are written: Ctrl-C quits too
            print()
    return 0


def _cmd_graph(args) -> int:
    from cmd_drake.fileio import OutputPathError, check_output_file
    from cmd_drake.runner import render_graph
    from cmd_drake.scenario import load_scenario
    from cmd_drake.scenarios_index import resolve_scenario
    scenario = load_scenario(resolve_scenario(args.scenario))
    out = Path(args.out) if args.out else Path(args.scenario).with_suffix(".svg")
    check_output_file(out, "--out" if args.out else "output file")  # before building
    try:
        print(render_graph(scenario, out))
    except OutputPathError as e:
        raise OutputPathError(f"{'--out' if args.out else 'output file'}: {e}") from None
    return 0


def _cmd_params(args) -> int:
    params = load_params(args.yaml)
    sys.stdout.write(params.to_yaml())
    return 0


def _cmd_analyze(args) -> int:
    params = load_params(args.params)
    from cmd_drake.analysis.controllability import controllability_report, format_controllability_report
    print(format_controllability_report(controllability_report(params)))
    return 0


def _cmd_calibrate(args) -> int:
    """Fit, print the report, then write the YAML atomically (nothing on failure)."""
    from cmd_drake.fileio import OutputPathError, check_output_file, write_atomically
    if args.calibrate_command == "accelerometer":
        from cmd_drake.calibration import calibrate_accelerometer as fit
    else:
        from cmd_drake.calibration import calibrate_pendulum as fit
    out = check_output_file(args.out, "--out")  # before fitting
    result = fit(args.csv)          # CalibrationError (one line) on a bad log
    text = result.to_yaml()
    type(result).from_yaml(text)    # what is written loads back
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(out, text)
    except OSError as e:
        raise OutputPathError(f"--out: cannot write {out}: {e.strerror or e}") from None
    print(result.report())
    print(f"wrote {out}")
    return 0


def _cmd_teleop(args) -> int:
    import logging

    from pydrake.geometry import Meshcat, MeshcatParams

    from cmd_drake.teleop import run_teleop
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        meshcat = Meshcat(MeshcatParams(host="localhost", port=None))
    finally:
        logger.setLevel(level)
    print(f"meshcat: {meshcat.web_url()}  (sliders vx, vy, dphi; keys A/D, S/W, E/Q; "
          f"X: zero; Stop or Escape: quit)", flush=True)
    result = run_teleop(meshcat, args.controller, duration=args.duration)
    s = result.summary
    x = s["final_state"]
    print(f"{args.controller}: {s['duration_s']:.1f} s, final pose ({x[0]:.3f}, {x[1]:.3f}, "
          f"{x[2]:.3f}), max |theta_p| {s['max_abs_theta_p_rad']:.3f} rad, max |tau| "
          f"{s['max_abs_tau_Nm']:.4f} N m, upright: {s['upright']}")
    return 0 if s["upright"] else 1


def _cmd_scenarios(args) -> int:
    from cmd_drake.scenarios_index import run
    return run(args)


def _cmd_campaign(args) -> int:
    from cmd_drake.campaign.command import main as campaign
    return campaign(args)


def _cmd_replay(args) -> int:
    from cmd_drake.rosbridge.replay import run
    return run(args)


def _cmd_export(args) -> int:
    from cmd_drake.export import export_controller
    from cmd_drake.fileio import check_output_dir
    from cmd_drake.scenario import load_scenario
    from cmd_drake.scenarios_index import resolve_scenario
    scenario = load_scenario(resolve_scenario(args.scenario), overrides=args.overrides,
                             scenario_text=args.scenario_text)
    out = check_output_dir(args.out, "--out")
    paths = export_controller(scenario, out)
    print(f"export: the {scenario.controller.type} controller of {scenario.name} as C99: "
          f"{', '.join(sorted(paths))} in {out}")
    return 0


_COMMANDS = {"run": _cmd_run, "track": _cmd_track, "graph": _cmd_graph, "params": _cmd_params,
             "analyze": _cmd_analyze, "calibrate": _cmd_calibrate, "campaign": _cmd_campaign,
             "teleop": _cmd_teleop, "scenarios": _cmd_scenarios, "design": lambda args: _design(args),
             "navigate": lambda args: __import__("cmd_drake.navigate").navigate.run(args),
             "compare": lambda args: _compare_command().run(args), "export": _cmd_export,
             "replay": _cmd_replay,
             "identify": lambda args: __import__("cmd_drake.identify").identify.run(args)}


def _design(args) -> int:
    from cmd_drake.design.command import run
    return run(args)


def _compare_command():
    from cmd_drake.campaign import compare_command
    return compare_command


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"cmd-drake: warning: {message}", file=sys.stderr if file is None else file)


class _Interrupt:
    """Ctrl-C (or SIGTERM) while a command runs: remember it, then raise
    KeyboardInterrupt, so that both end a command the same way (a campaign
    keeps what it recorded and ends its workers).

    Raised inside a callback that Drake calls from C++ (a LeafSystem's publish
    building a ``RigidTransform``), pybind11 can turn the KeyboardInterrupt
    into another exception (a ``TypeError: incompatible constructor
    arguments``); `main` reports whatever ends a command after a Ctrl-C as the
    interrupt.  Installed only in the main thread and only for a signal that
    is not ignored (SIGINT in a background job), and restored afterwards."""

    def __init__(self):
        import signal
        import threading
        self.hit = False
        self.signum = None
        self._previous = {}
        if threading.current_thread() is not threading.main_thread():
            return
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous = signal.getsignal(signum)
            if previous in (signal.SIG_IGN, None):
                continue
            self._previous[signum] = previous
            signal.signal(signum, self._handle)

    def _handle(self, signum, frame):
        self.hit = True
        self.signum = signum
        raise KeyboardInterrupt

    def restore(self):
        import signal
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous = {}


#: The commands that simulate or design controllers: one BLAS thread (`cmd_drake.runtime`).
SIMULATING = ("run", "track", "teleop", "campaign", "compare", "design", "navigate")


def _process_settings(args):
    """The command's process settings: Drake's log at WARNING unless ``-v``, and
    for `SIMULATING` commands one BLAS thread (`cmd_drake.runtime`)."""
    import contextlib

    from cmd_drake.runtime import drake_log_level, single_blas_thread
    stack = contextlib.ExitStack()
    stack.enter_context(drake_log_level(getattr(args, "verbose", False)))
    if args.command in SIMULATING:
        stack.enter_context(single_blas_thread())
    return stack


def _interrupted(signum=None) -> int:
    import signal
    print(f"{PROG}: interrupted", file=sys.stderr)
    return EXIT_TERMINATED if signum == signal.SIGTERM else EXIT_INTERRUPTED


def main(argv=None) -> int:
    """Entry point of ``cmd-drake``; returns the exit status (0 ok, 2 user
    error, 130 interrupted by Ctrl-C, 143 by SIGTERM)."""
    import warnings

    from cmd_drake.errors import CmdError
    PROGRAM[0] = argv is None
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as e:
        return _fail(e)
    sigint = _Interrupt()
    try:
        with warnings.catch_warnings(), _process_settings(args):
            warnings.simplefilter("default")
            shown = warnings.showwarning
            warnings.showwarning = _show_warning  # one line each, like the errors
            try:
                return _COMMANDS[args.command](args)
            finally:
                warnings.showwarning = shown
    except BaseException as e:
        # After a Ctrl-C whatever ends the command is the interrupt (see _Interrupt).
        if sigint.hit or isinstance(e, KeyboardInterrupt):
            return _interrupted(sigint.signum)
        if isinstance(e, CmdError):
            return _fail(e)
        if isinstance(e, MemoryError):  # not foreseen by the checks (a huge grid or table)
            return _fail(f"out of memory ({' '.join(str(e).split()) or 'MemoryError'})")
        if isinstance(e, OSError):  # not foreseen by the checks (e.g. a disk that fills up)
            return _fail(f"{e.filename}: {e.strerror or e}" if e.filename else
                         (e.strerror or f"{type(e).__name__}: {e}"))
        if isinstance(e, ValueError):
            return _fail(f"{type(e).__name__}: {e}")
        raise
    finally:
        sigint.restore()
        freeze_if_program()


if __name__ == "__main__":
    sys.exit(main())
