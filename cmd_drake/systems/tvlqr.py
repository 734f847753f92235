"""`TvlqrController`: time-varying LQR tracking of a planned trajectory (7.2) as a LeafSystem.

The error state (7.2.1), its linearisation and the gains (`design_tvlqr`, three
methods) are pure math in `cmd_drake.control.tvlqr`.

Controller
----------
`TvlqrController` is a discrete LeafSystem (default 500 Hz).  Its discrete
state holds the held torques and the three world-frame integrals ``I``
(forward Euler, updated after the torque is computed).  Per step it reads
three ports, looks the gain up by index (``k = round((t - t_0) / T)``,
clamped to the grid; after ``t_f`` the last gain) and does one 4 x 11
matrix-vector product.
"""

from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.control.tvlqr import (AUTHOR_Q_DIAG, AUTHOR_R, DEFAULT_DESIGN_RATE_HZ,
                                     DEFAULT_RATE_HZ, DEFAULT_TORQUE_LIMIT, METHODS, TvlqrDesign,
                                     design_tvlqr, tracking_error, wrap_angle)
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.discrete_controller import DiscreteTorqueController, saturate
from cmd_drake.validation import check_number
from cmd_drake.validation import finite_number as _check_number  # the config's ScenarioError checks

__all__ = ["TvlqrController", "TvlqrControllerConfig"]


class TvlqrController(DiscreteTorqueController):
    """Discrete TVLQR ``tau = sat(tau_ff + K(t) e)`` with the error of (7.2.1).

    Ports
    -----
    input ``state`` (8):  the plant state.
    input ``reference`` (8):  ``x_r(t)`` (e.g. `TrajectoryReferenceSource`).
    input ``feedforward`` (n_w, optional):  ``tau_ff(t)``; unconnected means zero.
    output ``wheel_torques`` (n_w):  held between updates (no feedthrough).

    Parameters
    ----------
    design : TvlqrDesign
    torque_limit : float
        Per-wheel saturation (N m); ``inf`` for none.

    Attributes
    ----------
    period, torque_limit, n_w, design.
    """

    def __init__(self, design: TvlqrDesign, torque_limit: float = DEFAULT_TORQUE_LIMIT):
        check_number("torque_limit", torque_limit, positive=True, allow_inf=True)
        DiscreteTorqueController.__init__(self, design.K.shape[1], design.period)
        self.design = design
        self.torque_limit = float(torque_limit)
        self._K = design.K
        self._t0 = float(design.times[0])
        self._last = len(design.times) - 1
        self._ff_port = self.DeclareVectorInputPort("feedforward", self.n_w)
        self._int_index = self.DeclareDiscreteState(3)

    def get_feedforward_input_port(self):
        return self._ff_port

    def control(self, t, x, x_r, tau_ff, integral):
        """``(tau, e)`` at time t (pure function of its arguments)."""
        k = int(round((t - self._t0) / self.period))
        k = 0 if k < 0 else (self._last if k > self._last else k)
        e = tracking_error(x, x_r, integral)
        return saturate(tau_ff + self._K[k] @ e, self.torque_limit), e

    def _update(self, context, discrete_state):
        x = self._state_port.Eval(context)
        x_r = self._reference_port.Eval(context)
        tau_ff = self._ff_port.Eval(context) if self._ff_port.HasValue(context) \
            else np.zeros(self.n_w)
        integral = context.get_discrete_state(self._int_index).get_value()
        tau, _ = self.control(context.get_time(), x, x_r, tau_ff, integral)
        discrete_state.set_value(self._tau_index, tau)
        d = np.array([x_r[0] - x[0], x_r[1] - x[1], wrap_angle(x_r[2] - x[2])])
        discrete_state.set_value(self._int_index, integral + self.period * d)


