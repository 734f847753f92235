"""``controller: {type: mpc}``: the dual-mode MPC of thesis ch. 6
(`cmd_drake.control.mpc`, `cmd_drake.control.mpc_preview`, `cmd_drake.systems.mpc`).

Two formulations, chosen by ``formulation`` (or a ``preset``):

``c_inf`` (the thesis' own, 6.1; presets ``thesis_simulation``, ``thesis_experimental``)
    The autonomous prediction model with reference preview over ``nr`` steps,
    the infinite-horizon perturbation ``c_inf``, the cost by the discrete
    Lyapunov equation, hard torques, softened theta_p / (vx, vy) polygon /
    dphi, the maximal admissible set by the LP algorithm, a named slack
    scheme (`cmd_drake.control.mpc_constraints.SLACK_SCHEMES`).
``pseudo_reference`` (the first increment, the default preset ``""``)
    Simon's pseudo-reference with an exact L1 offset penalty, the LQR's terminal
    set on the error; no preview (`diagrams/mpc_balance.yaml`).

Every tuning field defaults to None, meaning "the preset's value"; a field
given in the scenario overrides the preset (`MpcControllerConfig.resolved`).
Reading a tuning field gives the value in force (the scenario's, else the
preset's: a data descriptor per tuning field, `_PresetDefault`), so the
scenario layer (``torque_limit``, the period from ``rate_hz``) sees the values
the controller runs with; the scenario's own value (None when left out) is
`MpcControllerConfig.given`.
"""

import dataclasses
import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional

import numpy as np

from cmd_drake.config.registry import ControllerConfigBase, design_error, register_controller
from cmd_drake.control.mpc import (
    AGGRESSIVE_Q_DIAG,
    AGGRESSIVE_R,
    DEFAULT_LAMBDA_MARGIN,
    DEFAULT_NC,
    DEFAULT_OFFSET_WEIGHT,
    DEFAULT_OUTPUT_LIMITS,
    DEFAULT_RATE_HZ,
    DEFAULT_SLACK_WEIGHTS,
    DEFAULT_TERMINAL_SLACK_WEIGHTS,
    DEFAULT_TORQUE_LIMIT,
    MpcSettings,
    design_mpc,
)
from cmd_drake.control.mpc_constraints import SLACK_SCHEMES
from cmd_drake.control.mpc_preview import PreviewMpcSettings, design_preview_mpc
from cmd_drake.control.qp_solvers import check_loop_solver
from cmd_drake.control.terminal_set import AdmissibleSet, maximal_admissible_set
from cmd_drake.errors import DomainError, ParameterError, ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.mpc import MpcController
from cmd_drake.validation import check_rate, real_number

FORMULATIONS = ("pseudo_reference", "c_inf")

