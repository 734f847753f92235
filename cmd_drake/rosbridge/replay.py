"""``cmd-drake replay LOG --out DIR``: recorded sensor readings through the EKF.

The filter is the project's (`cmd_drake.estimation.ekf.EkfCore`, its
compiled update `cmd_drake.estimation.kernels.ekf_update_held` as the
`cmd_drake.systems.ekf.CmdEkf` system runs it); nothing of it is rewritten
here.  Two kinds of log:

``run.mcap`` written by this project (`cmd_drake.rosbridge.topics`)
    ``/ekf/input`` holds, per filter update, the exact float64 measurement
    vector and torque command the in-loop filter read, and the metadata
    record ``cmd_drake.ekf`` its robot model, parameters and state after
    initialization: the replay starts from that state and performs the same
    updates, so its estimate is the in-loop one (``/ekf/estimate``) to the
    bit; ``summary.json``'s ``max_abs_difference_from_recorded`` says by how
    much it is not.
a CSV log with a header (`CSV_COLUMNS`)
    One row per sample: ``t`` (s; without it the rows are ``1 / --rate``
    apart from 0), ``theta_1 .. theta_n`` (the encoders: wheel angles
    relative to the body, rad; n sets the wheels, which must match the
    robot), ``p, q, r`` (the gyro, rad/s, body frame); optional ``a_x, a_y,
    a_z`` (the accelerometer's specific force, m/s^2: without them the
    filter runs on the gyro and encoders, its accelerometer rows skipped) and
    ``tau_1 .. tau_n`` (the torque command in effect, N m: the acceleration
    compensation; without them none).  The robot and the filter are the
    prototype's and the default `EkfParameters` at ``--rate``, or those of
    ``--scenario FILE.yaml``; the initial estimate is zero (or the
    scenario's).  The real robot's gyroscope log
    (``../shared/data/calibration/gyroscope_calibration_data.csv``: ``p, q, r,
    theta_1..4`` at 1 kHz, the body swinging freely with the wheels held)
    is such a log; ``--pendulum`` then also fits the swing (4.4.7,
    `cmd_drake.calibration.pendulum.fit_pendulum` on the encoders) and
    reports the filter's lean against the fit.

Each step's innovation is that of the filter's compiled step
(`EkfCore.step` with ``innovation``, on a copy of the state before the update), with
its covariance ``S`` and the consistency statistic ``NIS = y^T S^-1 y``
over the rows used (``dof`` of them; a consistent filter's NIS averages
``dof``, and 95 % of the steps lie below the chi-square 95 % quantile).

``--shadow`` (with ``--scenario``) runs the scenario's controller in shadow
mode (`shadow`): at each of its updates it reads the replayed estimate as
the loop would and the scenario's reference; what it would have commanded is
``shadow.csv`` (``t, tau_1..n``) and, for a ``run.mcap``, compared with the
recorded ``/cmd_torque``.

Outputs (into DIR, moved in only when everything is written): ``estimate.csv``
(``t`` and the 8-state estimate, the bias estimates and P's diagonal after
each step), ``innovations.csv`` (``t``, the innovation of each row, ``nis``,
``dof``), ``estimate.png``, ``nis.png`` and ``summary.json``.  A log that is
not an MCAP or a CSV, or lacks a column or topic, is one line naming it.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
from pathlib import Path

import numpy as np

from cmd_drake.errors import CmdError

__all__ = ["CSV_COLUMNS", "ReplayError", "add_parser", "read_csv_log", "read_mcap_log",
           "replay", "run"]

#: The CSV log's columns (module docstring); ``n`` the wheels, ``[...]`` optional.
CSV_COLUMNS = ("[t]", "theta_1..theta_n", "p", "q", "r", "[a_x, a_y, a_z]", "[tau_1..tau_n]")
#: The files a replay writes.
OUTPUTS = ("estimate.csv", "innovations.csv", "estimate.png", "nis.png", "summary.json")


class ReplayError(CmdError):
    """A log that cannot be replayed (one line naming the file and the field)."""


# -- logs --------------------------------------------------------------------------
class Log:
    """What a replay feeds the filter: the filter (``core``, ``s0``), and per
    update ``t`` (K), ``measurements`` (K x (n_w + 10), `measurement_layout`),
    ``torque`` (K x n_w or None); ``recorded`` ((times, estimates) of the
    in-loop filter, or None); ``commands`` ((times, torques) the in-loop
    controller commanded, or None); ``source`` (a description)."""

    def __init__(self, core, s0, t, measurements, torque, source, recorded=None):
        self.core, self.s0, self.t, self.measurements, self.torque = core, s0, t, \
            measurements, torque
        self.source, self.recorded = source, recorded
        self.commands = None    # (times in ns, commands) the in-loop controller gave


def _fail(path, message):
    raise ReplayError(f"{path}: {message}")


def read_mcap_log(path) -> Log:
    """The filter's inputs and starting state recorded in a ``run.mcap`` of this project."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    from cmd_drake.rosbridge.cdr import TYPESTORE
    path = Path(path)
    rows, est, commands, meta = [], [], [], {}
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            for _, channel, message in reader.iter_messages(
                    topics=["/ekf/input", "/ekf/estimate", "/cmd_torque"]):
                if channel.topic == "/ekf/input":
                    rows.append(message.data)
                elif channel.topic == "/cmd_torque":
                    commands.append((message.log_time, message.data))
                else:
                    est.append((message.log_time, message.data))
            f.seek(0)
            for record in make_reader(f).iter_metadata():
                meta[record.name] = dict(record.metadata)
    except (McapError, ValueError, EOFError, OSError, struct.error) as e:
        _fail(path, f"not a readable MCAP file ({' '.join(str(e).split()) or type(e).__name__})")
    if not rows:
        _fail(path, "/ekf/input: no messages (a run.mcap of a run with the EKF is needed)")
    if "cmd_drake.ekf" not in meta:
        _fail(path, "metadata cmd_drake.ekf: missing (the filter's parameters and state)")
    from pydrake.common.yaml import yaml_load_typed

    from cmd_drake.estimation.ekf import EkfCore
    from cmd_drake.estimation.ekf_parameters import EkfParameters
    from cmd_drake.params import CmdParameters
    record = meta["cmd_drake.ekf"]
    try:
        params = CmdParameters.from_yaml(record["params"])
        filt = yaml_load_typed(schema=EkfParameters, data=record["filter"])
        s0 = np.array([float(v) for v in json.loads(record["initial_state"])])
    except (KeyError, ValueError, RuntimeError, CmdError) as e:
        _fail(path, f"metadata cmd_drake.ekf: {' '.join(str(e).split())}")
    core = EkfCore(params, filt)
    if s0.shape != (core.size,):
        _fail(path, f"metadata cmd_drake.ekf: initial_state has {s0.size} numbers, the filter "
                    f"{core.size}")
    data = np.array([TYPESTORE.deserialize_cdr(r, "std_msgs/msg/Float64MultiArray").data
                     for r in rows])
    n = params.n_w
    if data.ndim != 2 or data.shape[1] != 2 * n + 11:
        _fail(path, f"/ekf/input: {data.shape[-1]} numbers a message, expected {2 * n + 11}")
    torque = data[:, n + 11:]
    recorded = None
    if est:
        values = np.array([TYPESTORE.deserialize_cdr(d, "std_msgs/msg/Float64MultiArray").data
                           for _, d in est])
        recorded = (np.array([t for t, _ in est], dtype=np.int64), values[:, :8])
    log = Log(core, s0, data[:, 0], data[:, 1:n + 11],
              None if np.all(np.isnan(torque)) else torque, f"MCAP {path.name}", recorded)
    if commands:
        log.commands = (np.array([t for t, _ in commands], dtype=np.int64), np.array(
            [TYPESTORE.deserialize_cdr(d, "std_msgs/msg/Float64MultiArray").data
             for _, d in commands]))
    return log


