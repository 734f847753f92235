"""Pure-math model of the CMD: kinematics (3.1), dynamics (3.2, Appendix A.3), the
names of the state entries (`STATE_NAMES`) and the robot's geometry: the inertia
cuboid (4.4.8), the footprint and the drawn body, wheels and rollers
(`cmd_drake.model.geometry`)."""

from cmd_drake.model.dynamics import CmdModel
from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.model.state import STATE_NAMES

__all__ = ["CmdKinematics", "CmdModel", "STATE_NAMES"]
