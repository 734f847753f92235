"""Navigation on generated maps: our planner and OMPL's side by side, planned and driven on the EKF.

For each seed, `cmd_drake.navigation.generate.generate_map` (3 m x 2 m at
2 cm by default: rooms, walls with one door 0.12-0.40 m wide each, along x,
along y or oblique, boxes) is written to ``--maps``; the passability oracle
(`cmd_drake.navigation.oracle.passability`) says whether start and goal are
joined, and then each method plans from the start to the goal and, when it
found a plan, the CMD drives it with TVLQR on the EKF (as ``cmd-drake
navigate`` does):

* ``ours``: `cmd_drake.navigate.navigation_scenario` with an empty region
  cache (regions grown for the query, GCS, the smooth flat plan kept in the
  regions);
* ``rrtconnect``, ``bitstar``: `cmd_drake.navigation.peer.ompl_plan` with the
  same footprint checker, ``--budget`` s of CPU time each, seeded by the
  map's seed; the path's vertices are turned into flat outputs by
  `cmd_drake.navigation.peer.smooth_through` and driven the same way.

Each method runs in a child process of its own (a fresh OMPL random number
generator, a wall-clock limit ``--timeout``).  One JSON row per map is
appended to ``--out``; a rerun skips the seeds already there.  Per method:
``ok`` (a plan), ``error`` (one line), ``plan_cpu_s`` / ``plan_wall_s``,
``length_m`` (of the path), ``clearance_m`` (least distance of the true
footprint to the obstacles along the path), ``plan_collisions`` (poses of
the path in collision for the planner's checker, `oracle.check_path`), and
for the drive ``drive_collisions`` (`check_path` on the driven states),
``collision_free`` (the true footprint, lean included), ``min_clearance_m``,
``upright``, ``goal_error_m`` and ``success``.  ``--table`` prints the
Markdown summary of a results file instead.

    python benchmarks/bench_navigation.py --count 50 --out out/bench_navigation.jsonl
    python benchmarks/bench_navigation.py --table out/bench_navigation.jsonl
"""

import argparse
import json
import math
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

METHODS = ("ours", "rrtconnect", "bitstar")


#: Where a child says which stage it is in (read when it runs out of time).
_STAGE = {"file": None}


def _stage(name):
    if _STAGE["file"] is not None:
        Path(_STAGE["file"]).write_text(name)


def _in_child(fn, timeout):
    """``fn()`` in a forked child; its JSON-able result, or ``{"ok": False, "error": ...}``."""
    fd, _STAGE["file"] = tempfile.mkstemp(prefix="bench_navigation_stage_")
    os.close(fd)
    try:
        return _run_child(fn, timeout)
    finally:
        os.unlink(_STAGE["file"])
        _STAGE["file"] = None


def _run_child(fn, timeout):
    import select
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:   # the child
        os.close(r)
        try:
            out = fn()
        except BaseException as e:   # one line per failure, the benchmark goes on
            last = traceback.extract_tb(e.__traceback__)[-1]
            out = {"ok": False, "error": f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
                                         f" ({Path(last.filename).name}:{last.lineno})"}
        data = json.dumps(out).encode()
        with os.fdopen(w, "wb") as f:
            f.write(data)
        os._exit(0)
    os.close(w)
    chunks, t_end = [], time.time() + timeout
    with os.fdopen(r, "rb") as f:
        while True:
            left = t_end - time.time()
            if left <= 0:
                os.kill(pid, 9)
                os.waitpid(pid, 0)
                stage = Path(_STAGE["file"]).read_text() or "the start"
                return {"ok": False, "error": f"timeout: more than {timeout:g} s of wall time, "
                                              f"in {stage}"}
            ready, _, _ = select.select([f], [], [], min(left, 5.0))
            if ready:
                b = os.read(f.fileno(), 1 << 20)
                if not b:
                    break
                chunks.append(b)
    os.waitpid(pid, 0)
    try:
        return json.loads(b"".join(chunks).decode())
    except ValueError:
        return {"ok": False, "error": "the child died without a result"}


