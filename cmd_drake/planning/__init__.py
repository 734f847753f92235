"""cmd_drake.planning: differential flatness and polynomial trajectories (thesis ch. 7).

* `FlatModel` (flatness.py): the flat outputs of (7.1.2) and the map from
  their derivatives to states, accelerations and wheel torques (7.1.3-6).
* `Vertex`, `Segment`, `PolynomialOptimization` (polynomials.py): optimally
  smooth piecewise polynomials through waypoints (7.3), by a closed form
  (banded KKT, reduced or QR-nullspace: closed_form.py) or a
  `MathematicalProgram` QP; `solve_closed_form` and `solve_qp` return Drake
  `PiecewisePolynomial` s.
* `optimize_segment_times` (timing.py): segment durations by gradient descent
  on (7.3.16).
* `solve_recursive`, `solve_sos` (constrained.py, sos.py): velocity-constrained
  trajectories on three subsegments per segment (7.4.1-8), per axis or under a
  circular limit through an M-gon; the recursion by default in the free vertex
  derivatives with DAQP (reduced_qp.py).
* `TrapezoidalLimits`, `plan_min_time`, `solve_min_time` (min_time.py): the
  two-stage trapezoidal minimum-time timing (7.4.22-30).
* `Waypoint`, `plan_waypoints`, `ReferenceTrajectory`, `load_trj` (trajectory.py):
  planned references (flat plan -> states, accelerations and feed-forward
  torques) and the author's ``.trj`` files; footprint clearance checks.

Pure math: nothing here builds Drake systems.
"""

from cmd_drake.planning.constrained import solve_recursive, solve_sos
from cmd_drake.planning.flatness import FlatModel
from cmd_drake.planning.min_time import TrapezoidalLimits, plan_min_time, solve_min_time
from cmd_drake.planning.polynomials import (
                                            Derivative,
                                            PolynomialOptimization,
                                            PolynomialSolution,
                                            Segment,
                                            Vertex,
                                            solve_closed_form,
                                            solve_qp,
)
from cmd_drake.planning.timing import TimingResult, optimize_segment_times
from cmd_drake.planning.trajectory import ReferenceTrajectory, Waypoint, load_trj, plan_waypoints

__all__ = ["FlatModel", "Derivative", "Vertex", "Segment", "PolynomialOptimization",
           "PolynomialSolution", "solve_closed_form", "solve_qp", "TimingResult",
           "optimize_segment_times", "solve_recursive", "solve_sos", "TrapezoidalLimits",
           "plan_min_time", "solve_min_time", "ReferenceTrajectory", "Waypoint", "load_trj",
           "plan_waypoints"]
