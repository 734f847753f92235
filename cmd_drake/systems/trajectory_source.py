"""A trajectory reference as a Drake source.

`TrajectoryReferenceSource` is a LeafSystem without inputs and with two
output ports, ``reference`` (8: the state ``x_r(t)``) and ``feedforward``
(n_w: ``tau_ff(t)``), evaluated from a `ReferenceTrajectory`'s first-order
holds (`PiecewisePolynomial.value`, which clamps: before the start and after
the end the source holds the first and last sample).  Both depend only on
time (``prerequisites_of_calc = time``).  `get_output_port()` without an index
is the ``reference`` port (the wiring layer's contract for every reference
source).  The scenario configs that make it are in
`cmd_drake.config.trajectories`.
"""



from pydrake.systems.framework import LeafSystem


__all__ = ["TrajectoryReferenceSource"]


class TrajectoryReferenceSource(LeafSystem):
    """Outputs ``reference`` (8) = ``x_r(t)`` and ``feedforward`` (n_w) = ``tau_ff(t)``.

    Parameters
    ----------
    trajectory : ReferenceTrajectory
    """

    def __init__(self, trajectory):
        LeafSystem.__init__(self)
        self.trajectory = trajectory
        self.n_w = trajectory.n_w
        self._x = trajectory.state_trajectory
        self._tau = trajectory.tau_trajectory
        t = {self.time_ticket()}
        self._ref_port = self.DeclareVectorOutputPort("reference", 8, self._calc_reference,
                                                      prerequisites_of_calc=t)
        self._ff_port = self.DeclareVectorOutputPort("feedforward", self.n_w, self._calc_ff,
                                                     prerequisites_of_calc=t)

    def get_output_port(self, port_index=0):
        """Port ``port_index`` (default 0: ``reference``)."""
        return LeafSystem.get_output_port(self, port_index)

    def get_reference_output_port(self):
        return self._ref_port

    def get_feedforward_output_port(self):
        return self._ff_port

    def _calc_reference(self, context, output):
        output.SetFromVector(self._x.value(context.get_time())[:, 0])

    def _calc_ff(self, context, output):
        output.SetFromVector(self._tau.value(context.get_time())[:, 0])