def _drive(reference, params, omap, checker):
    """Drive ``reference`` (planned already) with TVLQR on the EKF; the drive's entries."""
    import numpy as np

    from cmd_drake.config import ESTIMATORS
    from cmd_drake.config.tvlqr import TvlqrControllerConfig
    from cmd_drake.navigation.oracle import check_path
    from cmd_drake.runner import run_scenario
    from cmd_drake.scenario import Scenario
    ref = reference.trajectory(params)
    controller = TvlqrControllerConfig(Q=[1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0, 0, 0, 0, 0],
                                       R=100.0, method="finite_horizon", rate_hz=500.0,
                                       torque_limit=0.1845)
    scenario = Scenario(name="bench_navigation", description="", duration=float(ref.duration + 0.5),
                        initial_state=[float(v) for v in ref.initial_state], plant=params,
                        plant_mode="discrete", controller=controller, reference=reference,
                        estimator=ESTIMATORS["ekf"](), random_seed=0)
    c0, w0 = time.process_time(), time.time()
    _stage("the drive on the EKF")
    result = run_scenario(scenario, out_dir=None, replay=False, plots=False)
    s = result.summary
    X = np.asarray(result.states)
    return dict(drive_collisions=check_path(omap, X[:, :3], checker=checker),
                collision_free=bool(s.get("collision_free")),
                min_clearance_m=round(float(s["min_clearance_m"]), 4),
                upright=bool(s.get("upright")), goal_error_m=round(float(s["final_goal_error_m"]), 4),
                success=bool(s.get("success")), fell=bool(result.fell),
                drive_s=round(float(ref.duration), 2),
                drive_cpu_s=round(time.process_time() - c0, 1),
                drive_wall_s=round(time.time() - w0, 1))


def _plan_ours(map_file, start, goal, drive, iris="zo"):
    import numpy as np

    from cmd_drake.config.map_plan import MapPlanReference
    from cmd_drake.navigation.oracle import check_path
    from cmd_drake.navigation.peer import FootprintValidity, path_clearance
    from cmd_drake.params import CmdParameters
    params = CmdParameters.prototype()
    c0, w0 = time.process_time(), time.time()
    with tempfile.TemporaryDirectory() as d:   # what `cmd-drake navigate` plans, cold
        reference = MapPlanReference(map=str(map_file), start=list(start), goal=list(goal),
                                     regions_dir=d, iris=iris)
        reference.validate()
        _stage("regions")
        reference.free_space(params)
        _stage("GCS and the smooth plan")
        info = reference.trajectory(params).planning
    _stage("checks of the plan")
    omap = reference.occupancy_map()
    row = dict(ok=True, plan_cpu_s=round(time.process_time() - c0, 2),
               plan_wall_s=round(time.time() - w0, 1),
               regions=int(info["n_regions"]), regions_cpu_s=round(float(info["regions_time_s"]), 2),
               gcs_cpu_s=round(float(info["gcs"].seconds), 3),
               smooth_method=str(info["method"]), plan_slowed=float(info["slowed"]),
               plan_certified=bool(info["certified"]), region_cuts=int(info["region_cuts"]))
    V = np.asarray(info["gcs"].vertices)
    checker = FootprintValidity(omap, params).checker
    ref = reference.trajectory(params)
    row.update(vertices=len(V), length_m=round(float(info["path_length_m"]), 3),
               gcs_length_m=round(float(info["gcs"].length), 3),
               clearance_m=round(path_clearance(omap, V, params), 4),
               plan_collisions=check_path(omap, V, checker=checker),
               smooth_collisions=check_path(omap, ref.states[::10, :3], checker=checker))
    if drive:
        row.update(_drive(reference, params, omap, checker))
    return row


