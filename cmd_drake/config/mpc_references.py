"""The moving references of thesis 6.2: ``reference: {type: ramp}`` (Fig 6.11) and
``reference: {type: lemniscate}`` (the figure of eight of Figs 6.12-6.13).

Both are functions of time (`RampReference.poses`, `LemniscateReference.poses`)
that give the source (`cmd_drake.systems.pose_source.PoseFunctionSource`) and
the ``preview`` hook a previewing MPC reads ahead, so the two always agree.
"""

import math
from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.config.registry import ReferenceConfigBase, register_reference
from cmd_drake.validation import finite_number, finite_vector


class _PoseFunctionReference(ReferenceConfigBase):
    """Shared hooks: the source and the preview are `poses`."""

    def make_source(self, params=None):
        from cmd_drake.systems.pose_source import PoseFunctionSource
        return PoseFunctionSource(self.poses)

    def preview(self, params=None):
        return self.poses

    def summary_extras(self, times, states, params) -> dict:
        err = np.linalg.norm(states[:, :2] - self.poses(times)[:, :2], axis=1)
        return {"max_position_error_m": float(np.max(err))}


@register_reference("ramp")
@dataclass
class RampReference(_PoseFunctionReference):
    """``type: ramp``: the pose ``start + velocity * (t - start_s)`` from
    ``start_s`` on (``start`` before): thesis Fig 6.11's ramp in y, 0.03 m per
    35 ms step, is ``velocity: [0, 0.857142857142857, 0]``."""

    type: str = "ramp"
    start: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0], metadata={
        "unit": "m, m, rad"})
    velocity: List[float] = field(default_factory=lambda: [0.0, 0.03 / 0.035, 0.0], metadata={
        "unit": "m/s, m/s, rad/s"})
    start_s: float = 0.0

    def validate(self, where="reference"):
        finite_vector(f"{where}.start", self.start, 3)
        finite_vector(f"{where}.velocity", self.velocity, 3)
        finite_number(f"{where}.start_s", self.start_s, nonnegative=True)

    def poses(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = np.maximum(t - self.start_s, 0.0)[:, None]
        return np.asarray(self.start, float)[None, :] + s * np.asarray(self.velocity, float)


@register_reference("lemniscate")
@dataclass
class LemniscateReference(_PoseFunctionReference):
    """``type: lemniscate``: the figure of eight of thesis Figs 6.12-6.13 (the
    lemniscate of Bernoulli), ``laps`` laps of ``period_s`` from ``start_s``,
    then held at the origin; with ``u = w (t - start_s) + pi/2``, ``w = 2 pi /
    period_s``::

        r_x = a sqrt(2) cos(u) / (sin(u)^2 + 1),   r_y = r_x sin(u),   r_phi = 0.

    It starts and ends at the origin, crossing it at half a lap."""

    type: str = "lemniscate"
    a: float = field(default=1.0, metadata={"unit": "m"})
    period_s: float = 10.0
    laps: int = field(default=1, metadata={"unit": "1 (count)"})
    start_s: float = 0.0

    def validate(self, where="reference"):
        finite_number(f"{where}.a", self.a, positive=True)
        finite_number(f"{where}.period_s", self.period_s, positive=True)
        finite_number(f"{where}.start_s", self.start_s, nonnegative=True)
        if isinstance(self.laps, bool) or not isinstance(self.laps, int) or self.laps < 1:
            from cmd_drake.errors import ScenarioError
            raise ScenarioError(f"{where}.laps: must be an integer >= 1, got {self.laps!r}")

    def poses(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = np.clip(t - self.start_s, 0.0, self.laps * self.period_s)
        u = 2.0 * math.pi * s / self.period_s + 0.5 * math.pi
        rx = self.a * math.sqrt(2.0) * np.cos(u) / (np.sin(u) ** 2 + 1.0)
        return np.column_stack([rx, rx * np.sin(u), np.zeros_like(rx)])

    def planned_path(self, n: int = 400):
        """The path (n, 2) for plots."""
        t = self.start_s + np.linspace(0.0, self.period_s, n)
        return self.poses(t)[:, :2]
