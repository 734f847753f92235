"""A planned trajectory as a reference source: `TrajectoryReference`, a
sub-diagram of two Drake ``TrajectorySource`` s (never a closed loop), the
source of the ``waypoints``, ``trajectory`` and ``map_plan`` references
(`cmd_drake.config.trajectories`)."""

from pydrake.systems.framework import Diagram


class TrajectoryReference(Diagram):
    """A planned trajectory as the reference source (``reference: waypoints |
    trajectory | map_plan``): output ``reference`` (8) = ``x_r(t)`` and
    ``feedforward`` (n_w) = ``tau_ff(t)``, the `ReferenceTrajectory`'s
    first-order holds (``state_trajectory``, ``tau_trajectory``), each a
    Drake ``TrajectorySource`` (C++; before and after the trajectory it holds
    the first and last sample; its cost against a Python LeafSystem:
    benchmarks/BENCHMARKS.md, "Fewer port reads per tick").
    `get_output_port()` without an index is ``reference`` (the wiring layer's
    contract for every reference source).

    Parameters
    ----------
    trajectory : ReferenceTrajectory
    """

    def __init__(self, trajectory):
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import TrajectorySource
        Diagram.__init__(self)
        self.trajectory = trajectory
        self.n_w = trajectory.n_w
        builder = DiagramBuilder()
        for name, pp in (("reference", trajectory.state_trajectory),
                         ("feedforward", trajectory.tau_trajectory)):
            source = builder.AddNamedSystem(name, TrajectorySource(pp))
            builder.ExportOutput(source.get_output_port(), name)
        builder.BuildInto(self)

    def get_output_port(self, port_index=0):
        """Port ``port_index`` (default 0: ``reference``)."""
        return Diagram.get_output_port(self, port_index)

    def get_reference_output_port(self):
        return self.GetOutputPort("reference")

    def get_feedforward_output_port(self):
        return self.GetOutputPort("feedforward")
