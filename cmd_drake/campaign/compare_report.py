"""The comparison's tables from its cells' ledgers: ``comparison.csv`` and ``comparison.md``.

`cell_stats` reduces a cell's records to one row: the success rate with its
Wilson 95% interval (`cmd_drake.campaign.report.wilson_interval`), the
status counts and, per metric of `COLUMNS`, the median over the runs that
completed (status ok, fell or limit_violated; ``error`` runs have no
metrics).  ``time_to_goal_1cm_s`` counts a run that never settled within
1 cm of the goal as infinitely long (so the median is "never" when at least
half never did) and ``arrived`` says how many did.  The compute per control
step is each run's median and 99th percentile of the controller's update
wall time (`cmd_drake.metrics`), their median over the runs.

`rank_values` ranks one statistic across the controllers (1 = best; equal
values share a rank, the next rank skips: 1, 1, 3); `table_8_1` does it for
every row of the spec's ``table`` and puts the thesis' rank next to each.
Given the records too, it tests every pair of controllers of a row on the
runs they share (the cells of a task share the campaign seed, so run k met
the same draws for every controller; `cmd_drake.significance`): the exact
McNemar test for a success rate (the pairs of its tasks pooled), the
Wilcoxon signed-rank test for a metric (the runs where both have a value;
a run that never arrived is later than any that did), Holm's adjustment
over the row's pairs, and ranks that separate only what differs at
`cmd_drake.significance.ALPHA` (`significance_ranks`; tied controllers
share a rank).
"""

import csv
import io
import math
from pathlib import Path

import numpy as np

from cmd_drake import significance
from cmd_drake.campaign.report import wilson_interval

#: Per-cell statistics: (key in the record's metrics, column, unit, what it is).
COLUMNS = (
    ("time_to_goal_1cm_s", "time_to_goal_1cm_s", "s",
     "time after which the position stays within 1 cm of the goal (median; never = inf)"),
    ("overshoot_m", "overshoot_m", "m", "overshoot past the goal along the start-goal line"),
    ("energy_tau2_Nm2s", "energy_tau2_Nm2s", "N^2 m^2 s", "int ||tau||^2 dt (thesis 8.1.3)"),
    ("max_abs_theta_p_rad", "peak_lean_rad", "rad", "peak |theta_p|"),
    ("max_abs_tau_Nm", "peak_torque_Nm", "N m", "peak |tau| of any wheel"),
    ("constraint_violation_s", "constraint_violation_s", "s",
     "time outside |theta_p| <= 0.3 rad, |vx|, |vy| <= 1 m/s, |dphi| <= 4 rad/s"),
    ("saturated_steps", "saturated_steps", "steps", "control steps with a torque at its limit"),
    ("min_clearance_m", "min_clearance_m", "m", "closest approach to a wall (< 0: contact)"),
    ("rms_jerk_mps3", "rms_jerk_mps3", "m/s^3", "RMS world-frame jerk of the body"),
    ("rms_position_error_m", "rms_tracking_error_m", "m",
     "RMS |position - the controller's own reference|"),
    ("final_position_error_m", "final_position_error_m", "m", "position error at the end"),
    ("control_update_median_s", "compute_median_s", "s",
     "controller update wall time per control step, median"),
    ("control_update_p99_s", "compute_p99_s", "s",
     "controller update wall time per control step, 99th percentile"),
)

#: Statistics a Table 8.1 row can rank by: the success rate or a column's metric key.
RANKABLE = ("success_rate",) + tuple(key for key, *_ in COLUMNS)


def run_value(record, key):
    """A run's value of ``key`` (a timing or a metric): a float, inf for a
    ``time_to_goal_1cm_s`` that never came, None where the run has none
    (an ``error`` run has no metrics)."""
    if record.get("status") == "error":
        return None
    v = (record.get("timing") or {}).get(key, (record.get("metrics") or {}).get(key))
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        return float(v)
    if key == "time_to_goal_1cm_s" and record.get("metrics"):
        return math.inf                    # never settled within 1 cm of the goal
    return None


def _values(records, key):
    out = [run_value(r, key) for r in records]
    return np.array([v for v in out if v is not None], dtype=float)


def cell_stats(records) -> dict:
    """One cell's statistics (module docstring); ``None`` where no run has
    the metric."""
    n = len(records)
    counts = {s: sum(r.get("status") == s for r in records)
              for s in ("ok", "fell", "limit_violated", "error")}
    lo, hi = wilson_interval(counts["ok"], n)
    s = {"runs": n, **counts, "success_rate": counts["ok"] / n if n else None,
         "wilson_low": lo if n else None, "wilson_high": hi if n else None}
    for key, *_ in COLUMNS:
        v = _values(records, key)
        s[key] = float(np.median(v)) if v.size else None
    arrivals = _values(records, "time_to_goal_1cm_s")
    s["arrived"] = int(np.sum(np.isfinite(arrivals)))
    return s


