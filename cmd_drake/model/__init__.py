"""Pure-math model of the CMD: kinematics (3.1) and dynamics (3.2, Appendix A.3)."""

from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.model.dynamics import CmdModel

__all__ = ["CmdKinematics", "CmdModel"]
