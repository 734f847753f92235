"""Run a scenario and write its outputs: `run_scenario` = `cmd_drake.diagram.build`
+ `cmd_drake.diagram.simulate` + the files.

Outputs (``out_dir``): ``log.npz``, ``log.csv``, ``states.png``,
``torques.png``, ``path.png``, ``replay.html``, ``run.mcap`` (the run as a
ROS 2 recording, `cmd_drake.rosbridge`) with the rosbag2 ``metadata.yaml``
that makes the folder a ROS 2 bag, and ``summary.json`` (plus
what the reference adds, e.g. ``tracking.png`` and ``top_view.png`` for
trajectory references).  Nothing is written until the simulation has
finished; the files are first written into a temporary folder next to
``out_dir`` and then moved in one by one with ``os.replace``, so a failure
leaves ``out_dir`` as it was; files of an earlier run in ``out_dir`` that
the new run does not write are then removed (only this tool's files:
`KNOWN_OUTPUTS` and what the old ``summary.json`` lists).  On Linux with two
or more cores the figures and ``run.mcap`` are made by children forked before
the simulation, which import what they need meanwhile (`_Prepared`), the
reference's figures by a grandchild (`_Beside`), while this process writes
the rest.

Run ``python -m cmd_drake.runner --render-graphs`` to regenerate the diagram
graphs ``diagrams/<scenario>.svg`` (needs graphviz ``dot``).
"""

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from cmd_drake.diagram import build, simulate
from cmd_drake.errors import CmdError
from cmd_drake.model.state import STATE_NAMES
from cmd_drake.results import RunResult
from cmd_drake.scenario import Scenario, load_scenario
from cmd_drake.scenarios_index import diagrams_dir

#: The bundled scenarios (the checkout's diagrams/, or cmd_drake/diagrams in a wheel).
DIAGRAMS = diagrams_dir()


def _recording_meshcat():
    """One Meshcat per process for the HTML replays (no browser needed)."""
    global _MESHCAT
    if _MESHCAT is None:
        import logging

        from pydrake.geometry import Meshcat, MeshcatParams
        logger = logging.getLogger("drake")
        level = logger.level
        logger.setLevel(logging.WARNING)  # its URL is of no use: it only records
        try:
            _MESHCAT = Meshcat(MeshcatParams(host="localhost", port=None))
        finally:
            logger.setLevel(level)
    return _MESHCAT


_MESHCAT = None


