"""What run k of a campaign is: its draws, its scenario and its status.

Pure and deterministic: every number of run ``k`` comes from numpy
generators seeded with ``SeedSequence(campaign seed, spawn_key=(k, section,
crc32(key)))``, one per drawn quantity, so run k depends on nothing but the
spec and k (not on the run count, the order runs are executed in, the
engine, or which other quantities the spec varies: adding a varied field
leaves every other draw as it was).  Sections: 0 initial state, 1 mismatch,
2 ``vary``, 3 faults, 4 the sensor seed, 5 pushes.

`scenario_for_run` turns the draws into the run's `Scenario`; `judge` turns
the run's summary into its status: ``ok``, ``fell`` (the robot fell while
``success.upright`` asks it not to) or ``limit_violated`` (a ``success.max`` /
``success.min`` bound broken, listed in ``violations``).  ``error`` (the run
raised) is set by the executor.
"""

import dataclasses
import math
import zlib
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from cmd_drake.campaign.spec import STATE_NAMES, CampaignSpec

SECTION = {"initial_state": 0, "mismatch": 1, "vary": 2, "faults": 3, "random_seed": 4,
           "pushes": 5}

#: Run statuses; only ``ok`` is a success.
STATUSES = ("ok", "fell", "limit_violated", "error")

#: Summary entries recorded as a run's metrics (besides ``final_state``):
#: every number of the summary but these (wall-clock times, the scenario's
#: own settings echoed back).
_NOT_METRICS = {"wall_s", "realtime_factor", "target_realtime_rate", "requested_duration_s",
                "upright_limit_rad", "control_rate_hz", "log_rate_hz", "n_w",
                "torque_limit_Nm", "random_seed"}


def _generator(seed: int, k: int, section: str, key: str = "") -> np.random.Generator:
    ss = np.random.SeedSequence(seed, spawn_key=(k, SECTION[section],
                                                 zlib.crc32(key.encode())))
    return np.random.Generator(np.random.PCG64(ss))


def _uniform(rng, r) -> float:
    return float(r.low) if r.low == r.high else float(rng.uniform(r.low, r.high))


@dataclass
class RunDraw:
    """The draws of one run (all plain numbers: the record's ``params``)."""

    run: int
    random_seed: int
    initial_state: Dict[str, float] = field(default_factory=dict)
    mismatch: Dict[str, float] = field(default_factory=dict)   # field -> factor
    mismatch_applied_to: str = "plant"
    vary: Dict[str, float] = field(default_factory=dict)
    faults: List[dict] = field(default_factory=list)
    pushes: List[dict] = field(default_factory=list)   # `Push` fields

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("run")
        return d


def run_seed(spec: CampaignSpec, k: int) -> int:
    """The sensor seed of run k (the scenario's ``random_seed``)."""
    if spec.random_seed != "per_run":
        return int(spec.random_seed)
    ss = np.random.SeedSequence(spec.seed, spawn_key=(k, SECTION["random_seed"]))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def draw_run(spec: CampaignSpec, k: int) -> RunDraw:
    """Run k's draws (module docstring)."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"run index must be a non-negative integer, got {k!r}")
    k = int(k)
    d = RunDraw(run=k, random_seed=run_seed(spec, k),
                mismatch_applied_to=spec.mismatch.apply_to)
    for name, r in spec.initial_state.items():
        d.initial_state[name] = _uniform(_generator(spec.seed, k, "initial_state", name), r)
    for name, rel in spec.mismatch.relative.items():
        rng = _generator(spec.seed, k, "mismatch", name)
        d.mismatch[name] = 1.0 + (float(rng.uniform(-rel, rel)) if rel > 0 else 0.0)
    for name, r in spec.vary.items():
        d.vary[name] = _uniform(_generator(spec.seed, k, "vary", name), r)
    for i, f in enumerate(spec.faults):
        rng = _generator(spec.seed, k, "faults", str(i))
        on = float(rng.random()) < f.probability          # always drawn: fixed stream
        start = _uniform(rng, f.start_s)
        duration = None if f.duration_s is None else _uniform(rng, f.duration_s)
        magnitude = None if f.magnitude is None else _uniform(rng, f.magnitude)
        if on:
            fault = dict(f.fault, start_s=start)
            if duration is not None:
                fault["duration_s"] = duration
            if magnitude is not None:
                fault["magnitude"] = magnitude
            d.faults.append(fault)
    for i, p in enumerate(spec.pushes):
        push = _draw_push(p, _generator(spec.seed, k, "pushes", str(i)))
        if push is not None:
            d.pushes.append(push)
    return d


def _draw_push(p, rng) -> Optional[dict]:
    """One `PushDraw`'s push (the `Push` fields) or None when it is off.
    Every quantity is drawn whether used or not, in a fixed order, so the
    stream does not depend on the spec's other choices."""
    on = float(rng.random()) < p.probability
    time_s = _uniform(rng, p.time_s)
    duration_s = _uniform(rng, p.duration_s)
    fx, fy = _uniform(rng, p.force_n[0]), _uniform(rng, p.force_n[1])
    magnitude = None if p.magnitude_n is None else _uniform(rng, p.magnitude_n)
    direction = _uniform(rng, p.direction_rad)
    height = None if p.height_m is None else _uniform(rng, p.height_m)
    torque = _uniform(rng, p.torque_nm)
    if not on:
        return None
    if magnitude is not None:
        fx, fy = magnitude * math.cos(direction), magnitude * math.sin(direction)
    return {"time_s": time_s, "duration_s": duration_s, "force_n": [fx, fy],
            "height_m": height, "torque_nm": torque}


