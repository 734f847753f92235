"""cmd_drake: the Collinear Mecanum Drive as Drake systems.

Data flow: parameters -> model (pure math) -> Drake systems -> diagrams -> runs.
"""

from cmd_drake._lazy import lazy_getattr
from cmd_drake.errors import CmdError, DomainError, ParameterError, ScenarioError
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.params import CmdParameters, MotorParameters

__version__ = "0.1.0"

# Heavier, optional parts are imported on first use.
_LAZY = {
    "CmdPlant": "cmd_drake.systems.plant",
    "FlatModel": "cmd_drake.planning.flatness",
    "PartialFeedbackLinearization": "cmd_drake.control.pfl",
}


__getattr__ = lazy_getattr(__name__, _LAZY)


__all__ = ["CmdError", "DomainError", "ParameterError", "ScenarioError", "CmdParameters",
           "MotorParameters", "CmdKinematics", "CmdModel", *_LAZY]