def read_csv_log(path, scenario=None, rate_hz: float = 1000.0) -> Log:
    """A CSV log (module docstring) with the filter of ``scenario`` (a `Scenario`,
    or the prototype's at ``rate_hz``)."""
    from cmd_drake.calibration import CalibrationError, read_csv_columns, read_csv_header
    from cmd_drake.estimation.ekf import EkfCore
    path = Path(path)
    try:
        header = [c.strip() for c in read_csv_header(path).strip().split(",")]
    except CalibrationError as e:
        raise ReplayError(str(e)) from None
    encoders = sorted((c for c in header if c.startswith("theta_") and c[6:].isdigit()),
                      key=lambda c: int(c[6:]))
    if not encoders:
        _fail(path, "theta_1..theta_n: missing (the encoder angles, rad); the columns are "
                    + ", ".join(CSV_COLUMNS))
    n = len(encoders)
    if encoders != [f"theta_{i + 1}" for i in range(n)]:
        _fail(path, f"theta_1..theta_{n}: the encoder columns must be numbered from 1 "
                    f"without gaps, got {', '.join(encoders)}")
    for name in ("p", "q", "r"):
        if name not in header:
            _fail(path, f"{name}: missing column (the gyro rates p, q, r in rad/s)")
    acc = [c for c in ("a_x", "a_y", "a_z") if c in header]
    if acc and len(acc) != 3:
        _fail(path, f"a_x, a_y, a_z: all three or none, got {', '.join(acc)}")
    taus = [f"tau_{i + 1}" for i in range(n)]
    has_tau = any(c in header for c in taus)
    if has_tau:
        missing = [c for c in taus if c not in header]
        if missing:
            _fail(path, f"{missing[0]}: missing column (tau_1..tau_{n}: all or none)")
    columns = (["t"] if "t" in header else []) + encoders + ["p", "q", "r"] + acc + \
        (taus if has_tau else [])
    try:
        data = read_csv_columns(path, columns, 2)
    except CalibrationError as e:
        raise ReplayError(str(e)) from None
    k = 0
    if "t" in header:
        t = data[:, 0]
        k = 1
        if not np.all(np.diff(t) > 0):
            _fail(path, "t: the times must increase from row to row")
    else:
        t = np.arange(len(data)) / float(rate_hz)
    enc, gyro = data[:, k:k + n], data[:, k + n:k + n + 3]
    k += n + 3
    accel = data[:, k:k + 3] if acc else np.full((len(data), 3), np.nan)
    k += 3 if acc else 0
    torque = data[:, k:k + n] if has_tau else None
    params, filt, x0 = _filter_of(scenario, rate_hz)
    if params.n_w != n:
        _fail(path, f"theta_1..theta_{n}: {n} encoders, the robot has {params.n_w} wheels")
    core = EkfCore(params, filt)
    s0 = core.initial_state(x0)
    meas = np.column_stack([enc, gyro, accel, t, t, t, t])
    if torque is not None:
        # the filter's update holds the command it is given for the next sample and
        # uses the one held before: give each update the next row's command
        s0[core.layout.tau] = torque[0]
        torque = np.vstack([torque[1:], torque[-1:]])
    return Log(core, s0, t + core.period, meas, torque, f"CSV {path.name}")


