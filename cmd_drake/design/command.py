"""``cmd-drake design report [--params FILE] --out DIR`` and
``cmd-drake design optimize SPEC.yaml --out DIR`` (thesis 3.3, co-design).

``report`` writes Figs 3.2-3.10 as PNGs, the acceleration sets of Figs 3.5-3.6
as a standalone meshcat page ``accel_sets.html`` (`cmd_drake.design.meshcat_sets`)
and ``design.json`` (`cmd_drake.design.summary`).  ``optimize`` writes ``design.json`` (the best
design, its objectives and the prototype's), ``params.yaml`` (the best
design's `CmdParameters`, loadable by ``--params`` and by a scenario's
``plant:``), ``designs.csv`` (the best design of every motor) and, with a
``pareto`` section, ``pareto.csv`` and ``pareto.png``; with a ``torque_margin``
section the per-motor designs are re-ranked by their closed-loop torque margin
(`cmd_drake.design.margin`; progress per design on stderr).  Bad input is one line
``cmd-drake: error: ...`` (exit 2) before anything is written; files are
written whole (temp file, then rename).
"""

import csv
import io
import json
import sys
from pathlib import Path

from cmd_drake.progress import add_output_options
from cmd_drake.validation import positive_int_argument


def add_parser(subparsers):
    """Register ``design`` with its two subcommands."""
    design = subparsers.add_parser("design", help="design analysis (thesis 3.3) and co-design",
                                   description="Design analysis of CMD layouts (thesis 3.3) "
                                               "and co-design of layout and motors.")
    dsub = design.add_subparsers(dest="design_command", metavar="ACTION",
                                 parser_class=type(design))
    dsub.required = True
    rep = dsub.add_parser("report", help="Figs 3.2-3.10, accel_sets.html and design.json",
                          description="Write Figs 3.2-3.10 (PNG) and design.json into DIR.")
    rep.add_argument("--params", metavar="FILE", default=None,
                     help="robot parameters YAML (default: the prototype)")
    rep.add_argument("--out", metavar="DIR", required=True, help="output folder")
    rep.add_argument("--fast", action="store_true", help="coarser grids (quick look)")
    opt = dsub.add_parser("optimize", help="co-design of roller angles, wheel positions, "
                                           "wheel radius and motor",
                          description="Optimise the design of SPEC.yaml (diagrams/design/) "
                                      "and write design.json, params.yaml, designs.csv "
                                      "(and pareto.csv, pareto.png) into DIR.")
    opt.add_argument("spec", metavar="SPEC.yaml", help="the design spec")
    opt.add_argument("--out", metavar="DIR", required=True, help="output folder")
    opt.add_argument("--starts", metavar="N", type=positive_int_argument, default=None,
                     help="starts per motor (default: the spec's)")
    add_output_options(opt)




def run(args) -> int:
    """Run ``design report`` or ``design optimize``; returns the exit status."""
    if args.design_command == "report":
        return _report(args)
    return _optimize(args)


def _report(args) -> int:
    from cmd_drake.cli_common import load_params
    from cmd_drake.design.figures import report_figures
    from cmd_drake.design.summary import design_summary
    from cmd_drake.fileio import check_output_dir, write_atomically
    base = load_params(args.params)
    out = check_output_dir(args.out)
    summary = design_summary(base)
    out.mkdir(parents=True, exist_ok=True)
    paths = report_figures(out, base, fast=args.fast)
    from cmd_drake.design.meshcat_sets import write_accel_sets_html
    tau_max = base.motor.controller_torque_limit
    scene = write_accel_sets_html(out / "accel_sets.html", tau_max=tau_max, base=base)
    summary["accel_sets_html_scale"] = {"dvx": scene["scale"][0], "dvy": scene["scale"][1],
                                        "ddphi": scene["scale"][2]}
    summary["files"] = sorted(list(paths) + ["accel_sets.html", "design.json"])
    write_atomically(out / "design.json", json.dumps(summary, indent=2) + "\n")
    print(f"design report: {len(paths)} figures, accel_sets.html (meshcat) and design.json "
          f"in {out}")
    for k in ("best_accel_roller_angle_deg", "best_power_roller_angle_deg",
              "equal_power_roller_angle_deg", "ordering_dvx_gain_percent",
              "central_wheel_gain_percent", "accel_set_volume"):
        print(f"  {k}: {_fmt(summary[k])}")
    return 0


def _fmt(v):
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items()) + "}"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _csv_text(rows):
    if not rows:
        return ""
    keys = list(rows[0])
    for r in rows[1:]:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _fmt_margin(m):
    import math
    return "failed (-inf)" if m is None or not math.isfinite(m) else f"{m:.4g}"


def _torque_margin(args, spec, results, status):
    """Closed-loop torque margins of the per-motor designs (re-ranks
    ``results``); the ``torque_margin`` record of design.json, or None."""
    if spec.torque_margin is None:
        return None
    from cmd_drake.design.margin import json_margin
    from cmd_drake.design.margin_runs import apply_torque_margin
    with _progress(args, "torque margin", len(results), "designs") as bar:
        ref = apply_torque_margin(spec, results, Path(args.spec).resolve().parent,
                                  progress=bar.step, status=status)
    tm = spec.torque_margin
    best = results[0].margin
    return {
        "definition": "min over runs and control steps of (tau_max - max_i |tau_i|) / tau_max, "
                      "unsaturated closed-loop demand; a fallen or off-track run: null (-inf)",
        "scenarios": list(tm.scenarios), "seeds": list(tm.seeds),
        "min_margin": tm.min_margin, "weight": spec.weights.torque_margin,
        "prototype": {**ref, "torque_margin": json_margin(ref["torque_margin"]),
                      "runs": [{**r, "margin": json_margin(r["margin"])} for r in ref["runs"]]},
        "best": None if best is None else {
            **best, "torque_margin": json_margin(best["torque_margin"]),
            "cost": json_margin(best["cost"]),
            "runs": [{**r, "margin": json_margin(r["margin"])} for r in best["runs"]]},
    }


