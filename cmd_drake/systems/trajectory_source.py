"""A trajectory reference as a Drake source.

`TrajectoryReferenceSource` is a LeafSystem without inputs and with two
output ports, ``reference`` (8: the state ``x_r(t)``) and ``feedforward``
(n_w: ``tau_ff(t)``), the `ReferenceTrajectory`'s first-order holds
(``state_trajectory``, ``tau_trajectory``; clamped: before the start and after
the end the source holds the first and last sample).  Both depend only on
time (``prerequisites_of_calc = time``).  Each output evaluation is one call
of the compiled `cmd_drake.control.kernels.first_order_hold_into` on the
samples, written into the output's own storage: the same numbers as
``PiecewisePolynomial.value`` bit for bit, without its matrix and the copy
(benchmarks/BENCHMARKS.md, "Speed of the estimation loops").  `get_output_port()` without an index
is the ``reference`` port (the wiring layer's contract for every reference
source).  The scenario configs that make it are in
`cmd_drake.config.trajectories`.
"""


import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.control.kernels import first_order_hold_into, first_order_hold_slopes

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
        times = np.ascontiguousarray(trajectory.times, dtype=float)
        ticket = {self.time_ticket()}
        ports = []
        for name, values in (("reference", trajectory.states), ("feedforward", trajectory.tau)):
            values = np.ascontiguousarray(values, dtype=float)
            ports.append(self.DeclareVectorOutputPort(
                name, values.shape[1], _hold_calc(times, values, first_order_hold_slopes(
                    times, values)), prerequisites_of_calc=ticket))
        self._ref_port, self._ff_port = ports

    def get_output_port(self, port_index=0):
        """Port ``port_index`` (default 0: ``reference``)."""
        return LeafSystem.get_output_port(self, port_index)

    def get_reference_output_port(self):
        return self._ref_port

    def get_feedforward_output_port(self):
        return self._ff_port


def _hold_calc(times, values, slopes, hold=first_order_hold_into):
    """An output callback: the first-order hold at the context's time (the
    arrays bound to the closure: no attribute look-ups per call)."""
    def calc(context, output):
        hold(times, values, slopes, context.get_time(), output.get_mutable_value())
    return calc
