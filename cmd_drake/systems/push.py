"""Pushes on the robot: a scenario's ``pushes:`` entries and
`push_trajectory`, their signal for the plant's ``disturbance`` input.

A push (`Push`) is a rectangular impulse: from ``time_s`` for
``duration_s``, a horizontal force ``force_n = [f_x, f_y]`` (N, in the yaw
frame: x along the wheel axis, y forward) at ``height_m`` above the wheel
axis on the pendulum (default null: its CoM, ``h_p`` of the plant), and a
yaw torque ``torque_nm`` (N m).  The plant turns it into generalised forces
(`cmd_drake.model.disturbance`, the derivation).  Pushes may not overlap
(two forces at different heights are not one ``(f, h)``).

`push_trajectory` gives ``disturbance = (f_x, f_y, h, tau_z)`` as a function
of time (zero outside every push), played by Drake's ``TrajectorySource``.
The wiring layer (`cmd_drake.diagram`) samples it with a ``ZeroOrderHold`` at
the plant's tick
(`cmd_drake.systems.discrete_plant.plant_period`), so that the push is held
over whole ticks, as the controller's torques are: it starts at the first
tick at or after ``time_s`` (within 1 ns) and the continuous and discrete
plants integrate the same force.  The impulse is ``force_n`` times the held
duration, ``duration_s`` rounded to whole ticks.

The accelerometer feels the push: the wiring layer also feeds the held
push into the sensor suite's ``disturbance`` input
(`cmd_drake.diagram.connect_pushes_to_sensors`), whose specific force is
then that of the plant's acceleration ``M^-1 (F v + B tau + Q - C v - G)``
(`cmd_drake.systems.sensor_suite`; ~9 m/s^2 more at the sensor for 30 N at
the CoM of the 3.2 kg robot, tests/test_push_accelerometer.py), in both
plant modes.  The EKF's own prediction still cannot know the push, so during
one the reading disagrees with the filter's model-compensated prediction as
a real one would (balance_push.yaml, seed 0: lean estimate error up to
1.7e-2 rad during and after the 30 N push, 4e-4 rad while the accelerometer
missed it; back to 2.9e-4 rad RMS over 5-7 s).
"""

import math
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.model.disturbance import DISTURBANCE_SIZE

#: Tolerance on the push window's edges (s): a tick within it of an edge is on it.
EDGE_TOL = 1e-9


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and \
        math.isfinite(value)


@dataclass
class Push:
    """One ``pushes:`` entry (module docstring)."""

    time_s: float = 0.0
    duration_s: float = 0.1
    force_n: List[float] = field(default_factory=lambda: [0.0, 0.0])
    height_m: Optional[float] = None
    torque_nm: float = 0.0

    def validate(self, where: str = "pushes[0]") -> None:
        """Raise `ScenarioError` (one line naming the field) on a bad value."""
        if not _finite(self.time_s) or self.time_s < 0:
            raise ScenarioError(f"{where}.time_s: must be a finite number >= 0, "
                                f"got {self.time_s!r}")
        if not _finite(self.duration_s) or self.duration_s <= 0:
            raise ScenarioError(f"{where}.duration_s: must be a finite number > 0, "
                                f"got {self.duration_s!r}")
        f = self.force_n
        if not isinstance(f, (list, tuple)) or len(f) != 2 or not all(_finite(v) for v in f):
            raise ScenarioError(f"{where}.force_n: must be 2 finite numbers [f_x, f_y] (N), "
                                f"got {f!r}")
        if self.height_m is not None and (not _finite(self.height_m) or self.height_m < 0):
            raise ScenarioError(f"{where}.height_m: must be a finite number >= 0 or null "
                                f"(the pendulum's CoM), got {self.height_m!r}")
        if not _finite(self.torque_nm):
            raise ScenarioError(f"{where}.torque_nm: must be a finite number, "
                                f"got {self.torque_nm!r}")

    @property
    def end_s(self) -> float:
        """When the push stops (s)."""
        return float(self.time_s) + float(self.duration_s)

    def disturbance(self, h_p: float) -> np.ndarray:
        """``(f_x, f_y, h, tau_z)`` while the push acts (``h_p``: the default height)."""
        h = h_p if self.height_m is None else self.height_m
        return np.array([self.force_n[0], self.force_n[1], h, self.torque_nm], dtype=float)


def validate_pushes(pushes, where: str = "pushes") -> None:
    """Each push valid, none overlapping another (one-line `ScenarioError`)."""
    if not isinstance(pushes, (list, tuple)):
        raise ScenarioError(f"{where}: must be a list of pushes, got {pushes!r}")
    for i, p in enumerate(pushes):
        if not isinstance(p, Push):
            raise ScenarioError(f"{where}[{i}]: must be a push, got {type(p).__name__}")
        p.validate(f"{where}[{i}]")
    order = sorted(range(len(pushes)), key=lambda i: pushes[i].time_s)
    for a, b in zip(order, order[1:]):
        if pushes[b].time_s < pushes[a].end_s - EDGE_TOL:
            raise ScenarioError(f"{where}[{b}]: overlaps {where}[{a}] (pushes may not overlap: "
                                f"[{pushes[a].time_s:g}, {pushes[a].end_s:g}) s)")


def push_trajectory(pushes, h_p: float):
    """The pushes as a zero-order-hold ``PiecewisePolynomial`` of ``disturbance
    = (f_x, f_y, h, tau_z)`` (4; ``h_p``: the default height): the push on
    ``[time_s, time_s + duration_s)`` (both edges moved ``EDGE_TOL`` earlier,
    so a tick within it of an edge is on it), zero outside every push.  The
    wiring layer (`cmd_drake.diagram.apply_pushes_config`) plays it with
    Drake's C++ ``TrajectorySource`` (a Python source cost a callback per
    tick)."""
    from pydrake.trajectories import PiecewisePolynomial
    validate_pushes(list(pushes))
    windows = sorted(((float(p.time_s) - EDGE_TOL, p.end_s - EDGE_TOL, p.disturbance(h_p))
                      for p in pushes), key=lambda w: w[0])
    zero = np.zeros(DISTURBANCE_SIZE)
    start = min([0.0] + [w[0] for w in windows]) - 1.0
    breaks, values = [start], [zero]
    for t0, t1, d in windows:
        if t0 > breaks[-1]:
            breaks.append(t0)
            values.append(d)
        else:                 # a push that starts where the previous one ended
            values[-1] = d
        breaks.append(t1)
        values.append(zero)
    breaks.append(breaks[-1] + 1.0)   # the last segment (zero) and its end
    values.append(zero)
    return PiecewisePolynomial.ZeroOrderHold(breaks, np.array(values).T)
