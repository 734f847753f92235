"""The CMD as a URDF for ROS tools: `cmd_urdf` (pure text).

ROS's ``/robot_description`` and Foxglove's 3D panel read URDF, not the
SDFormat of `cmd_drake.model_file`; this is the same robot drawn the same
way, simplified: ``base_link`` (the yaw frame, a thin footprint plate),
``body`` on the revolute joint ``lean`` (axis x at height ``r_w``: the drawn
box of `cmd_drake.visualization.meshcat_viz.body_dimensions`, its mass and
inertia), ``wheel_i`` on ``spin_i`` at ``(l_i, 0, r_w)`` (a cylinder of
radius ``r_w`` about x, with a marker box so that its turning shows),
i = 0 .. n_w - 1.  The joints' names and frames are those of
`cmd_drake.rosbridge.topics` (``/joint_states``, ``/tf``).
"""

from __future__ import annotations

from xml.sax.saxutils import escape

__all__ = ["cmd_urdf"]


def _f(*values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _material(name: str, rgba: str) -> str:
    return f'<material name="{name}"><color rgba="{rgba}"/></material>'


def cmd_urdf(params, dims: dict, name: str = "cmd") -> str:
    """URDF text of the robot ``params`` (`CmdParameters`) drawn with ``dims``
    (`body_dimensions`: ``width``, ``depth``, ``height``, ``bottom``,
    ``wheel_width``)."""
    r_w = float(params.r_w)
    W, D, H, z0, t_w = (float(dims[k]) for k in ("width", "depth", "height", "bottom",
                                                  "wheel_width"))
    out = [f'<?xml version="1.0"?>\n<robot name="{escape(name)}">',
           _material("body", "0.20 0.40 0.85 1"), _material("hub", "0.18 0.18 0.20 1"),
           _material("marker", "0.90 0.10 0.10 1"), _material("footprint", "0.9 0.2 0.2 0.3"),
           '<link name="base_link"><visual><origin xyz="0 0 0.001"/><geometry>'
           f'<box size="{_f(W, D, 0.002)}"/></geometry><material name="footprint"/></visual>'
           '</link>',
           '<link name="body"><inertial>'
           f'<origin xyz="{_f(0, 0, params.h_p)}"/><mass value="{_f(params.m_p)}"/>'
           f'<inertia ixx="{_f(params.I_pbx)}" iyy="{_f(params.I_pby)}" izz="{_f(params.I_pbz)}"'
           ' ixy="0" ixz="0" iyz="0"/></inertial>'
           f'<visual><origin xyz="{_f(0, 0, z0 + 0.5 * H)}"/><geometry>'
           f'<box size="{_f(W, D, H)}"/></geometry><material name="body"/></visual></link>',
           '<joint name="lean" type="continuous"><parent link="base_link"/><child link="body"/>'
           f'<origin xyz="{_f(0, 0, r_w)}"/><axis xyz="1 0 0"/></joint>']
    for i in range(params.n_w):
        out.append(
            f'<link name="wheel_{i}"><inertial><mass value="{_f(params.m_w)}"/>'
            f'<inertia ixx="{_f(params.I_wx)}" iyy="{_f(params.I_wyz)}" '
            f'izz="{_f(params.I_wyz)}" ixy="0" ixz="0" iyz="0"/></inertial>'
            '<visual><origin rpy="0 1.5707963267949 0"/><geometry>'
            f'<cylinder radius="{_f(r_w)}" length="{_f(t_w)}"/></geometry>'
            '<material name="hub"/></visual>'
            f'<visual><origin xyz="{_f(0, 0, 0.8 * r_w)}"/><geometry>'
            f'<box size="{_f(1.05 * t_w, 0.3 * r_w, 0.4 * r_w)}"/></geometry>'
            '<material name="marker"/></visual></link>')
        out.append(f'<joint name="spin_{i}" type="continuous"><parent link="base_link"/>'
                   f'<child link="wheel_{i}"/><origin xyz="{_f(params.l[i], 0, r_w)}"/>'
                   '<axis xyz="1 0 0"/></joint>')
    out.append("</robot>\n")
    return "\n".join(out)
