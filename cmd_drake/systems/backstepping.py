"""The backstepping controllers of thesis chapter 5 as discrete Drake systems.

One `BacksteppingController` class, three modes:

``body_velocity`` (5.3)
    body-frame velocity ``(vx, vy, dphi) -> (vxr, vyr, dphir)``; laws
    `cmd_drake.control.backstepping_laws.body_velocity_law`.
``inertial_velocity`` (5.4)
    inertial-frame velocity ``(dx, dy, dphi) -> (dxr, dyr, dphir)``; laws
    `cmd_drake.control.inertial_velocity_law.inertial_velocity_law` (rebuilt
    from 5.4.7, see that module).
``position`` (5.5)
    global pose ``(x, y, phi) -> (xr, yr, phir)``: the position law
    `cmd_drake.control.backstepping_laws.position_law` generates the inertial
    velocity reference ``(dxr, dyr, dphir)`` of an inner inertial velocity
    controller.

Every update (period ``1/rate_hz``, 500 Hz by default), with the plant state
``x`` sampled and held:

1. the fast inner lean loop ``w3 = K_theta_p (theta_pr - theta_p) - K_dtheta_p dtheta_p``
   (5.3, linear, gains ``[1000, 60]`` by default: ``omega_n = 31.6 rad/s``,
   damping 0.95) drives theta_p to the internal reference theta_pr;
2. the wheel torques realising ``w = (w1, w2, w3)`` through the PFL
   (``PartialFeedbackLinearization.torques``: w -> vin -> u -> tau, 5.1.4)
   are written to the held output (no direct feedthrough; a zero-order hold);
3. the controller states ``(w1, w2, theta_pr[, dxr, dyr, dphir])`` are
   advanced over the period by explicit Euler on the outer laws with ``x``
   held.  A step that would leave the constraint set (the barriers'
   domain, where the laws are not defined) is split in halves, recursively,
   up to ``max_substeps``; the steady lean ``f^-1_dvy,ss`` depends only on the
   held ``x`` and is computed once per update.

The torques are not saturated unless ``torque_limit`` is finite (the thesis'
simulations bound accelerations, not torques).

Ports
-----
input ``state`` (8)
    ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``.
input ``reference`` (8), slots by mode (the rest is ignored):
    body_velocity: ``reference[4:7] = (vxr, vyr, dphir)`` (body frame);
    inertial_velocity: ``reference[4:7] = (dxr, dyr, dphir)`` (inertial frame);
    position: ``reference[0:3] = (xr, yr, phir)`` (the ``setpoint`` layout).
output ``wheel_torques`` (n_w)
    the torques (N m), held between updates.
output ``law_state`` (6)
    ``(w1, w2, theta_pr, dxr, dyr, dphir)`` after the last update (the last
    three: the position mode's velocity reference, else 0).
output ``diagnostics`` (len `DIAGNOSTICS`)
    values at the last update time ``t_k``, from ``x(t_k)`` and the states
    before the update: see `DIAGNOSTICS`.

Initialisation (an initialisation event reads the initial state): ``theta_pr
= theta_p(0)``, ``w2 = 0``, ``w1 = 0`` (body) or ``vy dphi`` (inertial,
position: zero forced acceleration), the position mode's velocity reference
= the initial inertial velocity.  A start outside the constraint set raises
DomainError (the controller cannot recover from a violation, thesis 5.3).

Cost (benchmarks/BENCHMARKS.md, "Speed of the ground-truth and controller
loops"): after the checks the update is one call of the compiled
`cmd_drake.control.backstepping_kernel.step`; f_ss is evaluated from
precomputed coefficients (`SteadyStateModel`) and the steady lean by Newton's
method from the last update's (compiled), with the exact bracketing search
(Python) every `EXACT_LEAN_EVERY` updates.
The numerics are `cmd_drake.control.backstepping_law.BacksteppingLaw` (pure
math; its Python `rates`, `advance` and `lyapunov` are the readable definitions
the kernel evaluates, tests/test_kernels.py compares them); its names are
importable from here too.

Also here: `PflFeedback`, the bare PFL feedback of thesis Fig 5.1.
"""

import math
from typing import Optional

import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.control.backstepping_law import (
    DEFAULT_RATE_HZ,
    DIAGNOSTICS,
    EXACT_LEAN_EVERY,
    LAW_STATE,
    BacksteppingLaw,
    InnerLoopGains,
)
from cmd_drake.control.pfl import PartialFeedbackLinearization
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.discrete_controller import DiscreteTorqueController


