"""A reference source from a function of time.

`PoseFunctionSource` is a LeafSystem without inputs whose output ``reference``
(8) is ``[x_r(t), y_r(t), phi_r(t), 0, 0, 0, 0, 0]``, the pose given by a
function of time (``poses(times) -> (len(times), 3)``, the same function a
reference config's ``preview`` hook gives a previewing controller).  It
depends only on time (``prerequisites_of_calc = time``).
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

__all__ = ["PoseFunctionSource"]


class PoseFunctionSource(LeafSystem):
    """Outputs ``reference`` (8) = ``[poses(t), 0 ...]``.

    Parameters
    ----------
    poses : callable
        ``poses(times) -> (len(times), 3)`` world poses (x, y, phi).
    """

    def __init__(self, poses):
        LeafSystem.__init__(self)
        self._poses = poses
        self._port = self.DeclareVectorOutputPort("reference", 8, self._calc,
                                                  prerequisites_of_calc={self.time_ticket()})

    def get_output_port(self, port_index=0):
        """Port ``port_index`` (default 0: ``reference``)."""
        return LeafSystem.get_output_port(self, port_index)

    def _calc(self, context, output):
        x = np.zeros(8)
        x[:3] = self._poses(np.array([context.get_time()]))[0]
        output.SetFromVector(x)