def _filter_of(scenario, rate_hz):
    """(robot, `EkfParameters`, initial estimate) of ``scenario``, or the prototype's."""
    from cmd_drake.estimation.ekf_parameters import EkfParameters
    from cmd_drake.params import CmdParameters
    if scenario is None:
        return CmdParameters.prototype(), EkfParameters(rate_hz=float(rate_hz)), None
    from cmd_drake.config.ekf import filter_parameters, initial_estimate
    config = scenario.estimator
    return (scenario.model_params, filter_parameters(config, scenario.model_params),
            initial_estimate(config, scenario.initial_state))


# -- the replay ----------------------------------------------------------------
def replay(log: Log) -> dict:
    """Feed the log through the filter: ``t`` (K, the sample times), ``estimate``
    (K x 8, after each step, at its sample time), ``bias`` (K x 2), ``P`` (K x 5),
    ``next`` (K x 8, the estimate held for the next update, what the loop reads),
    ``innovation`` (K x (n_w + 3), NaN where a step did not update), ``nis``
    and ``dof`` (K), ``status`` (K: 1 filtered, 0 ignored, -1 rejected)."""
    from cmd_drake.estimation.ekf_parameters import N_X
    from cmd_drake.estimation.kernels import ekf_update_held
    core, n = log.core, log.core.n_w
    L = core.layout
    s = log.s0.copy()
    k = len(log.t)
    out = {"t": log.measurements[:, n + 6].copy(), "estimate": np.empty((k, 8)),
           "bias": np.empty((k, 2)), "P": np.empty((k, N_X)), "next": np.empty((k, 8)),
           "innovation": np.full((k, n + 3), np.nan), "nis": np.full(k, np.nan),
           "dof": np.zeros(k, dtype=int), "status": np.zeros(k, dtype=int)}
    cov = L.P.start + (N_X + 1) * np.arange(N_X)
    has_tau = log.torque is not None
    no_tau = np.zeros(n)
    record = {}
    for j in range(k):
        m = log.measurements[j]
        tau = log.torque[j] if has_tau else no_tau
        # the innovation: the same compiled step on a copy (with the held
        # command, as the update uses it)
        copy = s.copy()
        held = copy[L.tau].copy() if has_tau else None
        record.clear()
        core.step(copy, m[n + 6], m[:n], m[n:n + 3], m[n + 3:n + 6], held, m[n + 7],
                  innovation=record)
        out["status"][j] = ekf_update_held(s, m, tau, has_tau, log.t[j], core.period, core._kc,
                                           core.W, core.pack_for(s))
        if record:
            y, S, active = record["y"], record["S"], record["active"]
            out["innovation"][j] = np.where(active, y, np.nan)
            ya = y[active]
            out["nis"][j] = float(ya @ np.linalg.solve(S[np.ix_(active, active)], ya))
            out["dof"][j] = int(active.sum())
        out["estimate"][j] = core.estimate(s)
        out["bias"][j] = s[L.b_p], s[L.b_q]
        out["P"][j] = s[cov]
        out["next"][j] = s[L.next]
    return out


