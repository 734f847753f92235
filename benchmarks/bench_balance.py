"""Benchmark: the balance scenario in Drake's Simulator vs. scipy's solve_ivp.

Both integrate the same closed loop: the plant (3.2.34) with its wheel angles
(12 states), the discrete 500 Hz LQR of diagrams/balance.yaml (the same
`LqrBalanceController.control`, zero-order hold, saturation at 0.1 N m) from
theta_p = 0.3 rad with a step to y = 1 m, 10 s.

* Drake: `cmd_drake.runner.run_scenario` (fixed-step RK3, one step per control
  period), without writing outputs, and once more with the Meshcat recording
  (what ``cmd-drake run`` does).
* scipy: one ``solve_ivp`` call per control interval [t_k, t_k+1] (the torque
  changes there), RK45 at rtol 1e-6 / atol 1e-9 and at the thesis' ode45
  tolerances 1e-9 / 1e-9 (Section 3.2), derivative `CmdModel.state_derivative`.

Printed, never asserted: simulated seconds per wall second, the ratio, and the
largest state difference between the runs.  Run::

    python benchmarks/bench_balance.py [--repeat 3] [--duration 10]
"""

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from cmd_drake.model.dynamics import CmdModel
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario

BALANCE = Path(__file__).resolve().parents[1] / "diagrams" / "balance.yaml"


def drake_run(scenario, replay=False):
    import tempfile
    if replay:
        with tempfile.TemporaryDirectory() as d:
            r = run_scenario(scenario, out_dir=d, plots=False)
    else:
        r = run_scenario(scenario)
    return r.summary["wall_s"], r


def scipy_run(scenario, rtol, atol):
    params = scenario.plant
    model = CmdModel(params)
    controller, _ = scenario.controller.make_controller(params)
    A_wheel = model._A  # wheel rates dtheta = A v (the plant's wheel-angle rows)
    n = params.n_w
    x_ref = scenario.reference.state()
    period = controller.period
    steps = int(round(scenario.duration / period))

    def f(t, s, tau):
        out = np.empty(8 + n)
        out[:8] = model.state_derivative(s[:8], tau)
        out[8:] = A_wheel @ s[4:8]
        return out

    s = np.zeros(8 + n)
    s[:8] = scenario.initial_state
    states = [s[:8].copy()]
    evals = 0
    wall = time.perf_counter()
    for k in range(steps):
        tau = controller.control(s[:8], x_ref)
        sol = solve_ivp(f, (k * period, (k + 1) * period), s, method="RK45", rtol=rtol,
                        atol=atol, args=(tau,))
        s = sol.y[:, -1]
        evals += sol.nfev
        states.append(s[:8].copy())
    wall = time.perf_counter() - wall
    return wall, np.array(states), evals


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per method (best is kept)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time (s)")
    args = parser.parse_args(argv)
    scenario = load_scenario(BALANCE).replace(duration=args.duration, log_rate_hz=500.0)
    T = scenario.duration

    best = lambda runs: min(runs, key=lambda r: r[0])  # noqa: E731
    w_drake, r = best([drake_run(scenario) for _ in range(args.repeat)])
    w_replay, _ = best([drake_run(scenario, replay=True) for _ in range(args.repeat)])
    x_drake = r.states  # sampled at every control instant (log_rate_hz = 500)

    rows = [("Drake Simulator, RK3 fixed 2 ms", w_drake, None),
            ("Drake Simulator + Meshcat recording", w_replay, None)]
    for rtol, atol in [(1e-6, 1e-9), (1e-9, 1e-9)]:
        w, x_scipy, evals = best([scipy_run(scenario, rtol, atol)
                                  for _ in range(max(1, args.repeat - 1))])
        m = min(len(x_scipy), len(x_drake))
        diff = np.max(np.abs(x_scipy[:m] - x_drake[:m]))
        rows.append((f"scipy solve_ivp RK45 rtol {rtol:g} atol {atol:g}", w,
                     f"{evals} f-evals, max |x_scipy - x_drake| = {diff:.1e}"))

    print(f"balance.yaml: {T:g} s simulated, n_w = {scenario.plant.n_w}, LQR at "
          f"{scenario.controller.rate_hz:g} Hz, best of {args.repeat}")
    print(f"{'method':46s} {'wall (s)':>9s} {'sim s / wall s':>15s} {'vs Drake':>9s}")
    for name, w, note in rows:
        print(f"{name:46s} {w:9.3f} {T / w:15.1f} {w / w_drake:8.1f}x" +
              (f"   ({note})" if note else ""))
    print(f"Drake: {r.summary['control_steps']} control steps, final y = "
          f"{r.states[-1, 1]:.5f} m, upright = {r.summary['upright']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
