"""Co-design of a CMD layout and its motors (thesis 3.4's "simultaneous
end-to-end optimisation of all CMD and motor parameters").

Decision variables: the roller-angle magnitudes ``a_i`` (the handedness
``signs`` is fixed by the spec), the wheel positions ``l_i`` and the wheel
radius ``r_w``; the motor is chosen by enumeration over the motor table
(`cmd_drake.design.motors`).  For each motor a Drake `MathematicalProgram`
(bounds, linear spacing and span constraints, a nonlinear cost) is solved by
SNOPT or IPOPT from several seeded starts; the best feasible solution over
starts and motors is the design.

Objectives (all at the upright equilibrium; `objectives`):

``accel_volume``
    volume of the maximal acceleration set (`sets.maximal_set_volume`) under
    the motor's torque limit ``min(stall, K_t I_max)``, (m/s^2)^2 rad/s^2;
``cruise_power``
    power to hold the spec's cruise body velocity, (3.3.6) + (3.3.7), W;
``yaw_authority``
    largest yaw acceleration the torque limit reaches, ``tau_max sum_i |T_2i|``
    (the support of the maximal set along ``ddphi``), rad/s^2.

The cost is ``sum_k w_k s_k log(f_k / f_k(prototype))`` with ``s_k = -1`` for
objectives to maximise and ``+1`` for power, so the weights are scale-free.
The closed-loop torque margin along flat trajectories (`cmd_drake.design.margin`,
a spec's ``torque_margin`` section) is expensive and not smooth, so it is no
part of the cost SNOPT sees: `cmd_drake.design.margin_runs.apply_torque_margin`
evaluates it on the
per-motor designs the multistart returns, drops those under its
``min_margin`` and re-ranks the rest by ``cost - w_tm (margin - margin_prototype)``.

Scaling with ``r_w`` (a wheel of fixed width): ``m_w ~ r_w^2``,
``I_wx, I_wyz ~ r_w^4``, ``r_r ~ r_w``.  Motor mass: the body mass is
``m_p = m_p0 + n_w m_motor - 4 m_motor0`` (the prototype's body holds its four
motors).  Total mass ``m_p + n_w m_w`` must not exceed the bound.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from cmd_drake.design import power as _power, sets as _sets
from cmd_drake.design.margin import TorqueMarginSpec, json_margin
from cmd_drake.design.motors import Motor, load_motors
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters, MotorParameters, TypedYaml

OBJECTIVES = ("accel_volume", "cruise_power", "yaw_authority")
_SENSE = {"accel_volume": -1.0, "cruise_power": 1.0, "yaw_authority": -1.0}


@dataclass
class DesignWeights:
    """Weights of the objectives (>= 0, at least one smooth one positive);
    ``torque_margin`` re-ranks the multistart's designs (needs a ``torque_margin``
    section, `cmd_drake.design.margin_runs.apply_torque_margin`)."""

    accel_volume: float = 1.0
    cruise_power: float = 0.0
    yaw_authority: float = 0.0
    torque_margin: float = 0.0

    def validate(self) -> None:
        """Check every field; raise `ParameterError` naming the first bad one."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"weights.{f.name}: must be a finite number >= 0, got {v!r}")
        if not any(getattr(self, k) > 0 for k in OBJECTIVES):
            raise ParameterError("weights: at least one of accel_volume, cruise_power, "
                                 "yaw_authority must be positive")


@dataclass
class DesignBounds:
    """Bounds of the design."""

    roller_angle_deg: list[float] = field(default_factory=lambda: [5.0, 85.0])
    r_w: list[float] = field(default_factory=lambda: [0.025, 0.04])
    max_wheel_span: float = 0.21     # l_n - l_1 (m); the prototype's
    min_wheel_gap: float = 0.04      # between neighbouring wheel centres (m)
    total_mass: float = 3.22         # kg; the prototype's

    def validate(self) -> None:
        """Check every field; raise `ParameterError` naming the first bad one."""
        for name in ("roller_angle_deg", "r_w"):
            lo_hi = getattr(self, name)
            if len(lo_hi) != 2 or not all(math.isfinite(v) for v in lo_hi) or \
                    not 0 < lo_hi[0] <= lo_hi[1]:
                raise ParameterError(f"bounds.{name}: must be [lo, hi] with 0 < lo <= hi, "
                                     f"got {lo_hi!r}")
        if not self.roller_angle_deg[1] < 90:
            raise ParameterError("bounds.roller_angle_deg: must stay below 90 degrees")
        for name in ("max_wheel_span", "min_wheel_gap", "total_mass"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"bounds.{name}: must be a positive number, got {v!r}")


