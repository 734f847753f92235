"""Benchmark: the exported C controllers' update (``cmd-drake export``) against the
Python controller's in the loop.

For each scenario: a short run on the true state logged at every control update;
its controller's median update time in the loop (``RunResult.timing``, the
update alone, its inputs read before the clock starts); then the export,
compiled with ``gcc -std=c99 -O2``, runs its update over the same logged
states (the harness's parsing and printing outside the timed loop) and reports
CPU time per update.  The MPC's C update is the part without the solver: the
parameter, the dual-mode check and, on QP steps, the QP's data for DAQP.

Printed, never asserted.  Run::

    python benchmarks/bench_export.py [--repeat 200]
"""

import argparse
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from cmd_drake.diagram import build, simulate
from cmd_drake.export import export_controller
from cmd_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
SCENARIOS = (("balance", 2.0), ("velocity_lqr", 2.0), ("gap_navigation", 3.0),
             ("mpc_balance", 3.0), ("mpc_y_step", 2.0))

#: Times ``repeat`` passes of the update over the rows (t, x, x_ref) on stdin.
TIMER = r"""#include <stdio.h>
#include <time.h>
#include "cmd_controller.h"
#define MAX_ROWS 4000
static double rows[MAX_ROWS][1 + 2 * CMD_N_X];
int main(int argc, char **argv)
{
    static cmd_controller_state s;
    double ff[CMD_N_W] = {0.0}, tau[CMD_N_W], sink = 0.0;
    int n = 0, i, k, repeat = 1;
    clock_t t0;
    if (argc > 1) sscanf(argv[1], "%d", &repeat);
    while (n < MAX_ROWS && scanf("%lf", &rows[n][0]) == 1) {
        for (i = 1; i < 1 + 2 * CMD_N_X; ++i) if (scanf("%lf", &rows[n][i]) != 1) return 2;
        ++n;
    }
    t0 = clock();
    for (k = 0; k < repeat; ++k) {
        cmd_controller_init(&s);
        for (i = 0; i < n; ++i) {
            cmd_controller_update(&s, rows[i][0], rows[i] + 1, rows[i] + 1 + CMD_N_X, ff, tau);
            sink += tau[0];
        }
    }
    printf("%.6g %d %g\n", (double)(clock() - t0) / CLOCKS_PER_SEC / ((double)n * repeat), n,
           sink);
    return 0;
}
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200)
    args = parser.parse_args(argv)
    gcc = shutil.which("gcc")
    if gcc is None:
        raise SystemExit("gcc is not on PATH")
    tmp = Path(tempfile.mkdtemp(prefix="bench_export_"))
    print(f"{'scenario':<16} {'Python update (us)':>19} {'C update (us)':>14} {'ratio':>7}")
    try:
        for name, duration in SCENARIOS:
            scenario = load_scenario(DIAGRAMS / f"{name}.yaml", overrides=["estimator=none"])
            period = scenario.controller.period
            scenario = scenario.replace(duration=period * round(duration / period),
                                        log_rate_hz=1.0 / period)
            result = simulate(build(scenario))
            rows = result.per_update()
            python_s = result.timing["control_update_median_s"]
            out = tmp / name
            export_controller(scenario, out)
            (out / "timer.c").write_text(TIMER)
            subprocess.run([gcc, "-std=c99", "-O2", "timer.c", "cmd_controller.c", "-lm", "-o",
                            "timer"], cwd=out, check=True)
            text = "\n".join(" ".join("%.17g" % v for v in row) for row in
                             np.column_stack([rows["t"], rows["x"], rows["reference"]]))
            done = subprocess.run([str(out / "timer"), str(args.repeat)], input=text,
                                  capture_output=True, text=True, check=True)
            c_s = float(done.stdout.split()[0])
            print(f"{name:<16} {python_s * 1e6:>19.2f} {c_s * 1e6:>14.3f} "
                  f"{python_s / c_s:>7.0f}")
    finally:
        shutil.rmtree(tmp, True)


if __name__ == "__main__":
    main()