# ----------------------------------------------------------------------------
# Scenario configuration (registered in cmd_drake.scenario as ``type: tvlqr``)
# ----------------------------------------------------------------------------
@dataclass
class TvlqrControllerConfig:
    """``type: tvlqr``: TVLQR tracking of a trajectory reference (7.2).

    Needs a reference of type ``waypoints`` or ``trajectory`` (its planned
    states and feed-forward torques).  ``Q``: the diagonal over the 11 error
    states of (7.2.1) (default: the author's ``blkdiag(I2, 0.01, I2, 0.01,
    0_5)``); ``R``: ``R I`` (default 1000); ``method``: ``finite_horizon``
    (default), ``continuous`` or ``frozen`` (module docstring); ``rate_hz`` (500), ``design_rate_hz`` (100) and
    ``torque_limit`` (N m, default 0.1845: the prototype's 5 A motor
    controllers, ``params.motor.controller_torque_limit``).
    """

    type: str = "tvlqr"
    Q: List[float] = field(default_factory=lambda: list(AUTHOR_Q_DIAG))
    R: float = AUTHOR_R
    method: str = "finite_horizon"
    rate_hz: float = DEFAULT_RATE_HZ
    design_rate_hz: float = DEFAULT_DESIGN_RATE_HZ
    torque_limit: float = DEFAULT_TORQUE_LIMIT

    #: The runner passes the scenario's reference to `make_controller`.
    needs_reference = True

    def validate(self, where="controller"):
        if len(self.Q) != 11:
            raise ScenarioError(f"{where}.Q: needs 11 numbers (the error states of 7.2.1), "
                                f"got {len(self.Q)}")
        for i, q in enumerate(self.Q):
            _check_number(f"{where}.Q[{i}]", q)
            if q < 0:
                raise ScenarioError(f"{where}.Q[{i}]: must be >= 0, got {q!r}")
        _check_number(f"{where}.R", self.R, positive=True)
        if self.method not in METHODS:
            raise ScenarioError(f"{where}.method: must be one of {', '.join(METHODS)}, "
                                f"got {self.method!r}")
        _check_number(f"{where}.rate_hz", self.rate_hz, positive=True)
        _check_number(f"{where}.design_rate_hz", self.design_rate_hz, positive=True)
        _check_number(f"{where}.torque_limit", self.torque_limit, positive=True)

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def make_controller(self, params: CmdParameters, reference=None):
        """Design the gains along ``reference.trajectory(params)`` and build
        the controller; returns ``(system, info)``."""
        if reference is None or not hasattr(reference, "trajectory"):
            kind = "none" if reference is None else repr(getattr(reference, "type", "?"))
            raise ScenarioError(f"controller.type: tvlqr needs a reference of type waypoints "
                                f"or trajectory, got {kind}")
        ref = reference.trajectory(params)
        # The design is cached per (weights, plant, reference): the CLI builds the
        # diagram once to check it before the run builds it again.
        key = (tuple(self.Q), self.R, self.method, self.rate_hz, self.design_rate_hz,
               params.to_yaml(), id(ref))
        cache = self.__dict__.setdefault("_design_cache", {})
        design = cache.get(key)
        if design is None:
            try:
                design = design_tvlqr(ref, params, np.asarray(self.Q), self.R,
                                      rate_hz=self.rate_hz, method=self.method,
                                      design_rate_hz=self.design_rate_hz)
            except ParameterError as e:
                raise ScenarioError(f"controller.{e}") from None
            cache.clear()
            cache[key] = design
        system = TvlqrController(design, torque_limit=self.torque_limit)
        info = {"type": self.type, "method": self.method, "rate_hz": self.rate_hz,
                "design_rate_hz": self.design_rate_hz, "torque_limit_Nm": self.torque_limit,
                "Q_diag": list(self.Q), "R": self.R, "design_wall_s": design.wall_s,
                "reference_max_abs_drift": design.max_abs_drift,
                "final_closed_loop_max_real_eigenvalue": design.final_closed_loop_max_real,
                "max_abs_gain": float(np.max(np.abs(design.K)))}
        return system, info
