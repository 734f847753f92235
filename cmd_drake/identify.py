"""``cmd-drake identify LOG --out DIR``: the robot's parameters from a recorded run.

The fit is `cmd_drake.calibration.identify.identify` (pure math); this
module reads the log into its `IdentificationData` and writes the result.
Three kinds of log, all written by this project:

``log.npz`` of ``cmd-drake run``
    ``t``, ``x`` (the logged state: lean ``theta_p``, rates ``dphi`` and
    ``dtheta_p``), ``wheel_angles`` (the encoders are these minus the lean)
    and ``tau`` (the torque held from each sample).  The body velocities
    are not read: the fit rebuilds them from the wheels.
``log.csv`` of ``cmd-drake run``
    The same columns: ``t, theta_p, dphi, dtheta_p, theta_1..theta_n,
    tau_1..tau_n``.
``run.mcap`` (a run with ``estimator: ekf``)
    The sensors: the encoder angles of every filter update (``/ekf/input``,
    read with `cmd_drake.rosbridge.replay.read_mcap_log`), the torque
    commands (``/cmd_torque``, each held until the next) and the filter's
    lean and bias-corrected pitch and yaw rates (``/ekf/estimate``,
    interpolated to the sample times; the rates shifted back by the whole
    samples they lag the raw gyro of ``/ekf/input``).  The nominal model is the one the
    filter ran with (metadata ``cmd_drake.ekf``).

The nominal model (the fit's start and every field it does not fit) is
``--model FILE.yaml`` (a `CmdParameters` YAML), else the MCAP's, else the
prototype.  A log that lacks what the fit needs is one line naming it (exit
2, nothing written).  Outputs (into DIR, all or nothing): ``model.yaml``
(the identified `CmdParameters`: the mapping a scenario's ``model:``
takes), ``identification.json`` (estimates, 1-sigma, 95 % intervals,
what is not excited, the base parameters, the singular values) and
``set_model.txt`` (the ``--set model.NAME=VALUE`` overrides of the fitted
parameters).
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from cmd_drake.errors import CmdError

__all__ = ["IdentifyError", "OUTPUTS", "add_parser", "read_log", "run", "run_identify"]

#: The files ``cmd-drake identify`` writes.
OUTPUTS = ("model.yaml", "identification.json", "set_model.txt")
#: The columns of a CSV log (``n`` the wheels).
CSV_COLUMNS = ("t", "theta_p", "dphi", "dtheta_p", "theta_1..theta_n", "tau_1..tau_n")


class IdentifyError(CmdError):
    """A log or a model that cannot be identified from (one line)."""


def add_parser(sub):
    """``cmd-drake identify LOG --out DIR`` on the subparsers ``sub``."""
    p = sub.add_parser(
        "identify", help="fit the robot's uncertain parameters to a recorded run",
        description="Fit m_p, h_p, the pendulum's inertias, the friction coefficients and r_w "
                    "to LOG (log.npz or log.csv of cmd-drake run, or a run.mcap of a run with "
                    "the EKF) and write model.yaml (usable as a scenario's model:), "
                    "identification.json (estimates, confidence intervals, the parameters "
                    "the run does not excite) and set_model.txt into DIR "
                    "(docs/api/guide/robot.md).")
    p.add_argument("log", metavar="LOG", help="log.npz, log.csv or run.mcap")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.add_argument("--model", metavar="FILE.yaml", default=None,
                   help="the nominal model (CmdParameters YAML; default: the MCAP's filter "
                        "model, else the prototype)")
    p.add_argument("--window", metavar="S", type=float, default=0.01,
                   help="Savitzky-Golay smoothing window of the encoders and rates (s, "
                        "default 0.01; wider for noisy sensors)")
    return p


def _fail(path, message):
    raise IdentifyError(f"{path}: {message}")


def read_log(path):
    """(`IdentificationData`, the log's nominal `CmdParameters` or None) of ``path``."""
    from cmd_drake.calibration.identify import IdentificationData
    path = Path(path)
    if not path.is_file():
        _fail(path, "no such file" if not path.exists() else "not a file")
    with open(path, "rb") as f:
        head = f.read(8)
    if head.startswith(b"\x89MCAP"):
        return _read_mcap(path)
    if head.startswith(b"PK"):
        cols = _read_npz(path)
    elif path.suffix.lower() == ".csv":
        cols = _read_csv(path)
    else:
        _fail(path, "not a log.npz, log.csv or run.mcap of this project")
    t, x3, x6, x7, wheels, tau, steps = cols
    if len(t) < 2 or not np.all(np.diff(t) > 0):
        _fail(path, "t: the times must increase from sample to sample")
    return IdentificationData(t=t, theta_p=x3, dtheta_p=x7, dphi=x6,
                              encoders=wheels - x3[:, None], tau=tau, source=str(path),
                              tau_steps=steps), None


def _read_npz(path):
    try:
        d = np.load(path, allow_pickle=False)
        keys = set(d.files)
    except (OSError, ValueError, EOFError) as e:
        _fail(path, f"not a readable .npz ({' '.join(str(e).split())})")
    need = {"t": "the sample times", "x": "the logged state", "wheel_angles": "the wheel angles",
            "tau": "the torque in effect at each sample"}
    for k, why in need.items():
        if k not in keys:
            _fail(path, f"{k}: missing ({why}; a log.npz of cmd-drake run has it)")
    try:
        t, x, wheels, tau = (np.asarray(d[k], dtype=float) for k in need)
    except (ValueError, TypeError) as e:
        _fail(path, f"not numeric ({' '.join(str(e).split())})")
    if x.ndim != 2 or x.shape[1] != 8:
        _fail(path, f"x: {x.shape} values, expected N x 8 (the state)")
    if wheels.ndim != 2 or tau.shape != wheels.shape or len(t) != len(x) or len(x) != len(tau):
        _fail(path, f"wheel_angles, tau: shapes {wheels.shape}, {tau.shape} do not match "
                    f"{len(t)} samples of the same wheels")
    steps = None
    if {"tau_t", "tau_control"} <= keys:      # the commands at the control rate
        tc, cmd = np.asarray(d["tau_t"], dtype=float), np.asarray(d["tau_control"], dtype=float)
        if cmd.shape == (len(tc), wheels.shape[1]) and len(tc) and tc[0] <= t[0] + 1e-9:
            steps = (tc, cmd)
    return t, x[:, 3], x[:, 6], x[:, 7], wheels, tau, steps


def _read_csv(path):
    from cmd_drake.calibration import CalibrationError, read_csv_columns, read_csv_header
    try:
        header = [c.strip() for c in read_csv_header(path).strip().split(",")]
    except CalibrationError as e:
        raise IdentifyError(str(e)) from None
    wheels = sorted((c for c in header if c.startswith("theta_") and c[6:].isdigit()),
                    key=lambda c: int(c[6:]))
    for name, why in (("t", "the sample times, s"), ("theta_p", "the lean, rad"),
                      ("dphi", "the yaw rate, rad/s"), ("dtheta_p", "the pitch rate, rad/s")):
        if name not in header:
            _fail(path, f"{name}: missing column ({why}); the columns are "
                        + ", ".join(CSV_COLUMNS))
    if not wheels:
        _fail(path, "theta_1..theta_n: missing (the wheel angles, rad); the columns are "
                    + ", ".join(CSV_COLUMNS))
    n = len(wheels)
    if wheels != [f"theta_{i + 1}" for i in range(n)]:
        _fail(path, f"theta_1..theta_{n}: must be numbered from 1 without gaps")
    taus = [f"tau_{i + 1}" for i in range(n)]
    missing = [c for c in taus if c not in header]
    if missing:
        _fail(path, f"{missing[0]}: missing column (the torques tau_1..tau_{n}, N m: the "
                    f"dynamics need them)")
    try:
        data = read_csv_columns(path, ["t", "theta_p", "dphi", "dtheta_p"] + wheels + taus, 2)
    except CalibrationError as e:
        raise IdentifyError(str(e)) from None
    return (data[:, 0], data[:, 1], data[:, 2], data[:, 3], data[:, 4:4 + n], data[:, 4 + n:],
            None)


def _read_mcap(path):
    from cmd_drake.calibration import CalibrationError
    from cmd_drake.calibration.identify import sensor_data
    from cmd_drake.rosbridge.replay import ReplayError, read_mcap_log
    try:
        log = read_mcap_log(path)
    except ReplayError as e:
        raise IdentifyError(str(e)) from None
    if log.recorded is None:
        _fail(path, "/ekf/estimate: no messages (the filter's lean and rates)")
    if log.commands is None:
        _fail(path, "/cmd_torque: no messages (the torque commands)")
    te, est = log.recorded
    tc, cmd = log.commands
    try:
        data = sensor_data(log.measurements, log.core.n_w, np.asarray(te, dtype=float) * 1e-9,
                           est, np.asarray(tc, dtype=float) * 1e-9, cmd, source=str(path))
    except CalibrationError as e:
        raise IdentifyError(str(e)) from None
    return data, log.core.params


def run_identify(log_path, out_dir, model_path=None, window_s: float = 0.01):
    """Read ``log_path``, fit, write the outputs into ``out_dir`` (all or
    nothing); returns the `Identification`."""
    from cmd_drake.calibration import CalibrationError
    from cmd_drake.calibration.identify import identify
    from cmd_drake.errors import ParameterError
    from cmd_drake.fileio import OutputPathError, check_output_dir, staging_dir
    from cmd_drake.params import CmdParameters
    out_dir = check_output_dir(out_dir, "--out")
    if not (isinstance(window_s, float) and math.isfinite(window_s) and window_s > 0):
        raise IdentifyError(f"--window: must be a positive number of seconds, got {window_s!r}")
    nominal = None
    if model_path is not None:
        try:
            nominal = CmdParameters.load(model_path)
        except ParameterError as e:
            raise IdentifyError(f"--model: {e}") from None
    data, log_params = read_log(log_path)
    nominal = nominal or log_params or CmdParameters.prototype()
    try:
        result = identify(data, nominal, window_s=window_s)
    except CalibrationError as e:
        raise IdentifyError(str(e)) from None
    summary = {"log": str(log_path), **result.summary()}
    overrides = "".join(f"--set model.{k}={result.estimates[k]!r}\n"
                        for k in result.estimates if result.excited[k])
    tmp = staging_dir(out_dir, "--out")
    try:
        (tmp / "model.yaml").write_text(result.params.to_yaml())
        (tmp / "identification.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
        (tmp / "set_model.txt").write_text(overrides)
        out_dir.mkdir(parents=True, exist_ok=True)
        for name in OUTPUTS:
            os.replace(tmp / name, out_dir / name)
    except OSError as e:
        raise OutputPathError(f"--out: cannot write {out_dir}: {e.strerror or e}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return result


def run(args) -> int:
    """``cmd-drake identify``: fit, print the table, write DIR."""
    from cmd_drake.calibration.identify import PARAMETERS
    result = run_identify(args.log, args.out, args.model, args.window)
    print(f"  {'parameter':<8} {'nominal':>12} {'identified':>12} {'95% interval':>27}")
    for k in PARAMETERS:
        e, s = result.estimates[k], result.std[k]
        ci = (f"[{e - 1.96 * s:.5g}, {e + 1.96 * s:.5g}]" if result.excited[k]
              else "not excited")
        print(f"  {k:<8} {result.nominal[k]:>12.5g} {e:>12.5g} {ci:>27}")
    if result.unexcited():
        print(f"not excited by this run (kept at the nominal value): "
              f"{', '.join(result.unexcited())}")
    print(f"wrote {args.out}: {', '.join(OUTPUTS)}")
    return 0