def _nis_summary(result) -> dict:
    from scipy.stats import chi2
    ok = np.isfinite(result["nis"]) & (result["dof"] > 0)
    nis, dof = result["nis"][ok], result["dof"][ok]
    if not nis.size:
        return {"steps_with_innovation": 0}
    return {"steps_with_innovation": int(nis.size), "nis_mean": float(np.mean(nis)),
            "dof_mean": float(np.mean(dof)),
            "nis_mean_over_dof": float(np.mean(nis) / np.mean(dof)),
            "fraction_within_chi2_95": float(np.mean(nis <= chi2.ppf(0.95, dof)))}


def _recorded_difference(log: Log, result) -> dict:
    """The replayed estimate against the in-loop one at the recorded times: the
    in-loop estimate read at update time ``t_j`` is the one held after the
    update before (``next``), or the initial state's at the first."""
    if log.recorded is None:
        return {}
    times, values = log.recorded
    held = held_estimates(log, result)
    diffs = [np.max(np.abs(held[int(t)] - v)) for t, v in zip(times, values) if int(t) in held]
    if not diffs:
        return {"compared_with_recorded": 0}
    return {"compared_with_recorded": len(diffs),
            "max_abs_difference_from_recorded": float(np.max(diffs))}


#: Start of the window the pendulum swing is compared over (s): the filter's
#: lean converges from its initial estimate first.
PENDULUM_SETTLE_S = 0.5


def _pendulum(log: Log, result) -> dict:
    """The filter's lean against the fit of (4.4.7) to the encoders' swing, from
    `PENDULUM_SETTLE_S` on.  Without an accelerometer the absolute lean is not
    observed (only its changes, by the gyro and the encoders), so the mean
    offset between the two is removed and reported (``lean_offset_rad``)."""
    from cmd_drake.calibration.pendulum import fit_pendulum
    n = log.core.n_w
    ok = result["status"] >= 0
    t = result["t"][ok]
    theta = -log.measurements[ok, :n].mean(axis=1)      # swing angle from the encoders
    fit = fit_pendulum(theta, float(np.median(np.diff(t))))
    window = t >= t[0] + PENDULUM_SETTLE_S
    lean = result["estimate"][ok, 3][window]
    fitted = fit["fitted"][window]
    offset = float(np.mean(lean - fitted))
    e = lean - fitted - offset
    swing = fitted - np.mean(fitted)
    return {"samples": int(window.sum()), "window_start_s": float(t[window][0]),
            "fit_percent": fit["fit_percent"],
            "natural_frequency_rad_s": math.sqrt(fit["w2"]),
            "lean_offset_rad": offset,
            "rms_lean_minus_fit_rad": float(np.sqrt(np.mean(e ** 2))),
            "max_abs_lean_minus_fit_rad": float(np.max(np.abs(e))),
            "rms_swing_rad": float(np.sqrt(np.mean(swing ** 2))),
            "lean_fit_correlation": float(np.corrcoef(lean, fitted)[0, 1]),
            "_series": (t[window], fitted + offset)}


