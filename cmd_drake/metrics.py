"""The comparison's metrics of one run, from its logs (pure numpy).

`log_metrics` adds to a run's summary what thesis ch. 8 compares the
controller families by (Table 8.1), computed from the logged true state,
reference and torques of `cmd_drake.results.RunResult`:

``time_to_goal_1cm_s``
    The first time after which the robot's position stays within 1 cm of the
    goal (the reference's last position), to the end of the run; None when
    the run ends farther than that.  Measured against the goal, not the
    moving reference, so a planned trajectory (TVLQR) and a step (LQR, MPC,
    backstepping) are timed alike: how long the manoeuvre takes.
``overshoot_m``
    How far the position goes past the goal along the start-to-goal line
    (max over the run of the projection of ``p - p_goal`` on it, >= 0).
``energy_tau2_Nm2s``
    ``int ||tau||^2 dt`` over the run, the torques as held between control
    updates: the thesis' power measure (8.1.3, ``E ~ ||tau||_2^2 dt``).
``rms_jerk_mps3``
    RMS of ``|d^3 (x, y)/dt^3|`` of the body in the world frame, the
    world-frame velocity differenced twice at the log rate (compare runs at
    the same ``log_rate_hz``).
``constraint_violation_s``
    Time spent outside the thesis' output constraints (6.2: ``|theta_p| <=
    0.3 rad``, ``|vx|, |vy| <= 1 m/s``, ``|dphi| <= 4 rad/s``,
    `OUTPUT_LIMITS`), summed over log samples; wall contact is the
    reference's ``min_clearance_m < 0``.

`update_time_summary` turns a controller's per-update wall times
(`cmd_drake.systems.discrete_controller.DiscreteTorqueController.update_wall_s`)
into ``control_update_median_s`` / ``control_update_p99_s``
(`cmd_drake.results.RunResult.timing`, not in the summary).  Wall times
differ from one execution of a run to the next, so a campaign record keeps
them apart from its metrics, in ``timing`` (with the MPC's solve times,
`split_timing`), which the record comparisons ignore
(`cmd_drake.campaign.command.VOLATILE`).
"""

import math

import numpy as np

#: Within this distance (m) of the goal counts as arrived (``time_to_goal_1cm_s``).
GOAL_TOLERANCE_M = 0.01

#: The output constraints of the thesis' MPC (thesis_simulation preset, 6.2):
#: |theta_p| (rad), |vx|, |vy| (m/s), |dphi| (rad/s), indices into the state.
OUTPUT_LIMITS = {3: 0.3, 4: 1.0, 5: 1.0, 6: 4.0}

#: The keys `log_metrics` returns.
LOG_METRICS = ("time_to_goal_1cm_s", "overshoot_m", "energy_tau2_Nm2s", "rms_jerk_mps3",
               "constraint_violation_s")


def time_to_goal(times, positions, goal, tol: float = GOAL_TOLERANCE_M):
    """First time after which ``|positions - goal| <= tol`` to the end, else None."""
    err = np.linalg.norm(np.asarray(positions, dtype=float) - np.asarray(goal)[None, :], axis=1)
    if err.size == 0 or err[-1] > tol:
        return None
    outside = np.nonzero(err > tol)[0]
    if outside.size == 0:
        return float(times[0])
    return float(times[min(outside[-1] + 1, len(times) - 1)])


def overshoot(positions, start, goal) -> float:
    """Max projection of ``p - goal`` on the unit start-to-goal direction (>= 0);
    0 when start and goal coincide."""
    d = np.asarray(goal, dtype=float) - np.asarray(start, dtype=float)
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        return 0.0
    proj = (np.asarray(positions, dtype=float) - np.asarray(goal)[None, :]) @ (d / n)
    return float(max(0.0, np.max(proj)))


def energy(torque_times, torques, t_end: float) -> float:
    """``sum_k ||tau_k||^2 (t_k+1 - t_k)``, the last torque held to ``t_end``."""
    tt = np.asarray(torque_times, dtype=float)
    tau = np.asarray(torques, dtype=float)
    if tt.size == 0:
        return 0.0
    dt = np.diff(np.append(tt, max(float(t_end), tt[-1])))
    return float(np.sum(np.sum(tau ** 2, axis=1) * dt))


def world_velocity(states) -> np.ndarray:
    """(N, 2) world-frame velocity ``R(phi) (vx, vy)`` of the body."""
    x = np.asarray(states, dtype=float)
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    return np.column_stack([c * x[:, 4] - s * x[:, 5], s * x[:, 4] + c * x[:, 5]])


def rms_jerk(times, states):
    """RMS of the norm of the world-frame jerk (velocity differenced twice); None
    for fewer than 3 distinct samples."""
    t = np.asarray(times, dtype=float)
    keep = np.concatenate([[True], np.diff(t) > 1e-9])
    t, v = t[keep], world_velocity(np.asarray(states)[keep])
    if t.size < 3:
        return None
    a = np.diff(v, axis=0) / np.diff(t)[:, None]
    ta = 0.5 * (t[1:] + t[:-1])
    j = np.diff(a, axis=0) / np.diff(ta)[:, None]
    return float(math.sqrt(np.mean(np.sum(j ** 2, axis=1))))


def constraint_violation_time(times, states, limits=None) -> float:
    """Seconds outside ``limits`` (state index -> bound on its magnitude), each
    log sample standing for the interval to the next."""
    limits = OUTPUT_LIMITS if limits is None else limits
    t = np.asarray(times, dtype=float)
    x = np.asarray(states, dtype=float)
    if t.size < 2:
        return 0.0
    out = np.zeros(len(t), dtype=bool)
    for i, bound in limits.items():
        out |= np.abs(x[:, i]) > bound
    return float(np.sum(np.diff(t)[out[:-1]]))


def log_metrics(times, states, references, torque_times, torques, t_end) -> dict:
    """The module docstring's metrics of one run (logs as in `RunResult`)."""
    states = np.asarray(states, dtype=float)
    refs = np.asarray(references, dtype=float)
    goal = refs[-1, :2]
    return {
        "time_to_goal_1cm_s": time_to_goal(times, states[:, :2], goal),
        "overshoot_m": overshoot(states[:, :2], states[0, :2], goal),
        "energy_tau2_Nm2s": energy(torque_times, torques, t_end),
        "rms_jerk_mps3": rms_jerk(times, states),
        "constraint_violation_s": constraint_violation_time(times, states),
    }


#: Summary numbers that are wall times (the MPC's QP solves and whole updates too).
TIMING_METRICS = ("control_update_median_s", "control_update_p99_s",
                  "mpc_qp_solve_ms_median", "mpc_qp_solve_ms_p99", "mpc_qp_solve_ms_max",
                  "controller_update_ms_median", "controller_update_ms_p99",
                  "controller_update_ms_max")


def split_timing(metrics: dict) -> dict:
    """Remove the `TIMING_METRICS` from ``metrics`` (in place) and return them."""
    return {k: metrics.pop(k) for k in TIMING_METRICS if k in metrics}


def update_time_summary(update_wall_s) -> dict:
    """``control_update_median_s`` / ``control_update_p99_s`` of per-update
    wall times (s); empty when there are none."""
    w = np.asarray(update_wall_s, dtype=float)
    if w.size == 0:
        return {}
    return {"control_update_median_s": float(np.median(w)),
            "control_update_p99_s": float(np.percentile(w, 99))}
