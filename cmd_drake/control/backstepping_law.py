"""`BacksteppingLaw`: the numerics of one backstepping control update (thesis
chapter 5), pure math without Drake; `cmd_drake.systems.backstepping` documents
the controller (modes, update order, ports) and wraps it in a LeafSystem.

After the checks and the steady lean (`SteadyStateModel`: Newton's method,
compiled, or the exact bracketing search) one update is one call of the compiled
`cmd_drake.control.backstepping_kernel.step`; the Python `rates`, `advance` and
`lyapunov` here are the readable definitions that kernel evaluates
(tests/test_kernels.py compares them).
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from cmd_drake.control import backstepping_kernel as _kernel
from cmd_drake.control.backstepping_laws import (
    BodyVelocityGains,
    PositionGains,
    SteadyStateModel,
    body_velocity_law,
    body_velocity_lyapunov,
    position_law,
    position_lyapunov,
)
from cmd_drake.control.inertial_velocity_law import (
    InertialVelocityGains,
    inertial_velocity_law,
    inertial_velocity_lyapunov,
    steady_inertial_leans,
)
from cmd_drake.control.pfl import PartialFeedbackLinearization
from cmd_drake.errors import DomainError, ParameterError
from cmd_drake.params import CmdParameters

MODES = ("body_velocity", "inertial_velocity", "position")
DEFAULT_RATE_HZ = 500.0

#: Entries of the ``diagnostics`` output.
DIAGNOSTICS = (
    "w3",            # inner-loop ddtheta_p command (rad/s^2)
    "theta_ss",      # steady lean f^-1_dvy,ss(0) (body) or f^-1(-vx dphi) (inertial, position)
    "V",             # velocity controller's Lyapunov function (5.3.11 / 5.4.7)
    "V_position",    # position controller's Lyapunov function (5.5.1), 0 otherwise
    "slow",          # slow-down factor exp(-K |theta_p - theta_pr| ...) (5.3.25 / 5.4.17)
    "u1",            # constrained acceleration: w1 (body) or w1 - vy dphi
    "substeps",      # Euler substeps used in this update
)
LAW_STATE = ("w1", "w2", "theta_pr", "dxr", "dyr", "dphir")
#: Every this many updates the steady lean is found by the exact (bracketing,
#: uniqueness-checking) search; in between by Newton's method from the last one.
EXACT_LEAN_EVERY = 25


def _triple(v) -> str:
    """``(a, b, c)`` with plain floats (6 significant digits) for messages."""
    return "(" + ", ".join(f"{float(x):.6g}" for x in v) + ")"


@dataclass
class InnerLoopGains:
    """The linear inner lean loop ``w3 = K_theta_p (theta_pr - theta_p) - K_dtheta_p dtheta_p``."""
    K_theta_p: float = field(default=1000.0, metadata={"unit": "1/s^2"})
    K_dtheta_p: float = field(default=60.0, metadata={"unit": "1/s"})

    def validate(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not v > 0:
                raise ParameterError(f"{f.name}: must be a finite number > 0, got {v!r}")


class BacksteppingLaw:
    """The numerics of a `BacksteppingController`, without Drake (plain numpy).

    Same parameters as `BacksteppingController`.  `step` is one control
    update; the checks (`check_reference`, `check_position_bounds`,
    `initial_law_state`) are also what scenario validation runs.
    """

    def __init__(self, params: CmdParameters, mode: str, gains, position_gains=None,
                 inner: InnerLoopGains | None = None, rate_hz: float = DEFAULT_RATE_HZ,
                 torque_limit: float = math.inf, rate_at: str = "theta_pr",
                 max_substeps: int = 64):
        if mode not in MODES:
            raise ParameterError(f"mode: must be one of {', '.join(MODES)}, got {mode!r}")
        want = BodyVelocityGains if mode == "body_velocity" else InertialVelocityGains
        if not isinstance(gains, want):
            raise ParameterError(f"gains: mode {mode} needs {want.__name__}, "
                                 f"got {type(gains).__name__}")
        gains.validate()
        if mode == "position":
            if not isinstance(position_gains, PositionGains):
                raise ParameterError("position_gains: the position mode needs PositionGains")
            position_gains.validate()
        inner = inner if inner is not None else InnerLoopGains()
        inner.validate()
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ParameterError(f"rate_hz: must be a positive number, got {rate_hz!r}")
        if not torque_limit > 0:
            raise ParameterError(f"torque_limit: must be positive (inf for none), "
                                 f"got {torque_limit!r}")
        if rate_at not in ("theta_pr", "theta_ss"):
            raise ParameterError(f"rate_at: must be 'theta_pr' or 'theta_ss', got {rate_at!r}")
        if not (isinstance(max_substeps, int) and max_substeps >= 1):
            raise ParameterError(f"max_substeps: must be an integer >= 1, got {max_substeps!r}")
        self.params = params
        self.mode = mode
        self.gains = gains
        self.position_gains = position_gains
        self.inner = inner
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        self.torque_limit = float(torque_limit)
        self.rate_at = rate_at
        self.max_substeps = int(max_substeps)
        self.pfl = PartialFeedbackLinearization(params)
        self.ss_model = SteadyStateModel.for_pfl(self.pfl)
        self.n_w = params.n_w
        self._last_reference = None
        # The compiled update (cmd_drake.control.backstepping_kernel): its parameters
        # and the model's arrays, contiguous floats.
        model = self.pfl.model
        self._kernel_parameters = _kernel.law_parameters(
            mode, gains, position_gains, inner, rate_at, self.period, self.torque_limit,
            self.max_substeps, params.r_w)
        self._kernel_ss = (np.ascontiguousarray(self.ss_model._C),
                           np.ascontiguousarray(self.ss_model._c_d))
        self._kernel_model = (np.ascontiguousarray(self.pfl._M_coef), model.kernel_constants(),
                              np.ascontiguousarray(model.F))
        self._kernel_input = (np.ascontiguousarray(self.pfl.B_hat),
                              np.ascontiguousarray(model.Lambda_pinv))

    @property
    def _bound(self):
        return self.gains.theta_p_max

    def reference_triple(self, r):
        """The reference this mode reads from the 8-vector ``r`` (module docstring)."""
        r = np.asarray(r, dtype=float)
        return r[0:3].copy() if self.mode == "position" else r[4:7].copy()

    def steady_lean(self, x, guess=None):
        """theta_ss of the held state: f^-1(0) (body) or f^-1(-vx dphi) (else).

        With ``guess`` Newton's method from there (`SteadyStateModel.lean`)."""
        target = 0.0 if self.mode == "body_velocity" else -x[4] * x[6]
        return self.ss_model.lean(x, target, guess=guess)

    def check_reference(self, ref3):
        """Raise DomainError unless the velocity reference is in A_ss with a steady
        lean inside ``theta_p_max`` (body: at the reference; inertial: at every
        heading); the position mode checks its velocity bounds instead
        (`check_position_bounds`)."""
        b = self._bound
        if self.mode == "body_velocity":
            x = np.array([0.0, 0.0, 0.0, 0.0, ref3[0], ref3[1], ref3[2], 0.0])
            try:
                th = self.ss_model.lean(x, 0.0)
            except DomainError as e:
                raise DomainError(f"reference: (vxr, vyr, dphir) = {_triple(ref3)} is "
                                  f"outside A_ss ({e})") from None
            if not abs(th) < b:
                raise DomainError(f"reference: (vxr, vyr, dphir) = {_triple(ref3)} "
                                  f"needs the steady lean {th:.4g} rad, not below theta_p_max "
                                  f"= {b:.4g}")
        elif self.mode == "inertial_velocity":
            try:
                th = steady_inertial_leans(self.pfl, ref3, ss_model=self.ss_model)
            except DomainError as e:
                raise DomainError(f"reference: (dxr, dyr, dphir) = {_triple(ref3)} is "
                                  f"outside A_ss at some heading ({e})") from None
            # the size only: opposite headings give opposite leans of one size,
            # and which of the two rounding makes larger is no property of the reference
            worst = float(np.max(np.abs(th)))
            if not worst < b:
                raise DomainError(f"reference: (dxr, dyr, dphir) = {_triple(ref3)} "
                                  f"needs steady leans up to {worst:.4g} rad in size over the "
                                  f"headings, not below theta_p_max = {b:.4g}")

    def check_position_bounds(self):
        """Position mode: every inertial velocity reference the position law can
        produce (speed < v_max, |dphir| < dphi_max) must have steady leans inside
        theta_p_max; checked on a grid of the bounds' extremes."""
        pg = self.position_gains
        worst = 0.0
        for speed in (pg.v_max, 0.5 * pg.v_max):
            for dphi in (-pg.dphi_max, -0.5 * pg.dphi_max, 0.0, 0.5 * pg.dphi_max, pg.dphi_max):
                ref = (speed, 0.0, dphi)
                try:
                    th = steady_inertial_leans(self.pfl, ref, ss_model=self.ss_model)
                except DomainError as e:
                    raise DomainError(f"position bounds: v_max = {pg.v_max:.4g} m/s, dphi_max = "
                                      f"{pg.dphi_max:.4g} rad/s reach outside A_ss ({e})") from None
                worst = max(worst, float(np.max(np.abs(th))))
        if not worst < self._bound:
            raise DomainError(f"position bounds: v_max = {pg.v_max:.4g} m/s, dphi_max = "
                              f"{pg.dphi_max:.4g} rad/s need steady leans up to {worst:.4g} rad, "
                              f"not below theta_p_max = {self._bound:.4g}")
        return worst

    def initial_law_state(self, x0):
        """(w1, w2, theta_pr, dxr, dyr, dphir) at the start (module docstring);
        DomainError for a start outside the constraint set."""
        x0 = self.pfl.check_state(x0, "initial_state")
        s = np.zeros(len(LAW_STATE))
        s[2] = x0[3]
        if self.mode != "body_velocity":
            s[0] = x0[5] * x0[6]
        if self.mode == "position":
            c, sn = math.cos(x0[2]), math.sin(x0[2])
            s[3] = c * x0[4] - sn * x0[5]
            s[4] = sn * x0[4] + c * x0[5]
            s[5] = x0[6]
            pg = self.position_gains
            if not math.hypot(s[3], s[4]) < pg.v_max:
                raise DomainError(f"initial_state: speed {math.hypot(s[3], s[4]):.4g} m/s is not "
                                  f"below v_max = {pg.v_max:.4g}")
            if not abs(s[5]) < pg.dphi_max:
                raise DomainError(f"initial_state: |dphi| = {abs(s[5]):.4g} rad/s is not below "
                                  f"dphi_max = {pg.dphi_max:.4g}")
        if not abs(x0[3]) < self._bound:
            raise DomainError(f"initial_state: |theta_p| = {abs(x0[3]):.4g} rad is not below "
                              f"theta_p_max = {self._bound:.4g} (theta_pr starts at theta_p)")
        try:
            th = self.steady_lean(x0)
        except DomainError as e:
            raise DomainError(f"initial_state: the initial velocity is outside A_ss ({e})") \
                from None
        if not abs(th) < self._bound:
            raise DomainError(f"initial_state: the steady lean of the initial velocity, "
                              f"{th:.4g} rad, is not below theta_p_max = {self._bound:.4g}")
        return s

    def inner_loop(self, x, theta_pr):
        """w3 = K_theta_p (theta_pr - theta_p) - K_dtheta_p dtheta_p."""
        return self.inner.K_theta_p * (theta_pr - x[3]) - self.inner.K_dtheta_p * x[7]

    def rates(self, x, s, ref3, theta_ss):
        """d/dt of the law state ``s`` (6) at the held state ``x``."""
        w = np.array([s[0], s[1], self.inner_loop(x, s[2])])
        out = np.zeros(len(LAW_STATE))
        if self.mode == "body_velocity":
            r = body_velocity_law(self.pfl, x, w, s[2], ref3, self.gains, theta_ss=theta_ss,
                                  rate_at=self.rate_at, check=False, ss_model=self.ss_model)
        else:
            vel_ref = s[3:6] if self.mode == "position" else ref3
            r = inertial_velocity_law(self.pfl, x, w, s[2], vel_ref, self.gains,
                                      theta_ss=theta_ss, rate_at=self.rate_at, check=False,
                                      ss_model=self.ss_model)
            if self.mode == "position":
                out[3:6] = position_law(x, s[3:6], ref3, self.position_gains, check=False)
        out[0], out[1], out[2] = r.dw1, r.dw2, r.dtheta_pr
        return out

    def constrained(self, x, s):
        """The barrier arguments (all must stay > 0) of the law state ``s``."""
        g = self.gains
        if self.mode == "body_velocity":
            m = [g.w1_max - abs(s[0])]
        else:
            m = [g.vxf_max - abs(s[0] - x[5] * x[6])]
        m += [g.w2_max - abs(s[1]), g.theta_p_max - abs(s[2])]
        if self.mode == "position":
            pg = self.position_gains
            m += [pg.v_max - math.hypot(s[3], s[4]), pg.dphi_max - abs(s[5])]
        return min(m)

    def advance(self, x, s, ref3, theta_ss, dt):
        """Euler over ``dt`` with step halving at the barriers; returns (s_new, substeps)."""
        n = 1
        while n <= self.max_substeps:
            h = dt / n
            z = s.copy()
            ok = True
            for _ in range(n):
                z = z + h * self.rates(x, z, ref3, theta_ss)
                if not self.constrained(x, z) > 0.0:
                    ok = False
                    break
            if ok:
                return z, n
            n *= 2
        self._raise_left_constraints(s)

    def lyapunov(self, x, s, ref3, theta_ss):
        """(V, V_position) at ``x`` and the law state ``s``."""
        w = (s[0], s[1], 0.0)
        if self.mode == "body_velocity":
            return body_velocity_lyapunov(x, w, s[2], theta_ss, ref3, self.gains), 0.0
        vel_ref = s[3:6] if self.mode == "position" else ref3
        V = inertial_velocity_lyapunov(x, w, s[2], theta_ss, vel_ref, self.gains)
        Vp = position_lyapunov(x, s[3:6], ref3, self.position_gains) \
            if self.mode == "position" else 0.0
        return V, Vp

    def step(self, x, s, r8, theta_ss_guess=None):
        """One control update: ``(tau, s_next, diagnostics)`` (plain numpy).

        ``theta_ss_guess`` (the previous update's steady lean) lets the steady
        lean be found by Newton's method instead of the exact bracketing search
        (`SteadyStateModel.lean`); the controller passes it except at every
        `EXACT_LEAN_EVERY`-th update.  After the checks and the steady lean the
        update is one call of the compiled
        `cmd_drake.control.backstepping_kernel.step`, which evaluates `rates`,
        `advance` and `lyapunov` and the PFL torques (tests pin it to them).
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (8,) or not _kernel.state_ok(x, self.pfl.max_lean):
            x = self.pfl.check_state(x, "state")  # raises the documented error
        ref3 = self.reference_triple(r8)
        key = tuple(ref3.tolist())
        if key != self._last_reference:
            if self.mode != "position":
                self.check_reference(ref3)
            self._last_reference = key
        try:
            theta_ss = self._steady_lean_fast(x, theta_ss_guess)
        except DomainError as e:
            raise DomainError(f"state: the velocity left A_ss ({e})") from None
        if not abs(theta_ss) < self._bound:
            raise DomainError(f"state: the steady lean {theta_ss:.4g} rad of the current velocity "
                              f"is not below theta_p_max = {self._bound:.4g} (the state left the "
                              f"constraint set)")
        s = np.asarray(s, dtype=float)
        tau, s_next, diag, status = _kernel.step(
            self._kernel_parameters, x, s, ref3, theta_ss, *self._kernel_ss,
            *self._kernel_model, *self._kernel_input)
        if status != _kernel.OK:
            self._raise_left_constraints(s)
        return tau, s_next, diag

    def _steady_lean_fast(self, x, guess):
        """`steady_lean` with the Newton iteration compiled (same fallback)."""
        target = 0.0 if self.mode == "body_velocity" else -x[4] * x[6]
        if guess is not None and math.isfinite(guess):
            ok, theta = _kernel.newton_lean(*self._kernel_ss, x, target, float(guess),
                                            self.ss_model.bound)
            if ok:
                return theta
        return self.ss_model.lean(x, target)

    def _raise_left_constraints(self, s):
        raise DomainError(
            f"law_state: the controller states {np.round(s, 6).tolist()} leave the constraint "
            f"set within one period even with {self.max_substeps} Euler substeps (gains too "
            f"aggressive for rate_hz = {self.rate_hz:g}, or the state left A_ss)")