def held_estimates(log: Log, result) -> dict:
    """The estimate a reader of the filter sees at each update time (ns -> 8):
    the one held after the update before it (the initial state's at the first)."""
    from cmd_drake.rosbridge.topics import stamp_ns
    held = dict(zip(stamp_ns(log.t + log.core.period).tolist(), result["next"]))
    held.setdefault(int(stamp_ns(log.t[0])), log.s0[log.core.layout.next])
    return held


def shadow(log: Log, result, scenario) -> dict:
    """The scenario's controller in shadow mode: at each of its update times
    ``k T`` it reads the replayed estimate (as the loop reads it) and the
    scenario's reference, and what it would command is kept; nothing acts.
    Returns ``t`` (M) and ``tau`` (M x n_w, held from ``t``)."""
    from cmd_drake.rosbridge.topics import stamp_ns
    model = scenario.model_params
    controller, _ = scenario.controller.make_controller(model, scenario.reference)
    source = scenario.reference.make_source(model) if scenario.reference is not None else None
    period = float(getattr(controller, "period", 0.0) or 0.0)
    if not period > 0:
        raise ReplayError(f"--shadow: the {scenario.controller.type} controller is not a "
                          f"discrete controller with a period")
    held = held_estimates(log, result)
    ctx = controller.CreateDefaultContext()
    sctx = source.CreateDefaultContext() if source is not None else None
    state_in, ref_in = controller.GetInputPort("state"), controller.GetInputPort("reference")
    ff_in = controller.GetInputPort("feedforward") if controller.HasInputPort("feedforward") \
        else None
    out = controller.GetOutputPort("wheel_torques")
    controller.ExecuteInitializationEvents(ctx)
    times, taus = [], []
    k = 0
    while True:
        t = k * period
        key = int(stamp_ns(t))
        if key not in held:
            break
        ctx.SetTime(t)
        state_in.FixValue(ctx, held[key])
        if sctx is not None:
            sctx.SetTime(t)
            ref_in.FixValue(ctx, source.get_output_port(0).Eval(sctx))
            if ff_in is not None:
                ff_in.FixValue(ctx, source.GetOutputPort("feedforward").Eval(sctx))
        else:
            ref_in.FixValue(ctx, np.zeros(8))
        ctx.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(ctx))
        times.append(t)
        taus.append(np.array(out.Eval(ctx), dtype=float))
        k += 1
    return {"t": np.array(times), "tau": np.array(taus).reshape(len(times), log.core.n_w)}


def _shadow_summary(log: Log, shadowed, controller_type: str) -> dict:
    from cmd_drake.rosbridge.topics import stamp_ns
    tau = shadowed["tau"]
    s = {"controller": controller_type, "steps": int(len(tau)),
         "max_abs_tau_Nm": float(np.max(np.abs(tau))) if tau.size else None}
    if log.commands is not None and tau.size:
        recorded = dict(zip(log.commands[0].tolist(), log.commands[1]))
        diffs = [np.max(np.abs(recorded[k] - row)) for k, row in
                 zip(stamp_ns(shadowed["t"]).tolist(), tau) if k in recorded]
        if diffs:
            s["compared_with_recorded"] = len(diffs)
            s["max_abs_difference_from_recorded_Nm"] = float(np.max(diffs))
    return s


