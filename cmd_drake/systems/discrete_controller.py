"""The frame shared by the discrete wheel-torque controllers.

`DiscreteTorqueController` is the LeafSystem base of `LqrBalanceController`,
`TvlqrController` and `BacksteppingController`.  It declares what every
controller type offers the runner (`cmd_drake.runner`):

* input ports ``state`` (8, the plant state) and ``reference`` (8);
* the held wheel torques as discrete state group 0 (n_w);
* one periodic discrete update every ``period`` s from t = 0, which calls the
  subclass's ``_update(context, discrete_state, inputs)`` with the values of
  its input ports (``inputs[i]`` of port ``i``, None where a port has none);
* the output port ``wheel_torques`` (n_w), read from that discrete state, so
  the torques are held between updates (a zero-order hold) and the output has
  no direct feedthrough from any input;
* ``update_wall_s``: the wall time (``time.perf_counter``) of every update,
  its input ports evaluated first so what feeds it (e.g. the EKF's estimate)
  is not counted: the controller's own compute per control step, which the
  run reports in `RunResult.timing` (`cmd_drake.metrics.update_time_summary`).

Subclasses declare their extra ports and state groups after calling
``DiscreteTorqueController.__init__`` (their indices then follow these).
"""

import time

import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.systems.ports import OptionalInput

_clock = time.perf_counter


def saturate(tau, limit):
    """Clip each wheel torque to ``[-limit, limit]``; ``limit = inf`` leaves it unchanged."""
    return np.minimum(np.maximum(tau, -limit), limit)


class DiscreteTorqueController(LeafSystem):
    """Ports, held torques and the periodic update of a discrete controller.

    Parameters
    ----------
    n_w : int
        Number of wheels (the size of ``wheel_torques``).
    period : float
        Update period (s).

    Attributes
    ----------
    n_w, period.
    update_wall_s : list of float
        Wall time (s) of each update so far (module docstring).
    """

    #: input ports an update cannot do without (checked on the first update)
    required_inputs = ("state",)

    def __init__(self, n_w: int, period: float):
        LeafSystem.__init__(self)
        self.n_w = n_w
        self.period = period
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._reference_port = self.DeclareVectorInputPort("reference", 8)
        self._tau_index = self.DeclareDiscreteState(n_w)
        self.update_wall_s = []
        self._append_wall = self.update_wall_s.append
        self._readers = None
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._timed_update)
        self._torque_port = self.DeclareStateOutputPort("wheel_torques", self._tau_index)

    def get_state_input_port(self):
        return self._state_port

    def get_reference_input_port(self):
        return self._reference_port

    def get_wheel_torques_output_port(self):
        return self._torque_port

    def _timed_update(self, context, discrete_state):
        """`_update`, timed (``update_wall_s``); the inputs are evaluated before
        the clock starts and handed to it, so what feeds them (e.g. the EKF's
        estimate) is not counted and no port is read twice.

        Whether each input is connected is asked on its first read and kept
        (`cmd_drake.systems.ports.OptionalInput`: a diagram's connections do
        not change once it is built): the per-update cost is one ``Eval`` per
        connected input and two clock reads.
        """
        readers = self._readers
        if readers is None:
            for name in self.required_inputs:   # as Eval would: a clear error
                if not self.GetInputPort(name).HasValue(context):
                    raise RuntimeError(f"{self.get_name()}: the input port {name!r} is not "
                                       f"connected")
            readers = self._readers = [OptionalInput(self.get_input_port(i))
                                       for i in range(self.num_input_ports())]
        inputs = [reader.read(context) for reader in readers]
        t0 = _clock()
        result = self._update(context, discrete_state, inputs)
        self._append_wall(_clock() - t0)
        return result

    def _update(self, context, discrete_state, inputs):
        """One control update: set the ``_tau_index`` group (and the subclass's
        own).  ``inputs[i]``: the value of input port ``i`` (None when it has none)."""
        raise NotImplementedError
