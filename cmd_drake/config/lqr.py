"""``controller: {type: lqr}``: the discrete balance LQR (3.2.2, `cmd_drake.systems.lqr`)."""

from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.config.registry import ControllerConfigBase, design_error, register_controller
from cmd_drake.control.lqr import DEFAULT_Q_DIAG, DEFAULT_R, DEFAULT_RATE_HZ, DEFAULT_TORQUE_LIMIT
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_rate, finite_number, finite_vector


@register_controller("lqr")
@dataclass
class LqrControllerConfig(ControllerConfigBase):
    """``type: lqr``: the discrete LQR of `cmd_drake.systems.lqr`.

    ``Q`` is the diagonal of the state weight (8, order of the state),
    ``R`` the input weight (``R I``), ``rate_hz`` the update rate and
    ``torque_limit`` the per-wheel saturation (N m).  Defaults: the gentle
    weights of `cmd_drake.control.lqr.DEFAULT_Q_DIAG` / `DEFAULT_R`, 500 Hz,
    0.1 N m.
    """

    type: str = "lqr"
    Q: List[float] = field(default_factory=lambda: list(DEFAULT_Q_DIAG), metadata={
        "unit": "1/m^2, 1/m^2, 1/rad^2, 1/rad^2, (s/m)^2, (s/m)^2, (s/rad)^2, (s/rad)^2"})
    R: float = field(default=DEFAULT_R, metadata={"unit": "1/(N m)^2"})
    rate_hz: float = DEFAULT_RATE_HZ
    torque_limit: float = DEFAULT_TORQUE_LIMIT

    def validate(self, where="controller"):
        finite_vector(f"{where}.Q", self.Q, 8)
        if any(q < 0 for q in self.Q):
            raise_error = f"{where}.Q: the diagonal must be >= 0, got {list(self.Q)}"
            from cmd_drake.errors import ScenarioError
            raise ScenarioError(raise_error)
        finite_number(f"{where}.R", self.R, positive=True)
        check_rate(f"{where}.rate_hz", self.rate_hz)
        finite_number(f"{where}.torque_limit", self.torque_limit, positive=True)

    def make_controller(self, params: CmdParameters, reference=None):
        """Design the gain and build the system; returns ``(system, info)``."""
        from cmd_drake.systems.lqr import make_lqr_controller
        try:
            system, design = make_lqr_controller(params, np.asarray(self.Q), self.R,
                                                 rate_hz=self.rate_hz,
                                                 torque_limit=self.torque_limit)
        except ParameterError as e:
            raise design_error(e) from None
        info = {"type": self.type, "rate_hz": self.rate_hz, "torque_limit_Nm": self.torque_limit,
                "Q_diag": list(self.Q), "R": self.R,
                "closed_loop_max_abs_eigenvalue":
                    float(np.max(np.abs(design.closed_loop_eigenvalues)))}
        return system, info
