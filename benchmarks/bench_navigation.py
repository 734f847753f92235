"""Cold region growth and GCS on generated maps, one row of JSON per map.

For each seed, `cmd_drake.navigation.generate.generate_map` (5 m x 4 m at
2 cm by default) is written to ``--maps`` and planned from its start to its
goal by `MapPlanReference` with an empty region cache (a temporary folder):
the regions grown for the query (count, CPU and wall time), the oracle's
verdict, GCS (success, CPU time, length) and the number of poses along the
GCS polyline in collision (`cmd_drake.navigation.oracle.check_path`, 5 mm
steps).  The smooth plan (`plan_through_regions`) is not run here.

    python benchmarks/bench_navigation.py 1 4 5 2 3 6 7 8
"""

import argparse
import json
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    """Run the benchmark over the seeds given; prints one JSON row per map."""
    from cmd_drake.config.map_plan import MapPlanReference
    from cmd_drake.navigation.generate import generate_map
    from cmd_drake.navigation.oracle import check_path
    from cmd_drake.params import CmdParameters
    from cmd_drake.planning.gcs import gcs_path
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seeds", type=int, nargs="+")
    ap.add_argument("--width", type=float, default=5.0)
    ap.add_argument("--height", type=float, default=4.0)
    ap.add_argument("--resolution", type=float, default=0.02)
    ap.add_argument("--maps", default="out/bench_navigation_maps", help="where the maps go")
    args = ap.parse_args(argv)
    params = CmdParameters.prototype()
    for seed in args.seeds:
        g = generate_map(seed, args.width, args.height, args.resolution)
        mp = g.write(Path(args.maps))
        with tempfile.TemporaryDirectory() as d:
            ref = MapPlanReference(map=str(mp), start=list(g.start), goal=list(g.goal),
                                   regions_dir=d)
            w0 = time.time()
            space = ref.free_space(params)
            oracle = (space.query or {}).get("oracle")
            row = dict(seed=seed, regions=len(space.regions),
                       regions_cpu_s=round(space.seconds, 1),
                       regions_wall_s=round(time.time() - w0, 1),
                       oracle=oracle.verdict if oracle is not None else None)
            try:
                ref.check_query(space, params)
                path = gcs_path(space.regions, ref.start, ref.goal)
                row.update(ok=True, gcs_cpu_s=round(path.seconds, 2),
                           gcs_length_m=round(path.length, 2),
                           gcs_collisions=check_path(ref.occupancy_map(), path.vertices))
            except Exception as e:   # one line per failure, the run goes on
                row.update(ok=False, error=str(e))
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
