"""The co-design's closed-loop torque margin evaluated (`cmd_drake.design.margin`
defines it): each design's base scenarios run through the wiring layer
(`cmd_drake.runner.run_scenario`) with the design as plant and model and the
torque limit lifted (`margin_scenario`), the margin of the runs (`run_margin`),
the prototype's as the reference (`prototype_margin`), and the re-ranking of
the multistart's designs (`apply_torque_margin`; a Pareto sweep's points:
`margin_evaluator`)."""

import dataclasses
import math
from pathlib import Path

import numpy as np

from cmd_drake.design.margin import UNSATURATED, TorqueMarginSpec
from cmd_drake.design.motors import load_motors
from cmd_drake.design.optimize import DesignResult, DesignSpec, prototype_params
from cmd_drake.errors import CmdError, ParameterError


def load_margin_scenarios(spec: TorqueMarginSpec, folder) -> list:
    """The base scenarios of ``spec``, loaded (paths relative to ``folder``)."""
    from cmd_drake.scenario import load_scenario
    out = []
    for name in spec.scenarios:
        path = Path(folder) / name
        if not path.is_file():
            raise ParameterError(f"torque_margin.scenarios: {path}: no such file")
        out.append(load_scenario(path))
    return out


def margin_scenario(base, params):
    """``base`` with the candidate's parameters as plant and model and the
    controller's torque limit lifted (`cmd_drake.design.margin` explains why)."""
    controller = base.controller
    if hasattr(controller, "torque_limit"):
        controller = dataclasses.replace(controller, torque_limit=UNSATURATED)
    return base.replace(plant=params, model=None, controller=controller)


def run_margin(params, tau_max: float, scenarios, spec: TorqueMarginSpec) -> dict:
    """Run every scenario and seed on the design; returns ``{"torque_margin",
    "peak_tau_Nm", "failed", "runs": [...]}`` (`cmd_drake.design.margin`)."""
    from cmd_drake.runner import run_scenario
    runs = []
    for base in scenarios:
        for seed in spec.seeds:
            try:
                r = run_scenario(margin_scenario(base, params), seed=int(seed),
                                 duration=spec.duration or None, replay=False, plots=False)
            except (CmdError, RuntimeError, ValueError) as e:  # e.g. no TVLQR for the design
                runs.append({"scenario": base.name, "seed": int(seed), "peak_tau_Nm": None,
                             "rms_position_error_m": None, "upright": False, "failed": True,
                             "error": str(e).splitlines()[0] if str(e) else type(e).__name__,
                             "margin": -math.inf})
                continue
            tau = np.asarray(r.torques, dtype=float)
            peak = float(np.abs(tau).max()) if tau.size else 0.0
            rms = r.summary.get("rms_position_error_m")
            failed = bool(r.fell or not r.summary.get("upright", True)
                          or (rms is not None and not rms <= spec.max_rms_position_error_m)
                          or not math.isfinite(peak))
            runs.append({"scenario": base.name, "seed": int(seed), "peak_tau_Nm": peak,
                         "rms_position_error_m": rms, "upright": bool(r.summary.get("upright")),
                         "failed": failed,
                         "margin": -math.inf if failed else (tau_max - peak) / tau_max})
    margin = min(run["margin"] for run in runs)
    peaks = [run["peak_tau_Nm"] for run in runs if run["peak_tau_Nm"] is not None]
    return {"torque_margin": margin, "tau_max_Nm": float(tau_max),
            "peak_tau_Nm": max(peaks) if peaks else None,
            "failed": any(run["failed"] for run in runs), "runs": runs}


def prototype_margin(spec: DesignSpec, scenarios) -> dict:
    """`run_margin` of the prototype with its motor (the reference)."""
    motor = load_motors()[0]
    return run_margin(prototype_params(), motor.torque_limit(spec.current_limit), scenarios,
                      spec.torque_margin)


def evaluate_margin(spec: DesignSpec, result: DesignResult, scenarios, m_ref: float) -> dict:
    """Set ``result.margin`` to its `run_margin` record plus
    ``feasible`` (``margin >= min_margin``) and the re-ranked ``cost``
    (``cost - w_tm (margin - m_ref)``, inf when either margin is -inf)."""
    tm = spec.torque_margin
    tau_max = next(m for m in spec.motor_list() if m.name == result.motor).torque_limit(
        spec.current_limit)
    rec = run_margin(result.params, tau_max, scenarios, tm)
    m = rec["torque_margin"]
    rec["feasible"] = bool(math.isfinite(m) and m >= tm.min_margin)
    rec["cost"] = float(result.cost - spec.weights.torque_margin * (m - m_ref)) \
        if math.isfinite(m) and math.isfinite(m_ref) else math.inf
    result.margin = rec
    return rec


def apply_torque_margin(spec: DesignSpec, results: list[DesignResult], folder,
                        progress=None, status: dict | None = None) -> dict:
    """Closed-loop torque margin of each design of ``results`` (in place), then
    re-rank: designs with ``margin >= min_margin`` first, by ``cost -
    w_tm (margin - margin_prototype)`` (``w_tm = weights.torque_margin``), the
    others after them by cost.  Returns the prototype's margin record.

    ``status``: as in `optimize` (the designs not yet evaluated keep
    ``margin = None`` and rank last)."""
    tm = spec.torque_margin
    scenarios = load_margin_scenarios(tm, folder)
    reference = prototype_margin(spec, scenarios)
    m_ref = reference["torque_margin"]
    for r in results:
        if status is not None and status.get("interrupted"):
            break
        evaluate_margin(spec, r, scenarios, m_ref)
        if progress is not None:
            progress(r.motor)

    def rank(r):
        """Sort key: feasible by re-ranked cost, then infeasible, then not evaluated."""
        if r.margin is None:
            return (2, r.cost)
        return (0, r.margin["cost"]) if r.margin["feasible"] else (1, r.cost)
    results.sort(key=rank)
    return reference


def margin_evaluator(spec: DesignSpec, folder):
    """A function that sets a `DesignResult`'s closed-loop torque margin
    (`evaluate_margin`) against the prototype's, the base scenarios loaded
    from ``folder`` and the prototype's margin run once, here; None without a
    ``torque_margin`` section (for `cmd_drake.design.optimize.pareto_front`)."""
    if spec.torque_margin is None:
        return None
    scenarios = load_margin_scenarios(spec.torque_margin, folder)
    m_ref = prototype_margin(spec, scenarios)["torque_margin"]
    return lambda result: evaluate_margin(spec, result, scenarios, m_ref)