def scenario_for_run(spec: CampaignSpec, draw: RunDraw, base=None):
    """The `Scenario` of a run: the base with the drawn initial state, the
    mismatch (``apply_to: plant``: ``plant`` scaled and ``model`` the base's
    nominal; ``model``: the other way round), the ``vary`` fields, the faults
    and pushes appended to the base's and the sensor seed.  Raises what an invalid
    drawn value raises (`ScenarioError`, `ParameterError`): the run's error."""
    from cmd_drake.scenario import override_scenario
    from cmd_drake.systems.faults import SensorFault
    base = spec.base_scenario() if base is None else base
    scenario = base
    if draw.initial_state:
        x0 = list(base.initial_state)
        for name, value in draw.initial_state.items():
            x0[STATE_NAMES.index(name)] = value
        scenario = scenario.replace(initial_state=x0)
    if draw.mismatch:
        nominal = base.plant if draw.mismatch_applied_to == "plant" else base.model_params
        scaled = dataclasses.replace(nominal, **{
            name: getattr(nominal, name) * factor for name, factor in draw.mismatch.items()})
        if draw.mismatch_applied_to == "plant":
            scenario = scenario.replace(plant=scaled, model=base.model_params)
        else:
            scenario = scenario.replace(model=scaled)
    if draw.vary:
        scenario = override_scenario(scenario, [f"{k}={v!r}" for k, v in draw.vary.items()],
                                     source=f"run {draw.run}")
    if draw.pushes:
        from cmd_drake.systems.push import Push
        scenario = scenario.replace(pushes=list(base.pushes) + [
            Push(**{**p, "force_n": list(p["force_n"])}) for p in draw.pushes])
    if draw.faults:
        faults = list(base.estimator.faults) + [SensorFault(**f) for f in draw.faults]
        scenario = scenario.replace(estimator=dataclasses.replace(scenario.estimator,
                                                                  faults=faults))
    return scenario.replace(random_seed=draw.random_seed)


# ----------------------------------------------------------------------------
# Metrics and status
# ----------------------------------------------------------------------------
def _plain(value):
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def metrics_from_summary(summary: dict) -> dict:
    """The numbers of a run's summary worth keeping (``_NOT_METRICS`` left
    out), plus ``final_state``; non-finite numbers become None (JSON)."""
    out = {}
    for key, value in summary.items():
        if key in _NOT_METRICS:
            continue
        if value is None or isinstance(value, (bool, int, float, np.bool_, np.integer,
                                                np.floating)):
            out[key] = _plain(value)
    if "final_state" in summary:
        out["final_state"] = [_plain(v) for v in summary["final_state"]]
    return out


def settled_metrics(result, settle_s: float) -> dict:
    """The lean-estimate error after the initial transient: RMS and max of
    ``theta_p_hat - theta_p`` over ``t >= settle_s`` of a run with the EKF
    (``rms_theta_p_estimate_error_settled_rad``,
    ``max_abs_theta_p_estimate_error_settled_rad``; the summary's own
    ``rms_theta_p_estimate_error_rad`` starts at 1 s).  None when the run has
    no estimator or ended (fell) before ``settle_s``."""
    if result is None or result.estimation is None:
        return {}
    t = np.asarray(result.times)
    e = np.asarray(result.estimation["estimated_state"])[:, 3] - np.asarray(result.states)[:, 3]
    w = t >= settle_s - 1e-9
    if not w.any():
        return {"rms_theta_p_estimate_error_settled_rad": None,
                "max_abs_theta_p_estimate_error_settled_rad": None}
    return {"rms_theta_p_estimate_error_settled_rad": _plain(float(np.sqrt(np.mean(e[w] ** 2)))),
            "max_abs_theta_p_estimate_error_settled_rad": _plain(float(np.max(np.abs(e[w]))))}


def judge(spec: CampaignSpec, metrics: dict):
    """``(status, violations)`` of a finished run (module docstring).  A
    bounded metric the run's summary lacks (or that is not finite) counts
    as broken."""
    if spec.success.upright and not metrics.get("upright", False):
        at = metrics.get("fell_at_s")
        return "fell", [f"fell at {at:.3f} s" if at is not None else "not upright"]
    violations = []
    for side, broken in (("max", lambda v, b: v > b), ("min", lambda v, b: v < b)):
        for key, bound in getattr(spec.success, side).items():
            value = metrics.get(key)
            if value is None:
                violations.append(f"{key} not available")
            elif broken(value, bound):
                violations.append(f"{key} = {value:.6g} {'>' if side == 'max' else '<'} "
                                  f"{bound:g}")
    return ("limit_violated" if violations else "ok"), violations


def plane_value(record: dict, name: str) -> Optional[float]:
    """The initial value of state ``name`` in a record: the drawn one, else
    None (the base's, the same for every run)."""
    return (record.get("params") or {}).get("initial_state", {}).get(name)