def _plan_peer(planner, map_file, start, goal, seed, budget, drive):
    from cmd_drake.navigation.oracle import check_path
    from cmd_drake.navigation.peer import FootprintValidity, ompl_plan, path_clearance
    from cmd_drake.params import CmdParameters
    params = CmdParameters.prototype()
    reference = _PeerReference(map=str(map_file), start=list(start), goal=list(goal))
    omap = reference.occupancy_map()
    validity = FootprintValidity(omap, params)
    _stage(f"OMPL {planner}")
    plan = ompl_plan(omap, start, goal, planner, budget, seed, validity=validity)
    row = dict(ok=plan.solved, status=plan.status, plan_cpu_s=round(plan.cpu_seconds, 2),
               plan_wall_s=round(plan.seconds, 2), state_checks=plan.state_checks)
    if not plan.solved:
        row["error"] = f"OMPL {planner}: {plan.status} in {budget:g} s"
        return row
    V = plan.vertices
    row.update(vertices=len(V), length_m=round(plan.length, 3),
               clearance_m=round(path_clearance(omap, V, params), 4),
               plan_collisions=check_path(omap, V, checker=validity.checker))
    reference.peer_vertices, reference.validity = V, validity
    _stage("the smooth plan")
    try:
        ref = reference.trajectory(params)
    except Exception as e:   # the smooth plan failed: the path stays counted, the drive not
        row.update(smooth_error=str(e).splitlines()[0])
        return row
    row.update(smooth_method=str(ref.planning["method"]),
               plan_slowed=float(ref.planning["slowed"]),
               smooth_length_m=round(float(ref.planning["path_length_m"]), 3),
               smooth_collisions=check_path(omap, ref.states[::10, :3], checker=validity.checker))
    if drive:
        row.update(_drive(reference, params, omap, validity.checker))
    return row


def _peer_reference_class():
    import numpy as np

    from cmd_drake.config.map_plan import MapPlanReference
    from cmd_drake.errors import ScenarioError

    class PeerReference(MapPlanReference):
        """`MapPlanReference` whose plan is the flat outputs through a peer's vertices."""

        def _plan(self, params):
            from cmd_drake.model.geometry import footprint_size
            from cmd_drake.navigation.peer import smooth_through
            from cmd_drake.planning.gcs import GcsPath, path_length
            from cmd_drake.planning.trajectory import ReferenceTrajectory as Ref, clearance
            t0 = time.process_time()
            S, info = smooth_through(self.peer_vertices, self.validity,
                                     (self.v_max, self.a_max, self.dphi_max, self.ddphi_max))
            ref = Ref.from_flat(S, params, rate_hz=self.rate_hz, name="peer",
                                waypoints=info["waypoints"], settle_s=self.settle_s)
            lean = float(np.max(np.abs(ref.states[:, 3])))
            c = float(np.min(clearance(ref.states[::25], self.wall_boxes(),
                                       footprint_size(params))))
            if not c > 0.0:
                raise ScenarioError(f"the smooth plan leans up to {lean:.3f} rad and its "
                                    f"footprint then reaches an obstacle ({1e3 * c:.0f} mm)")
            V = np.asarray(self.peer_vertices)
            # the entries `MapPlanReference.summary_extras` reads of a plan of ours
            info.update(method="peer", slowed=1.0, certified=False, region_cuts=0)
            info.update(planned_max_abs_lean_rad=lean, planned_min_clearance_m=c,
                        gcs=GcsPath(V, np.ones(len(V) - 1)), plan_time_s=time.process_time() - t0,
                        regions_time_s=0.0, regions_cached=False, n_regions=0,
                        regions_file=None, path_length_m=path_length(S), space=None)
            ref.planning = info
            return ref

    return PeerReference


class _LazyPeer:
    def __call__(self, **kw):
        return _peer_reference_class()(**kw)


_PeerReference = _LazyPeer()


def run_map(seed, args, done_methods=()):
    """The row of one seed: the map, the oracle's verdict and each method's entries."""
    from cmd_drake.navigation.generate import generate_map
    from cmd_drake.navigation.oracle import passability
    g = generate_map(seed, args.width, args.height, args.resolution)
    map_file = g.write(Path(args.maps))
    c0 = time.process_time()
    o = passability(g.omap, g.start, g.goal)
    row = dict(seed=seed, iris=args.iris, map=str(map_file), size=[args.width, args.height, args.resolution],
               start=[round(v, 4) for v in g.start], goal=[round(v, 4) for v in g.goal],
               doors=[dict(orientation=w.orientation, width=round(d.width, 4)) for w, d in g.doors],
               boxes=len(g.boxes), oracle=o.verdict, oracle_reason=o.reason,
               oracle_cpu_s=round(time.process_time() - c0, 2), budget_s=args.budget)
    b = o.bottleneck if o.bottleneck is not None else o.narrowest
    if b is not None:
        row["narrowest"] = dict(x=round(b.x, 3), y=round(b.y, 3), gap_m=round(b.gap_m, 3),
                                needed_m=round(b.needed_m, 3))
    for m in args.methods:
        t = time.time()
        if m == "ours":
            res = _in_child(lambda: _plan_ours(map_file, g.start, g.goal, not args.no_drive,
                                               args.iris), args.timeout)
        else:
            res = _in_child(lambda: _plan_peer(m, map_file, g.start, g.goal, seed, args.budget,
                                               not args.no_drive), args.timeout)
        res["wall_s"] = round(time.time() - t, 1)
        row[m] = res
    return row


