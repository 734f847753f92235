"""Pure-math model of the CMD: kinematics (3.1), dynamics (3.2, Appendix A.3) and the
names of the state entries (`STATE_NAMES`)."""

from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.model.state import STATE_NAMES

__all__ = ["CmdKinematics", "CmdModel", "STATE_NAMES"]
