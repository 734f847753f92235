"""A planned reference for trajectory tracking (thesis 7.1-7.3, 7.2).

`ReferenceTrajectory` holds a (nominally) dynamically feasible reference

* the state ``x_r(t) = [x, y, phi, theta_p, vx, vy, dphi, dtheta_p]`` (8,
  body-frame velocities as everywhere in cmd_drake),
* its acceleration ``dv_r(t) = (dvx, dvy, ddphi, ddtheta_p)`` (4), and
* the feed-forward wheel torques ``tau_ff(t)`` (n_w),

as Drake `PiecewisePolynomial` s (first-order holds through samples on a
uniform grid, 1 kHz by default: the rate of the author's ``.trj`` files; at
the grid points the values are exact).  It comes from

* flat outputs (`ReferenceTrajectory.from_flat`): a 3-row piecewise
  polynomial ``S = (S1, S2, S3)`` (C^4, C^4, C^3) mapped to states and
  torques by `FlatModel.state_from_flat` (7.1.2-6) at every grid point, or
  from waypoints (`plan_flat_outputs`, `ReferenceTrajectory.from_waypoints`)
  through the optimally smooth polynomials of 7.3 (closed form 7.3.12-15);
* a ``.trj`` file (`load_trj`): the author's planned trajectories, CSV
  without header, 1 kHz from t = 0, columns ``x, y, phi, theta_p, vx, vy,
  dphi, dtheta_p, tau_1 .. tau_n`` (``../shared/data/README.md``).  The file
  holds no accelerations: ``dv_r`` is the second-order finite difference of
  the velocities (``numpy.gradient``).  `ReferenceTrajectory.to_trj` writes
  the same format.

Waypoints are poses ``(x, y, phi)`` of the *flat outputs* at given times, as
in the thesis' planner: at a waypoint at rest (``theta_p = 0``) the flat
outputs are the pose; elsewhere the body's ``(x, y)`` differs from ``(S1,
S2)`` by ``lam theta_p`` (7.1.2), a few mm for the prototype.

Pure math: nothing here builds Drake systems (`cmd_drake.diagram.
TrajectoryReference` does).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.model.geometry import footprint_polygon, footprint_polygons
from cmd_drake.params import CmdParameters
from cmd_drake.validation import finite_number

__all__ = ["Waypoint", "ReferenceTrajectory", "plan_flat_outputs", "plan_waypoints", "load_trj",
           "TRJ_RATE_HZ", "polygon_distance",
           "polygon_distances", "clearance"]

#: Sample rate of the author's .trj files (Hz).
TRJ_RATE_HZ = 1000.0


@dataclass
class Waypoint:
    """A flat-output waypoint ``(x, y, phi)`` at time ``t``.

    ``at_rest`` (a thesis *boundary* waypoint) fixes every derivative up to the
    continuity order to zero; otherwise only the position is fixed.
    ``yaw_at_rest`` fixes only the yaw's derivatives to zero (``phi`` held at
    the waypoint while ``x, y`` pass through it): the flat outputs are
    decoupled, so ``S3`` may have its own waypoint kinds.
    """

    t: float
    x: float
    y: float
    phi: float
    at_rest: bool = False
    yaw_at_rest: bool = False

    @property
    def pose(self):
        return np.array([self.x, self.y, self.phi], dtype=float)


def _check_waypoints(waypoints) -> list:
    wps = list(waypoints)
    if len(wps) < 2:
        raise ScenarioError(f"waypoints: need at least 2, got {len(wps)}")
    for i, w in enumerate(wps):
        if not isinstance(w, Waypoint):
            raise ScenarioError(f"waypoints[{i}]: must be a Waypoint, got {type(w).__name__}")
        for name in ("t", "x", "y", "phi"):
            finite_number(f"waypoints[{i}].{name}", getattr(w, name))
        if i and not w.t > wps[i - 1].t:
            raise ScenarioError(f"waypoints[{i}].t: must be greater than waypoints[{i - 1}].t "
                                f"({wps[i - 1].t:g}), got {w.t:g}")
    return wps


def plan_flat_outputs(waypoints: Sequence[Waypoint], derivative_to_optimize: int = 4,
                      durations=None):
    """Optimally smooth flat outputs through waypoints (7.3, closed form 7.3.12-15).

    Parameters
    ----------
    waypoints : sequence of Waypoint
        At least two, strictly increasing times.
    derivative_to_optimize : int
        k of (7.3.2) (default 4, snap: nonic segments, C^4 junctions).
    durations : (M,) array, optional
        Segment durations (default: from the waypoint times).

    Returns
    -------
    (PiecewisePolynomial, PolynomialSolution)
        The 3-row trajectory ``(S1, S2, S3)`` and the solution (cost, segments).
    """
    from cmd_drake.planning.polynomials import PolynomialOptimization, PolynomialSolution, Segment, Vertex
    wps = _check_waypoints(waypoints)
    if not any(w.yaw_at_rest and not w.at_rest for w in wps):
        verts = [Vertex.start_or_end(w.t, w.pose) if w.at_rest else
                 Vertex.waypoint(w.t, w.pose) for w in wps]
        sol = PolynomialOptimization(verts, derivative_to_optimize).solve_closed_form(durations)
        return sol.trajectory(), sol
    # (S1, S2) and S3 as two problems on the same segment times.
    v12 = [Vertex.start_or_end(w.t, w.pose[:2]) if w.at_rest else
           Vertex.waypoint(w.t, w.pose[:2]) for w in wps]
    v3 = [Vertex.start_or_end(w.t, w.pose[2:]) if (w.at_rest or w.yaw_at_rest) else
          Vertex.waypoint(w.t, w.pose[2:]) for w in wps]
    s12 = PolynomialOptimization(v12, derivative_to_optimize).solve_closed_form(durations)
    s3 = PolynomialOptimization(v3, derivative_to_optimize).solve_closed_form(durations)
    segs = [Segment(a.duration, np.vstack([a.coefficients, b.coefficients]))
            for a, b in zip(s12.segments, s3.segments)]
    sol = PolynomialSolution(segs, s12.breaks, np.concatenate([s12.cost, s3.cost]),
                             "closed_form")
    return sol.trajectory(), sol


def plan_waypoints(waypoints: Sequence[Waypoint], derivative_to_optimize: int = 4,
                   timing: str = "fixed", limits=None, smooth: str = "closed_form"):
    """Flat outputs through waypoints, with the segment timing of choice.

    Parameters
    ----------
    waypoints : sequence of Waypoint
    derivative_to_optimize : int
        k of (7.3.2).
    timing : {"fixed", "optimize", "min_time"}
        ``fixed``: the waypoint times (`plan_flat_outputs`).  ``optimize``:
        segment durations by gradient descent on (7.3.16) at the same total
        duration (`optimize_segment_times`, on the problem without yaw holds),
        then `plan_flat_outputs` on them.  ``min_time``: the thesis' two-stage
        scheme (7.4.22-30, `cmd_drake.planning.min_time.solve_min_time`:
        trapezoidal minimum-time durations under ``limits``, then the
        full-degree optimally smooth polynomials); the waypoint times are then
        its results, and the first and last waypoints must be at rest.
    limits : (v_max, a_max, dphi_max, ddphi_max), for ``min_time``
    smooth : {"closed_form", "recursive", "sos"}
        Stage 2 of ``min_time``: the unconstrained optimally smooth polynomial
        (Fig 7.14's red curves) or with ``|dS_i/dt| <= v_i`` enforced by the
        recursive QP / SOS (7.4).

    Returns
    -------
    (S, info)
        ``S`` a 3-row `PiecewisePolynomial` (or, for ``min_time``, a tuple of
        three 1-row ones with their own subsegment breaks); ``info`` a dict
        with ``timing``, ``durations``, ``cost`` (J of the returned plan; ``None``
        for min_time) and the ``waypoints`` at their final times; for
        ``optimize`` also ``initial_cost`` and ``timing_cost``, J of the timing
        problem (no yaw holds) at the initial and the optimised durations.
    """
    wps = _check_waypoints(waypoints)
    times = np.array([w.t for w in wps])
    if timing == "fixed":
        S, sol = plan_flat_outputs(wps, derivative_to_optimize)
        return S, dict(timing=timing, durations=np.diff(times), cost=sol.total_cost,
                       waypoints=wps)
    if timing == "optimize":
        from cmd_drake.planning.polynomials import PolynomialOptimization, Vertex
        from cmd_drake.planning.timing import optimize_segment_times
        verts = [Vertex.start_or_end(w.t, w.pose) if w.at_rest else Vertex.waypoint(w.t, w.pose)
                 for w in wps]
        res = optimize_segment_times(PolynomialOptimization(verts, derivative_to_optimize),
                                     total_time=float(times[-1] - times[0]))
        T = res.durations
        new_t = times[0] + np.concatenate([[0.0], np.cumsum(T)])
        wps = [Waypoint(float(t), w.x, w.y, w.phi, w.at_rest, w.yaw_at_rest)
               for t, w in zip(new_t, wps)]
        S, sol = plan_flat_outputs(wps, derivative_to_optimize)
        return S, dict(timing=timing, durations=T, cost=sol.total_cost,
                       initial_cost=res.initial_cost, timing_cost=res.cost, waypoints=wps)
    if timing == "min_time":
        try:
            from cmd_drake.planning.min_time import solve_min_time
        except ImportError:
            raise ScenarioError("timing: min_time needs cmd_drake.planning.min_time, which is "
                                "not available") from None
        if limits is None:
            raise ScenarioError("timing: min_time needs limits (v_max, a_max, dphi_max, "
                                "ddphi_max)")
        if not (wps[0].at_rest and wps[-1].at_rest) or any(w.at_rest or w.yaw_at_rest
                                                            for w in wps[1:-1]):
            raise ScenarioError("waypoints: timing min_time plans rest-to-rest through "
                                "position-only interior waypoints (kinds rest, position..., "
                                "rest)")
        if derivative_to_optimize != 4:
            raise ScenarioError("derivative_to_optimize: timing min_time uses k = 4")
        plan = solve_min_time([w.pose for w in wps], tuple(float(v) for v in limits),
                              smooth=smooth, start_time=float(times[0]))
        T = np.asarray(plan.durations, dtype=float)
        new_t = times[0] + np.concatenate([[0.0], np.cumsum(T)])
        wps = [Waypoint(float(t), w.x, w.y, w.phi, w.at_rest, w.yaw_at_rest)
               for t, w in zip(new_t, wps)]
        return tuple(plan.trajectories), dict(timing=timing, durations=T, cost=None,
                                              waypoints=wps, plan=plan)
    raise ScenarioError(f"timing: must be fixed, optimize or min_time, got {timing!r}")


def _polynomial_data(pp):
    """A Drake `PiecewisePolynomial` as plain data: its breaks and, per
    segment, the coefficients of every entry (`_polynomial_from_data`)."""
    segments = []
    for i in range(pp.get_number_of_segments()):
        m = pp.getPolynomialMatrix(i)
        segments.append([[np.asarray(m[r, c].GetCoefficients(), dtype=float)
                          for c in range(m.shape[1])] for r in range(m.shape[0])])
    return np.asarray(pp.get_segment_times(), dtype=float), segments


def _polynomial_from_data(data):
    """The `PiecewisePolynomial` of `_polynomial_data` (the same coefficients)."""
    from pydrake.polynomial import Polynomial
    from pydrake.trajectories import PiecewisePolynomial
    breaks, segments = data
    return PiecewisePolynomial(
        [np.array([[Polynomial(c) for c in row] for row in seg], dtype=object)
         for seg in segments], list(breaks))


def _grid(t0, t1, rate_hz):
    n = max(int(round((t1 - t0) * rate_hz)), 1)
    return t0 + np.arange(n + 1) / rate_hz if abs(t0 + n / rate_hz - t1) < 1e-9 \
        else np.append(t0 + np.arange(n) / rate_hz, t1)


class ReferenceTrajectory:
    """A reference state, acceleration and feed-forward torque trajectory.

    Parameters
    ----------
    times : (N,) array
        Strictly increasing sample times (s), N >= 2.
    states : (N, 8) array
        ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]`` (body-frame velocities).
    dv : (N, 4) array
        ``(dvx, dvy, ddphi, ddtheta_p)``.
    tau : (N, n_w) array
        Feed-forward wheel torques (N m).
    name : str
        A label (file stem or scenario name).
    flat : PiecewisePolynomial, optional
        The flat outputs the reference was mapped from.
    waypoints : list of Waypoint, optional
        The waypoints it was planned through (for drawing).

    Attributes
    ----------
    state_trajectory, dv_trajectory, tau_trajectory : PiecewisePolynomial
        First-order holds through the samples (8, 4 and n_w rows).  Note that
        `PiecewisePolynomial.value` clamps outside ``[start_time, end_time]``:
        the reference holds its first and last sample there.
    """

    def __init__(self, times, states, dv, tau, name: str = "", flat=None, waypoints=None,
                 source: str = ""):
        t = np.asarray(times, dtype=float).reshape(-1)
        where = source or name or "trajectory"
        if t.size < 2:
            raise ScenarioError(f"{where}: needs at least 2 samples, got {t.size}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ScenarioError(f"{where}: sample times must be finite and strictly increasing")
        arrays = {}
        for key, value, cols in (("states", states, 8), ("dv", dv, 4), ("tau", tau, None)):
            a = np.asarray(value, dtype=float)
            if a.ndim != 2 or a.shape[0] != t.size or (cols is not None and a.shape[1] != cols):
                raise ScenarioError(f"{where}: {key} must be ({t.size}, {cols or 'n_w'}), "
                                    f"got shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ScenarioError(f"{where}: {key} contains NaN or inf")
            arrays[key] = a
        self.times = t
        self.states, self.dv, self.tau = arrays["states"], arrays["dv"], arrays["tau"]
        self.n_w = self.tau.shape[1]
        self.name = name
        self.flat = flat
        self.waypoints = list(waypoints) if waypoints is not None else None
        self.source = source

    # Pickling (a plan kept on disk, `cmd_drake.disk_cache`; a campaign's
    # workers): Drake's PiecewisePolynomial does not pickle, so the flat
    # outputs travel as their breaks and coefficients and are rebuilt exactly
    # (the same doubles); the first-order holds are built again on first use.
    def __getstate__(self):
        state = {k: v for k, v in self.__dict__.items()
                 if k not in ("state_trajectory", "dv_trajectory", "tau_trajectory")}
        if self.flat is not None:
            flat = self.flat
            parts = list(flat) if isinstance(flat, (list, tuple)) else [flat]
            kind = type(flat).__name__ if isinstance(flat, (list, tuple)) else ""
            state["flat"] = (kind, [_polynomial_data(p) for p in parts])
        return state

    def __setstate__(self, state):
        if state.get("flat") is not None:
            kind, parts = state["flat"]
            parts = [_polynomial_from_data(p) for p in parts]
            flat = {"tuple": tuple, "list": list}[kind](parts) if kind else parts[0]
            state = dict(state, flat=flat)
        self.__dict__.update(state)

    # The first-order holds are built on first use (a plan that is slowed
    # again, or settled into a copy, never needs its own).
    @functools.cached_property
    def state_trajectory(self):
        """First-order hold through the states (8 rows) at ``times``."""
        from pydrake.trajectories import PiecewisePolynomial
        return PiecewisePolynomial.FirstOrderHold(self.times, self.states.T)

    @functools.cached_property
    def dv_trajectory(self):
        """First-order hold through the accelerations ``dv`` (4 rows) at ``times``."""
        from pydrake.trajectories import PiecewisePolynomial
        return PiecewisePolynomial.FirstOrderHold(self.times, self.dv.T)

    @functools.cached_property
    def tau_trajectory(self):
        """First-order hold through the feed-forward torques (n_w rows) at ``times``."""
        from pydrake.trajectories import PiecewisePolynomial
        return PiecewisePolynomial.FirstOrderHold(self.times, self.tau.T)

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_flat(cls, S, params: CmdParameters | None = None, rate_hz: float = TRJ_RATE_HZ,
                  flat_model=None, name: str = "", waypoints=None, settle_s: float = 0.0):
        """Map flat outputs to a reference by the flat model (7.1.2-6).

        Parameters
        ----------
        S : PiecewisePolynomial (3 rows), or a sequence of three 1-row ones
            ``(S1, S2, S3)``, at least C^4 in S1, S2 and C^3 in S3.
        params : CmdParameters, optional
            The robot (default: the prototype); ignored if ``flat_model`` is given.
        rate_hz : float
            Sample rate of the stored reference (Hz).
        flat_model : FlatModel, optional
        settle_s : float
            Extra time at the final (rest) sample appended after the end.

        Raises
        ------
        DomainError
            A yaw rate near the flat model's singularity (`FlatModel`).
        """
        from cmd_drake.planning.flatness import FlatModel
        finite_number("rate_hz", rate_hz, positive=True)
        fm = flat_model if flat_model is not None else FlatModel(params)
        parts = list(S) if isinstance(S, (list, tuple)) else [S]
        t = _grid(max(p.start_time() for p in parts), min(p.end_time() for p in parts), rate_hz)
        p, v, dv, tau = fm.state_from_trajectory(S, t)
        x = np.hstack([p, v])
        ref = cls(t, x, dv, tau, name=name, flat=S, waypoints=waypoints, source=name)
        ref._flat_model = fm
        return ref.with_settle(settle_s, rate_hz)

    @classmethod
    def from_waypoints(cls, waypoints: Sequence[Waypoint], params: CmdParameters | None = None,
                       rate_hz: float = TRJ_RATE_HZ, derivative_to_optimize: int = 4,
                       name: str = "", settle_s: float = 0.0):
        """Plan optimally smooth flat outputs through ``waypoints`` (7.3, closed
        form) and map them by the flat model (`from_flat`)."""
        S, _ = plan_flat_outputs(waypoints, derivative_to_optimize)
        return cls.from_flat(S, params, rate_hz=rate_hz, name=name, waypoints=waypoints,
                             settle_s=settle_s)

    def with_settle(self, settle_s: float, rate_hz: float = TRJ_RATE_HZ):
        """A copy with ``settle_s`` seconds of the last sample appended (at rest
        for a rest-to-rest plan)."""
        finite_number("settle_s", settle_s, nonnegative=True)
        if settle_s == 0:
            return self
        extra = _grid(self.end_time, self.end_time + settle_s, rate_hz)[1:]
        rep = [np.vstack([a, np.repeat(a[-1:], extra.size, 0)])
               for a in (self.states, self.dv, self.tau)]
        out = ReferenceTrajectory(np.append(self.times, extra), *rep, name=self.name,
                                  flat=self.flat, waypoints=self.waypoints, source=self.source)
        out.__dict__.update({k: v for k, v in self.__dict__.items()
                             if k in ("_flat_model", "planning")})
        return out

    # ------------------------------------------------------------ queries
    @property
    def start_time(self) -> float:
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        return self.end_time - self.start_time

    @property
    def initial_state(self) -> np.ndarray:
        return self.states[0].copy()

    @property
    def final_state(self) -> np.ndarray:
        return self.states[-1].copy()

    def sample(self, times):
        """``(x_r, dv_r, tau_ff)`` at ``times`` (clamped to the time range):
        arrays (N, 8), (N, 4), (N, n_w)."""
        t = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), self.times[0], self.times[-1])
        out = []
        for table in (self.states, self.dv, self.tau):
            out.append(np.column_stack([np.interp(t, self.times, table[:, j])
                                        for j in range(table.shape[1])]))
        return tuple(out)

    def position(self, t):
        """Reference ``(x, y)`` at the times ``t`` (array), shape (len(t), 2)."""
        return self.sample(t)[0][:, :2]

    def path_xy(self, max_points: int = 2000) -> np.ndarray:
        """The planned ``(x, y)`` path, at most ``max_points`` samples."""
        step = max(1, int(math.ceil(len(self.times) / max_points)))
        idx = np.unique(np.append(np.arange(0, len(self.times), step), len(self.times) - 1))
        return self.states[idx, :2].copy()

    def unactuated_residual(self, params: CmdParameters | None = None) -> np.ndarray:
        """The full model's unactuated residual ``h_4 - r_w h_2`` (N m) at every
        sample: zero for an exactly feasible ``(x_r, dv_r)`` (7.1.5)."""
        from cmd_drake.planning.flatness import FlatModel
        fm = getattr(self, "_flat_model", None) if params is None else None
        fm = fm or FlatModel(params)
        return fm.unactuated_residual(self.states[:, :4], self.states[:, 4:], self.dv)

    def kinematic_mismatch(self) -> float:
        """Largest distance (m) between the stored ``(x, y)`` and the integral
        (trapezoidal) of the body velocities rotated by ``phi``."""
        x = self.states
        c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
        vw = np.column_stack([c * x[:, 4] - s * x[:, 5], s * x[:, 4] + c * x[:, 5]])
        dt = np.diff(self.times)[:, None]
        integ = x[0, :2] + np.vstack([np.zeros(2), np.cumsum(0.5 * (vw[1:] + vw[:-1]) * dt, 0)])
        return float(np.max(np.linalg.norm(integ - x[:, :2], axis=1)))

    # ------------------------------------------------------------ .trj files
    def to_trj(self, filename, rate_hz: float = TRJ_RATE_HZ) -> Path:
        """Write the ``.trj`` format (CSV, no header, ``rate_hz`` from t = 0,
        columns ``x, y, phi, theta_p, vx, vy, dphi, dtheta_p, tau_1..n``).

        The reference is resampled (linear interpolation) on ``start + k/rate``;
        times are re-based to start at 0.
        """
        t = _grid(self.start_time, self.end_time, rate_hz)
        x, _, tau = self.sample(t)
        path = Path(filename)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(path, np.hstack([x, tau]), delimiter=",", fmt="%.10g")
        return path

    def __repr__(self):
        return (f"ReferenceTrajectory({self.name!r}, {self.start_time:g}..{self.end_time:g} s, "
                f"{len(self.times)} samples, n_w={self.n_w})")


def load_trj(filename, n_w: int | None = None, rate_hz: float = TRJ_RATE_HZ,
             name: str | None = None) -> ReferenceTrajectory:
    """Read a ``.trj`` file (module docstring) as a `ReferenceTrajectory`.

    Parameters
    ----------
    filename : path
    n_w : int, optional
        Expected number of wheels (columns ``8 + n_w``); default: from the file.
    rate_hz : float
        Sample rate (1 kHz for the author's files).

    Raises
    ------
    ScenarioError
        One line naming the file (and the line) for a missing file, a row
        with the wrong number of columns, a non-number, NaN/inf, or fewer than
        two rows.
    """
    from cmd_drake.fileio import read_text
    where = str(filename)
    text = read_text(filename, ".trj file", "CSV", ScenarioError)
    rows, ncol = [], None
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split(",")
        if ncol is None:
            ncol = len(fields)
            if ncol < 8 + 3:
                raise ScenarioError(
                    f"{where}: line {lineno}: {ncol} columns, a .trj needs 8 states and at least "
                    f"3 wheel torques (x,y,phi,theta_p,vx,vy,dphi,dtheta_p,tau_1..tau_n)")
            if n_w is not None and ncol != 8 + n_w:
                raise ScenarioError(f"{where}: line {lineno}: {ncol} columns, expected "
                                    f"{8 + n_w} for n_w = {n_w} wheels")
        elif len(fields) != ncol:
            raise ScenarioError(f"{where}: line {lineno}: {len(fields)} columns, expected {ncol}")
        try:
            row = [float(f) for f in fields]
        except ValueError:
            bad = next(f for f in fields if not _is_float(f))
            raise ScenarioError(f"{where}: line {lineno}: not a number: {bad.strip()!r}") from None
        if not all(math.isfinite(v) for v in row):
            raise ScenarioError(f"{where}: line {lineno}: contains NaN or inf")
        rows.append(row)
    if len(rows) < 2:
        raise ScenarioError(f"{where}: needs at least 2 rows of samples, got {len(rows)}")
    a = np.array(rows)
    t = np.arange(a.shape[0]) / rate_hz
    x, tau = a[:, :8], a[:, 8:]
    dv = np.gradient(x[:, 4:8], t, axis=0, edge_order=2)
    return ReferenceTrajectory(t, x, dv, tau, name=name or Path(filename).stem, source=where)


def _is_float(text) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


# ----------------------------------------------------------------------------
# Footprint and clearance (gap navigation, Fig 7.16)
# ----------------------------------------------------------------------------
def rectangle_polygon(center, size) -> np.ndarray:
    """Corners (4, 2) of an axis-aligned rectangle."""
    cx, cy = center
    sx, sy = 0.5 * size[0], 0.5 * size[1]
    return np.array([[cx - sx, cy - sy], [cx + sx, cy - sy], [cx + sx, cy + sy],
                     [cx - sx, cy + sy]], dtype=float)


def _point_segment_distance(p, a, b):
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def polygon_distance(P, Q) -> float:
    """Signed distance (m) between two convex polygons (corners in order).

    Positive: the Euclidean gap; negative: minus the smallest overlap along
    the polygons' edge normals (separating-axis theorem), i.e. they intersect.
    """
    P, Q = np.asarray(P, dtype=float), np.asarray(Q, dtype=float)
    overlap = math.inf
    for poly in (P, Q):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.column_stack([edges[:, 1], -edges[:, 0]])
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        pp, qq = P @ normals.T, Q @ normals.T
        ov = np.minimum(pp.max(0), qq.max(0)) - np.maximum(pp.min(0), qq.min(0))
        if np.any(ov <= 0):
            overlap = None
            break
        overlap = min(overlap, float(ov.min()))
    if overlap is not None:
        return -overlap
    best = math.inf
    for A, Bp in ((P, Q), (Q, P)):
        for p in A:
            for k in range(len(Bp)):
                best = min(best, _point_segment_distance(p, Bp[k], Bp[(k + 1) % len(Bp)]))
    return best


def _unit_normals(polys):
    """Outward-or-inward unit edge normals (..., 4, 2) of polygons (..., 4, 2)."""
    edges = np.roll(polys, -1, axis=-2) - polys
    normals = np.stack([edges[..., 1], -edges[..., 0]], axis=-1)
    return normals / np.linalg.norm(normals, axis=-1)[..., None]


def _overlaps(P, Q, normals):
    """Overlap of the projections of P (N, k, 2) and Q (N or 1, m, 2) on each of
    ``normals`` (N or 1, j, 2): (N, j)."""
    pp = np.einsum("nkd,njd->nkj", P, np.broadcast_to(normals, (P.shape[0],) + normals.shape[1:]))
    qq = np.einsum("nkd,njd->nkj", np.broadcast_to(Q, (P.shape[0],) + Q.shape[1:]),
                   np.broadcast_to(normals, (P.shape[0],) + normals.shape[1:]))
    return np.minimum(pp.max(1), qq.max(1)) - np.maximum(pp.min(1), qq.min(1))


def _point_segment_distances(points, a, b):
    """Distance from each point (N, k, 2) to each segment a-b (N or 1, m, 2): (N, k, m)."""
    p = points[:, :, None, :]
    a, b = a[:, None, :, :], b[:, None, :, :]
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
    r = p - (a + t[..., None] * ab)
    return np.sqrt(np.sum(r * r, axis=-1))


def polygon_distances(P, Q) -> np.ndarray:
    """`polygon_distance` of each convex polygon of ``P`` (N, k, 2) to the convex
    polygon ``Q`` (m, 2), at once: (N,)."""
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)[None]
    ov = np.concatenate([_overlaps(P, Q, _unit_normals(P)), _overlaps(P, Q, _unit_normals(Q))],
                        axis=1)
    apart = np.any(ov <= 0, axis=1)
    out = -ov.min(axis=1)
    if np.any(apart):
        Pa = P[apart]
        gap = np.minimum(
            _point_segment_distances(Pa, Q, np.roll(Q, -1, axis=1)).min(axis=(1, 2)),
            _point_segment_distances(np.broadcast_to(Q, (len(Pa),) + Q.shape[1:]), Pa,
                                     np.roll(Pa, -1, axis=1)).min(axis=(1, 2)))
        out[apart] = gap
    return out


def clearance(states, walls, size, lean: bool = True) -> np.ndarray:
    """Signed distance (m) from the robot's footprint to the nearest wall at
    every state (rows of ``states``); ``walls`` is a list of ``(center_xy,
    size_xy)`` axis-aligned rectangles.  ``inf`` without walls.  The
    footprints (`footprint_polygons`) and their distances to each wall
    (`polygon_distances`, `polygon_distance` for all states at once) are
    computed as arrays."""
    states = np.atleast_2d(np.asarray(states, dtype=float))
    out = np.full(states.shape[0], math.inf)
    if not walls or states.shape[0] == 0:
        return out
    F = footprint_polygons(states, size, lean)
    for c, s in walls:
        out = np.minimum(out, polygon_distances(F, rectangle_polygon(c, s)))
    return out
    rects = [rectangle_polygon(c, s) for c, s in walls]
    reach = 0.5 * math.hypot(size[0], size[1]) + size[2]
    for i, x in enumerate(states):
        F = None
        for (c, s), Rw in zip(walls, rects):
            # cheap bound first: centre distance minus the radii
            gap = max(abs(x[0] - c[0]) - 0.5 * s[0], abs(x[1] - c[1]) - 0.5 * s[1]) - reach
            if gap > out[i]:
                continue
            F = footprint_polygon(x, size, lean) if F is None else F
            out[i] = min(out[i], polygon_distance(F, Rw))
    return out
