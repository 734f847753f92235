"""Test-signal sources."""

import numpy as np
from pydrake.systems.framework import LeafSystem


class SquareWave(LeafSystem):
    """``amplitude * sign(cos(2 pi f t))`` on the first ``active`` of ``size``
    outputs (the rest zero), as a discrete state toggled at ``t = (k + 1/2) /
    (2 f)``: the simulator steps to each switch, so no integration step sees
    both levels.  Output port ``w``."""

    def __init__(self, frequency_hz: float, amplitude: float, size: int = 3,
                 active: int | None = None):
        LeafSystem.__init__(self)
        active = size if active is None else active
        half = 0.5 / frequency_hz
        x0 = np.zeros(size)
        x0[:active] = float(amplitude)
        index = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(half, 0.5 * half, self._toggle)
        self.DeclareStateOutputPort("w", index)

    def _toggle(self, context, discrete_state):
        discrete_state.set_value(0, -context.get_discrete_state(0).get_value())