@dataclass
class DesignLimits:
    """Bounds on the objectives relative to the prototype's (0: unused):
    ``accel_volume: 1.0`` keeps the volume >= the prototype's,
    ``cruise_power: 1.0`` the power <= the prototype's (epsilon constraints)."""

    accel_volume: float = 0.0
    cruise_power: float = 0.0
    yaw_authority: float = 0.0

    def validate(self) -> None:
        """Check every field; raise `ParameterError` naming the first bad one."""
        for k in OBJECTIVES:
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"limits.{k}: must be a ratio >= 0 (0: unused), got {v!r}")

    def active(self) -> dict:
        """{objective: ratio} of the limits in use."""
        return {k: getattr(self, k) for k in OBJECTIVES if getattr(self, k) > 0}


@dataclass
class ParetoSpec:
    """A Pareto front of two objectives by a sweep of their weights."""

    objectives: list[str] = field(default_factory=lambda: ["accel_volume", "cruise_power"])
    points: int = 7

    def validate(self) -> None:
        """Check every field; raise `ParameterError` naming the first bad one."""
        if len(self.objectives) != 2 or len(set(self.objectives)) != 2 or \
                not set(self.objectives) <= set(OBJECTIVES):
            raise ParameterError(f"pareto.objectives: must be two different of "
                                 f"{list(OBJECTIVES)}, got {self.objectives!r}")
        if self.points < 2:
            raise ParameterError(f"pareto.points: must be >= 2, got {self.points!r}")


@dataclass
class DesignSpec(TypedYaml):
    """``cmd-drake design optimize SPEC.yaml`` (``diagrams/design/*.yaml``)."""

    signs: list[int] = field(default_factory=lambda: [1, -1, -1, 1])
    weights: DesignWeights = field(default_factory=DesignWeights)
    cruise_velocity: list[float] = field(default_factory=lambda: [0.5, 0.0, 0.0, 0.0])
    bounds: DesignBounds = field(default_factory=DesignBounds)
    limits: DesignLimits = field(default_factory=DesignLimits)
    current_limit: float = 5.0
    motor_table: str = ""            # a YAML file; empty: the shipped table
    motors: list[str] = field(default_factory=list)  # names to use; empty: all
    starts: int = 4
    seed: int = 0
    solver: str = "snopt"
    pareto: ParetoSpec | None = None
    torque_margin: TorqueMarginSpec | None = None

    def validate(self) -> None:
        """Check every field; raise `ParameterError` naming the first bad one."""
        if self.weights.torque_margin > 0 and self.torque_margin is None:
            raise ParameterError("weights.torque_margin: needs a torque_margin section (the "
                                 "base scenarios the closed-loop margin is measured on)")
        if len(self.signs) < 3 or any(s not in (-1, 1) for s in self.signs):
            raise ParameterError(f"signs: must be >= 3 entries of +1 or -1, got {self.signs!r}")
        if len(self.cruise_velocity) != 4 or not all(math.isfinite(v) for v in self.cruise_velocity):
            raise ParameterError("cruise_velocity: must be a body velocity (vx, vy, dphi, "
                                 f"dtheta_p), got {self.cruise_velocity!r}")
        n = len(self.signs)
        b = self.bounds
        if (n - 1) * b.min_wheel_gap > b.max_wheel_span + 1e-12:
            raise ParameterError(f"bounds.min_wheel_gap: {n} wheels {b.min_wheel_gap} m apart "
                                 f"do not fit in max_wheel_span {b.max_wheel_span} m")
        if not (math.isfinite(self.current_limit) and self.current_limit > 0):
            raise ParameterError(f"current_limit: must be positive, got {self.current_limit!r}")
        if self.starts < 1:
            raise ParameterError(f"starts: must be >= 1, got {self.starts!r}")
        if self.solver not in ("snopt", "ipopt"):
            raise ParameterError(f"solver: must be 'snopt' or 'ipopt', got {self.solver!r}")

    def motor_list(self) -> list[Motor]:
        """The motors to enumerate (the table, restricted to ``motors``)."""
        table = load_motors(self.motor_table or None)
        if not self.motors:
            return table
        by_name = {m.name: m for m in table}
        for name in self.motors:
            if name not in by_name:
                raise ParameterError(f"motors: {name!r} is not in the motor table")
        return [by_name[n] for n in self.motors]


