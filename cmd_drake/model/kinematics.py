"""Inverse and forward kinematics of the CMD (thesis 3.1, the rows of Phi in 3.2.18).

Conventions (docs/api/guide/conventions.md):

* body-frame velocity ``v = (vx, vy, dphi, dtheta_p)``, with
  ``(vx, vy) = R(phi)^T (dx, dy)``;
* the wheel angle ``theta_i`` is measured about the wheel axis relative to the
  yaw frame b (not the leaning pendulum); an encoder, fixed to the pendulum,
  reads ``theta_i - theta_p`` (4.5.1);
* no slip along each roller axis (3.1.5):
  ``dtheta_i = -(cot(alpha_i) vx + vy + l_i dphi) / r_w``;
* rolling of each roller (3.1.7): ``dOmega_i = vx / (r_r sin(alpha_i))``.
  The thesis' printed roller rows of Phi, ``2 cos(phi) cos(alpha_i) / r_r``,
  are available as ``variant="text"``; physics and the author's code give
  ``cos(phi) / (r_r sin(alpha_i))`` (the default, ``variant="code"``).
"""

from __future__ import annotations

import numpy as np

from cmd_drake.params import CmdParameters


def rotation(phi):
    """The planar rotation R(phi) from body to inertial frame."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


class CmdKinematics:
    """Kinematic maps of one CMD layout (precomputed constant matrices).

    ``wheel_matrix`` (n_w x 3) maps ``(vx, vy, dphi)`` to the wheel rates
    ``dtheta``; it equals ``Lambda^T`` (3.2.28), since each wheel torque's
    generalised force is the transpose of its rate map.
    """

    def __init__(self, params: CmdParameters):
        self.params = params
        alpha = np.asarray(params.alpha)
        self.cot_alpha = 1.0 / np.tan(alpha)
        self.sin_alpha = np.sin(alpha)
        self.cos_alpha = np.cos(alpha)
        self.l = np.asarray(params.l, dtype=float)
        r_w = params.r_w
        # dtheta = W @ (vx, vy, dphi)   (3.1.5)
        self.wheel_matrix = -np.column_stack(
            [self.cot_alpha, np.ones_like(self.l), self.l]) / r_w
        self._wheel_pinv = np.linalg.pinv(self.wheel_matrix)
        rank = np.linalg.matrix_rank(self.wheel_matrix)
        self.forward_rank = int(rank)

    # -- inverse kinematics -------------------------------------------------
    def wheel_rates(self, v) -> np.ndarray:
        """Wheel rates ``dtheta_i`` (relative to the yaw frame) from the body
        velocity ``(vx, vy, dphi[, dtheta_p])``  (3.1.5)."""
        v = np.asarray(v)
        return self.wheel_matrix @ v[..., :3].T if v.ndim > 1 else self.wheel_matrix @ v[:3]

    def encoder_rates(self, v) -> np.ndarray:
        """Wheel rates relative to the pendulum body, as an encoder sees them
        (``dtheta_i - dtheta_p``, 4.5.1); ``v`` must include ``dtheta_p``."""
        v = np.asarray(v, dtype=float)
        return self.wheel_rates(v) - v[3]

    def roller_rates(self, v, variant: str = "code") -> np.ndarray:
        """Roller rates ``dOmega_i`` from the body velocity (3.1.7).

        ``variant="code"`` (default): ``vx / (r_r sin(alpha_i))``.
        ``variant="text"``: the thesis' printed row of (3.2.18),
        ``2 cos(alpha_i) vx / r_r`` (kept for comparison only; it does not
        satisfy the rolling constraint).
        """
        vx = np.asarray(v, dtype=float)[0]
        r_r = self.params.r_r
        if variant == "code":
            return vx / (r_r * self.sin_alpha)
        if variant == "text":
            return 2.0 * self.cos_alpha * vx / r_r
        raise ValueError(f"variant: must be 'code' or 'text', got {variant!r}")

    def body_velocity(self, phi, dx, dy, dphi):
        """``(vx, vy, dphi)`` from the inertial-frame velocity ``(dx, dy, dphi)``."""
        c, s = np.cos(phi), np.sin(phi)
        return np.array([c * dx + s * dy, -s * dx + c * dy, dphi])

    def inertial_velocity(self, phi, vx, vy, dphi):
        """``(dx, dy, dphi)`` from the body-frame velocity."""
        c, s = np.cos(phi), np.sin(phi)
        return np.array([c * vx - s * vy, s * vx + c * vy, dphi])

    def wheel_rates_inertial(self, phi, dx, dy, dphi) -> np.ndarray:
        """Wheel rates from the inertial-frame velocity (rows of Phi, 3.2.18):
        ``dtheta_i = -(cos(alpha_i+phi) dx + sin(alpha_i+phi) dy) / (r_w sin alpha_i)
        - l_i dphi / r_w``."""
        return self.wheel_rates(self.body_velocity(phi, dx, dy, dphi))

    # -- forward kinematics -------------------------------------------------
    def body_velocity_from_wheels(self, dtheta) -> np.ndarray:
        """Least-squares ``(vx, vy, dphi)`` from the wheel rates (relative to
        the yaw frame): ``pinv(W) dtheta``.  Exact when the rates are
        consistent (n_w = 3 always is; n_w > 3 projects out slip)."""
        return self._wheel_pinv @ np.asarray(dtheta, dtype=float)

    def body_velocity_from_encoders(self, dtheta_e, dtheta_p) -> np.ndarray:
        """As `body_velocity_from_wheels` from encoder rates (relative to the
        pendulum) and the pendulum's pitch rate."""
        return self.body_velocity_from_wheels(np.asarray(dtheta_e, dtype=float) + dtheta_p)

    # -- constraints --------------------------------------------------------
    def constraint_residuals(self, v, dtheta, dOmega) -> tuple[np.ndarray, np.ndarray]:
        """Residuals of the no-slip (3.1.5) and rolling (3.1.7) constraints,
        evaluated from first principles at each wheel's contact point.

        The contact point's velocity in the body frame is
        ``v_C = (vx, vy + l_i dphi + r_w dtheta_i, 0)``; the roller axis is
        ``u_p = (cos alpha_i, sin alpha_i, 0)`` and ``u_t`` is perpendicular to it
        in the ground plane.  No slip: ``v_C . u_p = 0``.  Rolling:
        ``v_C . u_t + r_r dOmega_i = 0``.
        """
        vx, vy, dphi = np.asarray(v, dtype=float)[:3]
        p = self.params
        vcx = vx * np.ones(p.n_w)
        vcy = vy + self.l * dphi + p.r_w * np.asarray(dtheta)
        u_p = np.stack([self.cos_alpha, self.sin_alpha])
        u_t = np.stack([-self.sin_alpha, self.cos_alpha])
        no_slip = vcx * u_p[0] + vcy * u_p[1]
        rolling = vcx * u_t[0] + vcy * u_t[1] + p.r_r * np.asarray(dOmega)
        return no_slip, rolling
