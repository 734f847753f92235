"""Thesis chapter 5 figures: the PFL square-wave response and the three backstepping controllers.

Reproduces, in the thesis' panel layout,

* Fig 5.1: the partially feedback linearised CMD with each of w a 0.25 Hz unit
  square wave (triangular vx, dphi, dtheta_p; unbounded vy; wheel torques);
* Fig 5.7: body-frame velocity control to (vx, vy, dphi) = (1, 1, 4)
  (``diagrams/body_velocity.yaml``);
* Fig 5.10: inertial-frame velocity control to (dx, dy, dphi) = (1, 1, 6)
  (``diagrams/inertial_velocity.yaml``), with the RMS velocity error of the
  limit cycle (thesis: 4.1 %);
* Fig 5.13: global position control to (2, 2, 2 pi) (``diagrams/position.yaml``).

::

    python examples/backstepping_figures.py                  # all, into out/examples/backstepping
    python examples/backstepping_figures.py --figure 5.10    # one figure
    python examples/backstepping_figures.py --smoke          # short runs (tests)

The same closed loops from the command line: ``cmd-drake run diagrams/body_velocity.yaml``.
"""

import argparse
import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from cmd_drake.control.backstepping_law import DIAGNOSTICS, LAW_STATE
from cmd_drake.diagram import build, simulate
from cmd_drake.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
DIAGRAMS = REPO / "diagrams"
FIGURES = ("5.1", "5.7", "5.10", "5.13")


def _inertial(x):
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    return c * x[:, 4] - s * x[:, 5], s * x[:, 4] + c * x[:, 5]