def pooled_success(stats_by_task: dict, tasks) -> tuple:
    """``(ok, runs)`` summed over ``tasks`` that have statistics."""
    ok = sum(stats_by_task[t]["ok"] for t in tasks if t in stats_by_task)
    n = sum(stats_by_task[t]["runs"] for t in tasks if t in stats_by_task)
    return ok, n


def rank_values(values: dict, better: str) -> dict:
    """Competition ranks of ``{controller: value}`` (None: not ranked; inf
    ranks last); values equal to 1e-12 relative share a rank."""
    present = {c: v for c, v in values.items() if v is not None}
    sign = 1.0 if better == "lower" else -1.0
    ranks = {}
    for c, v in present.items():
        better_count = 0
        for d, w in present.items():
            if d == c:
                continue
            a, b = sign * w, sign * v
            if a < b and not (math.isfinite(a) and math.isfinite(b)
                              and abs(a - b) <= 1e-12 * max(abs(a), abs(b))):
                better_count += 1
        ranks[c] = better_count + 1
    return ranks


def paired_test(metric, tasks, first, second):
    """The paired test of two controllers' records on ``tasks``
    (``first``/``second``: ``{task: records}``): McNemar on success
    (``status == ok``) for ``success_rate``, the pairs of every task pooled,
    else Wilcoxon on ``metric`` of ``tasks[0]``; runs are paired by their
    index, and only runs both cells recorded are used."""
    if metric == "success_rate":
        a, b = [], []
        for t in tasks:
            x = {r["run"]: r for r in first.get(t, [])}
            y = {r["run"]: r for r in second.get(t, [])}
            for k in sorted(x.keys() & y.keys()):
                a.append(x[k].get("status") == "ok")
                b.append(y[k].get("status") == "ok")
        return significance.mcnemar_paired(a, b)
    x = {r["run"]: run_value(r, metric) for r in first.get(tasks[0], [])}
    y = {r["run"]: run_value(r, metric) for r in second.get(tasks[0], [])}
    keys = [k for k in sorted(x.keys() & y.keys()) if x[k] is not None and y[k] is not None]
    return significance.wilcoxon_paired([x[k] for k in keys], [y[k] for k in keys])


def row_tests(metric, tasks, better, values, records_by_controller,
              alpha=significance.ALPHA) -> dict:
    """Every pair of the ranked controllers of one row tested
    (`paired_test`), Holm-adjusted over the row: ``{"tests": {(a, b):
    (PairedTest, adjusted p)}, "ranks": significance ranks, "order": best
    first, "next": {c: (the next-ranked controller, adjusted p) or None}}``;
    ``values``: ``{controller: point estimate or None}``."""
    ranked = [c for c, v in values.items() if v is not None]
    pairs = [(a, b) for i, a in enumerate(ranked) for b in ranked[i + 1:]]
    raw = [paired_test(metric, tasks, records_by_controller[a], records_by_controller[b])
           for a, b in pairs]
    adjusted = significance.holm([t.p for t in raw])
    tests = {pair: (t, q) for pair, t, q in zip(pairs, raw, adjusted)}
    by_set = {frozenset(pair): q for pair, q in zip(pairs, adjusted)}
    ranks, order = significance.significance_ranks(values, better, by_set, alpha)
    nxt = {c: ((order[i + 1], by_set[frozenset((c, order[i + 1]))])
               if i + 1 < len(order) else None) for i, c in enumerate(order)}
    return {"tests": tests, "ranks": ranks, "order": order, "next": nxt, "alpha": alpha}


def fmt_p(p) -> str:
    """A p-value for the tables (2 significant digits)."""
    return f"{p:.2g}"


def fmt(value, unit="") -> str:
    """A number for the tables (4 significant digits; inf: never)."""
    if value is None:
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "never"
    if isinstance(value, int):
        return str(value)
    text = f"{value:.4g}"
    return f"{text} {unit}".strip() if unit else text


