"""Dual-mode MPC (thesis chapter 6) on the CMD: the scenarios of Figs 6.5 and 6.7 and more.

Designs the MPC (50 Hz, n_c = 10, |tau| <= 0.1 N m) around the aggressive
LQR of diagrams/balance_aggressive.yaml, closes the loop on the nonlinear
plant in Drake and plots the thesis' panels (torques, c_0, c_inf, cost J,
position, lean, velocity, solve time)::

    python examples/mpc.py                       # lean_step: 0.3 rad lean + 1 m step in y
    python examples/mpc.py --case y_step         # Fig 6.5: step r_y = 1 m from rest
    python examples/mpc.py --case x_step         # Fig 6.7: step r_x = 1 m from rest
    python examples/mpc.py --case vy_regulation  # 6.2: regulation from vy = 1 m/s
    python examples/mpc.py --smoke               # a very short headless run (tests)

The lean_step case from the command line: ``cmd-drake run diagrams/mpc_balance.yaml``.
"""

import argparse
from pathlib import Path

import numpy as np

from cmd_drake.config.mpc import MpcControllerConfig
from cmd_drake.config.references import SetpointReference
from cmd_drake.control.qp_solvers import LOOP_SOLVERS
from cmd_drake.diagram import build, simulate
from cmd_drake.scenario import Scenario, default_simulator_config
from cmd_drake.systems.mpc import DIAGNOSTICS, MODE_LQR, MODE_QP

CASES = {  # initial state, reference state
    "lean_step": ([0, 0, 0, 0.3, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0, 0, 0]),
    "y_step": ([0] * 8, [0, 1, 0, 0, 0, 0, 0, 0]),
    "x_step": ([0] * 8, [1, 0, 0, 0, 0, 0, 0, 0]),
    "vy_regulation": ([0, 0, 0, 0, 0, 1.0, 0, 0], [0] * 8),
}


def plot(run, settings, path, title):
    """Thesis-style panels (cf. Figs 6.5-6.7)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t, x, tau, D = run["t"], run["x"], run["tau"], run["diagnostics"]
    n = tau.shape[1]
    k = len(DIAGNOSTICS)
    c0, cinf = D[:, k:k + n], D[:, k + n:k + 2 * n]
    fig, ax = plt.subplots(4, 2, figsize=(10, 10), sharex=True)
    lim = settings.torque_limit
    ax[0, 0].step(t, tau, where="post")
    ax[0, 0].axhline(lim, ls="--", c="k")
    ax[0, 0].axhline(-lim, ls="--", c="k")
    ax[0, 0].set_ylabel("tau (N m)")
    ax[0, 1].step(t, c0, where="post")
    ax[0, 1].set_ylabel("c_0 (N m)")
    ax[1, 0].step(t, cinf, where="post")
    ax[1, 0].set_ylabel("c_inf (N m)")
    ax[1, 1].plot(t, D[:, 0])
    ax[1, 1].set_ylabel("J")
    ax[2, 0].plot(t, x[:, 0], label="x")
    ax[2, 0].plot(t, x[:, 1], label="y")
    ax[2, 0].set_ylabel("position (m)")
    ax[2, 0].legend()
    ax[2, 1].plot(t, x[:, 3])
    for s in (1, -1):
        ax[2, 1].axhline(s * settings.output_limits[0], ls="--", c="k")
    ax[2, 1].set_ylabel("theta_p (rad)")
    ax[3, 0].plot(t, x[:, 4], label="vx")
    ax[3, 0].plot(t, x[:, 5], label="vy")
    for s in (1, -1):
        ax[3, 0].axhline(s * settings.output_limits[2], ls="--", c="k")
    ax[3, 0].set_ylabel("velocity (m/s)")
    ax[3, 0].legend()
    ax[3, 1].plot(t, 1e3 * D[:, 1])
    ax[3, 1].set_ylabel("t_exec (ms)")
    for a in ax[-1]:
        a.set_xlabel("t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES), default="lean_step")
    parser.add_argument("--duration", type=float, default=6.0, help="simulated time (s)")
    parser.add_argument("--nc", type=int, default=10, help="control horizon n_c")
    parser.add_argument("--solver", choices=LOOP_SOLVERS, default="clarabel",
                        help="loop QP back end (those agreeing with the reference to 1e-6)")
    parser.add_argument("--out", default="out/examples/mpc", help="folder for the plot")
    parser.add_argument("--smoke", "--headless", action="store_true", dest="smoke",
                        help="a very short run (0.3 s) for tests")
    args = parser.parse_args(argv)
    duration = 0.3 if args.smoke else args.duration

    config = MpcControllerConfig(nc=args.nc, solver=args.solver)
    settings = config.settings()
    x0, x_ref = CASES[args.case]
    scenario = Scenario(name=f"mpc_{args.case}", duration=duration, controller=config,
                        reference=SetpointReference(target=list(map(float, x_ref[:3]))),
                        initial_state=list(map(float, x0)), log_rate_hz=config.rate_hz,
                        simulator=default_simulator_config(0.002))
    built = build(scenario)
    controller = built.controller
    design = controller.design
    tset = design.terminal_set
    print(f"MPC at {settings.rate_hz:g} Hz, n_c = {design.nc}: {design.n_z} QP variables, "
          f"{design.qp.A.shape[0]} constraints; terminal set {tset.G.shape[0]} rows "
          f"(t* = {tset.steps}); lambda = {design.lam:.1f} (min {design.lambda_min:.1f})")
    result = simulate(built)
    run = {"t_end": result.summary["duration_s"], "wall_s": result.wall_s, "fell": result.fell}
    if result.fell:
        print(f"{args.case}: fell at t = {run['t_end']:.2f} s")
        return 1
    run.update((k, v) for k, v in result.per_update().items() if k in ("t", "x", "tau",
                                                                        "diagnostics"))
    D, x, tau = run["diagnostics"], run["x"], run["tau"]
    qp = D[:, 2] == MODE_QP
    st = controller.stats
    print(f"{args.case}: simulated {run['t_end']:g} s in {run['wall_s']:.2f} s "
          f"({run['t_end'] / run['wall_s']:.1f}x real time); fell: {run['fell']}")
    print(f"  QP steps {st['qp_steps']}, LQR steps {st['lqr_steps']}, "
          f"fallbacks {st['fallback_steps']}")
    if qp.any():
        print(f"  solve time per QP: mean {1e3 * D[qp, 1].mean():.2f} ms, "
              f"max {1e3 * D[qp, 1].max():.2f} ms ({args.solver})")
    if (D[:, 2] == MODE_LQR).any():
        print(f"  terminal set entered at t = {run['t'][np.argmax(D[:, 2] == MODE_LQR)]:.2f} s")
    print(f"  final x = {np.array2string(x[-1], precision=4)}")
    print(f"  max |tau| = {np.abs(tau).max():.4f} N m, max |theta_p| = "
          f"{np.abs(x[:, 3]).max():.3f} rad, max |vx|, |vy| = {np.abs(x[:, 4]).max():.3f}, "
          f"{np.abs(x[:, 5]).max():.3f} m/s")
    out = Path(args.out) / f"mpc_{args.case}.png"
    plot(run, settings, out, f"dual-mode MPC, {args.case}, n_c = {design.nc}")
    print(f"plot: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