def run_scenario(scenario: Scenario, out_dir=None, meshcat=None, duration=None,
                 realtime_rate=None, replay: bool = True, plots: bool = True,
                 seed=None, on_built=None, progress=None, mcap: bool = True,
                 live=None) -> RunResult:
    """Build, simulate and (optionally) write the outputs of a scenario.

    Parameters
    ----------
    scenario : Scenario
    out_dir : path, optional
        Where to write logs, plots, the HTML replay and ``summary.json``.
    meshcat : pydrake.geometry.Meshcat, optional
        A live Meshcat to draw into (and record from).  Without one, and with
        ``out_dir`` and ``replay``, a process-wide recording Meshcat is used.
    duration : float, optional
        Overrides ``scenario.duration``.
    realtime_rate : float, optional
        Overrides the simulator's ``target_realtime_rate`` (0: as fast as possible).
    replay, plots : bool
        Write the HTML replay / the PNG plots (with ``out_dir``).
    seed : int, optional
        Overrides ``scenario.random_seed``.
    on_built : callable, optional
        Called with the `BuiltDiagram` before the simulation starts (the
        command line compiles the run's kernels there,
        `cmd_drake.kernel_cache.compile_kernels`).
    progress : callable, optional
        ``progress(t)`` with the simulated time while simulating
        (`cmd_drake.diagram.simulate`).
    mcap : bool
        Write the ROS 2 recording ``run.mcap`` (with ``out_dir``;
        `cmd_drake.rosbridge.from_run.write_run_mcap`).
    live : optional
        A live view fed while simulating (`cmd_drake.rosbridge.live.LiveView`):
        ``live.start(built, simulator)`` after initialization, ``live.update(t)``
        with each progress report.

    Returns
    -------
    RunResult
    """
    if duration is not None:
        scenario = scenario.replace(duration=duration)
    scenario.validate()
    if meshcat is None and out_dir is not None and replay:
        meshcat = _recording_meshcat()
        meshcat.Delete()
    built = build(scenario, meshcat=meshcat)
    if on_built is not None:
        on_built(built)
    # Children forked now prepare (imports, first-use setup) while this process
    # simulates, then draw the figures and write run.mcap from the result.
    figures = _Prepared.start(scenario, _warm_figures, _draw_figures) \
        if out_dir is not None and plots else None
    recorder = _Prepared.start(scenario, _warm_mcap, _write_mcap) \
        if out_dir is not None and mcap else None
    try:
        recording = meshcat is not None and (out_dir is not None and replay)
        from cmd_drake.visualization import meshcat_viz as viz
        if meshcat is not None:
            scenario.reference is not None and scenario.reference.draw(meshcat, scenario.plant)
            planned = _planned_xy(scenario)
            viz.frame_camera(meshcat, planned)   # the live view: the start and the plan
        if recording:   # before Initialize: its publish is the replay's frame 0
            viz.start_recording(meshcat, fps=30)
        on_initialized = None
        if live is not None:
            on_initialized = lambda simulator: live.start(built, simulator)  # noqa: E731
            progress = _both(progress, live.update)
        result = simulate(built, seed=seed, realtime_rate=realtime_rate, progress=progress,
                          on_initialized=on_initialized)
        if recording:
            viz.finish_recording(meshcat)
            viz.frame_camera(meshcat, np.vstack([planned, result.states[:, :2]]))   # the replay
        if out_dir is not None:
            result.files = _write_outputs(result, Path(out_dir), meshcat if recording else None,
                                          plots, figures, mcap, recorder)
    finally:
        for child in (figures, recorder):
            if child is not None:
                child.cancel()
    return result


def _both(first, second):
    """``first(t)`` (if any), then ``second(t)``."""
    if first is None:
        return second

    def both(t):
        first(t)
        second(t)
    return both


def _planned_xy(scenario) -> np.ndarray:
    """The initial (x, y) and, for a planned reference, its path: what the camera frames."""
    xy = [np.asarray(scenario.initial_state, dtype=float)[:2].reshape(1, 2)]
    trajectory = getattr(scenario.reference, "trajectory", None)
    if callable(trajectory):
        xy.append(np.asarray(trajectory(scenario.model_params).path_xy(), dtype=float)[:, :2])
    return np.vstack(xy)


def _json_safe(obj):
    """Strict JSON: non-finite floats become null (JSON has no inf or NaN)."""
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# Output files
# ----------------------------------------------------------------------------
def csv_header(n_w: int):
    """Column names of ``log.csv`` (thesis notation, SI units)."""
    return (["t"] + list(STATE_NAMES) + [f"theta_{i + 1}" for i in range(n_w)]
            + [f"tau_{i + 1}" for i in range(n_w)] + ["x_r", "y_r", "phi_r"])


#: Files every run may write (the optional ones included); see `_previous_outputs`.
KNOWN_OUTPUTS = ("log.npz", "log.csv", "states.png", "torques.png", "path.png",
                 "tracking.png", "top_view.png", "mpc.png", "replay.html", "run.mcap",
                 "metadata.yaml", "summary.json")


