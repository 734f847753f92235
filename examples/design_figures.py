"""Figs 3.2-3.10 of thesis 3.3, the acceleration sets in meshcat
(``accel_sets.html``) and their numbers (``design.json``)::

    python examples/design_figures.py                       # into out/examples/design
    python examples/design_figures.py --params my.yaml      # another robot
    python examples/design_figures.py --smoke --out /tmp/d  # coarse grids (tests)

The same as ``cmd-drake design report [--params FILE] --out DIR``; the numbers
against the thesis: docs/api/guide/design.md.
"""

import argparse
import json
from pathlib import Path

from cmd_drake.design.figures import report_figures
from cmd_drake.design.meshcat_sets import write_accel_sets_html
from cmd_drake.design.summary import design_summary
from cmd_drake.params import CmdParameters


def main(argv=None) -> int:
    """Write every figure of 3.3, accel_sets.html and design.json into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/examples/design", help="output folder")
    parser.add_argument("--params", default=None, help="robot parameters YAML")
    parser.add_argument("--smoke", action="store_true", help="coarse grids (tests)")
    args = parser.parse_args(argv)
    base = CmdParameters.load(args.params) if args.params else CmdParameters.prototype()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = report_figures(out, base, fast=args.smoke)
    write_accel_sets_html(out / "accel_sets.html", tau_max=base.motor.controller_torque_limit,
                          base=base)
    summary = design_summary(base)
    (out / "design.json").write_text(json.dumps(summary, indent=2) + "\n")
    for k in ("best_accel_roller_angle_deg", "best_power_roller_angle_deg",
              "equal_power_roller_angle_deg", "ordering_dvx_gain_percent",
              "central_wheel_gain_percent", "accel_set_volume"):
        print(f"{k}: {summary[k]}  (thesis: {summary['thesis'].get(k, '-')})")
    print(f"{len(paths)} figures and accel_sets.html in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