def _preload():
    """Import what every child needs once, before the first fork (OMPL's random
    number generator is not started by an import)."""
    import ompl.geometric  # noqa: F401
    import pydrake.all  # noqa: F401

    import cmd_drake.config.tvlqr  # noqa: F401
    import cmd_drake.navigate  # noqa: F401
    import cmd_drake.navigation.peer  # noqa: F401
    import cmd_drake.runner  # noqa: F401


def _done(path):
    rows = {}
    if Path(path).is_file():
        for line in Path(path).read_text().splitlines():
            if line.strip():
                try:
                    r = json.loads(line)
                except ValueError:   # a line cut by a killed run: run that map again
                    continue
                rows[r["seed"]] = r
    return rows


def _median(v):
    v = sorted(v)
    if not v:
        return math.nan
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def _quantile(v, q):
    v = sorted(v)
    return v[min(len(v) - 1, int(math.ceil(q * len(v))) - 1)] if v else math.nan


def table(rows, methods=METHODS) -> str:
    """The Markdown summary of result rows: one column per method."""
    rows = [r for r in rows if all(m in r for m in methods)]
    passable = [r for r in rows if r["oracle"] == "passable"]
    impassable = [r for r in rows if r["oracle"] == "impassable"]
    undecided = [r for r in rows if r["oracle"] == "undecided"]
    lines = [f"Maps: {len(rows)} ({len(passable)} passable, {len(impassable)} impassable, "
             f"{len(undecided)} undecided by the oracle).", "",
             "| | " + " | ".join(methods) + " |", "|---|" + "---:|" * len(methods)]

    def add(label, fn):
        lines.append(f"| {label} | " + " | ".join(fn(m) for m in methods) + " |")

    def ok_on(rs, m):
        return [r for r in rs if r[m].get("ok")]

    def pct(a, b):
        return f"{len(a)}/{len(b)} ({100.0 * len(a) / len(b):.0f} %)" if b else "-"

    def stat(m, key, fmt="{:.2f}", rs=None):
        vals = [r[m][key] for r in ok_on(rs if rs is not None else passable, m)
                if isinstance(r[m].get(key), (int, float))]
        if not vals:
            return "-"
        return (f"{fmt.format(_median(vals))} / {fmt.format(_quantile(vals, 0.9))} / "
                f"{fmt.format(max(vals))}")

    add("plans on passable maps", lambda m: pct(ok_on(passable, m), passable))
    add("plans on impassable maps (must be 0)", lambda m: str(len(ok_on(impassable, m))))
    add("plans on undecided maps", lambda m: f"{len(ok_on(undecided, m))}/{len(undecided)}")
    add("plan CPU s, median / p90 / max", lambda m: stat(m, "plan_cpu_s", "{:.1f}"))
    add("plan wall s, median / p90 / max", lambda m: stat(m, "plan_wall_s", "{:.1f}"))
    add("path length m, median / p90 / max", lambda m: stat(m, "length_m"))
    add("path clearance mm (true footprint), min / median",
        lambda m: (lambda v: f"{1e3 * min(v):.1f} / {1e3 * _median(v):.1f}" if v else "-")(
            [r[m]["clearance_m"] for r in ok_on(passable, m) if "clearance_m" in r[m]]))
    add("paths with poses in collision (checker, margin incl.)",
        lambda m: str(sum(1 for r in ok_on(passable, m) if r[m].get("plan_collisions", 0) > 0)))
    add("smooth plans with poses in collision (checker, margin incl.)",
        lambda m: str(sum(1 for r in ok_on(passable, m) if r[m].get("smooth_collisions", 0) > 0)))
    add("smooth plan failed", lambda m: str(sum(1 for r in ok_on(passable, m)
                                                 if "smooth_error" in r[m])))
    driven = {m: [r for r in ok_on(passable, m) if "drive_collisions" in r[m]] for m in methods}
    add("driven on the EKF", lambda m: str(len(driven[m])))
    add("drives with poses in collision (check_path)",
        lambda m: str(sum(1 for r in driven[m] if r[m]["drive_collisions"] > 0)))
    add("drives touching an obstacle (true footprint)",
        lambda m: str(sum(1 for r in driven[m] if not r[m]["collision_free"])))
    add("drives upright", lambda m: f"{sum(1 for r in driven[m] if r[m]['upright'])}"
                                    f"/{len(driven[m])}")
    add("drives reaching the goal (< 5 cm), collision-free",
        lambda m: f"{sum(1 for r in driven[m] if r[m]['success'])}/{len(driven[m])}")
    add("min clearance driven mm, min / median",
        lambda m: (lambda v: f"{1e3 * min(v):.1f} / {1e3 * _median(v):.1f}" if v else "-")(
            [r[m]["min_clearance_m"] for r in driven[m]]))
    return "\n".join(lines)


