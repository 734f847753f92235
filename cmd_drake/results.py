"""The logs and summary of a simulated run (`cmd_drake.diagram.simulate`).

`collect` reads a built closed loop's loggers from a root context into a
`RunResult`, aligned as the wiring layer's docstring says (`held_samples`:
the sample logged at ``t_k+1`` is what the periodic update at ``t_k``
computed), and `run_summary` turns them into the ``summary.json`` entries.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from cmd_drake.scenario import Scenario


@dataclass
class RunResult:
    """Logs and summary of one run.

    ``times`` (N) and ``states`` (N x 8), ``wheel_angles`` (N x n_w),
    ``references`` (N x 8) at the log rate (the end state appended when the
    log misses it); ``torques`` (M x n_w) the torque held from
    ``torque_times`` (M) on, one row per control step; ``torques_at_log``
    (N x n_w) the torque in effect at each ``times`` sample; ``controller``
    the logged controller outputs by name, raw (row k: the value visible at
    ``k T``, before the update at ``k T``; see `RunResult.held`); ``timing``
    the controller's wall time per update (median, p99; not in ``summary``,
    which is the same for the same seed, bit for bit).
    """

    scenario: Scenario
    times: np.ndarray
    states: np.ndarray
    wheel_angles: np.ndarray
    references: np.ndarray
    torque_times: np.ndarray
    torques: np.ndarray
    torques_at_log: np.ndarray
    summary: dict
    files: dict = field(default_factory=dict)
    estimation: dict = None  # the estimator's logs at `times`
    controller: dict = field(default_factory=dict)
    fell: bool = False
    wall_s: float = 0.0
    timing: dict = field(default_factory=dict)  # wall times per control update (volatile)

    def held(self, name: str) -> np.ndarray:
        """Controller output ``name`` as computed by the update at ``torque_times[k]``
        (row k), i.e. the value held on ``[t_k, t_k+1)``."""
        return held_samples(self.controller[name])

    def per_update(self) -> dict:
        """The logs row by row at the control updates ``t_k = k T`` (the
        scenario's ``log_rate_hz`` must equal the control rate): ``t``, ``x``
        (the state at ``t_k``), ``reference``, ``tau`` (held from ``t_k``) and,
        per logged controller output, ``<name>`` (what the update at ``t_k``
        computed) and ``<name>_before`` (the value it read: that of the update
        at ``t_k-1``, e.g. a controller's internal state)."""
        n = len(self.torques)
        if len(self.times) != n + 1 or not np.allclose(self.times[:n], self.torque_times):
            raise ValueError("per_update: log the state at the control rate "
                             "(log_rate_hz = the controller's rate_hz)")
        out = {"t": self.times[:n], "x": self.states[:n], "reference": self.references[:n],
               "tau": self.torques}
        for name, data in self.controller.items():
            out[name] = held_samples(data)[:n]
            out[f"{name}_before"] = data[:n]
        return out


def held_samples(logged: np.ndarray) -> np.ndarray:
    """Rows of a log taken at every control instant ``k T`` of a value a
    periodic update computes and holds: the sample at ``t_k+1`` is what the
    update at ``t_k`` computed (module docstring), so row k of the result is
    the value held from ``t_k``."""
    return np.asarray(logged)[1:]


def _logged(logger, context):
    log = logger.FindLog(context)
    return log.sample_times().copy(), log.data().T.copy()


def collect(built, context, wall: float = 0.0, fell: bool = False) -> RunResult:
    """The run's logs (aligned by `held_samples`) and summary from a root context;
    ``built`` is the `cmd_drake.diagram.BuiltDiagram`."""
    scenario = built.scenario
    t_end = float(context.get_time())
    times, states = _logged(built.state_logger, context)
    _, wheel = _logged(built.wheel_angle_logger, context)
    _, refs = _logged(built.reference_logger, context)
    tt, tau_logged = _logged(built.torque_logger, context)
    continuous = built.period <= 0
    period = built.period if not continuous else 1.0 / scenario.log_rate_hz
    if continuous:  # a continuous law's torque at t is what acts at t: no shift
        torque_times, torques = tt, tau_logged
    else:
        torque_times, torques = tt[1:] - period, held_samples(tau_logged)
    plant_context = built.plant.GetMyContextFromRoot(context)
    if times.size == 0 or times[-1] < t_end - 1e-12:  # the log missed the end state
        times = np.append(times, t_end)
        states = np.vstack([states, built.plant.GetOutputPort("state").Eval(plant_context)])
        wheel = np.vstack([wheel, built.plant.GetOutputPort("wheel_angles").Eval(plant_context)])
        refs = np.vstack([refs, built.reference_source.get_output_port().Eval(
            built.reference_source.GetMyContextFromRoot(context))])
    if torques.shape[0] == 0:
        torque_times = np.zeros(1)
        torques = np.asarray(built.controller.GetOutputPort("wheel_torques").Eval(
            built.controller.GetMyContextFromRoot(context)))[None, :]
    idx = np.clip(np.searchsorted(torque_times, times + 1e-9 * period, side="right") - 1,
                  0, len(torque_times) - 1)
    controller_logs = {name: _logged(lg, context)[1]
                       for name, lg in built.controller_loggers.items()}
    summary = run_summary(built, times, states, refs, torques, t_end, wall, fell)
    summary.update(_comparison_metrics(built, times, states, refs, torque_times, torques, t_end))
    timing = _update_timing(built, len(torques))
    estimation = None
    if built.estimation is not None:
        estimation = built.estimation.collect(context, times)
        summary.update(scenario.estimator.summary(times, states, estimation))
        summary["estimator_info"] = built.estimation.info
    return RunResult(scenario=scenario, times=times, states=states, wheel_angles=wheel,
                     references=refs, torque_times=torque_times, torques=torques,
                     torques_at_log=torques[idx], summary=summary, estimation=estimation,
                     controller=controller_logs, fell=bool(fell), wall_s=wall, timing=timing)


def _comparison_metrics(built, times, states, refs, torque_times, torques, t_end) -> dict:
    """The controller comparison's metrics from the logs (`cmd_drake.metrics`)."""
    from cmd_drake.metrics import LOG_METRICS, log_metrics
    ref = built.scenario.reference
    if ref is None or ref.has_position:
        return log_metrics(times, states, refs, torque_times, torques, t_end)
    return dict.fromkeys(LOG_METRICS)


def _update_timing(built, steps: int) -> dict:
    """The controller's own compute per update over the run's last ``steps``
    updates, when it timed them (`cmd_drake.metrics.update_time_summary`)."""
    from cmd_drake.metrics import update_time_summary
    wall = list(getattr(built.controller, "update_wall_s", None) or [])
    return update_time_summary(wall[-steps:] if steps else [])


def run_summary(built, times, states, refs, torques, t_end, wall, fell) -> dict:
    """The run's ``summary.json`` entries.

    ``final_position_error_m`` / ``rms_position_error_m``: ``|(x, y) - (x_r,
    y_r)|`` at the last sample / RMS over every logged sample, the transient
    included.  For a set-point step that RMS therefore mostly measures how far
    and how fast the step goes, not a steady tracking error (the final error is
    the steady one).  References whose vector carries no pose
    (``has_position = False``, e.g. ``type: velocity``) get ``null`` for both
    and for ``final_yaw_error_rad``; their own errors come from
    ``summary_extras``.
    """
    scenario = built.scenario
    limit = scenario.torque_limit
    has_position = scenario.reference is None or scenario.reference.has_position
    pos_err = np.linalg.norm(states[:, :2] - refs[:, :2], axis=1)
    yaw_err = (states[:, 2] - refs[:, 2] + math.pi) % (2 * math.pi) - math.pi
    abs_theta = np.abs(states[:, 3])
    max_tau = float(np.max(np.abs(torques)))
    saturated = np.any(np.abs(torques) >= limit * (1 - 1e-12), axis=1)
    sim = scenario.simulator_config()
    s = {
        "scenario": scenario.name,
        "controller": scenario.controller.type,
        "controller_info": built.controller_info,
        "n_w": scenario.plant.n_w,
        "duration_s": t_end,
        "requested_duration_s": float(scenario.duration),
        "wall_s": wall,
        "realtime_factor": t_end / wall if wall > 0 else math.inf,
        "target_realtime_rate": float(sim.target_realtime_rate),
        "final_state": [float(v) for v in states[-1]],
        "final_position_error_m": float(pos_err[-1]) if has_position else None,
        "final_yaw_error_rad": float(abs(yaw_err[-1])) if has_position else None,
        "max_abs_theta_p_rad": float(np.max(abs_theta)),
        "final_abs_theta_p_rad": float(abs_theta[-1]),
        "max_abs_tau_Nm": max_tau,
        "torque_limit_Nm": limit if math.isfinite(limit) else None,  # null: unsaturated
        "saturated_steps": int(np.sum(saturated)),
        "control_steps": int(len(torques)),
        "upright": (not fell) and bool(np.all(abs_theta <= scenario.upright_limit_rad)),
        "upright_limit_rad": scenario.upright_limit_rad,
        "fell_at_s": t_end if fell else None,
        "control_rate_hz": 1.0 / built.period if built.period > 0 else None,
        "log_rate_hz": scenario.log_rate_hz,
        "plant_mode": scenario.plant_mode,
        "simulator": {"integration_scheme": sim.integration_scheme,
                      "use_error_control": sim.use_error_control,
                      "max_step_size": sim.max_step_size,
                      "accuracy": sim.accuracy if sim.use_error_control else None},
        "estimator": scenario.estimator_name,
    }
    if scenario.actuators is not None:
        s["actuators"] = dataclasses.asdict(scenario.actuators)
    if scenario.reference is not None:
        s["reference"] = scenario.reference.type
        s["rms_position_error_m"] = float(np.sqrt(np.mean(pos_err ** 2))) if has_position \
            else None
        s.update(scenario.reference.summary_extras(times, states, scenario.plant))
    s.update(scenario.controller.summary_extras(built.controller_info))
    return s
