"""``controller: {type: tvlqr}``: TVLQR tracking of a planned trajectory (7.2,
`cmd_drake.systems.tvlqr`)."""

import time
from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.config.registry import ControllerConfigBase, design_error, register_controller
from cmd_drake.control.tvlqr import (
    AUTHOR_Q_DIAG,
    AUTHOR_R,
    DEFAULT_DESIGN_RATE_HZ,
    DEFAULT_RATE_HZ,
    DEFAULT_TORQUE_LIMIT,
    METHODS,
    design_tvlqr,
)
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.tvlqr import TvlqrController
from cmd_drake.validation import check_rate, finite_number


@register_controller("tvlqr")
@dataclass
class TvlqrControllerConfig(ControllerConfigBase):
    """``type: tvlqr``: TVLQR tracking of a trajectory reference (7.2).

    Needs a reference of type ``waypoints`` or ``trajectory`` (its planned
    states and feed-forward torques).  ``Q``: the diagonal over the 11 error
    states of (7.2.1) (default: the author's ``blkdiag(I2, 0.01, I2, 0.01,
    0_5)``); ``R``: ``R I`` (default 1000); ``method``: ``finite_horizon``
    (default), ``continuous`` or ``frozen`` (`cmd_drake.control.tvlqr`);
    ``rate_hz`` (500), ``design_rate_hz`` (100) and
    ``torque_limit`` (N m, default 0.1845: the prototype's 5 A motor
    controllers, ``params.motor.controller_torque_limit``).
    """

    type: str = "tvlqr"
    Q: List[float] = field(default_factory=lambda: list(AUTHOR_Q_DIAG), metadata={
        "unit": "1/(m s)^2, 1/(m s)^2, 1/(rad s)^2, 1/m^2, 1/m^2, 1/rad^2, 1/rad^2, (s/m)^2, "
                "(s/m)^2, (s/rad)^2, (s/rad)^2"})
    R: float = field(default=AUTHOR_R, metadata={"unit": "1/(N m)^2"})
    method: str = "finite_horizon"
    rate_hz: float = DEFAULT_RATE_HZ
    design_rate_hz: float = DEFAULT_DESIGN_RATE_HZ
    torque_limit: float = DEFAULT_TORQUE_LIMIT

    def validate(self, where="controller"):
        if len(self.Q) != 11:
            raise ScenarioError(f"{where}.Q: needs 11 numbers (the error states of 7.2.1), "
                                f"got {len(self.Q)}")
        for i, q in enumerate(self.Q):
            finite_number(f"{where}.Q[{i}]", q)
            if q < 0:
                raise ScenarioError(f"{where}.Q[{i}]: must be >= 0, got {q!r}")
        finite_number(f"{where}.R", self.R, positive=True)
        if self.method not in METHODS:
            raise ScenarioError(f"{where}.method: must be one of {', '.join(METHODS)}, "
                                f"got {self.method!r}")
        check_rate(f"{where}.rate_hz", self.rate_hz)
        check_rate(f"{where}.design_rate_hz", self.design_rate_hz)
        finite_number(f"{where}.torque_limit", self.torque_limit, positive=True)

    def make_controller(self, params: CmdParameters, reference=None):
        """Design the gains along ``reference.trajectory(params)`` and build
        the controller; returns ``(system, info)``."""
        ref = None if reference is None else reference.planned(params)
        if ref is None:
            kind = "none" if reference is None else repr(reference.type)
            raise ScenarioError(f"controller.type: tvlqr needs a reference of type waypoints "
                                f"or trajectory, got {kind}")
        # The design is cached per (weights, plant, reference): the CLI builds the
        # diagram once to check it before the run builds it again.
        key = (tuple(self.Q), self.R, self.method, self.rate_hz, self.design_rate_hz,
               params.to_yaml(), id(ref))
        cache = self.__dict__.setdefault("_design_cache", {})
        if key not in cache:
            # ... and on disk (`cmd_drake.disk_cache`), by the reference's samples
            # (all the design reads of it) and the weights.
            from cmd_drake.disk_cache import memoize, source_digest
            code = source_digest("cmd_drake.control.tvlqr", "cmd_drake.model", "cmd_drake.params")
            wall0 = time.perf_counter()
            try:
                design, stored = memoize(
                    "tvlqr", key[:-1] + (ref.times, ref.states, ref.dv, ref.tau),
                    lambda: design_tvlqr(ref, params, np.asarray(self.Q), self.R,
                                         rate_hz=self.rate_hz, method=self.method,
                                         design_rate_hz=self.design_rate_hz), code=code)
            except ParameterError as e:
                raise design_error(e) from None
            cache.clear()
            cache[key] = design, stored, time.perf_counter() - wall0
        design, stored, wall_s = cache[key]
        system = TvlqrController(design, torque_limit=self.torque_limit)
        info = {"type": self.type, "method": self.method, "rate_hz": self.rate_hz,
                "design_rate_hz": self.design_rate_hz, "torque_limit_Nm": self.torque_limit,
                "Q_diag": list(self.Q), "R": self.R,
                # this run's: the design's own time, or reading it from the disk cache
                "design_wall_s": wall_s, "design_cached": stored,
                "reference_max_abs_drift": design.max_abs_drift,
                "final_closed_loop_max_real_eigenvalue": design.final_closed_loop_max_real,
                "max_abs_gain": float(np.max(np.abs(design.K)))}
        return system, info