# ---------------------------------------------------------------- the design
_P0 = None


def prototype_params():
    """The prototype's `CmdParameters`, made once and shared (never modify it)."""
    global _P0
    if _P0 is None:
        _P0 = CmdParameters.prototype()
    return _P0


def design_params(signs, a, l, r_w, motor: Motor, current_limit=5.0, base=None) -> CmdParameters:
    """`CmdParameters` of a design (scaling rules: module docstring)."""
    P0 = base if base is not None else prototype_params()
    n = len(signs)
    k = r_w / P0.r_w
    m_motor0 = load_motors()[0].mass
    motor_params = MotorParameters(
        torque_constant=motor.K_t, terminal_resistance=motor.R,
        stall_torque=motor.stall_torque,
        nominal_torque=min(P0.motor.nominal_torque, motor.stall_torque),
        controller_current_limit=current_limit)
    return P0.replace(
        alpha=[float(s * ai) for s, ai in zip(signs, a)], l=[float(x) for x in l],
        r_w=float(r_w), r_r=P0.r_r * k, m_w=P0.m_w * k ** 2, I_wx=P0.I_wx * k ** 4,
        I_wyz=P0.I_wyz * k ** 4, m_p=P0.m_p + n * motor.mass - 4 * m_motor0,
        motor=motor_params)


def total_mass(params: CmdParameters) -> float:
    """``m_p + n_w m_w`` (kg)."""
    return params.m_p + params.n_w * params.m_w


def objectives(params: CmdParameters, cruise_velocity, torque_limit: float) -> dict:
    """The three objectives of a design (module docstring)."""
    T = _sets.torque_map(params)
    return {
        "accel_volume": _sets.maximal_set_volume(T, torque_limit),
        "cruise_power": float(_power.power(params, np.atleast_2d(cruise_velocity))[0]),
        "yaw_authority": float(torque_limit * np.abs(T[2]).sum()),
    }


def prototype_objectives(spec: DesignSpec) -> dict:
    """The objectives of the prototype's layout with its motor, under the spec's
    current limit (the reference the cost is normalised by)."""
    P = prototype_params()
    motor = load_motors()[0]
    return objectives(P, spec.cruise_velocity, motor.torque_limit(spec.current_limit))


def weighted_cost(values: dict, reference: dict, weights: dict) -> float:
    """``sum_k w_k s_k log(f_k / f_k_ref)``."""
    return float(sum(w * _SENSE[k] * math.log(max(values[k], 1e-300) / reference[k])
                     for k, w in weights.items() if w > 0))


def _with_fd_gradient(f, h=1e-6):
    """A cost callable for `MathematicalProgram.AddCost`: plain floats pass
    through; for AutoDiffXd input the gradient is taken by central differences."""
    from pydrake.autodiffutils import AutoDiffXd

    def cost(z):
        """The cost at ``z`` (floats or AutoDiffXd)."""
        if z.dtype != object:
            return f(np.asarray(z, dtype=float))
        zv = np.array([zi.value() for zi in z])
        dz = np.array([zi.derivatives() for zi in z])
        val = f(zv)
        g = np.zeros(len(zv))
        for i in range(len(zv)):
            e = np.zeros(len(zv))
            e[i] = h
            g[i] = (f(zv + e) - f(zv - e)) / (2 * h)
        return AutoDiffXd(val, g @ dz if dz.size else np.zeros(0))
    return cost


@dataclass
class DesignResult:
    """One optimised design."""

    motor: str
    signs: list[int]
    a: list[float]
    l: list[float]
    r_w: float
    values: dict
    cost: float
    success: bool
    params: CmdParameters = None
    margin: dict | None = None   # `margin_runs.run_margin` of the design

    def row(self) -> dict:
        """A flat record (JSON / CSV)."""
        return {"motor": self.motor, "cost": self.cost, "success": self.success,
                **self.values,
                **{f"alpha_{i + 1}_deg": math.degrees(s * a)
                   for i, (s, a) in enumerate(zip(self.signs, self.a))},
                **{f"l_{i + 1}": x for i, x in enumerate(self.l)}, "r_w": self.r_w,
                "total_mass": total_mass(self.params),
                **({} if self.margin is None else {
                    "torque_margin": json_margin(self.margin["torque_margin"]),
                    "peak_tau_Nm": self.margin["peak_tau_Nm"],
                    "tau_max_Nm": self.margin["tau_max_Nm"],
                    "margin_failed": self.margin["failed"],
                    "margin_feasible": self.margin["feasible"],
                    "margin_cost": json_margin(self.margin["cost"])})}