#: The named presets.  ``""``: the first increment (diagrams/mpc_balance.yaml).
#: ``thesis_simulation``: the author's simulation controller (thesis 6.2):
#: Ts = 0.035 s, n_c = n_r = 10, Q = diag(1, 1, 1, 0, 0, 0, 0, 0.01), R = 0.2 I,
#: |tau| <= 0.1 N m, theta_p <= 0.3 rad, vx, vy <= 1 m/s, dphi <= 4 rad/s, MAS
#: tolerance 1e-9 (redundant rows removed), slacks "individual to n_i for theta_p
#: and vy, then shared" with n_i = 3, W = 1e-12, slack weights (1e4, 1e-5, 1e-5,
#: 1e-5), shared (1e5, 1e5, 1e2, 1e2).  ``thesis_experimental``: the same with
#: |tau| <= 0.08 N m, n_r = 12, R = 0.5 I (the thesis' experimental figure of
#: eight also raised n_c to 12; set ``nc: 12`` for that).  Both add two things
#: that are ours, not the author's (docs/api/guide/control.md, "Output constraints"): ``hard_first``
#: (the slacks held at zero unless that QP is infeasible) and ``output_margins``
#: (0.01 rad, 0.01, 0.02 m/s, 0: the planned limits tightened by the measured
#: error of the linear prediction on the nonlinear plant; vy: its 3-step error,
#: `examples/mpc_model_error.py`); on an estimator the
#: limits are tightened further by its `ESTIMATE_MARGINS`.  ``hard_first: false``
#: with ``output_margins: [0, 0, 0, 0]`` (and ``estimate_margins: [0, 0, 0, 0]``
#: on the EKF) is the author's controller.
PRESETS = {
    "": dict(formulation="pseudo_reference", Q=list(AGGRESSIVE_Q_DIAG), R=AGGRESSIVE_R,
             rate_hz=DEFAULT_RATE_HZ, nc=DEFAULT_NC, torque_limit=DEFAULT_TORQUE_LIMIT,
             output_limits=list(DEFAULT_OUTPUT_LIMITS),
             slack_weights=list(DEFAULT_SLACK_WEIGHTS),
             terminal_slack_weights=list(DEFAULT_TERMINAL_SLACK_WEIGHTS),
             offset_weight=DEFAULT_OFFSET_WEIGHT, lambda_margin=DEFAULT_LAMBDA_MARGIN,
             mas_max_steps=200),
    "thesis_simulation": dict(
        formulation="c_inf", Q=[1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.01], R=0.2,
        rate_hz=1.0 / 0.035, nc=10, nr=10, torque_limit=0.1,
        output_limits=[0.3, 1.0, 1.0, 4.0], facets=8,
        slack_scheme="individual_to_ni_for_theta_p_and_vy_then_shared", ni=3, n_block=5,
        individual_slack_weights=[1e4, 1e-5, 1e-5, 1e-5],
        shared_slack_weights=[1e5, 1e5, 1e2, 1e2], cinf_weight=1e-12, mas_tolerance=1e-9,
        mas_max_steps=400, hard_first=True, output_margins=[0.01, 0.01, 0.02, 0.0]),
}
PRESETS["thesis_experimental"] = dict(PRESETS["thesis_simulation"], torque_limit=0.08,
                                      nr=12, R=0.5)

#: The estimator's share of the output margins (theta_p, vx, vy, dphi), added to
#: ``output_margins`` when the controller is closed on that estimator and the
#: scenario leaves ``estimate_margins`` out: the largest ``|x_hat - x|`` of each
#: output after the filter's first 0.2 s, measured over the six MPC scenarios
#: closed on the EKF (seeds 0-2, docs/api/guide/control.md: 3.1 mrad, 0.026,
#: 0.043 m/s, 0.067 rad/s; theta_p 4.2 mrad on the figure of eight since the
#: filter trusts the accelerometer less while the compensation is large),
#: rounded up (theta_p to 1 mrad, the rest to 0.01).
#: The true state (``none``) has no estimate error.
ESTIMATE_MARGINS = {"none": (0.0, 0.0, 0.0, 0.0), "ekf": (0.005, 0.03, 0.05, 0.07)}

_PSEUDO_ONLY = ("slack_weights", "terminal_slack_weights", "offset_weight", "lambda_margin")
_CINF_ONLY = ("nr", "facets", "slack_scheme", "ni", "n_block", "individual_slack_weights",
              "shared_slack_weights", "cinf_weight", "mas_tolerance", "hard_first",
              "output_margins", "estimate_margins")

_DESIGN_CACHE: dict = {}
#: The c_inf formulation's maximal admissible set (seconds to a minute of LPs)
#: is also kept on disk, as the arrays of its `AdmissibleSet` in a ``.npz``
#: file named by a hash of the numbers it was computed from (the closed-loop
#: matrix, the stage constraints and the recursion's options): the same inputs
#: give the same set, any change of them another file.  The folder is
#: `cmd_drake.disk_cache.cache_dir` (``$CMD_DRAKE_CACHE``, ``off`` disables it).
_SET_ARRAYS = ("G", "h", "kind", "index", "step")