def _stop_on_sigint(status):
    """Ctrl-C sets ``status["interrupted"]`` (the optimisation stops after the
    solve in progress and keeps what had finished); returns the restorer."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.getsignal(signal.SIGINT)
    if previous in (signal.SIG_IGN, None):
        return lambda: None
    signal.signal(signal.SIGINT, lambda signum, frame: status.__setitem__("interrupted", True))
    return lambda: signal.signal(signal.SIGINT, previous)


class _progress:
    """A `cmd_drake.progress.Progress` of ``total`` items (a bar on a terminal,
    a line per tenth otherwise; nothing with ``-q``); ``step(item)`` counts one."""

    def __init__(self, args, desc, total, unit):
        from cmd_drake.progress import Progress
        self.bar = Progress(desc, total, unit, quiet=getattr(args, "quiet", False))
        self.done = 0

    def step(self, item=None):
        self.done += 1
        self.bar.update_to(self.done, None if item is None else
                           f"{item:.3g}" if isinstance(item, float) else str(item))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.bar.close()
        return False


def _optimize(args) -> int:
    from cmd_drake.design.margin_runs import load_margin_scenarios
    from cmd_drake.design.optimize import DesignSpec
    from cmd_drake.errors import ParameterError
    from cmd_drake.fileio import check_output_dir
    if not Path(args.spec).is_file():
        raise ParameterError(f"{args.spec}: no such file")
    spec = DesignSpec.load(args.spec)
    if args.starts is not None:
        spec.starts = args.starts
    motors = spec.motor_list()
    if spec.torque_margin is not None:  # bad base scenarios fail before the optimisation
        load_margin_scenarios(spec.torque_margin, Path(args.spec).resolve().parent)
    out = check_output_dir(args.out)
    status = {}
    restore = _stop_on_sigint(status)
    try:
        return _optimize_run(args, spec, motors, out, status)
    finally:
        restore()


def _optimize_run(args, spec, motors, out, status) -> int:
    from cmd_drake.design.figures import pareto_figure
    from cmd_drake.design.margin_runs import margin_evaluator
    from cmd_drake.design.optimize import optimize, pareto_front, prototype_objectives
    from cmd_drake.errors import ParameterError
    from cmd_drake.fileio import write_atomically
    with _progress(args, "design optimize", len(motors), "motors") as bar:
        results = optimize(spec, progress=bar.step, status=status)
    if status.get("interrupted") and not results:
        raise KeyboardInterrupt
    if not results:
        raise ParameterError(f"{args.spec}: no motor of the table fits the bounds "
                             "(total_mass, r_w)")
    reference = prototype_objectives(spec)
    margin_record = _torque_margin(args, spec, results, status)
    best = results[0]
    out.mkdir(parents=True, exist_ok=True)
    files = ["design.json", "params.yaml", "designs.csv"]
    record = {"spec": str(args.spec), "best": best.row(), "prototype": reference,
              "gain_over_prototype_percent": {
                  k: 100.0 * (best.values[k] / reference[k] - 1.0) for k in reference},
              "solver": spec.solver, "starts_per_motor": spec.starts,
              "torque_margin": margin_record or "not evaluated (no torque_margin section)"}
    if status.get("interrupted"):
        record["interrupted"] = "Ctrl-C: the motors that finished only"
    if spec.pareto is not None and not status.get("interrupted"):
        with _progress(args, "pareto", spec.pareto.points, "points") as pbar:
            margin = margin_evaluator(spec, Path(args.spec).resolve().parent)
            rows = pareto_front(spec, progress=pbar.step, status=status, margin=margin)
        if status.get("interrupted"):
            record["interrupted"] = "Ctrl-C: the Pareto points that finished only"
        write_atomically(out / "pareto.csv", _csv_text(rows))
        pareto_figure(out / "pareto.png", rows, spec.pareto.objectives, reference)
        files += ["pareto.csv", "pareto.png"]
        record["pareto_objectives"] = list(spec.pareto.objectives)
    record["files"] = sorted(files)
    best.params.save(out / "params.yaml")
    write_atomically(out / "designs.csv", _csv_text([r.row() for r in results]))
    write_atomically(out / "design.json", json.dumps(record, indent=2) + "\n")
    print(f"design optimize: best {best.motor}: " + ", ".join(
        f"{k} {best.values[k]:.4g} (prototype {reference[k]:.4g})" for k in reference))
    if margin_record:
        m = best.margin
        print(f"  torque margin (closed loop, {len(m['runs']) if m else 0} runs): "
              + (f"{_fmt_margin(m['torque_margin'])}, peak {_fmt_margin(m['peak_tau_Nm'])} "
                 f"of {m['tau_max_Nm']:.4g} N m" if m else "not evaluated")
              + f" (prototype {_fmt_margin(margin_record['prototype']['torque_margin'])})"
              + ("" if m and m["feasible"] else
                 f"; no design reaches min_margin {spec.torque_margin.min_margin}"))
    print(f"  written to {out}")
    if status.get("interrupted"):
        print("cmd-drake: interrupted (kept what had finished)", file=sys.stderr)
        return 130
    return 0