def optimize_motor(spec: DesignSpec, motor: Motor, weights: dict, reference: dict,
                   rng=None) -> DesignResult | None:
    """Best design for one motor (None when the mass bound leaves no wheel)."""
    from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver
    signs = list(spec.signs)
    n = len(signs)
    b = spec.bounds
    tau_max = motor.torque_limit(spec.current_limit)
    P0 = prototype_params()
    # mass: m_p(motor) + n m_w0 (r_w / r_w0)^2 <= total_mass
    m_p = P0.m_p + n * motor.mass - 4 * load_motors()[0].mass
    room = b.total_mass - m_p
    if room <= 0:
        return None
    r_hi = min(b.r_w[1], P0.r_w * math.sqrt(room / (n * P0.m_w)))
    if r_hi < b.r_w[0]:
        return None
    a_lo, a_hi = np.radians(b.roller_angle_deg)

    def unpack(z):
        """(a, l, r_w) from the decision vector."""
        return z[:n], z[n:2 * n], z[2 * n]

    def f(z):
        """The weighted cost of the decision vector."""
        a, l, r = unpack(z)
        try:
            P = design_params(signs, a, l, r, motor, spec.current_limit)
        except ParameterError:
            return 1e3
        return weighted_cost(objectives(P, spec.cruise_velocity, tau_max), reference, weights)

    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(2 * n + 1, "z")
    lo = np.concatenate([np.full(n, a_lo), np.full(n, -b.max_wheel_span), [b.r_w[0]]])
    hi = np.concatenate([np.full(n, a_hi), np.full(n, b.max_wheel_span), [r_hi]])
    prog.AddBoundingBoxConstraint(lo, hi, z)
    for i in range(n - 1):
        prog.AddLinearConstraint(z[n + i + 1] - z[n + i] >= b.min_wheel_gap)
    prog.AddLinearConstraint(z[2 * n - 1] - z[n] <= b.max_wheel_span)
    prog.AddLinearConstraint(z[2 * n - 1] + z[n] == 0.0)  # centred on the CoM
    prog.AddCost(_with_fd_gradient(f), vars=z)
    limits = spec.limits.active()
    for name, ratio in limits.items():
        def g(zz, name=name):
            """log(objective / prototype's) of the decision vector."""
            a, l, r = unpack(zz)
            try:
                P = design_params(signs, a, l, r, motor, spec.current_limit)
            except ParameterError:
                return -1e3 * _SENSE[name]
            value = objectives(P, spec.cruise_velocity, tau_max)[name]
            return math.log(max(value, 1e-300) / reference[name])
        bound = math.log(ratio)
        lb, ub = (bound, np.inf) if _SENSE[name] < 0 else (-np.inf, bound)
        scalar = _with_fd_gradient(g)
        prog.AddConstraint(lambda zz, scalar=scalar: np.array([scalar(zz)]),
                           np.array([lb]), np.array([ub]), z, description=f"limit_{name}")
    solver = SnoptSolver() if spec.solver == "snopt" else IpoptSolver()
    rng = rng if rng is not None else np.random.default_rng(spec.seed)

    def _within_limits(zz, tol=1e-6):
        a, l, r = unpack(zz)
        try:
            v = objectives(design_params(signs, a, l, r, motor, spec.current_limit),
                           spec.cruise_velocity, tau_max)
        except ParameterError:
            return False
        return all(_SENSE[k] * math.log(v[k] / reference[k]) <= _SENSE[k] * math.log(q) + tol
                   for k, q in limits.items())
    best = None
    for k in range(spec.starts):
        if k == 0:  # the prototype's layout (clipped into the bounds)
            l0 = np.linspace(-b.max_wheel_span / 2, b.max_wheel_span / 2, n)
            z0 = np.concatenate([np.clip(np.full(n, math.pi / 4), a_lo, a_hi), l0,
                                 [min(max(P0.r_w, b.r_w[0]), r_hi)]])
        else:
            span = rng.uniform((n - 1) * b.min_wheel_gap, b.max_wheel_span)
            gaps = rng.dirichlet(np.ones(n - 1)) * (span - (n - 1) * b.min_wheel_gap) \
                + b.min_wheel_gap
            l0 = np.concatenate([[0.0], np.cumsum(gaps)])
            l0 -= 0.5 * (l0[0] + l0[-1])
            z0 = np.concatenate([rng.uniform(a_lo, a_hi, n), l0, [rng.uniform(b.r_w[0], r_hi)]])
        res = solver.Solve(prog, z0)
        zs = res.GetSolution(z)
        ok = res.is_success() or (not limits and _feasible(zs, lo, hi, n, b))
        if not ok:
            continue
        zs = np.clip(zs, lo, hi)
        if not _within_limits(zs):
            continue
        cost = f(zs)
        if best is None or cost < best[0]:
            best = (cost, zs, res.is_success())
    if best is None:
        return None
    cost, zs, success = best
    a, l, r = unpack(zs)
    P = design_params(signs, a, l, r, motor, spec.current_limit)
    return DesignResult(motor.name, signs, [float(x) for x in a], [float(x) for x in l], float(r),
                        objectives(P, spec.cruise_velocity, tau_max), cost, bool(success), P)


