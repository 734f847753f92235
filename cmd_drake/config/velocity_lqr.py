"""``controller: {type: velocity_lqr}``: balance while driving at a commanded body
velocity (`cmd_drake.control.velocity_lqr`, `cmd_drake.systems.velocity_lqr`);
its reference is ``{type: velocity, frame: body, velocity: [vx, vy, dphi]}``."""

from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.config.registry import ControllerConfigBase, design_error, register_controller
from cmd_drake.control.velocity_lqr import DEFAULT_Q_DIAG, DEFAULT_Q_INTEGRAL, DEFAULT_R, design_velocity_lqr
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.validation import check_rate, finite_number, finite_vector


@register_controller("velocity_lqr")
@dataclass
class VelocityLqrControllerConfig(ControllerConfigBase):
    """``type: velocity_lqr``: ``Q`` the diagonal over ``(theta_p, vx, vy, dphi,
    dtheta_p)`` (5), ``Q_integral`` the weight of each velocity-error integral
    (0: none), ``R`` (``R I``), ``rate_hz`` (500), ``torque_limit`` (0.1 N m)."""

    type: str = "velocity_lqr"
    Q: List[float] = field(default_factory=lambda: list(DEFAULT_Q_DIAG), metadata={
        "unit": "1/rad^2, (s/m)^2, (s/m)^2, (s/rad)^2, (s/rad)^2"})
    Q_integral: float = field(default=DEFAULT_Q_INTEGRAL, metadata={
        "unit": "1/m^2, 1/m^2, 1/rad^2 (the integrals of vx, vy, dphi)"})
    R: float = field(default=DEFAULT_R, metadata={"unit": "1/(N m)^2"})
    rate_hz: float = 500.0
    torque_limit: float = 0.1

    def validate(self, where="controller"):
        finite_vector(f"{where}.Q", self.Q, 5)
        if any(q < 0 for q in self.Q):
            raise ScenarioError(f"{where}.Q: the diagonal must be >= 0, got {list(self.Q)}")
        finite_number(f"{where}.Q_integral", self.Q_integral, nonnegative=True)
        finite_number(f"{where}.R", self.R, positive=True)
        check_rate(f"{where}.rate_hz", self.rate_hz)
        finite_number(f"{where}.torque_limit", self.torque_limit, positive=True)

    def check_scenario(self, scenario):
        ref = scenario.reference
        if ref is None or ref.type != "velocity" or getattr(ref, "frame", None) != "body":
            got = "none" if ref is None else ref.type
            raise ScenarioError(f"reference: the velocity_lqr controller needs a reference "
                                f"with type: velocity, frame: body, got {got}")

    def make_controller(self, params, reference=None):
        from cmd_drake.analysis.linearization import linearize
        from cmd_drake.systems.velocity_lqr import VelocityLqrController
        lin = linearize(params)
        A, B = lin.A, lin.B
        try:
            design = design_velocity_lqr(A, B, self.Q, self.R, dt=self.period,
                                         Q_integral=self.Q_integral)
        except ParameterError as e:
            raise design_error(e) from None
        system = VelocityLqrController(design, self.torque_limit)
        info = {"type": self.type, "rate_hz": self.rate_hz, "torque_limit_Nm": self.torque_limit,
                "Q_diag": list(self.Q), "Q_integral": self.Q_integral, "R": self.R,
                "closed_loop_max_abs_eigenvalue":
                    float(np.max(np.abs(design.closed_loop_eigenvalues)))}
        return system, info