def _finish(fig, axes, path):
    for ax in np.ravel(axes):
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small", loc="best")
    for ax in np.ravel(axes)[-2:]:
        ax.set_xlabel("t (s)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


class _Run:
    """A run's logs at the control updates (`RunResult.per_update`), with the
    backstepping law's state (``law``: what the update at t_k read) and
    diagnostics (``diag``) by column name."""

    def __init__(self, result):
        u = result.per_update()
        self.t, self.x, self.tau = u["t"], u["x"], u["tau"]
        self._law, self._diag = u["law_state_before"], u["diagnostics"]
        self.realtime_factor = result.summary["realtime_factor"]

    def law(self, name):
        return self._law[:, LAW_STATE.index(name)]

    def diag(self, name):
        return self._diag[:, DIAGNOSTICS.index(name)]


def figure_5_1(out, duration):
    scenario = load_scenario(DIAGRAMS / "pfl_square_wave.yaml").replace(duration=duration)
    run = simulate(build(scenario))
    t, x, tau = run.times, run.states, run.torques
    fig = Figure(figsize=(7, 7))
    axes = fig.subplots(3, 1, sharex=True)
    for j, name in ((4, r"$v_x$"), (6, r"$\dot\phi$"), (7, r"$\dot\theta_p$")):
        axes[0].plot(t, x[:, j], label=name)
    axes[1].plot(t, x[:, 5], label=r"$v_y$")
    for i in range(tau.shape[1]):
        axes[2].plot(t, tau[:, i], label=rf"$\tau_{i + 1}$")
    axes[2].set_ylabel("N m")
    fig.suptitle("Fig 5.1: PFL response to a 0.25 Hz square wave in each of w")
    path = _finish(fig, axes, out / "fig_5_1_pfl_square_wave.png")
    tri = np.interp(t % 4.0, [0, 1, 3, 4], [0, 1, -1, 0])
    numbers = {"max_triangle_error": float(np.max(np.abs(x[:, [4, 6, 7]] - tri[:, None]))),
               "vy_end": float(x[-1, 5]), "max_abs_tau_Nm": float(np.max(np.abs(tau)))}
    return path, numbers


def _run(name, duration):
    scenario = load_scenario(DIAGRAMS / f"{name}.yaml")
    scenario = scenario.replace(duration=duration, log_rate_hz=scenario.controller.rate_hz)
    return scenario, _Run(simulate(build(scenario)))


def figure_5_7(out, duration):
    s, r = _run("body_velocity", duration)
    t, x = r.t, r.x
    fig = Figure(figsize=(9, 6))
    ax = fig.subplots(2, 2, sharex=True)
    ax[0, 0].plot(t, x[:, 4], label=r"$v_x$")
    ax[0, 0].plot(t, x[:, 5], label=r"$v_y$")
    ax[0, 1].plot(t, r.law("w1"), label=r"$w_1$")
    ax[0, 1].plot(t, r.law("w2"), label=r"$w_2$")
    ax[1, 0].plot(t, x[:, 6], label=r"$\dot\phi$")
    ax[1, 1].plot(t, x[:, 3], label=r"$\theta_p$")
    ax[1, 1].plot(t, r.law("theta_pr"), "--", label=r"$\theta_{pr}$")
    ax[1, 1].plot(t, r.diag("theta_ss"), ":", label=r"$f^{-1}_{\dot v_y,ss}(0)$")
    fig.suptitle("Fig 5.7: body-frame velocity control, reference (1, 1, 4)")
    path = _finish(fig, ax, out / "fig_5_7_body_velocity.png")
    g = s.controller.gains
    numbers = {"final_velocity": x[-1, 4:7].tolist(), "final_theta_p": float(x[-1, 3]),
               "final_theta_ss": float(r.diag("theta_ss")[-1]),
               "max_abs_theta_pr": float(np.max(np.abs(r.law("theta_pr")))),
               "max_abs_w1": float(np.max(np.abs(r.law("w1")))),
               "max_abs_w2": float(np.max(np.abs(r.law("w2")))),
               "bounds": [g.theta_p_max, g.w1_max, g.w2_max],
               "max_abs_tau_Nm": float(np.max(np.abs(r.tau))),
               "realtime_factor": r.realtime_factor}
    return path, numbers


def figure_5_10(out, duration):
    s, r = _run("inertial_velocity", duration)
    t, x = r.t, r.x
    dx, dy = _inertial(x)
    fig = Figure(figsize=(9, 6))
    ax = fig.subplots(2, 2, sharex=True)
    ax[0, 0].plot(t, dx, label=r"$\dot x$")
    ax[0, 0].plot(t, dy, label=r"$\dot y$")
    ax[0, 1].plot(t, r.diag("u1"), label=r"$w_1 - v_y\dot\phi$")
    ax[0, 1].plot(t, r.law("w2"), label=r"$w_2$")
    ax[1, 0].plot(t, x[:, 6], label=r"$\dot\phi$")
    ax[1, 1].plot(t, x[:, 3], label=r"$\theta_p$")
    ax[1, 1].plot(t, r.law("theta_pr"), "--", label=r"$\theta_{pr}$")
    ax[1, 1].plot(t, r.diag("theta_ss"), ":", label=r"$f^{-1}_{\dot v_y,ss}(-v_x\dot\phi)$")
    fig.suptitle("Fig 5.10: inertial-frame velocity control, reference (1, 1, 6)")
    path = _finish(fig, ax, out / "fig_5_10_inertial_velocity.png")
    extras = s.reference.summary_extras(t, x)
    g = s.controller.gains
    numbers = {"rms_velocity_error_rel_last_third": extras["rms_velocity_error_rel"],
               "thesis_rms_velocity_error_rel": 0.041,
               "max_abs_theta_pr": float(np.max(np.abs(r.law("theta_pr")))),
               "max_abs_u1": float(np.max(np.abs(r.diag("u1")))),
               "max_abs_w2": float(np.max(np.abs(r.law("w2")))),
               "bounds": [g.theta_p_max, g.vxf_max, g.w2_max],
               "max_abs_tau_Nm": float(np.max(np.abs(r.tau))),
               "realtime_factor": r.realtime_factor}
    return path, numbers


def figure_5_13(out, duration):
    s, r = _run("position", duration)
    t, x = r.t, r.x
    dx, dy = _inertial(x)
    fig = Figure(figsize=(9, 10))
    ax = fig.subplots(4, 2, sharex=True)
    ax[0, 0].plot(t, x[:, 0], label="x")
    ax[0, 0].plot(t, x[:, 1], label="y")
    ax[0, 1].plot(t, x[:, 2], label=r"$\phi$")
    ax[1, 0].plot(t, dx, label=r"$\dot x$")
    ax[1, 0].plot(t, r.law("dxr"), "--", label=r"$\dot x_r$")
    ax[1, 1].plot(t, dy, label=r"$\dot y$")
    ax[1, 1].plot(t, r.law("dyr"), "--", label=r"$\dot y_r$")
    ax[2, 0].plot(t, x[:, 6], label=r"$\dot\phi$")
    ax[2, 0].plot(t, r.law("dphir"), "--", label=r"$\dot\phi_r$")
    ax[2, 1].plot(t, np.hypot(r.law("dxr"), r.law("dyr")), label=r"$\|v_r\|$")
    ax[3, 0].plot(t, x[:, 3], label=r"$\theta_p$")
    ax[3, 0].plot(t, r.law("theta_pr"), "--", label=r"$\theta_{pr}$")
    ax[3, 1].plot(t, r.diag("u1"), label=r"$w_1 - v_y\dot\phi$")
    ax[3, 1].plot(t, r.law("w2"), label=r"$w_2$")
    fig.suptitle(r"Fig 5.13: global position control, reference (2, 2, 2$\pi$)")
    path = _finish(fig, ax, out / "fig_5_13_position.png")
    target = np.asarray(s.reference.target, dtype=float)
    pg = s.controller.position_gains
    numbers = {"final_pose_error": (x[-1, :3] - target).tolist(),
               "overshoot_m_rad": [float(np.max(x[:, k]) - target[k]) for k in range(3)],
               "max_speed": float(np.max(np.hypot(dx, dy))),
               "max_reference_speed": float(np.max(np.hypot(r.law("dxr"), r.law("dyr")))),
               "max_abs_dphi": float(np.max(np.abs(x[:, 6]))),
               "bounds_speed_yaw_rate": [pg.v_max, pg.dphi_max],
               "max_abs_tau_Nm": float(np.max(np.abs(r.tau))),
               "realtime_factor": r.realtime_factor}
    return path, numbers


MAKERS = {"5.1": (figure_5_1, 10.0), "5.7": (figure_5_7, 5.0), "5.10": (figure_5_10, 6.0),
          "5.13": (figure_5_13, 8.0)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figure", choices=FIGURES, action="append",
                        help="which figure(s) (default: all)")
    parser.add_argument("--duration", type=float, help="simulated time (s), overrides each")
    parser.add_argument("--out", default="out/examples/backstepping", help="folder for the plots")
    parser.add_argument("--smoke", "--headless", action="store_true", dest="smoke",
                        help="very short runs (0.2 s each) for tests")
    args = parser.parse_args(argv)
    out = Path(args.out)
    numbers = {}
    for name in args.figure or FIGURES:
        make, duration = MAKERS[name]
        duration = 0.2 if args.smoke else (args.duration or duration)
        path, nums = make(out, duration)
        numbers[f"fig_{name}"] = nums
        print(f"Fig {name}: {path}")
        for k, v in nums.items():
            print(f"    {k}: {np.round(v, 5).tolist() if isinstance(v, list) else round(v, 5)}")
    with open(out / "numbers.json", "w") as f:
        json.dump(numbers, f, indent=2, default=lambda v: None if v is None else float(v))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
