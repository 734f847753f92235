"""Teleoperation from Meshcat's browser controls.

`MeshcatTeleop` is a LeafSystem without inputs that reads three Meshcat
sliders, ``vx``, ``vy`` (m/s, body frame) and ``dphi`` (rad/s), at a fixed
rate (each also moved by the keyboard: A / D, S / W, E / Q, and X zeroes them).
Its output ``reference`` (8) is, in ``position`` mode, a moving pose ``[x_r,
y_r, phi_r, 0 ...]`` integrated from the commanded body velocity (for a
position controller such as the MPC) and, in ``velocity`` mode, ``[0, 0, 0,
0, vx, vy, dphi, 0]`` (for the body-velocity backstepping controller).  A
``Stop`` button (Escape) ends teleoperation: `stop_requested`.
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

__all__ = ["MeshcatTeleop", "SLIDERS"]

#: (name, decrement key, increment key) of the sliders.
SLIDERS = (("vx", "KeyA", "KeyD"), ("vy", "KeyS", "KeyW"), ("dphi", "KeyE", "KeyQ"))
STOP_BUTTON = "Stop"
ZERO_BUTTON = "Zero"


class MeshcatTeleop(LeafSystem):
    """Sliders -> reference (module docstring).

    Parameters
    ----------
    meshcat : pydrake.geometry.Meshcat
    mode : ``"position"`` or ``"velocity"``.
    period : update period of the reading (s).
    limits : (vx, vy, dphi) slider ranges (+-).
    """

    def __init__(self, meshcat, mode: str = "position", period: float = 0.02,
                 limits=(0.5, 0.5, 1.5)):
        LeafSystem.__init__(self)
        if mode not in ("position", "velocity"):
            raise ValueError(f"mode: must be position or velocity, got {mode!r}")
        self.meshcat = meshcat
        self.mode = mode
        self.period = float(period)
        for (name, dec, inc), lim in zip(SLIDERS, limits):
            if name not in meshcat.GetSliderNames():
                meshcat.AddSlider(name, -lim, lim, lim / 20.0, 0.0, dec, inc)
        for name, key in ((STOP_BUTTON, "Escape"), (ZERO_BUTTON, "KeyX")):
            if name not in meshcat.GetButtonNames():
                meshcat.AddButton(name, key)
        self._zero_clicks = meshcat.GetButtonClicks(ZERO_BUTTON)
        self._stop_clicks = meshcat.GetButtonClicks(STOP_BUTTON)
        self._index = self.DeclareDiscreteState(6)  # pose (3), command (3)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self._port = self.DeclareVectorOutputPort("reference", 8, self._calc,
                                                  prerequisites_of_calc={
                                                      self.xd_ticket()})

    def get_output_port(self, port_index=0):
        return LeafSystem.get_output_port(self, port_index)

    def command(self) -> np.ndarray:
        """The sliders' (vx, vy, dphi) now (the Zero button sets them to 0)."""
        clicks = self.meshcat.GetButtonClicks(ZERO_BUTTON)
        if clicks != self._zero_clicks:
            self._zero_clicks = clicks
            for name, _, _ in SLIDERS:
                self.meshcat.SetSliderValue(name, 0.0)
        return np.array([self.meshcat.GetSliderValue(n) for n, _, _ in SLIDERS])

    def stop_requested(self) -> bool:
        """Whether the Stop button was pressed since this system was made."""
        return self.meshcat.GetButtonClicks(STOP_BUTTON) != self._stop_clicks

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._index).get_value().copy()
        cmd = self.command()
        if self.mode == "position":  # integrate the commanded body velocity
            phi = s[2]
            c, sn = math.cos(phi), math.sin(phi)
            s[0] += self.period * (c * cmd[0] - sn * cmd[1])
            s[1] += self.period * (sn * cmd[0] + c * cmd[1])
            s[2] += self.period * cmd[2]
        s[3:] = cmd
        discrete_state.set_value(self._index, s)

    def _calc(self, context, output):
        s = context.get_discrete_state(self._index).get_value()
        x = np.zeros(8)
        if self.mode == "position":
            x[:3] = s[:3]
        else:
            x[4:7] = s[3:]
        output.SetFromVector(x)
