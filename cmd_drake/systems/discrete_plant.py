"""The CMD plant as a discrete-time system (a scenario's ``plant_mode:
discrete``): `DiscretePlantStepper`, the LeafSystem of
`DiscreteCmdPlant` (a sub-diagram of it and two Drake primitives, a
``ZeroOrderHold`` and a ``Demultiplexer``).

The continuous `cmd_drake.systems.plant.CmdPlant` is the reference.  This
plant has no continuous state: every ``period`` (the tick, the finest event
period of the loop) it integrates the same dynamics over the tick with the
same fixed-step scheme Drake's Simulator runs on the continuous plant --
Drake's ``RungeKutta3Integrator`` step (its stages and the order of its
additions), steps of at most ``max_step`` -- compiled in one call
(`cmd_drake.model.kernels.plant_step`), so the Simulator takes no continuous
steps and calls no derivative callbacks.  With a torque input held over the
tick (a discrete controller's output) it therefore gives the continuous
plant's states to rounding; tests/test_discrete_plant.py checks every scenario.

Timing: the plant's outputs at time ``t`` are always the state *at* ``t``:
integrated from the state held at the last tick ``t_k <= t`` with the torques
on the input (which a discrete controller holds over ``[t_k, t_k+1)``), so
what the sensors sample and the controller reads at ``t_k+1`` is the state
the continuous plant reaches there.  The held state lives in a C++
``ZeroOrderHold`` that samples this integration at every tick (one Python
output callback per tick, cached for every reader; no Python update event).
The hold's default value (zeros, its last element 0: "not started") stands
for the scenario's initial state, so ``SetDefaultContext`` /
``SetRandomContext`` and Drake's Monte Carlo start there.

Wheel motors (``motors``, ``compensation``): an input that depends on the
plant's own state within the tick (cogging, friction) cannot be held; they
are evaluated inside the integration at every stage, as the continuous
plant's ``WheelMotors`` block is, and the input is then the motors' command.
The output ``applied_torques`` is the motors' torque at ``t`` (what the
accelerometer's dynamics need).  A compensation fed the true state is fused
the same way; one fed the estimate stays its own block (its output is read
once per tick: the estimate it reads is propagated to the tick, not to each
stage as with the continuous plant).

Pushes: the optional input ``disturbance`` (4, `CmdPlant`'s) is read like
the torques, at the context's time, and held over the tick inside the
integration; the wiring layer feeds it through a hold at the tick (as it does
for the continuous plant), so both plants see the same push.  Unconnected:
no push (bit for bit the plant without the port).

Ports (the names of `CmdPlant`'s): inputs ``wheel_torques`` (n_w; with motors
inside, their command) and ``disturbance`` (4, optional), outputs ``state`` (8), ``wheel_angles`` (n_w) and,
with motors, ``applied_torques`` (n_w).  Float only (no scalar conversion:
linearise the continuous plant).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, LeafSystem

from cmd_drake.model.disturbance import DISTURBANCE_SIZE
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.model.kernels import NO_PUSH, plant_step as _plant_step
from cmd_drake.params import CmdParameters
from cmd_drake.systems.ports import OptionalInput


class DiscretePlantStepper(LeafSystem):
    """The integration over the tick (module docstring) as an output: inputs
    ``wheel_torques`` (n_w), ``disturbance`` (4, optional) and ``held`` (the held vector,
    `DiscreteCmdPlant`),
    output ``next``: ``[x (8), theta (n_w), applied torques (n_w, with
    motors), t, 1]`` at the context's time."""

    def __init__(self, params: CmdParameters, initial_state, max_step: float,
                 motors=None, compensation=None):
        LeafSystem.__init__(self)
        n = params.n_w
        self.n_w = n
        self.model = CmdModel(params)
        self._pack = self.model.kernel_pack
        self._x0 = np.zeros(8 + n)
        self._x0[:8] = initial_state
        self.max_step = float(max_step)
        self._mode = 0 if motors is None else (1 if compensation is None else 2)
        empty = np.zeros(0)
        self._motors = empty if motors is None else motors
        self._comp = empty if compensation is None else compensation
        self.size = 8 + n + (n if motors is not None else 0) + 2
        self._u_port = self.DeclareVectorInputPort("wheel_torques", n)
        self._held_port = self.DeclareVectorInputPort("held", self.size)
        self._d_port = self.DeclareVectorInputPort("disturbance", DISTURBANCE_SIZE)
        # bound once: the step runs every tick
        self._u_eval, self._held_eval = self._u_port.Eval, self._held_port.Eval
        self._d = OptionalInput(self._d_port, NO_PUSH)
        self._next_port = self.DeclareVectorOutputPort(
            "next", self.size, self._calc, prerequisites_of_calc={
                self.time_ticket(), self.input_port_ticket(self._u_port.get_index()),
                self.input_port_ticket(self._held_port.get_index()),
                self.input_port_ticket(self._d_port.get_index())})

    def _calc(self, context, output):
        _plant_step(self._held_eval(context), context.get_time(),
                    self._u_eval(context), self._d.read(context), self._x0, self._pack, self.max_step,
                    self._mode, self._motors, self._comp, output.get_mutable_value())

    def get_wheel_torques_input_port(self):
        return self._u_port

    def get_disturbance_input_port(self):
        """The optional push (4, `CmdPlant`'s ``disturbance``)."""
        return self._d_port

    def get_held_input_port(self):
        return self._held_port

    def get_next_output_port(self):
        return self._next_port