def table_8_1(comparison, stats: dict, results: dict = None) -> list:
    """Rows ``{criterion, metric, tasks, better, cells: {controller: {rank,
    value, text, thesis}}, notes}``; ``stats``: ``{(task, controller): cell_stats}``.
    With ``results`` (``{(task, controller): records}``) each row also has
    ``significance`` (`row_tests`) and each cell ``sig_rank``, its rank by
    the paired tests."""
    units = {key: unit for key, _, unit, _ in COLUMNS}
    rows = []
    for row in comparison.table:
        values, texts, notes = {}, {}, ([row.note] if row.note else [])
        for t in row.tasks:
            task = comparison.tasks[t]
            if task.pending:
                notes.append(f"{t} pending: {task.pending}")
        for c in comparison.controllers:
            cells = [comparison.cell(t, c) for t in row.tasks]
            run = [x for x in cells if x.status == "run" and (x.task, c) in stats]
            if not run:
                na = [x for x in cells if x.status == "n/a"]
                texts[c] = (f"n/a: {na[0].reason}" if na else
                            f"pending: {cells[0].reason}" if cells else "-")
                values[c] = None
                continue
            if row.metric == "success_rate":
                by_task = {x.task: stats[(x.task, c)] for x in run}
                ok, n = pooled_success(by_task, [x.task for x in run])
                values[c] = ok / n if n else None
                lo, hi = wilson_interval(ok, n)
                texts[c] = f"{ok}/{n} = {ok / n:.0%} [{lo:.0%}, {hi:.0%}]" if n else "-"
            else:
                v = stats[(run[0].task, c)][row.metric]
                values[c] = v
                texts[c] = fmt(v, units.get(row.metric, ""))
                if row.metric == "time_to_goal_1cm_s":
                    st = stats[(run[0].task, c)]
                    texts[c] += f" ({st['arrived']}/{st['runs']} arrived)"
        ranks = rank_values(values, row.better)
        out = {"criterion": row.criterion, "metric": row.metric, "tasks": row.tasks,
               "better": row.better, "notes": notes,
               "cells": {c: {"rank": ranks.get(c), "value": values[c], "text": texts[c],
                             "thesis": row.thesis.get(c)}
                         for c in comparison.controllers}}
        if results is not None:
            by_controller = {c: {t: results[(t, c)] for t in row.tasks if (t, c) in results}
                             for c in comparison.controllers}
            sig = row_tests(row.metric, row.tasks, row.better, values, by_controller)
            out["significance"] = sig
            for c, cell in out["cells"].items():
                cell["sig_rank"] = sig["ranks"].get(c)
        rows.append(out)
    return rows


def csv_text(comparison, stats: dict) -> str:
    """``comparison.csv``: one row per (controller, task), the n/a and pending
    cells included with their reason."""
    keys = ["runs", "ok", "fell", "limit_violated", "error", "success_rate", "wilson_low",
            "wilson_high", "arrived"]
    header = ["controller", "task", "status", "reason", "campaign"] + keys + \
        [col for _, col, _, _ in COLUMNS]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for c in comparison.controllers:
        for t in comparison.tasks:
            cell = comparison.cell(t, c)
            st = stats.get((t, c))
            row = [c, t, cell.status, cell.reason, f"{t}/{c}/results.jsonl" if st else ""]
            row += [_csv(st.get(k)) if st else "" for k in keys]
            row += [_csv(st.get(key)) if st else "" for key, *_ in COLUMNS]
            w.writerow(row)
    return buf.getvalue()


