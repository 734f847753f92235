"""The co-design's closed-loop torque margin: how much of a design's motor
torque is left while it tracks a set of flat trajectories.

This module holds the spec and the definitions (pure); the evaluation,
`cmd_drake.design.margin_runs`, runs real closed-loop simulations through the
one wiring layer (`cmd_drake.runner.run_scenario` -> `cmd_drake.diagram.build`
/ `simulate`).  For a candidate design (its `CmdParameters`, from
`optimize.design_params`, and its motor's torque limit ``tau_max``), every
base scenario of the spec's ``torque_margin`` section (e.g.
``diagrams/design/margin_track.yaml``: a flat-output plan tracked by TVLQR) is
run with

* ``plant`` = the candidate's parameters and ``model`` = None (the model-based
  parts -- flat map, feed-forward torques, TVLQR gains -- know the candidate
  exactly);
* the controller's ``torque_limit`` lifted to `UNSATURATED` (N m), so the
  logged torques are the closed loop's *demand*, not a clipped copy of it;

for each seed of ``seeds``.  The margin of a design is

    margin = min over runs and control steps of (tau_max - max_i |tau_i|) / tau_max

(1: no torque used, 0: the motor is at its limit somewhere, < 0: the loop
demands more than the motor gives).  A run that falls (``upright`` false) or
tracks worse than ``max_rms_position_error_m`` counts as failed, as does one
that cannot be built or run for the design (its ``error`` is kept): its
margin, and so the design's, is ``-inf`` (infeasible).

It is expensive (one simulation per scenario and seed) and not smooth, so it is
not part of SNOPT's cost: `margin_runs.apply_torque_margin` evaluates it on the
per-motor designs the multistart returns, drops those under ``min_margin`` and
re-ranks the rest by ``cost - w (margin - margin_prototype)``.
"""

import math
from dataclasses import dataclass, field

from cmd_drake.errors import ParameterError

#: The controller torque limit of the margin runs (N m): far above any motor's.
UNSATURATED = 1.0e3


@dataclass
class TorqueMarginSpec:
    """The ``torque_margin`` section of a design spec.

    ``scenarios``: base scenario files (relative to the spec's folder);
    ``seeds``: the run seeds of each; ``duration``: overrides the scenarios'
    (0: theirs); ``min_margin``: designs below it are dropped (a constraint);
    ``max_rms_position_error_m``: a run tracking worse counts as failed.
    """

    scenarios: list[str] = field(default_factory=lambda: ["margin_track.yaml"])
    seeds: list[int] = field(default_factory=lambda: [0])
    duration: float = 0.0
    min_margin: float = 0.0
    max_rms_position_error_m: float = 0.05

    def validate(self) -> None:
        """Check every field; raise `ParameterError` naming the first bad one."""
        if not self.scenarios or not all(isinstance(s, str) and s for s in self.scenarios):
            raise ParameterError("torque_margin.scenarios: must be a non-empty list of "
                                 f"scenario files, got {self.scenarios!r}")
        if not self.seeds:
            raise ParameterError("torque_margin.seeds: must list at least one seed")
        if not (math.isfinite(self.duration) and self.duration >= 0):
            raise ParameterError(f"torque_margin.duration: must be >= 0 (0: the scenario's), "
                                 f"got {self.duration!r}")
        if not (math.isfinite(self.min_margin) and self.min_margin <= 1):
            raise ParameterError(f"torque_margin.min_margin: must be a number <= 1, "
                                 f"got {self.min_margin!r}")
        if not (math.isfinite(self.max_rms_position_error_m)
                and self.max_rms_position_error_m > 0):
            raise ParameterError("torque_margin.max_rms_position_error_m: must be positive, "
                                 f"got {self.max_rms_position_error_m!r}")


def json_margin(value: float):
    """A margin for JSON/CSV: ``None`` for ``-inf`` (a failed run)."""
    return None if not math.isfinite(value) else float(value)
