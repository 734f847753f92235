"""``DIR/report.md`` and its plots, from the ledger's records.

* the success rate with its Wilson score 95% interval (`wilson_interval`)
  and the count of each status;
* ``plots/metrics.png``: the distributions of the main metrics, successes
  and failures stacked;
* ``plots/plane.png``: the success rate over the initial-state plane of
  ``report.plane`` (default initial lean x initial lateral velocity), binned,
  with every run drawn on top;
* the worst runs (errors, then falls by time, then broken limits, then the
  rest by ``report.worst_by``) with the ``cmd-drake campaign ... --only k``
  command that replays each and writes its full outputs and replay.

Every file is written atomically (`cmd_drake.fileio`).
"""

import math
import shlex
from pathlib import Path

import numpy as np

from cmd_drake.campaign.draws import STATUSES, plane_value
from cmd_drake.campaign.spec import CampaignSpec
from cmd_drake.fileio import shown_path

#: Metrics drawn in ``plots/metrics.png`` when the runs have them.
PLOTTED = ("max_abs_theta_p_rad", "final_position_error_m", "max_abs_tau_Nm",
           "saturated_steps", "rms_theta_p_estimate_error_rad",
           "rms_theta_p_estimate_error_settled_rad",
           "final_position_estimate_error_m", "rms_position_error_m", "min_clearance_m")


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054):
    """Wilson score interval of a binomial proportion (default 95%):
    ``(low, high)``; ``(0, 1)`` for ``n = 0``."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def replay_command(spec: CampaignSpec, out_dir, k: int) -> str:
    """The command line that reruns run ``k`` of the campaign (``--only k``)."""
    return (f"cmd-drake campaign {shlex.quote(spec.source)} --out {shlex.quote(str(out_dir))} "
            f"--only {k}")


def _badness(record, worst_by):
    """Sort key: errors first, then falls (earliest first), then broken
    limits, then by ``worst_by`` (largest first)."""
    m = record.get("metrics") or {}
    status = record.get("status")
    value = m.get(worst_by)
    value = -math.inf if value is None else float(value)
    rank = {"error": 0, "fell": 1, "limit_violated": 2}.get(status, 3)
    fell_at = m.get("fell_at_s")
    return (rank, fell_at if (status == "fell" and fell_at is not None) else 0.0,
            -value, record["run"])


def worst_runs(records, spec: CampaignSpec, n=None):
    """The ``n`` worst records (default ``spec.report.worst``) by ``spec.report.worst_by``."""
    n = spec.report.worst if n is None else n
    return sorted(records, key=lambda r: _badness(r, spec.report.worst_by))[:n]


def _fmt(v, digits=4):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{digits}g}"


def _metric_values(records, key):
    vals = [(r.get("metrics") or {}).get(key) for r in records]
    return np.array([v for v in vals if isinstance(v, (int, float)) and not isinstance(v, bool)],
                    dtype=float)


def _plot_metrics(records, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cmd_drake.fileio import atomic_open
    keys = [k for k in PLOTTED if _metric_values(records, k).size]
    if not keys:
        return None
    cols = 2
    rows = math.ceil(len(keys) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(10, 3.0 * rows), squeeze=False,
                             layout="constrained")
    ok = [r for r in records if r["status"] == "ok"]
    bad = [r for r in records if r["status"] in ("fell", "limit_violated")]
    for ax, key in zip(axes.flat, keys):
        a, b = _metric_values(ok, key), _metric_values(bad, key)
        both = np.concatenate([a, b])
        bins = np.histogram_bin_edges(both, bins=30) if np.ptp(both) > 0 else 10
        # stepfilled: one polygon per stack instead of a rectangle per bin (with
        # the constrained layout: BENCHMARKS.md, "The test suite")
        ax.hist([a, b], bins=bins, stacked=True, histtype="stepfilled",
                color=["tab:green", "tab:red"], label=[f"ok ({a.size})", f"failed ({b.size})"])
        ax.set_title(key, fontsize=10)
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=90)
    plt.close(fig)
    return path


def _plot_plane(records, spec, path, bins=8):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cmd_drake.fileio import atomic_open
    ax_x, ax_y = spec.report.plane
    pts = [(plane_value(r, ax_x), plane_value(r, ax_y), r["status"] == "ok") for r in records
           if r["status"] != "error"]
    pts = [p for p in pts if p[0] is not None and p[1] is not None]
    if len(pts) < 2:
        return None
    x, y, ok = (np.array(v, dtype=float) for v in zip(*pts))
    rx = spec.initial_state[ax_x]
    ry = spec.initial_state[ax_y]
    ex = np.linspace(rx.low, rx.high, bins + 1) if rx.high > rx.low else np.array([rx.low - .5,
                                                                                   rx.low + .5])
    ey = np.linspace(ry.low, ry.high, bins + 1) if ry.high > ry.low else np.array([ry.low - .5,
                                                                                   ry.low + .5])
    total, _, _ = np.histogram2d(x, y, bins=[ex, ey])
    good, _, _ = np.histogram2d(x[ok == 1], y[ok == 1], bins=[ex, ey])
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(total > 0, good / total, np.nan)
    fig, ax = plt.subplots(figsize=(7, 5.5))
    mesh = ax.pcolormesh(ex, ey, rate.T, cmap="RdYlGn", vmin=0, vmax=1, shading="flat")
    fig.colorbar(mesh, ax=ax, label="success rate")
    for i in range(len(ex) - 1):
        for j in range(len(ey) - 1):
            if total[i, j]:
                ax.text(0.5 * (ex[i] + ex[i + 1]), 0.5 * (ey[j] + ey[j + 1]),
                        f"{int(good[i, j])}/{int(total[i, j])}", ha="center", va="center",
                        fontsize=7, zorder=3,
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))
    ax.scatter(x[ok == 1], y[ok == 1], s=3, c="k", marker=".", alpha=0.35, label="ok")
    ax.scatter(x[ok == 0], y[ok == 0], s=10, c="k", marker="x", linewidths=0.6, alpha=0.5,
               label="failed")
    units = {"theta_p": "rad", "phi": "rad", "x": "m", "y": "m", "vx": "m/s", "vy": "m/s",
             "dphi": "rad/s", "dtheta_p": "rad/s"}
    ax.set_xlabel(f"initial {ax_x} ({units[ax_x]})")
    ax.set_ylabel(f"initial {ax_y} ({units[ax_y]})")
    ax.set_title(f"{spec.name}: success over the initial {ax_x} x {ax_y} plane")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=90)
    plt.close(fig)
    return path


def write_report(spec: CampaignSpec, records, out_dir, *, requested: int,
                 extra_lines=()) -> Path:
    """Write ``report.md`` and ``plots/*.png`` for ``records`` (the runs
    below ``requested``); returns the report's path."""
    from cmd_drake.fileio import write_atomically
    out_dir = Path(out_dir)
    plots = out_dir / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    records = sorted(records, key=lambda r: r["run"])
    n = len(records)
    counts = {s: sum(r["status"] == s for r in records) for s in STATUSES}
    ok = counts["ok"]
    lo, hi = wilson_interval(ok, n)
    metrics_png = _plot_metrics(records, plots / "metrics.png")
    plane_png = _plot_plane(records, spec, plots / "plane.png") \
        if all(a in spec.initial_state for a in spec.report.plane) else None

    L = [f"# Campaign `{spec.name}`", ""]
    if spec.description:
        L += [" ".join(spec.description.split()), ""]
    L += [f"- spec: `{spec.source}` (identity `{spec.identity()[:12]}`), base scenario "
          f"`{shown_path(spec.base)}`" + (f" with `{' '.join(spec.overrides)}`" if spec.overrides else ""),
          f"- campaign seed {spec.seed}; runs recorded: {n} of {requested}"
          + ("" if n == requested else " (incomplete: rerun the same command to resume)"),
          f"- mismatch applied to: `{spec.mismatch.apply_to}`"
          + (f" ({', '.join(f'{k} +-{v:.0%}' for k, v in spec.mismatch.relative.items())})"
             if spec.mismatch.relative else " (none)"), ""]
    L += list(extra_lines) + ([""] if extra_lines else [])
    L += ["## Success", ""]
    if n:
        L += [f"**{ok} of {n} runs succeeded: {ok / n:.1%} (Wilson 95% interval "
              f"{lo:.1%} - {hi:.1%})**", ""]
    crit = ["upright"] if spec.success.upright else []
    crit += [f"{k} <= {v:g}" for k, v in spec.success.max.items()]
    crit += [f"{k} >= {v:g}" for k, v in spec.success.min.items()]
    L += [f"Success: {', '.join(crit) or 'the run completes'}.", "",
          "| status | runs | share |", "|---|---:|---:|"]
    L += [f"| {s} | {counts[s]} | {counts[s] / n:.1%} |" if n else f"| {s} | 0 | - |"
          for s in STATUSES]
    broken = {}
    for r in records:
        for v in r.get("violations") or []:
            key = v.split(" ")[0] if r["status"] == "limit_violated" else "fell"
            broken[key] = broken.get(key, 0) + 1
    if broken:
        L += ["", "Failed criteria (a run can break several):", "",
              "| criterion | runs |", "|---|---:|"]
        L += [f"| {k} | {v} |" for k, v in sorted(broken.items(), key=lambda kv: -kv[1])]
    L += ["", "## What varied", ""]
    for name, r in spec.initial_state.items():
        L.append(f"- initial {name}: U[{r.low:g}, {r.high:g}]")
    for name, rel in spec.mismatch.relative.items():
        L.append(f"- {spec.mismatch.apply_to} {name}: nominal x U[{1 - rel:g}, {1 + rel:g}]")
    for name, r in spec.vary.items():
        L.append(f"- {name}: U[{r.low:g}, {r.high:g}]")
    for i, f in enumerate(spec.faults):
        L.append(f"- fault {i} `{f.fault.get('type')}`: probability {f.probability:g}, start "
                 f"U[{f.start_s.low:g}, {f.start_s.high:g}] s")
    for i, p in enumerate(spec.pushes):
        force = (f"|f| U[{p.magnitude_n.low:g}, {p.magnitude_n.high:g}] N at direction "
                 f"U[{p.direction_rad.low:.3g}, {p.direction_rad.high:.3g}] rad"
                 if p.magnitude_n is not None else
                 f"f_x U[{p.force_n[0].low:g}, {p.force_n[0].high:g}] N, "
                 f"f_y U[{p.force_n[1].low:g}, {p.force_n[1].high:g}] N")
        where = "the CoM" if p.height_m is None else \
            f"height U[{p.height_m.low:g}, {p.height_m.high:g}] m"
        L.append(f"- push {i}: probability {p.probability:g}, at U[{p.time_s.low:g}, "
                 f"{p.time_s.high:g}] s for U[{p.duration_s.low:g}, {p.duration_s.high:g}] s, "
                 f"{force} at {where}, yaw torque U[{p.torque_nm.low:g}, "
                 f"{p.torque_nm.high:g}] N m")
    L.append(f"- sensor seed: {'drawn per run' if spec.random_seed == 'per_run' else spec.random_seed}")
    L += ["", "## Metrics", "", "| metric | runs | median | p5 | p95 | max |",
          "|---|---:|---:|---:|---:|---:|"]
    done = [r for r in records if r["status"] != "error"]
    for key in PLOTTED:
        v = _metric_values(done, key)
        if v.size:
            L.append(f"| {key} | {v.size} | {_fmt(float(np.median(v)))} | "
                     f"{_fmt(float(np.percentile(v, 5)))} | {_fmt(float(np.percentile(v, 95)))} "
                     f"| {_fmt(float(v.max()))} |")
    wall = _metric_values([{"metrics": {"w": r.get("wall_s")}} for r in records], "w")
    if wall.size:
        L += ["", f"Run time per run (one worker): median {np.median(wall):.2f} s, "
                  f"total {wall.sum():.0f} s of worker time."]
    if metrics_png:
        L += ["", "![metric distributions](plots/metrics.png)"]
    if plane_png:
        L += ["", f"## Success over the initial {spec.report.plane[0]} x "
                  f"{spec.report.plane[1]} plane", "", "![success plane](plots/plane.png)"]
    worst = worst_runs(records, spec)
    if worst:
        ax_x, ax_y = spec.report.plane
        L += ["", "## Worst runs", "",
              f"Ordered: errors, falls (earliest first), broken limits, then by "
              f"`{spec.report.worst_by}`.", "",
              f"| run | status | why | {ax_x}_0 | {ax_y}_0 | {spec.report.worst_by} | replay |",
              "|---:|---|---|---:|---:|---:|---|"]
        for r in worst:
            why = r.get("message") or "; ".join(r.get("violations") or []) or "-"
            why = why.replace("|", "/")
            L.append(f"| {r['run']} | {r['status']} | {why[:120]} | "
                     f"{_fmt(plane_value(r, ax_x))} | {_fmt(plane_value(r, ax_y))} | "
                     f"{_fmt((r.get('metrics') or {}).get(spec.report.worst_by))} | "
                     f"`{replay_command(spec, out_dir, r['run'])}` |")
    errors = {}
    for r in records:
        if r["status"] == "error":
            errors.setdefault(r.get("message"), []).append(r["run"])
    if errors:
        L += ["", "## Errors", ""]
        for msg, runs in errors.items():
            L.append(f"- {len(runs)} run(s) ({', '.join(map(str, runs[:10]))}"
                     f"{', ...' if len(runs) > 10 else ''}): `{msg}`")
    L += ["", "## Files", "",
          "- `results.jsonl`: one record per run (`run`, `seed`, `params`, `metrics`, `status`, "
          "`violations`, `message`), appended as runs finish",
          "- `results.parquet`: the same records as one flat table",
          "- `runs/<k>/`: the full outputs of a replayed run (`--only k`)", ""]
    return write_atomically(out_dir / "report.md", "\n".join(L))