def stored_admissible_set(Phi, F, f, kind=None, index=None, **options) -> AdmissibleSet:
    """`maximal_admissible_set` ``(Phi, F, f, kind, index, **options)``, read from
    the disk cache when these inputs were computed before (module notes)."""
    from cmd_drake.disk_cache import cache_dir
    folder = cache_dir()
    if folder is None:
        return maximal_admissible_set(Phi, F, f, kind, index, **options)
    h = hashlib.sha256(repr(sorted(options.items())).encode())
    for a in (Phi, F, f, kind, index):
        a = np.ascontiguousarray(np.zeros(0) if a is None else a)
        h.update(repr((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    path = folder / f"mas_{h.hexdigest()[:32]}.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            return AdmissibleSet(*(z[k] for k in _SET_ARRAYS), steps=int(z["steps"]),
                                 rows_before_pruning=int(z["rows_before_pruning"]))
    except (OSError, KeyError, ValueError):   # not there yet, or unreadable: compute
        pass
    mas = maximal_admissible_set(Phi, F, f, kind, index, **options)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f"{path.stem}.{os.getpid()}.tmp.npz"
        np.savez(tmp, **{k: getattr(mas, k) for k in _SET_ARRAYS}, steps=mas.steps,
                 rows_before_pruning=mas.rows_before_pruning)
        os.replace(tmp, path)
    except OSError:
        pass
    return mas


def cached_design(params: CmdParameters, settings):
    """`design_mpc` / `design_preview_mpc` by the settings' type, cached on
    (params, settings) in memory; the previewing design's maximal admissible
    set also on disk (`stored_admissible_set`)."""
    key = (params.to_yaml(), repr(settings))
    design = _DESIGN_CACHE.get(key)
    if design is not None:
        return design
    if isinstance(settings, PreviewMpcSettings):
        design = design_preview_mpc(params, settings, admissible_set=stored_admissible_set)
    else:
        design = design_mpc(params, settings)
    if len(_DESIGN_CACHE) >= 6:
        _DESIGN_CACHE.pop(next(iter(_DESIGN_CACHE)))
    _DESIGN_CACHE[key] = design
    return design


@register_controller("mpc")
@dataclass
class MpcControllerConfig(ControllerConfigBase):
    """``type: mpc``: the dual-mode MPC of thesis chapter 6 (module docstring).

    ``preset`` (``""``, ``thesis_simulation``, ``thesis_experimental``:
    `PRESETS`) gives every tuning field that the scenario leaves out (None).
    Shared fields: ``formulation`` (``c_inf`` or ``pseudo_reference``), ``Q``
    (8, diagonal), ``R`` (``R I``), ``rate_hz``, ``nc``, ``torque_limit`` (N m,
    hard), ``output_limits`` (theta_p, vx, vy, dphi; soft; ``.inf`` for none),
    ``mas_max_steps``.  ``c_inf`` only: ``nr`` (reference preview), ``facets``
    (of the (vx, vy) polygon), ``slack_scheme`` (one of
    `cmd_drake.control.mpc_constraints.SLACK_SCHEMES`), ``ni``, ``n_block``,
    ``individual_slack_weights`` / ``shared_slack_weights`` (4 each: theta_p,
    vx, vy, dphi), ``cinf_weight`` (W), ``mas_tolerance``.
    ``pseudo_reference`` only: ``slack_weights`` / ``terminal_slack_weights``
    (linear, quadratic), ``offset_weight``, ``lambda_margin``.  ``solver``: one
    of `cmd_drake.control.qp_solvers.LOOP_SOLVERS` (``clarabel``, the reference
    MathematicalProgram path; ``daqp``): the back ends that agree with it to
    1e-6; ``osqp``, ``proxsuite`` and ``osqp_direct`` are benchmark-only.
    ``dual_mode``: skip the QP when its answer is known.  ``c_inf`` also:
    ``hard_first`` and ``output_margins`` (ours, not the thesis': the slacks
    held at zero unless that is infeasible, and the planned output limits
    tightened by the measured model error;
    `cmd_drake.control.mpc_preview.PreviewMpcSettings`) and
    ``estimate_margins`` (4 numbers added to ``output_margins``: the measured
    error of the state estimate; left out (``[]``), `ESTIMATE_MARGINS` of the
    scenario's ``estimator``, recorded by `check_scenario`; the true state's
    are 0).  ``estimate_margins: [0, 0, 0, 0]`` with ``hard_first: false`` and
    ``output_margins: [0, 0, 0, 0]`` is the author's controller on any estimator.
    """

    type: str = "mpc"
    preset: str = ""
    formulation: Optional[str] = None
    Q: Optional[List[float]] = field(default=None, metadata={
        "unit": "1/m^2, 1/m^2, 1/rad^2, 1/rad^2, (s/m)^2, (s/m)^2, (s/rad)^2, (s/rad)^2"})
    R: Optional[float] = field(default=None, metadata={"unit": "1/(N m)^2"})
    rate_hz: Optional[float] = None
    nc: Optional[int] = field(default=None, metadata={"unit": "1 (count: steps)"})
    torque_limit: Optional[float] = None
    output_limits: Optional[List[float]] = field(default=None, metadata={
        "unit": "rad, m/s, m/s, rad/s"})
    mas_max_steps: Optional[int] = field(default=None, metadata={"unit": "1 (count: steps)"})
    nr: Optional[int] = field(default=None, metadata={"unit": "1 (count: steps)"})
    facets: Optional[int] = field(default=None, metadata={"unit": "1 (count: sides)"})
    slack_scheme: Optional[str] = None
    ni: Optional[int] = field(default=None, metadata={"unit": "1 (count: steps)"})
    n_block: Optional[int] = field(default=None, metadata={"unit": "1 (count: steps)"})
    individual_slack_weights: Optional[List[float]] = field(default=None, metadata={
        "unit": "1 (slacks in fractions of the limits)"})
    shared_slack_weights: Optional[List[float]] = field(default=None, metadata={
        "unit": "1 (slacks in fractions of the limits)"})
    cinf_weight: Optional[float] = field(default=None, metadata={
        "unit": "1 (a factor on c_inf's cost)"})
    mas_tolerance: Optional[float] = field(default=None, metadata={
        "unit": "1 (rows normalised to 1)"})
    hard_first: Optional[bool] = None
    output_margins: Optional[List[float]] = field(default=None, metadata={
        "unit": "rad, m/s, m/s, rad/s"})
    estimate_margins: List[float] = dataclasses.field(default_factory=list, metadata={
        "unit": "rad, m/s, m/s, rad/s"})
    slack_weights: Optional[List[float]] = field(default=None, metadata={
        "unit": "1/y, 1/y^2 (y: the output's unit, as output_limits)"})
    terminal_slack_weights: Optional[List[float]] = field(default=None, metadata={
        "unit": "1/y, 1/y^2 (y: the output's unit, as output_limits)"})
    offset_weight: Optional[float] = field(default=None, metadata={
        "unit": "1/m^2 (x, y), 1/rad^2 (phi)"})
    lambda_margin: Optional[float] = field(default=None, metadata={
        "unit": "1 (a multiple of lambda_min)"})
    solver: str = "clarabel"
    dual_mode: bool = True

    def resolved(self) -> dict:
        """Every tuning field: the scenario's value, else the preset's."""
        if self.preset not in PRESETS:
            raise ScenarioError(f"preset: unknown preset {self.preset!r} (known: "
                                f"{', '.join(repr(k) for k in PRESETS)})")
        out = dict(PRESETS[self.preset])
        for name in _TUNING:
            value = self.given(name)
            if value is not None:
                out[name] = value
        for k, v in {**PRESETS["thesis_simulation"], **PRESETS[""]}.items():
            out.setdefault(k, v)  # the other formulation's fields (unused)
        return out

    def given(self, name: str):
        """The tuning field ``name`` as the scenario gave it (None: left out)."""
        return self.__dict__.get(name)

    def check_scenario(self, scenario) -> None:
        """Record the scenario's estimator (``none`` or ``ekf``): it chooses the
        `ESTIMATE_MARGINS` that ``estimate_margins`` left out stands for."""
        object.__setattr__(self, "_estimator", scenario.estimator_name)

    def total_output_margins(self) -> tuple:
        """``output_margins + estimate_margins`` (theta_p, vx, vy, dphi): what the
        c_inf formulation's planned output limits are tightened by."""
        r = self.resolved()
        est = self.estimate_margins
        if not est:  # left out (empty): the scenario's estimator's
            est = ESTIMATE_MARGINS.get(getattr(self, "_estimator", "none"),
                                       ESTIMATE_MARGINS["none"])
        return tuple(round(float(m) + float(e), 12) for m, e in zip(r["output_margins"], est))

    def settings(self):
        """`MpcSettings` (pseudo_reference) or `PreviewMpcSettings` (c_inf)."""
        r = self.resolved()
        common = dict(Q=tuple(float(q) for q in r["Q"]), R=float(r["R"]),
                      rate_hz=float(r["rate_hz"]), nc=r["nc"],
                      torque_limit=float(r["torque_limit"]),
                      output_limits=tuple(float(v) for v in r["output_limits"]),
                      mas_max_steps=r["mas_max_steps"])
        if r["formulation"] == "c_inf":
            return PreviewMpcSettings(
                nr=r["nr"], facets=r["facets"], slack_scheme=r["slack_scheme"], ni=r["ni"],
                n_block=r["n_block"],
                slack_weights=tuple(float(v) for v in r["individual_slack_weights"]),
                shared_slack_weights=tuple(float(v) for v in r["shared_slack_weights"]),
                cinf_weight=float(r["cinf_weight"]), mas_tolerance=float(r["mas_tolerance"]),
                hard_first=r["hard_first"],
                output_margins=self.total_output_margins(), **common)
        return MpcSettings(slack_weights=tuple(float(v) for v in r["slack_weights"]),
                           terminal_slack_weights=tuple(float(v)
                                                        for v in r["terminal_slack_weights"]),
                           offset_weight=float(r["offset_weight"]),
                           lambda_margin=float(r["lambda_margin"]), **common)

    def validate(self, where="controller"):
        if self.preset not in PRESETS:
            raise ScenarioError(f"{where}.preset: unknown preset {self.preset!r} (known: "
                                f"{', '.join(repr(k) for k in PRESETS)})")
        r = self.resolved()
        if r["formulation"] not in FORMULATIONS:
            raise ScenarioError(f"{where}.formulation: must be one of {', '.join(FORMULATIONS)}, "
                                f"got {r['formulation']!r}")
        foreign = _PSEUDO_ONLY if r["formulation"] == "c_inf" else _CINF_ONLY
        for name in foreign:
            value = self.given(name) if name in _TUNING else getattr(self, name)
            if value is not None and not (name == "estimate_margins" and len(value) == 0):
                raise ScenarioError(f"{where}.{name}: not a field of the {r['formulation']} "
                                    f"formulation")
        if len(r["Q"]) != 8:
            raise ScenarioError(f"{where}.Q: needs 8 numbers, got {len(r['Q'])}")
        for i, q in enumerate(r["Q"]):
            real_number(f"{where}.Q[{i}]", q)
            if not (math.isfinite(q) and q >= 0):
                raise ScenarioError(f"{where}.Q[{i}]: must be finite and >= 0, got {q!r}")
        for name in ("R", "torque_limit"):
            real_number(f"{where}.{name}", r[name], positive=True)
        check_rate(f"{where}.rate_hz", r["rate_hz"])
        ints = ("nc", "mas_max_steps") + (("nr", "facets", "ni", "n_block")
                                          if r["formulation"] == "c_inf" else ())
        for name in ints:
            v = r[name]
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ScenarioError(f"{where}.{name}: must be an integer >= 1, got {v!r}")
        try:
            check_loop_solver(self.solver)
        except ParameterError as e:
            raise ScenarioError(f"{where}.{e}") from None
        if len(r["output_limits"]) != 4:
            raise ScenarioError(f"{where}.output_limits: needs 4 numbers (theta_p, vx, vy, "
                                f"dphi), got {len(r['output_limits'])}")
        if r["formulation"] == "c_inf":
            if not isinstance(r["hard_first"], bool):
                raise ScenarioError(f"{where}.hard_first: must be true or false, "
                                    f"got {r['hard_first']!r}")
            if not isinstance(r["output_margins"], (list, tuple)) or len(r["output_margins"]) != 4:
                raise ScenarioError(f"{where}.output_margins: needs 4 numbers (theta_p, vx, vy, "
                                    f"dphi)")
            for i, v in enumerate(r["output_margins"]):
                real_number(f"{where}.output_margins[{i}]", v)
            est = self.estimate_margins
            if not isinstance(est, (list, tuple)) or len(est) not in (0, 4):
                raise ScenarioError(f"{where}.estimate_margins: needs 4 numbers (theta_p, "
                                    f"vx, vy, dphi), or none for the estimator's")
            if len(est):
                for i, v in enumerate(est):
                    real_number(f"{where}.estimate_margins[{i}]", v)
                    if not v >= 0:
                        raise ScenarioError(f"{where}.estimate_margins[{i}]: must be >= 0, "
                                            f"got {v!r}")
            if r["slack_scheme"] not in SLACK_SCHEMES:
                raise ScenarioError(f"{where}.slack_scheme: must be one of "
                                    f"{', '.join(SLACK_SCHEMES)}, got {r['slack_scheme']!r}")
        else:
            for name in ("offset_weight", "lambda_margin"):
                real_number(f"{where}.{name}", r[name], positive=True)
            for name in ("slack_weights", "terminal_slack_weights"):
                if len(r[name]) != 2:
                    raise ScenarioError(f"{where}.{name}: needs 2 numbers (linear, quadratic), "
                                        f"got {len(r[name])}")
        try:
            self.settings().validate()
        except ParameterError as e:
            raise ScenarioError(f"{where}.{e}") from None

    def logged_outputs(self):
        """The per-update diagnostics (cost, mode, solve time, c_0, c_inf, ...)."""
        return ("diagnostics",)

    def make_controller(self, params: CmdParameters, reference=None):
        """Design (cached) and build the controller; returns ``(system, info)``.

        The previewing design reads the reference's future poses through the
        reference config's ``preview(params)`` hook.  ``info["solve_stats"]`` is
        the system's `MpcController.stats`, updated in place during the run.
        """
        settings = self.settings()
        try:
            check_loop_solver(self.solver)
        except ParameterError as e:
            raise ScenarioError(f"controller.{e}") from None
        try:
            design = cached_design(params, settings)
        except ParameterError as e:
            raise design_error(e) from None
        except DomainError as e:  # e.g. a terminal set not determined (a high rate_hz)
            raise ScenarioError(f"controller: {e}") from None
        preview = None
        if design.formulation == "c_inf" and reference is not None:
            preview = reference.preview(params)
        try:
            system = MpcController(design, solver=self.solver, dual_mode=self.dual_mode,
                                   preview=preview)
        except ParameterError as e:
            raise ScenarioError(f"controller.{e}") from None
        r = self.resolved()
        info = {"type": self.type, "preset": self.preset, "formulation": design.formulation,
                "rate_hz": float(r["rate_hz"]), "nc": design.nc,
                "torque_limit_Nm": float(r["torque_limit"]), "Q_diag": list(r["Q"]),
                "R": float(r["R"]), "solver": self.solver, "dual_mode": self.dual_mode,
                "qp_variables": int(design.n_z), "qp_constraints": int(design.qp.A.shape[0]),
                "closed_loop_max_abs_eigenvalue":
                    float(np.max(np.abs(np.linalg.eigvals(design.Phi)))),
                "solve_stats": system.stats}
        if design.formulation == "c_inf":
            mas = design.mas
            info.update({"nr": design.nr, "slack_scheme": settings.slack_scheme,
                         "slack_variables": int(design.slacks.n),
                         "terminal_set_rows": int(mas.G.shape[0]),
                         "terminal_set_output_rows": design.mas_output_rows,
                         "terminal_set_rows_before_pruning": int(mas.rows_before_pruning),
                         "terminal_set_steps": int(mas.steps),
                         "previewing": preview is not None})
        else:
            tset = design.terminal_set
            info.update({"terminal_set_rows": int(tset.G.shape[0]),
                         "terminal_set_steps": int(tset.steps),
                         "lambda_min": design.lambda_min, "lambda": design.lam})
        info["_solve_times"] = system.solve_times
        info["_update_times"] = system.update_wall_s
        return system, info

    def write_outputs(self, result, directory) -> dict:
        """``mpc.png``: the thesis-style panels (`cmd_drake.visualization.mpc_panels`)."""
        from cmd_drake.visualization.mpc_panels import plot_mpc_panels
        r = self.resolved()
        plot_mpc_panels(result, Path(directory) / "mpc.png", float(r["torque_limit"]),
                        [float(v) for v in r["output_limits"]],
                        title=f"{result.scenario.name}: mpc ({r['formulation']}, "
                              f"n_c = {r['nc']}, solver {self.solver})")
        return {"mpc_png": "mpc.png"}

    def summary_extras(self, info) -> dict:
        """The MPC's ``summary.json`` entries.  Two wall times (ms), each as
        ``_median`` / ``_p99`` / ``_max`` (null without a sample):

        * ``mpc_qp_solve_ms_*``: the QP back end's solve call alone, over the
          ``mpc_qp_steps`` control steps that called it (the dual mode skips
          it where the QP's answer is known);
        * ``controller_update_ms_*``: the controller's whole update over every
          control step, the ``controller_updates`` it ran (``control_steps``
          counts the logged torques, one fewer when the last update's torque
          is held past the log's end): forming the parameter, the dual-mode
          check, building and solving the QP or applying the known answer
          (the LQR-mode steps), the diagnostics; what feeds its inputs (e.g.
          the EKF) is not counted.

        Then ``mpc_fallback_steps`` and the QP's and the terminal set's sizes.
        The timings change from run to run; the campaign records keep them
        apart from the metrics (`cmd_drake.metrics.TIMING_METRICS`)."""
        solves = np.asarray(info.pop("_solve_times", []), dtype=float) * 1e3
        updates = np.asarray(info.pop("_update_times", []), dtype=float) * 1e3
        stats = info.get("solve_stats", {})
        out = {**_ms_stats("mpc_qp_solve_ms", solves), "mpc_qp_steps": int(solves.size),
               **_ms_stats("controller_update_ms", updates),
               "controller_updates": int(updates.size),
               "mpc_fallback_steps": int(stats.get("fallback_steps", 0)),
               "terminal_set_rows": info.get("terminal_set_rows"),
               "qp_variables": info.get("qp_variables"),
               "qp_constraints": info.get("qp_constraints")}
        return out


def _ms_stats(prefix: str, ms) -> dict:
    """``<prefix>_median`` / ``_p99`` / ``_max`` of the times ``ms`` (None if empty)."""
    if not ms.size:
        return dict.fromkeys((f"{prefix}_median", f"{prefix}_p99", f"{prefix}_max"))
    return {f"{prefix}_median": float(np.median(ms)), f"{prefix}_p99": float(np.percentile(ms, 99)),
            f"{prefix}_max": float(np.max(ms))}


_TUNING = frozenset(f.name for f in dataclasses.fields(MpcControllerConfig)
                    if f.name not in ("type", "preset", "solver", "dual_mode",
                                      "estimate_margins"))


class _PresetDefault:
    """A tuning field of `MpcControllerConfig` (a data descriptor, as the
    dataclasses documentation's "descriptor-typed fields"): it stores what is
    assigned (the scenario's value, None when left out) and reads as that
    value, or as the preset's when it is None."""

    def __init__(self, name: str):
        self.name = name

    def __get__(self, obj, owner=None):
        if obj is None:
            return None                    # the field's default
        value = obj.__dict__.get(self.name)
        return obj.resolved()[self.name] if value is None else value

    def __set__(self, obj, value):
        obj.__dict__[self.name] = value


for _name in _TUNING:
    setattr(MpcControllerConfig, _name, _PresetDefault(_name))
