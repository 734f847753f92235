"""The EKF in the loop on a random drive back to its start (thesis 4.6, Fig 4.20).

The thesis' experiment: random movements in all states for ~48 s, ending
where they began, to measure the dead-reckoning drift (0.073 m on the
prototype over 68 s).  Here the LQR tracks a random drive
(`RandomDriveReference`, drawn with the sensors from the run's seed) closed
on the EKF's estimate (plant -> encoders, gyroscope, accelerometer at 1 kHz
-> EKF -> controller), and the figure shows
position, heading, velocity, pitch, the gyro-bias estimates against the
true biases and the covariance diagonal, like Fig 4.20::

    python examples/estimation.py                    # 60 s, into out/examples/estimation
    python examples/estimation.py --faults           # with sensor faults on the way
    python examples/estimation.py --benchmark        # also: ground truth vs EKF speed
    python examples/estimation.py --smoke --out /tmp/est   # a short headless run (tests)

``--faults`` adds, 10 s apart from t = 5 s, a 100 ms encoder dropout, a
0.05 rad/s gyro bias step about p_x, 1 s of accelerometer vibration bursts, a
0.5 s stuck accelerometer, a stuck encoder and 10 ms of NaN gyro readings
(`cmd_drake.systems.faults`), and reports what the filter skipped, rejected,
gated and reset.  ``benchmarks/bench_estimation.py`` is the full benchmark.

The same loop from the command line: ``cmd-drake run diagrams/balance_ekf.yaml``
(or any scenario with ``--estimator ekf``).
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from cmd_drake.config.ekf import EkfEstimatorConfig
from cmd_drake.config.lqr import LqrControllerConfig
from cmd_drake.config.random_drive import RandomDriveReference
from cmd_drake.estimation.ekf import EkfCore
from cmd_drake.estimation.ekf_parameters import EkfParameters
from cmd_drake.scenario import Scenario
from cmd_drake.systems.faults import SensorFault


def fault_list(duration: float):
    """The ``--faults`` set, scheduled 10 s apart from t = 5 s (those that fit)."""
    faults = [SensorFault(type="encoder_dropout", duration_s=0.1),
              SensorFault(type="gyro_bias_step", magnitude=0.05, axis=0),
              SensorFault(type="accelerometer_vibration", duration_s=1.0, magnitude=5.0),
              SensorFault(type="stuck", sensor="accelerometer", duration_s=0.5),
              SensorFault(type="stuck", sensor="encoders", channels=[0], duration_s=0.5),
              SensorFault(type="non_finite", sensor="gyroscope", duration_s=0.01)]
    out = []
    for k, f in enumerate(faults):
        f.start_s = (5.0 + 10.0 * k) if duration >= 20.0 else duration * (k + 1) / 8.0
        out.append(f)
    return out


def scenario(duration: float, seed: int, estimator: str = "ekf", faults=()) -> Scenario:
    """The random drive as a scenario (upright start at the origin)."""
    return Scenario(name="estimation_drive", duration=duration,
                    controller=LqrControllerConfig(),
                    reference=RandomDriveReference(duration_s=duration),
                    estimator=None if estimator == "none" else EkfEstimatorConfig(faults=list(faults)),
                    random_seed=seed,
                    description="LQR on a random drive back to the start")


def ekf_step_time_us(n: int = 3000) -> float:
    """Wall time of one `EkfCore.step` (default parameters, model compensation;
    ``benchmarks/bench_estimation.py`` times it in the loop's configuration)."""
    from cmd_drake.params import CmdParameters
    core = EkfCore(CmdParameters.prototype(), EkfParameters())
    s = core.initial_state()
    rng = np.random.default_rng(0)
    enc = np.zeros(4)
    acc = np.array([0.0, 0.0, 9.81])
    core.step(s, 0.0, enc, np.zeros(3), acc, np.zeros(4))
    readings = rng.normal(0, 1e-3, (n, 3))
    t0 = time.perf_counter()
    for k in range(1, n):
        core.step(s, k * 1e-3, enc + 1e-4 * k, readings[k], acc + readings[k], np.zeros(4))
    return (time.perf_counter() - t0) / (n - 1) * 1e6


def plot(result, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t, x = result.times, result.states
    est = result.estimation
    xh = est["estimated_state"]
    fig, ax = plt.subplots(6, 1, figsize=(8, 13), sharex=True)
    for i, name in ((0, "x"), (1, "y")):
        ax[0].plot(t, x[:, i], label=f"{name}")
        ax[0].plot(t, xh[:, i], "--", label=f"{name} estimate")
    ax[0].set_ylabel("position (m)")
    ax[1].plot(t, x[:, 2], label="phi")
    ax[1].plot(t, xh[:, 2], "--", label="phi estimate")
    ax[1].set_ylabel("heading (rad)")
    for i, name in ((4, "vx"), (5, "vy")):
        ax[2].plot(t, x[:, i], label=name)
        ax[2].plot(t, xh[:, i], "--", label=f"{name} estimate")
    ax[2].set_ylabel("velocity (m/s)")
    ax[3].plot(t, x[:, 3], label="theta_p")
    ax[3].plot(t, xh[:, 3], "--", label="theta_p estimate")
    ax[3].set_ylabel("pitch (rad)")
    bt = est["true_gyro_bias_filter_frame"]
    for i, name in ((0, "b_p"), (1, "b_q")):
        ax[4].plot(t, bt[:, i], label=f"{name} true")
        ax[4].plot(t, est["bias_estimates"][:, i], "--", label=f"{name} estimate")
    lim = 3.0 * float(np.max(np.abs(bt[:, :2]))) + 1e-3    # past the first-steps transient
    ax[4].set_ylim(-lim, lim)
    ax[4].set_ylabel("gyro bias (rad/s)")
    for i, name in ((0, "Var(theta_p)"), (3, "Var(b_p)"), (4, "Var(b_q)")):
        ax[5].semilogy(t, est["covariance"][:, i], label=name)
    ax[5].set_ylabel("variance")
    ax[5].set_xlabel("t (s)")
    for a in ax:
        a.legend(fontsize=7, ncol=4, loc="upper right")
        a.grid(alpha=0.3)
    s = result.summary
    fig.suptitle(f"EKF on a {s['duration_s']:.0f} s random drive: dead-reckoning error "
                 f"{s['final_position_estimate_error_m'] * 1000:.1f} mm, pitch RMS error "
                 f"{s['rms_theta_p_estimate_error_rad']:.1e} rad")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    from cmd_drake.runner import run_scenario
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="simulated time (s)")
    parser.add_argument("--seed", type=int, default=0, help="the run's seed (drive and sensors)")
    parser.add_argument("--out", default="out/examples/estimation", help="output folder")
    parser.add_argument("--benchmark", action="store_true",
                        help="also run the ground-truth loop and time the EKF step")
    parser.add_argument("--faults", action="store_true",
                        help="inject sensor faults along the drive")
    parser.add_argument("--smoke", "--headless", action="store_true", dest="smoke",
                        help="a short run (3 s) for tests")
    args = parser.parse_args(argv)
    duration = 3.0 if args.smoke else args.duration
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    faults = fault_list(duration) if args.faults else []
    result = run_scenario(scenario(duration, args.seed, faults=faults), plots=False)
    s = result.summary
    x = result.states
    path_m = float(np.sum(np.hypot(np.diff(x[:, 0]), np.diff(x[:, 1]))))
    report = {
        "duration_s": s["duration_s"], "path_length_m": path_m,
        "yaw_range_rad": float(np.ptp(x[:, 2])), "upright": s["upright"],
        "final_distance_from_start_m": float(np.hypot(*x[-1, :2])),
        "final_position_estimate_error_m": s["final_position_estimate_error_m"],
        "thesis_prototype_drift_m": 0.073,
        "rms_theta_p_estimate_error_rad": s["rms_theta_p_estimate_error_rad"],
        "final_gyro_bias_estimate_error_rad_s": s["final_gyro_bias_estimate_error_rad_s"],
        "true_gyro_bias_rad_s": [float(v) for v in
                                 result.estimation["true_gyro_bias_filter_frame"][-1, :2]],
        "realtime_factor_ekf": s["realtime_factor"],
        "faults": [f"{f.type} at {f.start_s:g} s" for f in faults],
        "ekf_rejected_readings": s["ekf_rejected_readings"],
        "ekf_encoder_updates_skipped": s["ekf_encoder_updates_skipped"],
        "ekf_accelerometer_updates_skipped": s["ekf_accelerometer_updates_skipped"],
        "ekf_encoder_rows_gated": s["ekf_encoder_rows_gated"],
        "ekf_bias_resets": s["ekf_bias_resets"],
    }
    if args.benchmark:
        truth = run_scenario(scenario(duration, args.seed, estimator="none"), plots=False)
        report["realtime_factor_ground_truth"] = truth.summary["realtime_factor"]
        report["ekf_step_us"] = ekf_step_time_us()
    for key, value in report.items():
        print(f"  {key:36s} {value}")
    plot(result, out / "estimation.png")
    (out / "estimation.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {out / 'estimation.png'} and {out / 'estimation.json'}")


if __name__ == "__main__":
    main()