def _previous_outputs(out_dir):
    """Names of the files an earlier run wrote into ``out_dir``: the
    `KNOWN_OUTPUTS` present plus those its ``summary.json`` lists under
    ``files`` (plain names only).  Nothing else in the folder is touched."""
    names = {n for n in KNOWN_OUTPUTS if (out_dir / n).is_file()}
    try:
        listed = json.loads((out_dir / "summary.json").read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        listed = []
    for n in listed if isinstance(listed, list) else []:
        if isinstance(n, str) and n and n == Path(n).name and not n.startswith(".") \
                and (out_dir / n).is_file():
            names.add(n)
    return names


def _write_outputs(result, out_dir, meshcat, plots, figures=None, mcap=False, recorder=None):
    """Write every output into a temp folder, then move each file into ``out_dir``;
    files of an earlier run there that this run does not write (e.g. a
    ``top_view.png`` or a ``replay.html`` written with other options) are then
    removed, so the folder holds one run's outputs only.  A folder that cannot
    be created or written raises `OutputPathError` (one line)."""
    from cmd_drake.fileio import OutputPathError, staging_dir
    tmp = staging_dir(out_dir)
    try:
        names = _write_all(result, tmp, meshcat, plots, figures, mcap, recorder)
        out_dir.mkdir(parents=True, exist_ok=True)
        stale = _previous_outputs(out_dir) - set(names.values())
        umask = os.umask(0)
        os.umask(umask)
        files = {}
        for key, name in names.items():
            os.chmod(tmp / name, 0o666 & ~umask)
            os.replace(tmp / name, out_dir / name)
            files[key] = str(out_dir / name)
        for name in sorted(stale):
            (out_dir / name).unlink(missing_ok=True)
        return files
    except OSError as e:
        if isinstance(e, OutputPathError):
            raise
        where = e.filename if e.filename else out_dir
        raise OutputPathError(f"cannot write {where}: {e.strerror or e}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _write_all(result, d, meshcat, plots, figures=None, mcap=False, recorder=None):
    """Every output into the folder ``d``; the figures by ``figures`` and the
    MCAP recording by ``recorder`` (`_Prepared` children, sent the result
    here) while this process writes the logs and the replay, or all here."""
    s = result.scenario
    n = s.plant.n_w
    children = [c for c in (figures if plots else None, recorder if mcap else None)
                if c is not None]
    if children and not _Prepared.send(children, result, d):
        children = []   # the children are gone: all here
    figures = figures if figures in children else None
    recorder = recorder if recorder in children else None
    names = _write_logs(result, d, meshcat, plots, figures, n)
    if mcap:
        got = recorder.names() if recorder is not None else None
        names.update(got if got is not None else _write_mcap(result, d))
    summary = dict(result.summary)
    summary["files"] = sorted(names.values()) + ["summary.json"]
    with open(d / "summary.json", "w") as f:
        json.dump(_json_safe(summary), f, indent=2, allow_nan=False)
    result.summary = summary
    names["summary"] = "summary.json"
    return names


def _warm_mcap(scenario) -> None:
    """What `_write_mcap` does once per process (`cmd_drake.rosbridge.from_run.warm_up`)."""
    from cmd_drake.rosbridge.from_run import warm_up
    warm_up(scenario)


def _write_mcap(result, d) -> dict:
    """``run.mcap`` and the rosbag2 ``metadata.yaml`` that makes the folder a ROS 2
    bag (`cmd_drake.rosbridge.from_run.write_run_mcap`) into ``d``."""
    from cmd_drake.rosbridge.from_run import write_run_mcap
    write_run_mcap(result, d / "run.mcap", d / "metadata.yaml")
    return {"mcap": "run.mcap", "bag_metadata": "metadata.yaml"}


def _write_logs(result, d, meshcat, plots, figures, n) -> dict:
    """``log.npz``, ``log.csv``, the replay and the figures into ``d``; their names."""
    names = {}
    np.savez(d / "log.npz", t=result.times, x=result.states, wheel_angles=result.wheel_angles,
             x_ref=result.references, tau=result.torques_at_log,
             tau_t=result.torque_times, tau_control=result.torques,
             state_names=np.array(STATE_NAMES),
             **({} if result.estimation is None else  # estimator: ekf
                {"x_hat": result.estimation["estimated_state"],
                 "bias_hat": result.estimation["bias_estimates"],
                 "bias_true": result.estimation["true_gyro_bias_filter_frame"],
                 "P_diag": result.estimation["covariance"]}))
    names["npz"] = "log.npz"
    table = np.column_stack([result.times, result.states, result.wheel_angles,
                             result.torques_at_log, result.references[:, :3]])
    np.savetxt(d / "log.csv", table, delimiter=",", header=",".join(csv_header(n)),
               comments="", fmt="%.10g")
    names["csv"] = "log.csv"
    if plots and figures is None:
        names.update(_draw_figures(result, d))
    if meshcat is not None:
        from cmd_drake.visualization.meshcat_viz import save_replay_html
        save_replay_html(meshcat, d / "replay.html")
        names["replay"] = "replay.html"
    if plots and figures is not None:
        drawn = figures.names()
        names.update(drawn if drawn is not None else _draw_figures(result, d))
    return names


def _draw_figures(result, d) -> dict:
    """Every figure of the run into ``d`` (`_run_figures`, `_reference_figures`);
    the reference's by a forked child meanwhile (`_Beside`).  Returns the names."""
    extra = None
    if result.scenario.reference is not None:
        extra = _Beside(lambda: _reference_figures(result, d))
    try:
        names = _run_figures(result, d)
        if extra is not None:
            names.update(extra.result())
    finally:
        if extra is not None:
            extra.cancel()
    return names


def _run_figures(result, d) -> dict:
    """``states.png``, ``torques.png``, ``path.png`` and the controller's figures."""
    from cmd_drake.visualization import plots as P
    s = result.scenario
    title = f"{s.name}: {s.controller.type}"
    P.plot_states(result.times, result.states, d / "states.png",
                  reference=result.references, title=title)
    P.plot_torques(result.torque_times, result.torques, d / "torques.png",
                   limit=s.torque_limit if math.isfinite(s.torque_limit) else None,
                   title=title)
    ref_xy = None if s.reference is None else result.references[-1, :2]
    waypoints = None
    planned = None if s.reference is None else s.reference.planned(s.plant)
    if planned is not None:  # a planned path, not a set point
        ref_xy = planned.path_xy()
        waypoints = None if not planned.waypoints else \
            [[w.x, w.y] for w in planned.waypoints]
    wall_boxes = getattr(s.reference, "wall_boxes", None)  # trajectory references
    P.plot_path(result.states[:, 0], result.states[:, 1], d / "path.png",
                reference_xy=ref_xy, waypoints=waypoints, title=title,
                walls=None if wall_boxes is None else wall_boxes())
    names = {"states_png": "states.png", "torques_png": "torques.png", "path_png": "path.png"}
    names.update(s.controller.write_outputs(result, d))  # e.g. the MPC's panels
    return names


def _reference_figures(result, d) -> dict:
    """The reference's figures (e.g. the thesis-style tracking figures)."""
    s = result.scenario
    return {} if s.reference is None else s.reference.write_outputs(result, d)


def _end_child(pid: int) -> None:
    """Kill the forked child ``pid`` (if it still runs) and reap it."""
    try:
        os.kill(pid, 9)
    except ProcessLookupError:
        pass
    os.waitpid(pid, 0)


def _child_result(pid: int, fd: int, timeout: float):
    """The JSON the forked child ``pid`` writes to the pipe ``fd`` (closed
    here), or None when it failed or wrote nothing within ``timeout`` s (it is
    then killed); the child is reaped either way."""
    import select
    with os.fdopen(fd) as f:
        ready, _, _ = select.select([f], [], [], timeout)
        text = f.read() if ready else ""
    if not ready:
        os.kill(pid, 9)
    _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) == 0 and text:
        return json.loads(text)
    return None


def _parallel() -> bool:
    """Whether figures are drawn in forked children (Linux, two or more cores;
    tests that look at the figures in this process patch it to False)."""
    return sys.platform == "linux" and (os.cpu_count() or 1) >= 2


def _fork() -> int:
    import warnings
    with warnings.catch_warnings():   # Python >= 3.12 warns about threads and fork
        warnings.simplefilter("ignore", DeprecationWarning)
        return os.fork()


class _Prepared:
    """A forked child, started before the simulation (`start`), that runs
    ``warm(scenario)`` (imports, first-use setup) while this process simulates, then
    ``job(result, d)`` on the result it is sent (`send`: its arrays pickled;
    the child has the scenario already) and sends back ``job``'s dict of file
    names (`names`).  The figures' child (`_warm_figures`, `_draw_figures`)
    and the MCAP's (`_warm_mcap`, `_write_mcap`).  None of it raises: a child
    that fails or is stuck is ended and its job is done here."""

    #: Seconds to wait for the child's files before doing its job here instead.
    TIMEOUT_S = 300.0

    @classmethod
    def start(cls, scenario, warm, job):
        """The child for ``scenario``, or None (no fork here)."""
        if not _parallel():
            return None
        try:
            return cls(scenario, warm, job)
        except OSError:
            return None

    def __init__(self, scenario, warm, job):
        down_r, down_w = os.pipe()
        up_r, up_w = os.pipe()
        pid = _fork()
        if pid == 0:   # the child
            os.close(down_w)
            os.close(up_r)
            code = 1
            try:
                _prepared_child(scenario, warm, job, down_r, up_w)
                code = 0
            finally:
                os._exit(code)
        os.close(down_r)
        os.close(up_w)
        self.pid, self.down, self.up = pid, down_w, up_r

    @staticmethod
    def send(children, result, d) -> bool:
        """Send the result (pickled once) to each child (False: one is gone;
        all are then cancelled)."""
        import dataclasses
        import pickle
        fields = {f.name: getattr(result, f.name) for f in dataclasses.fields(result)
                  if f.name != "scenario"}
        try:
            data = pickle.dumps((str(d), fields), protocol=pickle.HIGHEST_PROTOCOL)
            for child in children:
                with os.fdopen(child.down, "wb") as f:
                    child.down = None
                    f.write(len(data).to_bytes(8, "little") + data)
            return True
        except Exception:
            for child in children:
                child.cancel()
            return False

    def names(self):
        """The names of the files the child wrote, or None (it failed or took
        longer than `TIMEOUT_S`: ended)."""
        if self.pid is None:
            return None
        (pid, self.pid), (up, self.up) = (self.pid, None), (self.up, None)
        return _child_result(pid, up, self.TIMEOUT_S)

    def cancel(self):
        """End the child if it still runs; close the pipes."""
        if self.pid is not None:
            _end_child(self.pid)
            self.pid = None
        for fd in (self.down, self.up):
            if fd is not None:
                os.close(fd)
        self.down = self.up = None


def _prepared_child(scenario, warm, job, down, up):
    """`_Prepared`'s child: ``warm(scenario)``, wait for the result, ``job`` it."""
    import pickle
    warm(scenario)
    # Length first, then exactly that much: a sibling forked later holds a copy
    # of this pipe's write end, so its end of file comes only when that one exits.
    with os.fdopen(down, "rb") as f:
        size = int.from_bytes(f.read(8) or b"\0", "little")
        data = f.read(size) if size else b""
    if len(data) != size or not data:   # no result: the run failed
        return
    d, fields = pickle.loads(data)
    from cmd_drake.results import RunResult
    names = job(RunResult(scenario=scenario, **fields), Path(d))
    with os.fdopen(up, "w") as f:
        json.dump(names, f)


def _warm_figures(scenario) -> None:
    """Import matplotlib and load its fonts and mathtext (what the first figure costs)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from cmd_drake.visualization import plots, tracking  # noqa: F401
    fig = Figure(figsize=(1, 1))
    fig.subplots().set_xlabel(r"$\dot\theta_p$ (rad/s)")
    FigureCanvasAgg(fig).draw()


class _Beside:
    """``job()`` (files written, returning a dict of names) run beside this
    process: in a forked child on Linux with two or more cores, else (or when
    the child fails) here, when `result` is asked for.  The child has this
    process's memory as it was (the run's result, the imported modules), writes
    the files and sends back ``job()``'s dict; it never returns into the
    caller (``os._exit``)."""

    #: Seconds to wait for a child before its job is done here instead.
    TIMEOUT_S = 300.0

    def __init__(self, job):
        self.job = job
        self.pid = None
        if not _parallel():
            return
        read, write = os.pipe()
        pid = _fork()
        if pid == 0:   # the child
            os.close(read)
            code = 1
            try:
                with os.fdopen(write, "w") as f:
                    json.dump(job(), f)
                code = 0
            finally:
                os._exit(code)
        os.close(write)
        self.pid, self.read = pid, read

    def cancel(self):
        """End the child if it still runs (its result is not wanted)."""
        if self.pid is not None:
            _end_child(self.pid)
            os.close(self.read)
            self.pid = None

    def result(self) -> dict:
        if self.pid is not None:
            pid, self.pid = self.pid, None
            got = _child_result(pid, self.read, self.TIMEOUT_S)
            if got is not None:
                return got
        return self.job()   # no child, or it failed: here


# ----------------------------------------------------------------------------
# Diagram graphs
# ----------------------------------------------------------------------------
def graphviz_string(scenario: Scenario) -> str:
    """The closed loop's graph (Graphviz dot source), without a visualiser.

    Drake numbers the nodes by process-wide system ids and emits the edges in
    an unspecified order; both are made canonical here (ids renumbered in
    order of appearance, edges sorted) so that re-rendering gives the same SVG.
    """
    return _canonical_dot(build(scenario).diagram.GetGraphvizString())


def _canonical_dot(src: str) -> str:
    import re
    ids = {}

    def renumber(m):
        key = (m.group(1), m.group(2))
        if key not in ids:
            ids[key] = len([k for k in ids if k[0] == m.group(1)]) + 1
        return f"{m.group(1)}{ids[key]}"

    # nodes s<id>, clusters cluster<id>, _<id>; a nested diagram's port
    # clusters clusters<id>in / out and their nodes s<id>in / out
    src = re.sub(r"\b(s|clusters|cluster|_)(\d+)(?=[:\s\[;{]|diagram|subsystems|in\b|out\b)",
                 renumber, src)
    lines = src.splitlines()
    edge = [i for i, line in enumerate(lines) if " -> " in line]
    if edge:
        block = sorted(lines[i] for i in edge)
        for i, line in zip(edge, block):
            lines[i] = line
    return "\n".join(lines) + "\n"


def render_graph(scenario: Scenario, path) -> Path:
    """Render the diagram graph to SVG with graphviz ``dot`` (written atomically).

    ``path`` is checked first (`cmd_drake.fileio.check_output_file`): a
    directory, a path under a regular file or an unwritable folder raises
    `OutputPathError` before anything is built, and nothing is left behind."""
    from cmd_drake.fileio import OutputPathError, check_output_file, write_atomically
    path = check_output_file(path)
    dot = shutil.which("dot")
    if dot is None:
        raise CmdError("graphviz 'dot' is not installed (apt-get install graphviz)")
    src = graphviz_string(scenario)
    proc = subprocess.run([dot, "-Tsvg"], input=src.encode(), capture_output=True, check=False)
    if proc.returncode != 0:
        raise CmdError(f"dot failed: {' '.join(proc.stderr.decode().split())}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(path, proc.stdout)
    except OSError as e:
        raise OutputPathError(f"cannot write {path}: {e.strerror or e}") from None
    return path


def render_all_graphs(directory=DIAGRAMS):
    """Render ``<directory>/<name>.svg`` for every scenario YAML there."""
    written = []
    for yaml_file in sorted(Path(directory).glob("*.yaml")):
        scenario = load_scenario(yaml_file)
        written.append(render_graph(scenario, yaml_file.with_suffix(".svg")))
    return written


def main(argv=None):
    """``python -m cmd_drake.runner``: ``--render-graphs`` or run one scenario."""
    import argparse
    parser = argparse.ArgumentParser(
        prog="python -m cmd_drake.runner",
        description="Regenerate the diagram graphs (diagrams/*.svg) or run one scenario.")
    parser.add_argument("--render-graphs", action="store_true",
                        help="render diagrams/<scenario>.svg for every diagrams/*.yaml")
    parser.add_argument("scenario", nargs="?", help="a scenario YAML to run (no outputs)")
    args = parser.parse_args(argv)
    if args.render_graphs:
        for p in render_all_graphs():
            print(p)
    if args.scenario:
        r = run_scenario(load_scenario(args.scenario))
        print(json.dumps(r.summary, indent=2))
    if not args.render_graphs and not args.scenario:
        parser.print_help()


if __name__ == "__main__":
    main()
