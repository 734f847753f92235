"""Set-point and test-signal references: ``reference: {type: setpoint}`` (a pose
step) and ``{type: square_wave}`` (the PFL input test of Fig 5.1).  The random
drive of Fig 4.20 is in `cmd_drake.config.random_drive`."""

import math
from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.config.registry import ReferenceConfigBase, register_reference
from cmd_drake.validation import check_rate, finite_number, finite_vector


def step_source(before, after, time_s: float):
    """A Drake source holding ``before`` until ``time_s`` and ``after`` from then
    on (a constant source when ``time_s`` is 0)."""
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial
    if time_s == 0:
        return ConstantVectorSource(np.asarray(after, dtype=float))
    values = np.column_stack([before, after, after])
    pp = PiecewisePolynomial.ZeroOrderHold([0.0, time_s, time_s + 1.0], values)
    return TrajectorySource(pp)


@register_reference("setpoint")
@dataclass
class SetpointReference(ReferenceConfigBase):
    """``type: setpoint``: a step to the pose ``target = [x, y, phi]``.

    The reference state is ``[x, y, phi, 0, 0, 0, 0, 0]`` (upright, at rest)
    from ``time_s`` on (default 0) and the upright origin before.
    """

    type: str = "setpoint"
    target: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    time_s: float = 0.0

    def validate(self, where="reference"):
        finite_vector(f"{where}.target", self.target, 3)
        finite_number(f"{where}.time_s", self.time_s, nonnegative=True)

    def state(self, t: float = math.inf) -> np.ndarray:
        """Reference state (8) at time t."""
        x = np.zeros(8)
        if t >= self.time_s:
            x[:3] = self.target
        return x

    def position(self, t):
        """Reference (x, y) at the times ``t`` (array), shape (len(t), 2)."""
        t = np.asarray(t, dtype=float)
        on = (t >= self.time_s)[:, None]
        return np.where(on, np.asarray(self.target[:2], dtype=float)[None, :], 0.0)

    def make_source(self, params=None):
        """A Drake source system with an 8-vector output: the reference state."""
        return step_source(np.zeros(8), self.state(), self.time_s)

    def preview(self, params=None):
        """The pose at any times: the origin before ``time_s``, the target from then
        on (what the source outputs), so a previewing MPC sees the step coming."""
        target = np.asarray(self.target, dtype=float)
        time_s = float(self.time_s)

        def poses(t):
            t = np.atleast_1d(np.asarray(t, dtype=float))
            return np.where((t >= time_s)[:, None], target[None, :], 0.0)
        return poses


@register_reference("square_wave")
@dataclass
class SquareWaveReference(ReferenceConfigBase):
    """``type: square_wave``: ``amplitude * sign(cos(2 pi f t))`` in slots 0-2 of
    the reference vector (the rest zero): the PFL input ``w = (dvx, ddphi,
    ddtheta_p)`` of thesis Fig 5.1 for ``controller: {type: pfl}``.  A discrete
    state toggled at ``t = (k + 1/2) / (2 f)``, so the simulator steps to every
    switch (`cmd_drake.systems.sources.SquareWave`)."""

    has_position = False

    type: str = "square_wave"
    frequency_hz: float = 0.25
    amplitude: float = field(default=1.0, metadata={
        "unit": "m/s^2 (dvx), rad/s^2 (ddphi, ddtheta_p)"})

    def validate(self, where="reference"):
        check_rate(f"{where}.frequency_hz", self.frequency_hz)
        finite_number(f"{where}.amplitude", self.amplitude)

    def make_source(self, params=None):
        from cmd_drake.systems.sources import SquareWave
        return SquareWave(self.frequency_hz, self.amplitude, size=8, active=3)