class BacksteppingController(DiscreteTorqueController):
    """Discrete backstepping controller (module docstring).

    Parameters
    ----------
    params : CmdParameters
    mode : "body_velocity", "inertial_velocity" or "position"
    gains : BodyVelocityGains (body_velocity) or InertialVelocityGains (the others)
    position_gains : PositionGains (position mode only)
    inner : InnerLoopGains
    rate_hz : float
    torque_limit : float
        Per-wheel saturation (N m); ``inf`` (default) for none.
    rate_at : "theta_pr" or "theta_ss"
        Where the steady-lean drift (5.3.13) is evaluated (see the laws).
    max_substeps : int
        Most Euler substeps per period before a constraint violation is an error.
    """

    required_inputs = ("state", "reference")

    def __init__(self, params: CmdParameters, mode: str, gains, position_gains=None,
                 inner: InnerLoopGains | None = None, rate_hz: float = DEFAULT_RATE_HZ,
                 torque_limit: float = math.inf, rate_at: str = "theta_pr",
                 max_substeps: int = 64):
        law = BacksteppingLaw(params, mode, gains, position_gains=position_gains,
                              inner=inner, rate_hz=rate_hz, torque_limit=torque_limit,
                              rate_at=rate_at, max_substeps=max_substeps)
        DiscreteTorqueController.__init__(self, law.n_w, law.period)
        self.law = law
        self.mode = mode
        self.torque_limit = law.torque_limit
        self._law_index = self.DeclareDiscreteState(len(LAW_STATE))
        self._diag_index = self.DeclareDiscreteState(len(DIAGNOSTICS))
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self._law_port = self.DeclareStateOutputPort("law_state", self._law_index)
        self._diag_port = self.DeclareStateOutputPort("diagnostics", self._diag_index)

    # -- ports ----------------------------------------------------------------
    def get_law_state_output_port(self):
        return self._law_port

    def get_diagnostics_output_port(self):
        return self._diag_port

    # -- events -----------------------------------------------------------------
    def _initialize(self, context, discrete_state):
        x0 = self._state_port.Eval(context)
        s = self.law.initial_law_state(x0)
        r8 = self._reference_port.Eval(context)
        ref3 = self.law.reference_triple(r8)
        if self.law.mode == "position":
            self.law.check_position_bounds()
        else:
            self.law.check_reference(ref3)
        self.law._last_reference = tuple(ref3.tolist())
        discrete_state.set_value(self._law_index, s)
        discrete_state.set_value(self._tau_index, np.zeros(self.n_w))
        discrete_state.set_value(self._diag_index, np.zeros(len(DIAGNOSTICS)))

    def _update(self, context, discrete_state, inputs):
        x, r8 = inputs[0], inputs[1]   # ports state, reference
        s = context.get_discrete_state(self._law_index).get_value()
        prev = context.get_discrete_state(self._diag_index).get_value()
        k = int(round(context.get_time() / self.period))
        # Newton from the last steady lean, the exact root search every EXACT_LEAN_EVERY steps.
        guess = prev[1] if (prev[-1] > 0 and k % EXACT_LEAN_EVERY) else None
        tau, s_next, diag = self.law.step(x, np.array(s), r8, guess)
        discrete_state.set_value(self._tau_index, tau)
        discrete_state.set_value(self._law_index, s_next)
        discrete_state.set_value(self._diag_index, diag)



# ----------------------------------------------------------------------------
# The bare PFL feedback (thesis Fig 5.1)
# ----------------------------------------------------------------------------
class PflFeedback(LeafSystem):
    """The partial feedback linearisation (5.1.4) as a system: ``w -> wheel torques``.

    Input ``state`` (8) and ``w`` (3: dvx, ddphi, ddtheta_p); output
    ``wheel_torques`` (n_w) = `PartialFeedbackLinearization.torques` (x, w).
    With ``w_from_reference`` the second input is ``reference`` (8, the
    controller contract of `cmd_drake.config.ControllerConfig`) and ``w`` its
    first three entries.
    Without ``rate_hz`` the output is a direct-feedthrough function of both
    inputs, evaluated at every integrator stage, so the closed loop has
    ``dvx = w1``, ``ddphi = w2``, ``ddtheta_p = w3`` exactly (up to integration
    error); with ``rate_hz`` it is sampled and held like the controllers.
    """

    def __init__(self, params: CmdParameters, rate_hz: Optional[float] = None,
                 w_from_reference: bool = False):
        LeafSystem.__init__(self)
        self.pfl = PartialFeedbackLinearization(params)
        self.n_w = params.n_w
        self.torque_limit = math.inf
        self._state_port = self.DeclareVectorInputPort("state", 8)
        if w_from_reference:
            self._w_port = self.DeclareVectorInputPort("reference", 8)
        else:
            self._w_port = self.DeclareVectorInputPort("w", 3)
        if rate_hz is None:
            self.period = 0.0
            self._torque_port = self.DeclareVectorOutputPort("wheel_torques", self.n_w,
                                                             self._calc)
        else:
            if not (math.isfinite(rate_hz) and rate_hz > 0):
                raise ParameterError(f"rate_hz: must be a positive number, got {rate_hz!r}")
            self.period = 1.0 / rate_hz
            self._tau_index = self.DeclareDiscreteState(self.n_w)
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
            self._torque_port = self.DeclareStateOutputPort("wheel_torques", self._tau_index)

    def _torques(self, context):
        return self.pfl.torques(self._state_port.Eval(context), self._w_port.Eval(context)[:3])

    def _calc(self, context, output):
        output.SetFromVector(self._torques(context))

    def _update(self, context, discrete_state):
        discrete_state.set_value(self._tau_index, self._torques(context))
