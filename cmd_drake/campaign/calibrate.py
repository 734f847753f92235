"""A campaign's robot that identifies itself before its run (the spec's ``calibrate:``).

`calibrate_scenario` runs the excitation scenario (`cmd_drake.campaign.spec.Calibrate`)
on the run's drawn plant, with the run's model as the nominal one, its
sensor errors and noise from `calibration_seed` (derived from the run's
sensor seed) and none of the campaign's faults or pushes; reads the
filter's inputs and estimates from the result in memory
(`cmd_drake.calibration.identify.sensor_data`, what ``cmd-drake identify
run.mcap`` reads from the file); identifies
(`cmd_drake.calibration.identify.identify`) and returns the run's scenario
with the identified model as its ``model`` (the controller, the planner,
the EKF and the compensation).  An excitation run that falls is repeated
once with the spec's ``retry`` overrides (a gentler manoeuvre), when it
has them.  When the calibration fails (every attempt falls, or the fit
rejects its data) the run keeps the nominal model; the record says which
(`calibrate_scenario`'s second value, the record's ``calibration``).
"""

import math

import numpy as np

from cmd_drake.campaign.spec import CampaignSpec

__all__ = ["calibrate_scenario", "calibration_seed"]

_EXCITATION_CACHE = {}


def calibration_seed(run_seed: int) -> int:
    """The excitation run's sensor seed: drawn from the run's sensor seed
    (its own stream: the run's sensor errors are not repeated)."""
    ss = np.random.SeedSequence(int(run_seed), spawn_key=(6,))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def _excitation(spec: CampaignSpec, retry: bool):
    key = (spec.calibrate.excitation_text, tuple(spec.calibrate.retry))
    if key not in _EXCITATION_CACHE:
        _EXCITATION_CACHE.clear()
        _EXCITATION_CACHE[key] = (spec.calibrate.scenario(),
                                  spec.calibrate.scenario(retry=True))
    return _EXCITATION_CACHE[key][int(retry)]


def calibrate_scenario(spec: CampaignSpec, scenario, run_seed: int):
    """``(scenario, calibration)``: ``scenario`` with the model identified on
    its plant (module docstring), and the record's ``calibration``:
    ``status`` (``identified`` or ``nominal``, the fallback), ``reason``
    (why it fell back, one line, else None), ``seed``, ``attempts`` (1, or 2
    when the first excitation run fell and was retried), ``not_excited`` and
    ``model`` (the identified value of every fitted parameter) and
    ``error`` (identified / plant - 1 of each)."""
    from cmd_drake.calibration import CalibrationError
    from cmd_drake.calibration.identify import PARAMETERS, identify, sensor_data
    from cmd_drake.diagram import build, simulate
    seed = calibration_seed(run_seed)
    nominal = scenario.model_params
    info = {"status": "nominal", "reason": None, "seed": seed, "attempts": 0,
            "not_excited": [], "model": None, "error": None}
    falls = []
    for retry in ((False, True) if spec.calibrate.retry else (False,)):
        run = _excitation(spec, retry).replace(plant=scenario.plant, model=nominal,
                                               random_seed=seed)
        info["attempts"] += 1
        result = simulate(build(run))
        if not result.fell:
            break
        falls.append(f"{result.summary.get('fell_at_s') or 0.0:.3f} s")
    else:
        info["reason"] = f"the excitation run fell (at {', '.join(falls)})"
        return scenario, info
    est = result.estimation
    try:
        data = sensor_data(est["filter_inputs"]["measurements"], scenario.plant.n_w,
                           result.times, est["estimated_state"], result.torque_times,
                           result.torques, source="calibration")
        ident = identify(data, nominal, window_s=spec.calibrate.window_s)
    except CalibrationError as e:
        info["reason"] = " ".join(str(e).split())
        return scenario, info
    values = {k: ident.estimates[k] for k in PARAMETERS}
    if not all(math.isfinite(v) and v > 0 for k, v in values.items() if k not in
               ("k_vw", "k_vr", "k_rw")):
        info["reason"] = "the fit gave a non-physical model"
        return scenario, info
    info.update(status="identified", not_excited=ident.unexcited(), model=values,
                error={k: values[k] / getattr(scenario.plant, k) - 1.0 for k in PARAMETERS
                       if getattr(scenario.plant, k) != 0})
    return scenario.replace(model=ident.params), info