def _feasible(z, lo, hi, n, b, tol=1e-6):
    l = z[n:2 * n]
    return (np.all(z >= lo - tol) and np.all(z <= hi + tol)
            and np.all(np.diff(l) >= b.min_wheel_gap - tol)
            and l[-1] - l[0] <= b.max_wheel_span + tol)


def optimize(spec: DesignSpec, weights: dict | None = None, progress=None,
             status: dict | None = None) -> list[DesignResult]:
    """Optimise for every motor of the spec; results sorted by cost (best first).

    ``progress(motor_name)`` is called after each motor (e.g. a tqdm update).
    With a ``status`` dict, the loop stops before the next motor once
    ``status["interrupted"]`` is set (the command's SIGINT handler sets it), and
    a KeyboardInterrupt sets it and stops (without ``status`` it propagates).
    """
    weights = weights if weights is not None else {
        k: getattr(spec.weights, k) for k in OBJECTIVES}
    reference = prototype_objectives(spec)
    rng = np.random.default_rng(spec.seed)
    out = []
    for motor in spec.motor_list():
        if status is not None and status.get("interrupted"):
            break
        try:
            r = optimize_motor(spec, motor, weights, reference, rng)
        except KeyboardInterrupt:
            if status is None:
                raise
            status["interrupted"] = True
            break
        if r is not None:
            out.append(r)
        if progress is not None:
            progress(motor.name)
    return sorted(out, key=lambda r: r.cost)


def pareto_front(spec: DesignSpec, progress=None, status: dict | None = None,
                 margin=None) -> list[dict]:
    """Designs of a sweep of the two Pareto objectives' weights, each marked
    ``dominated`` or not among all the sweep's designs (`mark_dominated`).
    ``status``: as in `optimize` (Ctrl-C keeps the points that finished).
    ``margin``: a function of a `DesignResult` called on each point's design
    (e.g. `cmd_drake.design.margin_runs.margin_evaluator`: its closed-loop
    torque margin, reported, not used by the sweep)."""
    o1, o2 = spec.pareto.objectives
    rows = []
    for w in np.linspace(0.0, 1.0, spec.pareto.points):
        if status is not None and status.get("interrupted"):
            break
        weights = {o1: float(w), o2: float(1.0 - w)}
        results = optimize(spec, weights, status=status)
        if status is not None and status.get("interrupted"):
            break
        if results:
            if margin is not None:
                margin(results[0])
            row = results[0].row()
            row.update(weight_1=float(w), weight_2=float(1.0 - w))
            rows.append(row)
        if progress is not None:
            progress(w)
    return mark_dominated(rows, (o1, o2))


def mark_dominated(rows: list[dict], objectives) -> list[dict]:
    """Set ``row["dominated"]``: another row is at least as good in both
    objectives and differs (volume and yaw: larger is better; power: smaller)."""
    o1, o2 = objectives
    for r in rows:
        better = [_SENSE[o1] * q[o1] <= _SENSE[o1] * r[o1] and _SENSE[o2] * q[o2] <= _SENSE[o2] * r[o2]
                  and (q[o1] != r[o1] or q[o2] != r[o2]) for q in rows]
        r["dominated"] = bool(any(better))
    return rows