def _write(d: Path, log: Log, result, summary, pendulum) -> None:
    n = log.core.n_w
    est = np.column_stack([result["t"], result["estimate"], result["bias"], result["P"]])
    header = ["t", "x", "y", "phi", "theta_p", "vx", "vy", "dphi", "dtheta_p", "b_p", "b_q",
              "P_theta_p", "P_vx", "P_vy", "P_b_p", "P_b_q"]
    np.savetxt(d / "estimate.csv", est, delimiter=",", header=",".join(header), comments="",
               fmt="%.17g")
    inn = np.column_stack([result["t"], result["innovation"], result["nis"], result["dof"]])
    header = (["t"] + [f"y_theta_{i + 1}" for i in range(n)] + ["y_acc_y", "y_acc_z",
                                                                "y_pseudo", "nis", "dof"])
    np.savetxt(d / "innovations.csv", inn, delimiter=",", header=",".join(header),
               comments="", fmt="%.17g")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(8, 6))
    axes = fig.subplots(3, 1, sharex=True)
    axes[0].plot(result["t"], result["estimate"][:, 3], label="EKF")
    if pendulum is not None:
        t, fitted = pendulum["_series"]
        axes[0].plot(t, fitted, "--", label="pendulum fit (4.4.7) + offset")
    axes[0].set_ylabel(r"$\theta_p$ (rad)")
    axes[0].legend(loc="upper right")
    axes[1].plot(result["t"], result["estimate"][:, 4:6])
    axes[1].set_ylabel("vx, vy (m/s)")
    axes[2].plot(result["t"], result["bias"])
    axes[2].set_ylabel(r"$b_p, b_q$ (rad/s)")
    axes[2].set_xlabel("t (s)")
    fig.suptitle(f"replay of {log.source}")
    FigureCanvasAgg(fig).print_png(str(d / "estimate.png"))
    fig = Figure(figsize=(8, 3.5))
    ax = fig.subplots()
    ax.semilogy(result["t"], np.maximum(result["nis"], 1e-12), ".", ms=1.5, label="NIS")
    ax.plot(result["t"], np.maximum(result["dof"], 1), label="dof")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("NIS")
    ax.legend(loc="upper right")
    FigureCanvasAgg(fig).print_png(str(d / "nis.png"))
    with open(d / "summary.json", "w") as f:
        json.dump(summary, f, indent=2, allow_nan=False)


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items() if not k.startswith("_")}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def run_replay(log_path, out_dir, scenario=None, rate_hz: float = 1000.0,
               pendulum: bool = False, shadow_controller: bool = False) -> dict:
    """Read ``log_path`` (MCAP or CSV), replay it (with ``shadow_controller``,
    also the ``scenario``'s controller in shadow mode, `shadow`) and write the
    outputs into ``out_dir`` (all or nothing); returns the summary."""
    from cmd_drake.fileio import OutputPathError, check_output_dir, staging_dir
    out_dir = check_output_dir(out_dir, "--out")
    if shadow_controller and scenario is None:
        raise ReplayError("--shadow: needs --scenario FILE.yaml (the controller and its "
                          "reference)")
    path = Path(log_path)
    if not path.is_file():
        _fail(path, "no such file" if not path.exists() else "not a file")
    with open(path, "rb") as f:
        head = f.read(8)
    if head.startswith(b"\x89MCAP"):
        log = read_mcap_log(path)
    elif path.suffix.lower() == ".csv":
        log = read_csv_log(path, scenario, rate_hz)
    else:
        _fail(path, "not an MCAP file (no MCAP magic) nor a .csv log")
    result = replay(log)
    ok = result["status"]
    summary = {"log": str(path), "source": log.source, "n_w": log.core.n_w,
               "filter_rate_hz": 1.0 / log.core.period, "samples": int(len(ok)),
               "steps_filtered": int(np.sum(ok == 1)), "steps_ignored": int(np.sum(ok == 0)),
               "steps_rejected": int(np.sum(ok == -1)),
               "torque_command": log.torque is not None,
               "final_estimate": [float(v) for v in result["estimate"][-1]],
               **_nis_summary(result), **_recorded_difference(log, result)}
    pend = _pendulum(log, result) if pendulum else None
    if pend is not None:
        summary["pendulum"] = _clean(pend)
    names = list(OUTPUTS)
    shadowed = None
    if shadow_controller:
        shadowed = shadow(log, result, scenario)
        summary["shadow"] = _shadow_summary(log, shadowed, scenario.controller.type)
        names.insert(2, "shadow.csv")
    summary["files"] = names
    summary = _clean(summary)
    tmp = staging_dir(out_dir, "--out")
    try:
        _write(tmp, log, result, summary, pend)
        if shadowed is not None:
            np.savetxt(tmp / "shadow.csv", np.column_stack([shadowed["t"], shadowed["tau"]]),
                       delimiter=",", comments="", fmt="%.17g", header=",".join(
                           ["t"] + [f"tau_{i + 1}" for i in range(log.core.n_w)]))
        out_dir.mkdir(parents=True, exist_ok=True)
        for name in names:
            os.replace(tmp / name, out_dir / name)
    except OSError as e:
        raise OutputPathError(f"--out: cannot write {out_dir}: {e.strerror or e}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return summary


# -- the command -------------------------------------------------------------------
def add_parser(sub):
    """``cmd-drake replay LOG --out DIR`` on the subparsers ``sub``."""
    p = sub.add_parser(
        "replay", help="feed a recorded run.mcap or a CSV log through the EKF",
        description="Feed the sensor readings and torque commands of LOG (a run.mcap this "
                    "project wrote, or a CSV log with the columns t, theta_1..theta_n, p, q, "
                    "r and optionally a_x, a_y, a_z, tau_1..tau_n) through the EKF and write "
                    "estimate.csv, innovations.csv (with the NIS), estimate.png, nis.png and "
                    "summary.json into DIR (docs/api/guide/robot.md).")
    p.add_argument("log", metavar="LOG", help="run.mcap or a CSV log")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.add_argument("--scenario", metavar="FILE.yaml", default=None,
                   help="a CSV log's robot and filter: those of this scenario (default: the "
                        "prototype and the default filter)")
    p.add_argument("--rate", metavar="HZ", type=float, default=1000.0,
                   help="a CSV log's sample rate without a t column, and the filter's rate "
                        "without --scenario (default 1000)")
    p.add_argument("--shadow", action="store_true",
                   help="also run the controller of --scenario in shadow mode on the replayed "
                        "estimate: what it would have commanded (shadow.csv)")
    p.add_argument("--pendulum", action="store_true",
                   help="the log is a free pendulum swing with the wheels held: fit (4.4.7) "
                        "to the encoders and report the filter's lean against the fit")
    return p


def run(args) -> int:
    """``cmd-drake replay``: replay, print a short report."""
    scenario = None
    if args.scenario is not None:
        from cmd_drake.scenario import load_scenario
        from cmd_drake.scenarios_index import resolve_scenario
        scenario = load_scenario(resolve_scenario(args.scenario))
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise ReplayError(f"--rate: must be a positive number, got {args.rate!r}")
    s = run_replay(args.log, Path(args.out), scenario, args.rate, args.pendulum, args.shadow)
    lines = [f"replayed {s['source']}: {s['samples']} samples, {s['steps_filtered']} filtered"]
    if "nis_mean" in s:
        lines.append(f"  NIS mean {s['nis_mean']:.3g} over {s['dof_mean']:.3g} rows a step "
                     f"({100 * s['fraction_within_chi2_95']:.1f} % within chi2 95 %)")
    if "max_abs_difference_from_recorded" in s:
        lines.append(f"  against the recorded estimate: max |difference| "
                     f"{s['max_abs_difference_from_recorded']:.3g} over "
                     f"{s['compared_with_recorded']} samples")
    if "shadow" in s:
        sh = s["shadow"]
        line = f"  shadow {sh['controller']}: {sh['steps']} commands, max |tau| " \
               f"{sh['max_abs_tau_Nm']:.4f} N m"
        if "max_abs_difference_from_recorded_Nm" in sh:
            line += (f", max |difference| from the recorded "
                     f"{sh['max_abs_difference_from_recorded_Nm']:.3g} N m")
        lines.append(line)
    if "pendulum" in s:
        p = s["pendulum"]
        lines.append(f"  pendulum: lean - fit rms {p['rms_lean_minus_fit_rad']:.4f} rad from "
                     f"{p['window_start_s']:g} s (swing rms {p['rms_swing_rad']:.4f} rad, "
                     f"correlation {p['lean_fit_correlation']:.4f}, offset "
                     f"{p['lean_offset_rad']:.3f} rad)")
    lines.append(f"wrote {args.out}/: {', '.join(s['files'])}")
    print("\n".join(lines))
    return 0