def _csv(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return "inf" if math.isinf(v) else repr(v)
    return str(v)


def markdown(comparison, stats: dict, out_dir, results: dict = None) -> str:
    """``comparison.md``: Table 8.1 measured next to the thesis, then every
    cell's numbers per task, with where each comes from.  With ``results``
    the table's ranks are those of the paired tests (`table_8_1`), each with
    the adjusted p against the next-ranked controller, and a section lists
    every pair's test."""
    ctrl = comparison.controllers
    L = [f"# Controller comparison `{comparison.name}`", ""]
    if comparison.description:
        L += [comparison.description, ""]
    L += [f"- spec: `{comparison.source}`; {comparison.runs} runs per cell, campaign seed "
          f"{comparison.seed} (the same draws for every controller on a task); every "
          f"controller closed on the EKF",
          f"- every number below is a statistic of `{out_dir}/<task>/<controller>/results.jsonl`"
          f" (the cell's campaign spec beside it: `spec.yaml`, its report: `report.md`)", ""]
    table = table_8_1(comparison, stats, results)
    tested = results is not None
    L += ["## Table 8.1, measured", ""]
    if tested:
        alpha = significance.ALPHA
        L += ["Each cell: the rank (1 = most suitable) by paired tests on the shared draws (run "
              "k of every controller met the same draws): the exact McNemar test for a success "
              "rate, the Wilcoxon signed-rank test for a median, Holm-adjusted over the pairs "
              f"of the row; controllers whose difference is not significant at {alpha:g} "
              "(family-wise) share a rank, marked `=`. Then the number behind it, in brackets "
              "the thesis' qualitative rank (Table 8.1; the LQR is not in it), and the "
              "adjusted p against the next-ranked controller (`differs from` below "
              f"{alpha:g}, `tied with` above).", ""]
    else:
        L += ["Each cell: the measured rank (1 = most suitable) and the number behind it; in "
              "brackets the thesis' qualitative rank (Table 8.1; the LQR is not in it).", ""]
    L += ["| criterion | ranked by | " + " | ".join(ctrl[c]["label"] for c in ctrl) + " |",
          "|---|---|" + "---|" * len(ctrl)]
    for row in table:
        by = (f"`{row['metric']}` on {' + '.join(row['tasks'])} "
              f"({row['better']} is better" + ("; median" if row["metric"] != "success_rate"
                                               else "; pooled") + ")")
        cells = []
        sig = row.get("significance")
        for c in ctrl:
            x = row["cells"][c]
            thesis = f" (thesis {x['thesis']})" if x["thesis"] is not None else ""
            if x["rank"] is None:
                cells.append(f"{x['text']}{thesis}")
            elif sig is None:
                cells.append(f"**{x['rank']}**: {x['text']}{thesis}")
            else:
                rank = x["sig_rank"]
                shared = sum(1 for v in sig["ranks"].values() if v == rank) > 1
                text = f"**{rank}{'=' if shared else ''}**: {x['text']}{thesis}"
                if sig["next"][c] is not None:
                    d, q = sig["next"][c]
                    word = "differs from" if q < sig["alpha"] else "tied with"
                    text += f"; {word} {d}: p = {fmt_p(q)}"
                cells.append(text)
        L.append(f"| {row['criterion']} | {by} | " + " | ".join(cells) + " |")
        for note in row["notes"]:
            L.append(f"|  | _{note}_ |" + " |" * len(ctrl))
    if tested:
        L += ["", "## Paired tests", "",
              "Every pair of the controllers a row ranks, on the runs both recorded, paired by "
              "run index (`cmd_drake.significance`). McNemar: `b` draws only the first "
              "succeeded on, `c` only the second; Wilcoxon: the pairs with a non-zero "
              "difference and the signed-rank statistic W. p: two-sided; Holm: adjusted over "
              "the row's pairs.", "",
              "| criterion | pair | test | pairs | b / c or non-zero | statistic | p | p (Holm) "
              "| significant |",
              "|---|---|---|---:|---:|---:|---:|---:|---|"]
        for row in table:
            for (a, b), (t, q) in row["significance"]["tests"].items():
                counts = (f"{t.only_first} / {t.only_second}" if t.test == "mcnemar"
                          else str(t.nonzero))
                L.append(f"| {row['criterion']} | {a} - {b} | {t.test} | {t.pairs} | {counts} "
                         f"| {t.statistic:.6g} | {fmt_p(t.p)} | {fmt_p(q)} "
                         f"| {'yes' if q < row['significance']['alpha'] else 'no'} |")
    L += ["", "## Every cell", ""]
    units = {col: unit for _, col, unit, _ in COLUMNS}
    for t, task in comparison.tasks.items():
        L += [f"### {task.label} (`{t}`)", ""]
        if task.pending:
            L += [f"Pending: {task.pending}.", ""]
            continue
        L += ["| controller | success (Wilson 95%) | " + " | ".join(
            f"{col} ({units[col]})" for _, col, _, _ in COLUMNS) + " | campaign |",
              "|---|---|" + "---:|" * len(COLUMNS) + "---|"]
        for c in ctrl:
            cell = comparison.cell(t, c)
            st = stats.get((t, c))
            if st is None:
                L.append(f"| {ctrl[c]['label']} | {cell.status}: {cell.reason} |"
                         + " |" * len(COLUMNS) + " |")
                continue
            rate = (f"{st['ok']}/{st['runs']} = {st['success_rate']:.0%} "
                    f"[{st['wilson_low']:.0%}, {st['wilson_high']:.0%}]" if st["runs"] else "-")
            vals = [fmt(st[key]) for key, *_ in COLUMNS]
            L.append(f"| {ctrl[c]['label']} | {rate} | " + " | ".join(vals)
                     + f" | `{t}/{c}/` |")
        L.append("")
    L += ["## Metrics", ""]
    L += [f"- `{col}` ({unit}): {what}" for _, col, unit, what in COLUMNS]
    L += ["- success: the task's criterion (the cell's `spec.yaml`, `success:`); failures by "
          "kind in the cell's `report.md`", ""]
    return "\n".join(L)


def write_outputs(comparison, results: dict, out_dir) -> tuple:
    """Write ``comparison.csv`` and ``comparison.md`` (atomically) from
    ``{(task, controller): records}``; returns their paths and the stats."""
    from cmd_drake.fileio import write_atomically
    out_dir = Path(out_dir)
    stats = {key: cell_stats(records) for key, records in results.items()}
    csv_path = write_atomically(out_dir / "comparison.csv", csv_text(comparison, stats))
    md_path = write_atomically(out_dir / "comparison.md",
                               markdown(comparison, stats, out_dir, results))
    return md_path, csv_path, stats
