"""What the command modules share, below all of them: loading a parameter
file (`load_params`), the first-run notice (`first_run_notice`), the options
that leave out a run's files (`add_file_options`, `file_options`), a run with
its progress on stderr (`run_with_progress`) and the short table of its
summary (`format_summary`).  Used by `cmd_drake.cli`, `cmd_drake.navigate`,
`cmd_drake.campaign.command` and `cmd_drake.design.command`; imports nothing
of theirs."""

import sys
from pathlib import Path

from cmd_drake.progress import PROG


def load_params(filename):
    """The `CmdParameters` of the YAML file ``filename`` with missing fields filled in
    from the prototype (the prototype itself for None); every error is a
    `ParameterError` of one line that starts with the file's name."""
    from cmd_drake.errors import CmdError, ParameterError
    from cmd_drake.params import CmdParameters
    if filename is None:
        return CmdParameters.prototype()
    if Path(filename).is_dir():
        raise ParameterError(f"{filename}: is a directory, not a parameter file")
    if not Path(filename).is_file():
        raise ParameterError(f"{filename}: no such file")
    try:
        return CmdParameters.from_yaml(filename=filename)
    except CmdError as e:  # the loader names the file, the validation only the field
        message = " ".join(str(e).split())
        if not message.startswith(f"{filename}: "):
            message = f"{filename}: {message}"
        raise ParameterError(message) from None


def add_file_options(parser):
    """Add ``--no-plots``, ``--no-replay`` and ``--no-mcap`` to a simulating
    subcommand's parser: the run without its PNG figures, its ``replay.html``
    or its ROS 2 recording (``run.mcap`` and ``metadata.yaml``).  The logs and
    ``summary.json`` are always written; a reference's own files are written
    with the figures (a map plan's ``plan.json`` and ``plan.trj``).  Gap
    navigation's process takes 5.2 s of CPU with all three and 1.9 s with
    none, most of the difference the figures (docs/api/guide/simulation.md)."""
    parser.add_argument("--no-plots", dest="plots", action="store_false",
                        help="do not write the figures (the PNGs; a map plan's plan.json and "
                             "plan.trj are written with them)")
    parser.add_argument("--no-replay", dest="replay", action="store_false",
                        help="do not write replay.html (the meshcat replay)")
    parser.add_argument("--no-mcap", dest="mcap", action="store_false",
                        help="do not write run.mcap and metadata.yaml (the run as a ROS 2 bag)")


def file_options(args) -> dict:
    """``plots``, ``replay`` and ``mcap`` of `add_file_options` (all True
    where a parser has not got them), as `run_with_progress` takes them."""
    return {k: getattr(args, k, True) for k in ("plots", "replay", "mcap")}


def first_run_notice(args):
    """On a machine where the kernels of `cmd_drake.kernel_cache.KERNELS` are
    not compiled yet, say so at once (before the scenario is loaded and built)."""
    if getattr(args, "quiet", False):
        return
    from cmd_drake.kernel_cache import any_missing
    if any_missing():
        print(f"{PROG}: first run on this machine: the simulation's kernels are compiled "
              f"once the scenario is built (cached afterwards)", file=sys.stderr, flush=True)


def run_with_progress(scenario, *, quiet: bool = False, **kwargs):
    """`cmd_drake.runner.run_scenario` with what a command shows on stderr meanwhile
    (nothing with ``quiet``): the run's kernels that are not cached yet compiled
    before the simulation with a report per kernel
    (`cmd_drake.kernel_cache.compile_kernels`; a kernel outside its tables is
    named when numba compiles it), then the simulated time
    (`cmd_drake.progress.Progress`)."""
    from cmd_drake.kernel_cache import report_other_compiles
    from cmd_drake.progress import Progress
    from cmd_drake.runner import run_scenario
    duration = float(kwargs.get("duration") or scenario.duration)
    bar = None

    def on_built(built):
        nonlocal bar
        freeze_if_program()   # what is imported and built stays: the collector skips it
        compile_kernels_with_progress(built, quiet)
        bar = Progress(f"simulating {scenario.name}", duration, "s simulated", quiet=quiet,
                       delay=1.0, fmt=".1f")
    try:
        with report_other_compiles(quiet=quiet):
            return run_scenario(scenario, on_built=on_built,
                                progress=lambda t: bar.update_to(t), **kwargs)
    finally:
        if bar is not None:
            bar.close()


