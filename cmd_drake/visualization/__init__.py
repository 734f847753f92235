"""cmd_drake.visualization: Meshcat rendering, standalone HTML replays and plots.

`meshcat_viz` draws the trail (and, standalone, the robot: `CmdMeshcatVisualizer`,
`add_cmd_visualizer`; the runs draw the robot on SceneGraph,
`cmd_drake.visualization.scene.add_scene_visualizer`), static extras (`draw_waypoints`,
`draw_planned_path`, `draw_walls`), frames the camera (`frame_camera`) and
handles recordings (`start_recording`, `finish_recording`,
`save_replay_html`).  `plots` writes PNG figures (`plot_states`,
`plot_torques`, `plot_path`).  Typical use::

    viz = add_cmd_visualizer(builder, plant, meshcat)
    ...
    start_recording(meshcat)
    simulator.AdvanceTo(T)
    finish_recording(meshcat)
    save_replay_html(meshcat, out / "replay.html")
"""

from cmd_drake._lazy import lazy_getattr
from cmd_drake.visualization.meshcat_viz import (
    CmdMeshcatVisualizer,
    add_cmd_visualizer,
    draw_planned_path,
    draw_walls,
    draw_waypoints,
    finish_recording,
    frame_camera,
    look_at,
    robot_poses,
    save_replay_html,
    start_recording,
)

# matplotlib is imported on first use of a plot (a run's process that draws no
# figure, or draws them in a child, never imports it)
__getattr__ = lazy_getattr(__name__, {name: "cmd_drake.visualization.plots"
                                      for name in ("plot_path", "plot_states", "plot_torques")})

__all__ = [
    "CmdMeshcatVisualizer", "add_cmd_visualizer", "draw_planned_path",
    "draw_walls", "draw_waypoints", "finish_recording", "frame_camera", "look_at", "robot_poses",
    "save_replay_html", "start_recording", "plot_path", "plot_states", "plot_torques",
]
