"""Co-design of a CMD layout and its motor, and its Pareto front::

    python examples/design_optimize.py                        # diagrams/design/prototype_motor.yaml
    python examples/design_optimize.py --spec diagrams/design/all_motors.yaml
    python examples/design_optimize.py --spec diagrams/design/torque_margin.yaml  # + closed-loop margin
    python examples/design_optimize.py --smoke --out /tmp/o   # one start, 3 Pareto points (tests)

Writes ``design.json`` (best design and the prototype's objectives),
``params.yaml`` (the design as `CmdParameters`, usable as a scenario's
``plant:``), ``designs.csv``, and with a ``pareto`` section ``pareto.csv``
and ``pareto.png``: the same as ``cmd-drake design optimize SPEC --out DIR``.
"""

import argparse
from pathlib import Path

from cmd_drake.cli import main as cli

REPO = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    """Run ``cmd-drake design optimize`` on ``--spec``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default=str(REPO / "diagrams/design/prototype_motor.yaml"))
    parser.add_argument("--out", default="out/examples/design_optimize", help="output folder")
    parser.add_argument("--smoke", action="store_true", help="one start per motor, 3 Pareto "
                                                             "points (tests)")
    args = parser.parse_args(argv)
    spec = args.spec
    if args.smoke:
        from cmd_drake.design.optimize import DesignSpec, ParetoSpec
        s = DesignSpec.load(spec)
        s.starts = 1
        if s.pareto is not None:
            s.pareto = ParetoSpec(objectives=s.pareto.objectives, points=3)
        Path(args.out).mkdir(parents=True, exist_ok=True)
        spec = str(Path(args.out) / "spec.yaml")
        s.save(spec)
    return cli(["design", "optimize", spec, "--out", args.out])


if __name__ == "__main__":
    raise SystemExit(main())
