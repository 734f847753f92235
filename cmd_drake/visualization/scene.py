"""The run drawn on SceneGraph: `add_scene_visualizer` (the model file's
MultibodyPlant, never stepped, and Drake's ``MeshcatVisualizer``), which the
wiring layer (`cmd_drake.diagram.build`) adds when a Meshcat is given, and
`scene_boxes` (a reference's walls as boxes for the model file).
"""

__all__ = ["add_scene_visualizer", "scene_boxes"]


def scene_boxes(reference) -> list:
    """The reference's walls as ``(center_xyz, size_xyz)`` boxes (none without walls)."""
    walls = getattr(reference, "walls", None) or []
    return [((w.center[0], w.center[1], 0.5 * w.height), (w.size[0], w.size[1], w.height))
            for w in walls]


def add_scene_visualizer(builder, plant, meshcat, params, boxes=(), publish_period=1 / 30):
    """Draw the run on SceneGraph with Drake's ``MeshcatVisualizer``.

    A ``MultibodyPlant`` holding `cmd_drake.model_file.cmd_sdf` and the
    ``boxes`` (walls, map obstacles: `cmd_drake.model_file.boxes_sdf`) is
    registered with a ``SceneGraph`` and finalized but never added to the
    diagram (never stepped: the dynamics stay in ``plant``; its inertias
    made physical where the plant's are not,
    `cmd_drake.model.geometry.physical_inertias`);
    `CmdModelPositions` maps the plant's state and wheel angles to its
    positions, Drake's ``MultibodyPositionToGeometryPose`` to SceneGraph
    poses, and ``MeshcatVisualizer`` (prefix ``visualizer``) draws them.  The
    trail is `CmdMeshcatVisualizer` with ``robot=False``.  Returns the
    ``MeshcatVisualizer``; its ``model_plant`` attribute keeps the
    MultibodyPlant alive (``MultibodyPositionToGeometryPose`` does not own it).
    """
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, SceneGraph
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose

    from cmd_drake.model.geometry import physical_inertias
    from cmd_drake.model_file import add_cmd_model, boxes_sdf
    from cmd_drake.systems.model_positions import CmdModelPositions
    from cmd_drake.visualization.meshcat_viz import add_cmd_visualizer

    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    model = MultibodyPlant(0.0)
    model.RegisterAsSourceForSceneGraph(scene_graph)
    instance = add_cmd_model(model, physical_inertias(params))   # drawn, never simulated
    if boxes:
        Parser(model).AddModelsFromString(boxes_sdf(boxes), "sdf")
    model.Finalize()
    index = {"x": model.GetJointByName("planar", instance).position_start(),
             "lean": model.GetJointByName("lean", instance).position_start(),
             "wheels": [model.GetJointByName(f"spin_{i}", instance).position_start()
                        for i in range(params.n_w)]}
    index.update(y=index["x"] + 1, phi=index["x"] + 2)
    positions = builder.AddNamedSystem("model_positions", CmdModelPositions(
        params, model.num_positions(), index, publish_period))
    to_pose = builder.AddNamedSystem("model_geometry_pose",
                                     MultibodyPositionToGeometryPose(model))
    builder.Connect(plant.get_state_output_port(), positions.get_state_input_port())
    if plant.HasOutputPort("wheel_angles"):
        builder.Connect(plant.GetOutputPort("wheel_angles"),
                        positions.get_wheel_angles_input_port())
    builder.Connect(positions.get_output_port(), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(
        model.get_source_id()))
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=publish_period))
    visualizer.model_plant = model
    visualizer.trail = add_cmd_visualizer(builder, plant, meshcat, params, publish_period,
                                          robot=False, camera=False)
    return visualizer
