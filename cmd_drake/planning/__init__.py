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

# Exported lazily (PEP 562): a plan read back from the disk cache needs only
# `trajectory` and `flatness`, not the solvers' scipy (0.15-0.25 s to import).
from cmd_drake._lazy import lazy_getattr

_LAZY = {
    "solve_recursive": "cmd_drake.planning.constrained",
    "solve_sos": "cmd_drake.planning.constrained",
    "FlatModel": "cmd_drake.planning.flatness",
    "TrapezoidalLimits": "cmd_drake.planning.min_time",
    "plan_min_time": "cmd_drake.planning.min_time",
    "solve_min_time": "cmd_drake.planning.min_time",
    **{name: "cmd_drake.planning.polynomials" for name in (
        "Derivative", "PolynomialOptimization", "PolynomialSolution", "Segment", "Vertex",
        "solve_closed_form", "solve_qp")},
    "TimingResult": "cmd_drake.planning.timing",
    "optimize_segment_times": "cmd_drake.planning.timing",
    **{name: "cmd_drake.planning.trajectory" for name in (
        "ReferenceTrajectory", "Waypoint", "load_trj", "plan_waypoints")},
}
__getattr__ = lazy_getattr(__name__, _LAZY)

__all__ = ["FlatModel", "Derivative", "Vertex", "Segment", "PolynomialOptimization",
           "PolynomialSolution", "solve_closed_form", "solve_qp", "TimingResult",
           "optimize_segment_times", "solve_recursive", "solve_sos", "TrapezoidalLimits",
           "plan_min_time", "solve_min_time", "ReferenceTrajectory", "Waypoint", "load_trj",
           "plan_waypoints"]