def failures(rows, method="ours") -> str:
    """One line per passable map the method did not plan (its error)."""
    out = []
    for r in rows:
        if r["oracle"] == "passable" and method in r and not r[method].get("ok"):
            doors = ", ".join(f"{d['orientation']} {100 * d['width']:.0f} cm" for d in r["doors"])
            out.append(f"- seed {r['seed']} (doors: {doors}): {r[method].get('error')}")
    return "\n".join(out)


def main(argv=None) -> int:
    """Run the benchmark (or print the table of a results file)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seeds", type=int, nargs="*", help="the maps' seeds (default: --count)")
    ap.add_argument("--count", type=int, default=50, help="seeds 0 .. COUNT-1 (default 50)")
    ap.add_argument("--width", type=float, default=3.0)
    ap.add_argument("--height", type=float, default=2.0)
    ap.add_argument("--resolution", type=float, default=0.02)
    ap.add_argument("--budget", type=float, default=10.0,
                    help="CPU time (s) of each OMPL planner per map (default 10)")
    ap.add_argument("--timeout", type=float, default=900.0,
                    help="wall time (s) after which a method's child is stopped (default 900)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--no-drive", action="store_true", help="plan only")
    ap.add_argument("--iris", choices=("zo", "np2"), default="zo",
                    help="ours: the region-growing algorithm (RegionSettings.iris; default zo)")
    ap.add_argument("--maps", default="out/bench_navigation_maps", help="where the maps go")
    ap.add_argument("--out", default="out/bench_navigation.jsonl", help="the rows (appended)")
    ap.add_argument("--table", metavar="JSONL", help="print the summary of a results file")
    args = ap.parse_args(argv)
    args.methods = [m for m in args.methods.split(",") if m]
    if args.table:
        rows = sorted(_done(args.table).values(), key=lambda r: r["seed"])
        methods = [m for m in args.methods if any(m in r for r in rows)]
        print(table(rows, methods))
        fails = failures(rows)
        if fails:
            print("\nOur planner on passable maps, not planned:\n" + fails)
        return 0
    _preload()
    seeds = args.seeds or list(range(args.count))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = _done(out)
    todo = [s for s in seeds if s not in done]
    print(f"{len(seeds) - len(todo)} of {len(seeds)} maps done in {out}; {len(todo)} to go",
          file=sys.stderr, flush=True)
    t0 = time.time()
    for n, seed in enumerate(todo, 1):
        row = run_map(seed, args)
        with out.open("a") as f:
            f.write(json.dumps(row) + "\n")
        per = (time.time() - t0) / n
        said = "; ".join(f"{m} {'ok' if row[m].get('ok') else 'FAIL'} {row[m]['wall_s']:.0f} s"
                         + (" drive " + ("clear" if row[m].get("drive_collisions") == 0
                                         else "HIT") if "drive_collisions" in row[m] else "")
                         for m in args.methods)
        print(f"[{n}/{len(todo)}] seed {seed} {row['oracle']}: {said}; "
              f"{per:.0f} s/map, ~{per * (len(todo) - n) / 60:.0f} min left",
              file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
