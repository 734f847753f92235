"""``reference: {type: teleop}``: the Meshcat sliders of `cmd_drake.systems.teleop`
(``cmd-drake teleop``, `cmd_drake.teleop`).

The Meshcat is a run-time object, not data: `TeleopReference.attach` hands it
over before the diagram is built (``make_source`` without one is a one-line
error).  ``mode: position`` (the MPC) integrates the commanded body velocity into
a moving pose; ``mode: velocity`` (the body-velocity backstepping controller,
which reads it like ``reference: {type: velocity, frame: body}``) passes the
velocity on.  No preview: the future of a hand-driven reference is unknown, so
a previewing MPC holds the current pose (the ``preview`` hook's default).
"""

from dataclasses import dataclass, field
from typing import List

from cmd_drake.config.registry import ReferenceConfigBase, register_reference
from cmd_drake.errors import ScenarioError
from cmd_drake.validation import check_rate, finite_vector


@register_reference("teleop")
@dataclass
class TeleopReference(ReferenceConfigBase):
    """``type: teleop``: ``mode`` (``position`` | ``velocity``), ``limits``
    (slider ranges of vx, vy (m/s) and dphi (rad/s)), ``rate_hz`` (reading rate).
    ``frame`` and ``velocity`` (the command at the start, zero) make it read as a
    body-frame velocity reference to the backstepping controllers."""

    type: str = "teleop"
    mode: str = "position"
    limits: List[float] = field(default_factory=lambda: [0.5, 0.5, 1.5], metadata={
        "unit": "m/s, m/s, rad/s"})
    rate_hz: float = 50.0
    frame: str = "body"
    velocity: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0], metadata={
        "unit": "m/s, m/s, rad/s"})

    @property
    def has_position(self):
        return self.mode == "position"

    def validate(self, where="reference"):
        if self.mode not in ("position", "velocity"):
            raise ScenarioError(f"{where}.mode: must be position or velocity, got {self.mode!r}")
        finite_vector(f"{where}.limits", self.limits, 3)
        if min(self.limits) <= 0:
            raise ScenarioError(f"{where}.limits: must be positive, got {list(self.limits)}")
        check_rate(f"{where}.rate_hz", self.rate_hz)
        if self.frame != "body" or list(self.velocity) != [0.0, 0.0, 0.0]:
            raise ScenarioError(f"{where}: frame and velocity are fixed (body, zero) for teleop")

    def attach(self, meshcat) -> "TeleopReference":
        """Give the source its Meshcat (before `cmd_drake.diagram.build`)."""
        self.__dict__["_meshcat"] = meshcat
        return self

    def make_source(self, params=None):
        from cmd_drake.systems.teleop import MeshcatTeleop
        meshcat = self.__dict__.get("_meshcat")
        if meshcat is None:
            raise ScenarioError("reference: teleop needs a Meshcat (use cmd-drake teleop)")
        return MeshcatTeleop(meshcat, self.mode, 1.0 / self.rate_hz, tuple(self.limits))