#: ``[True]`` while `cmd_drake.cli.main` runs as the program (``cmd-drake``, ``python -m cmd_drake``).
PROGRAM = [False]


def freeze_if_program():
    """As the program, move every object tracked so far into the garbage
    collector's permanent generation (``gc.freeze``): the modules, the built
    diagram and its data stay until exit, and each collection then skips them,
    the exit's too (benchmarks/BENCHMARKS.md, "First run and main job").  Not
    when `cmd_drake.cli.main` is called by other code."""
    if PROGRAM[0]:
        import gc
        gc.freeze()


def compile_kernels_with_progress(built, quiet: bool):
    """Compile the kernels of ``built`` that are not cached, one report line (or
    a bar) per kernel (`cmd_drake.kernel_cache.compile_kernels`)."""
    from cmd_drake.kernel_cache import COMPILING, compile_kernels, kernels_of
    from cmd_drake.progress import Progress
    bar = None

    def start(missing):
        nonlocal bar
        bar = Progress(COMPILING, len(missing), "", quiet=quiet, bar_desc="compiling kernels")
        bar.line("; ".join(missing))
        done = []

        def step(name):
            done.append(name)
            bar.update_to(len(done), name)
        return step
    try:
        compile_kernels(kernels_of(built.diagram), start)
    finally:
        if bar is not None:
            bar.close()


def format_summary(s: dict) -> str:
    """A short table of a run's summary."""
    rows = [
        ("scenario", s["scenario"]),
        ("controller", s["controller"]),
        ("simulated", f"{s['duration_s']:.3f} s"),
        ("wall", f"{s['wall_s']:.3f} s ({s['realtime_factor']:.1f}x real time)"),
        ("upright", "yes" if s["upright"] else f"NO (fell at {s['fell_at_s']:.3f} s)"),
        ("max |theta_p|", f"{s['max_abs_theta_p_rad']:.4f} rad"),
    ]
    if s.get("final_position_error_m") is not None:  # null: the reference has no position
        rows.append(("final position error", f"{s['final_position_error_m'] * 100:.2f} cm"))
    if s.get("rms_position_error_m") is not None:
        rows.append(("rms position error", f"{s['rms_position_error_m'] * 100:.2f} cm"))
    if s.get("final_velocity_error_mps") is not None:  # type: velocity (summary_extras)
        rows.append(("final velocity error", f"{s['final_velocity_error_mps'] * 100:.2f} cm/s"))
    if s.get("rms_velocity_error_last_third_mps") is not None:
        rows.append(("rms velocity error", f"{s['rms_velocity_error_last_third_mps'] * 100:.2f} "
                                           f"cm/s (last third)"))
    if "rms_theta_p_estimate_error_rad" in s:  # estimator: ekf
        rows.append(("theta_p estimate error",
                     f"{s['rms_theta_p_estimate_error_rad']:.5f} rad rms (max "
                     f"{s['max_abs_theta_p_estimate_error_rad']:.5f}) from "
                     f"{s['estimate_error_window_s'][0]:g} s"))
        rows.append(("position estimate error",
                     f"{s['final_position_estimate_error_m'] * 100:.2f} cm at the end "
                     f"(dead reckoning)"))
    limit = s["torque_limit_Nm"]
    limit = "none" if limit is None else f"{limit:g}"
    rows.append(("max |tau|", f"{s['max_abs_tau_Nm']:.4f} N m (limit {limit}, "
                              f"saturated {s['saturated_steps']}/{s['control_steps']} steps)"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)