def plant_period(scenario) -> float:
    """The tick of a scenario's discrete plant: the finest of the simulator's
    ``max_step_size``, the controller's period, the sensors' period (with an
    estimator) and the log period, the steps the Simulator takes on the
    continuous plant of the same scenario."""
    periods = [scenario.simulator_config().max_step_size, 1.0 / scenario.log_rate_hz]
    if scenario.controller.period > 0:
        periods.append(scenario.controller.period)
    if scenario.estimator is not None:
        periods.append(1.0 / scenario.estimator.rate_hz)
    return float(min(periods))


class DiscreteCmdPlant(Diagram):
    """The CMD plant, discrete in time (``plant_mode: discrete``,
    `cmd_drake.systems.discrete_plant` explains it): the stepper
    (`DiscretePlantStepper`, the integration over the tick as an output), a
    Drake ``ZeroOrderHold`` that holds its result at every tick and a
    ``Demultiplexer`` that splits it into the ports of `CmdPlant`: a
    sub-diagram of three systems, never a closed loop.

    Parameters
    ----------
    params : CmdParameters
    period : float
        The tick (s): the hold's update period.
    max_step : float
        The largest integration step within a tick (s).
    initial_state : array_like (8), optional
        The default state (wheel angles zero), as `CmdPlant`'s.
    motors : ndarray, optional
        The wheel motors inside the plant, as their kernel takes them
        (`cmd_drake.systems.actuators.wheel_motor_model`); the input is then
        their command and the output ``applied_torques`` their torques.
    compensation : ndarray, optional
        The compensation fed the true state, inside the plant (needs ``motors``;
        `cmd_drake.systems.actuators.compensation_model`).
    """

    def __init__(self, params=None, period: float = 1e-3,
                 max_step: float | None = None, initial_state=None, motors=None,
                 compensation=None):
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import Demultiplexer, ZeroOrderHold

        Diagram.__init__(self)
        params = params if params is not None else CmdParameters.prototype()
        if compensation is not None and motors is None:
            raise ValueError("DiscreteCmdPlant: a fused compensation needs the motors")
        self.params = params
        self.model = CmdModel(params)
        n = params.n_w
        self.n_w = n
        self.period = float(period)
        self.max_step = float(period if max_step is None else min(max_step, period))
        self.has_wheel_angles = True
        self.has_motors = motors is not None
        self.has_compensation = compensation is not None
        self.initial_state = np.zeros(8) if initial_state is None else \
            np.array(initial_state, dtype=float).reshape(8)
        builder = DiagramBuilder()
        stepper = builder.AddNamedSystem("stepper", DiscretePlantStepper(
            params, self.initial_state, self.max_step, motors, compensation))
        hold = builder.AddNamedSystem("hold", ZeroOrderHold(self.period, stepper.size))
        sizes = [8, n] + ([n] if motors is not None else []) + [2]
        split = builder.AddNamedSystem("split", Demultiplexer(sizes))
        builder.Connect(stepper.get_next_output_port(), hold.get_input_port())
        builder.Connect(hold.get_output_port(), stepper.get_held_input_port())
        builder.Connect(stepper.get_next_output_port(), split.get_input_port())
        self.stepper, self.hold = stepper, hold
        builder.ExportInput(stepper.get_wheel_torques_input_port(), "wheel_torques")
        builder.ExportInput(stepper.get_disturbance_input_port(), "disturbance")
        builder.ExportOutput(split.get_output_port(0), "state")
        builder.ExportOutput(split.get_output_port(1), "wheel_angles")
        if motors is not None:
            builder.ExportOutput(split.get_output_port(2), "applied_torques")
        builder.BuildInto(self)

    # -- ports (as CmdPlant's) ------------------------------------------------
    def get_wheel_torques_input_port(self):
        return self.GetInputPort("wheel_torques")

    def get_disturbance_input_port(self):
        """The optional push on the body (`CmdPlant`'s ``disturbance``)."""
        return self.GetInputPort("disturbance")

    def get_state_output_port(self):
        return self.GetOutputPort("state")

    def get_wheel_angles_output_port(self):
        return self.GetOutputPort("wheel_angles")

    def get_applied_torques_output_port(self):
        """The motors' torques (with motors inside)."""
        return self.GetOutputPort("applied_torques")

    def SetState(self, context, x, wheel_angles=None):
        """Set the plant in its ``context`` to ``x = [p, v]`` (8) and optional
        wheel angles at the context's time."""
        n = self.n_w
        v = np.zeros(self.stepper.size)
        v[:8] = x
        if wheel_angles is not None:
            v[8:8 + n] = wheel_angles
        v[-2], v[-1] = context.get_time(), 1.0
        self.hold.SetVectorState(self.GetMutableSubsystemContext(self.hold, context), v)
