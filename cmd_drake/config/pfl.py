"""``controller: {type: pfl}``: the bare partial feedback linearisation (5.1.4)
of thesis Fig 5.1, driven by a reference whose first three entries are
``w = (dvx, ddphi, ddtheta_p)`` (e.g. ``reference: {type: square_wave}``)."""

import math
from dataclasses import dataclass
from typing import Optional

from cmd_drake.config.registry import ControllerConfigBase, register_controller
from cmd_drake.errors import ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_rate


@register_controller("pfl")
@dataclass
class PflControllerConfig(ControllerConfigBase):
    """``type: pfl``: `cmd_drake.systems.backstepping.PflFeedback`.

    ``rate_hz``: null (default) for the continuous law (evaluated at every
    integrator stage, so ``dvx = w1``, ``ddphi = w2``, ``ddtheta_p = w3``
    exactly up to integration error), or a rate for a sampled, held law.  No
    saturation (``torque_limit`` is infinite).
    """

    type: str = "pfl"
    rate_hz: Optional[float] = None

    torque_limit = math.inf

    def validate(self, where="controller"):
        if self.rate_hz is not None:
            check_rate(f"{where}.rate_hz", self.rate_hz)

    @property
    def period(self) -> float:
        return 0.0 if self.rate_hz is None else 1.0 / self.rate_hz

    def check_scenario(self, scenario):
        if scenario.reference is None or scenario.reference.has_position:
            kind = "none" if scenario.reference is None else scenario.reference.type
            raise ScenarioError(f"reference: the pfl controller reads w from the reference "
                                f"(e.g. type: square_wave), got {kind}")

    def make_controller(self, params: CmdParameters, reference=None):
        from cmd_drake.systems.backstepping import PflFeedback
        system = PflFeedback(params, rate_hz=self.rate_hz, w_from_reference=True)
        return system, {"type": self.type, "rate_hz": self.rate_hz, "torque_limit_Nm": None}
