"""``reference: {type: random_drive}``: a seeded random drive that returns to
its start (thesis 4.6, Fig 4.20), for measuring dead-reckoning drift."""

import math
from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.validation import count, finite_number


@dataclass
class RandomDriveReference:
    """``reference: {type: random_drive, ...}``: a smooth, seeded random drive
    that returns to its start, for measuring dead-reckoning drift (the
    thesis' Fig 4.20 experiment: random movements in all states, ending where
    they began).

    Each of ``x``, ``y`` (m) and ``phi`` (rad) is
    ``w(t) sum_k A_k sin(2 pi f_k t + psi_k)`` over ``harmonics`` terms with
    ``A_k`` uniform in ``[0.5, 1] amplitude``, ``f_k`` uniform in
    ``[min_frequency_hz, max_frequency_hz]`` and ``psi_k`` uniform, under the
    envelope ``w(t) = sin^2(pi t / duration_s)``: pose and velocity are zero
    at ``t = 0`` and ``t = duration_s`` (and held at zero after).  The
    reference state is ``[x, y, phi, 0, v_b, dphi, 0]`` with the body-frame
    velocity ``v_b = R(phi)^T (dx, dy)``.
    """

    type: str = "random_drive"
    seed: int = 0
    duration_s: float = 60.0
    amplitude_m: float = 0.3
    yaw_amplitude_rad: float = 0.8
    harmonics: int = 3
    min_frequency_hz: float = 0.02
    max_frequency_hz: float = 0.1

    def validate(self, where: str = "reference") -> None:
        count(f"{where}.seed", self.seed)
        count(f"{where}.harmonics", self.harmonics, 1)
        finite_number(f"{where}.duration_s", self.duration_s, positive=True)
        finite_number(f"{where}.amplitude_m", self.amplitude_m, nonnegative=True)
        finite_number(f"{where}.yaw_amplitude_rad", self.yaw_amplitude_rad, nonnegative=True)
        lo = finite_number(f"{where}.min_frequency_hz", self.min_frequency_hz, positive=True)
        hi = finite_number(f"{where}.max_frequency_hz", self.max_frequency_hz, positive=True)
        if hi < lo:
            raise ScenarioError(f"{where}.max_frequency_hz: must be >= min_frequency_hz, "
                                f"got {hi} < {lo}")

    def _terms(self):
        rng = np.random.default_rng(np.random.SeedSequence([int(self.seed), 7]))
        k = int(self.harmonics)
        amp = np.array([self.amplitude_m, self.amplitude_m, self.yaw_amplitude_rad])[:, None]
        A = amp * rng.uniform(0.5, 1.0, (3, k))
        f = rng.uniform(self.min_frequency_hz, self.max_frequency_hz, (3, k))
        psi = rng.uniform(0.0, 2.0 * math.pi, (3, k))
        return A, 2.0 * math.pi * f, psi

    def pose_and_rate(self, t):
        """``(pose (N, 3), d pose / dt (N, 3))`` at the times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        A, w, psi = self._terms()
        T = float(self.duration_s)
        tc = np.clip(t, 0.0, T)[:, None, None]
        arg = w[None] * tc + psi[None]
        g = np.sum(A[None] * np.sin(arg), axis=2)          # (N, 3)
        dg = np.sum(A[None] * w[None] * np.cos(arg), axis=2)
        tt = tc[:, :, 0]
        env = np.sin(math.pi * tt / T) ** 2
        denv = (math.pi / T) * np.sin(2.0 * math.pi * tt / T)
        pose = env * g
        rate = denv * g + env * dg
        off = (t < 0) | (t > T)
        pose[off] = 0.0
        rate[off] = 0.0
        return pose, rate

    def state(self, t: float) -> np.ndarray:
        """Reference state (8) at time ``t``."""
        pose, rate = self.pose_and_rate([t])
        return self._states(pose, rate)[0]

    def _states(self, pose, rate):
        phi = pose[:, 2]
        c, s = np.cos(phi), np.sin(phi)
        x = np.zeros((len(phi), 8))
        x[:, :3] = pose
        x[:, 4] = c * rate[:, 0] + s * rate[:, 1]
        x[:, 5] = -s * rate[:, 0] + c * rate[:, 1]
        x[:, 6] = rate[:, 2]
        return x

    def position(self, t):
        """Reference ``(x, y)`` at the times ``t`` (array), shape (len(t), 2)."""
        return self.pose_and_rate(t)[0][:, :2]

    def make_source(self):
        """A `TrajectorySource` of the reference state (8), linear between
        samples 10 ms apart."""
        from pydrake.systems.primitives import TrajectorySource
        from pydrake.trajectories import PiecewisePolynomial
        T = float(self.duration_s)
        t = np.linspace(0.0, T, int(math.ceil(T / 0.01)) + 1)
        pose, rate = self.pose_and_rate(t)
        X = self._states(pose, rate)
        t = np.append(t, T + 1.0)
        X = np.vstack([X, np.zeros(8)])
        return TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, X.T))
