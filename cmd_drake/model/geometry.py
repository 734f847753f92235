"""The robot's bounding geometry derived from its parameters (pure math).

The thesis estimates the pendulum's inertias by modelling it as a solid
cuboid of width w (along the wheel axis, body x), depth d (body y) and height
h (4.4.8): ``I_px = m_p (d^2 + h^2) / 12``, ``I_py = m_p (w^2 + h^2) / 12``,
``I_pz = m_p (w^2 + d^2) / 12``.  `inertia_cuboid` inverts these, e.g.
``h^2 = 6 (I_pbx + I_pby - I_pbz) / m_p``: 0.334 x 0.109 x 0.362 m for the
prototype.  The planner's footprint (`cmd_drake.planning.trajectory.footprint_size`)
is built on it.
"""

import math

from cmd_drake.params import CmdParameters

__all__ = ["inertia_cuboid"]


def inertia_cuboid(params: CmdParameters):
    """``(w, d, h)`` (m) of the solid cuboid with the pendulum's mass and
    inertias ``I_pbx, I_pby, I_pbz`` (4.4.8); an entry is None where a
    triangle inequality of the inertias fails (its square would be <= 0)."""
    m, ix, iy, iz = params.m_p, params.I_pbx, params.I_pby, params.I_pbz

    def side(s):
        return math.sqrt(6.0 * s / m) if s > 0 else None

    return side(iy + iz - ix), side(ix + iz - iy), side(ix + iy - iz)
