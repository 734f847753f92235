"""The one-step model error of the MPC's linear prediction, measured on its closed loops.

For every control step ``k`` of a closed-loop run on the nonlinear plant (true
state), ``w_k = x_{k+1} - (A x_k + B u_k)``: what the plant did beyond the ZOH
model ``(A, B)`` the design predicts with (thesis 6.1.9, linearised upright,
3.2.34).  Printed per case: the largest ``|w|`` of each velocity component and
theta_p (positions are left out: the outputs do not depend on them), and
``tube``: the largest output error that a one-step error bounded by the case's
``|w|`` box can build up under the LQR error feedback ``Phi = A - B K``,
``sum_i |C Phi^i| |w|`` over 200 steps (theta_p, vx, vy, dphi); ``near_limits``:
the largest ``|w|`` over the steps with an output beyond 90 % of its limit;
``j_step``: the largest output error of the j-step prediction (j = 1..3 = n_i)
with the inputs that were applied; all next to the
preset's ``output_margins`` (0.01 rad, 0.01, 0.01 m/s, 0).

    python examples/mpc_model_error.py [--cases steps,stopping,figure8,ramp] [--ramp-nr 10,25,35] [--out DIR]

Scenarios: the y and x steps, the infeasible start, the stops from vy = 1 and
2 m/s (recovering steps included: they are model error too), the
figure-of-eight (n_c = 10), and the y ramp of Fig 6.11 at the ``--ramp-nr``
previews (n_c = n_r).
"""

import argparse
import json
from pathlib import Path

import numpy as np

from cmd_drake.diagram import build, simulate
from cmd_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
#: Velocity and lean indices of the state [x, y, phi, theta_p, vx, vy, dphi, dtheta_p].
NAMES = ("theta_p", "vx", "vy", "dphi", "dtheta_p")
IDX = (3, 4, 5, 6, 7)
CASES = {
    "steps": [("mpc_y_step", ()), ("mpc_x_step", ()), ("mpc_infeasible_start", ())],
    "stopping": [("mpc_vy_disturbance", ()),
                 ("mpc_vy_disturbance", ("initial_state=[0,0,0,0,0,1.0,0,0]",))],
    "figure8": [("mpc_figure8", ())],
}


def one_step_errors(result, design):
    """``(W, near)``: the one-step errors ``x_{k+1} - A x_k - B u_k`` (K, 8) at the
    control steps, and which of them start near the limits (`_near_limits`)."""
    T = 1.0 / design.settings.rate_hz
    tk = np.asarray(result.torque_times)
    t = np.asarray(result.times)
    i = np.searchsorted(t, tk - 1e-9)
    ok = (i < t.size) & (np.abs(t[np.minimum(i, t.size - 1)] - tk) < 1e-6)
    nx = design.A.shape[0]
    X = np.full((tk.size, nx), np.nan)
    X[ok] = result.states[i[ok], :nx]
    U = np.asarray(result.torques)[:tk.size]
    W = X[1:] - X[:-1] @ design.A.T - U[:-1] @ design.B.T
    near = _near_limits(X[:-1], design)
    fin = np.all(np.isfinite(W), axis=1)
    W, near = W[fin], near[fin]
    if W.shape[0] == 0:
        raise RuntimeError("no logged state at the control instants: log at the control rate")
    assert abs(tk[1] - tk[0] - T) < 1e-9
    return W, near


def _near_limits(X, design, within=0.9):
    """Steps whose state has an output beyond ``within`` of its true limit."""
    lim = design.settings.output_limits
    out = np.zeros(X.shape[0], bool)
    for i, L in zip((3, 4, 5, 6), lim):
        if np.isfinite(L):
            out |= np.abs(X[:, i]) > within * L
    return out


def j_step_errors(W, design, depth):
    """Largest ``|C (x_{k+j} - x_{k+j|k})|`` for j = 1..depth, the prediction
    ``x_{k+j|k}`` from ``x_k`` by the ZOH model with the inputs that were applied:
    ``sum_i A^(j-1-i) w_{k+i}`` (theta_p, vx, vy, dphi per depth)."""
    out, A = [], design.A
    acc = np.zeros_like(W)
    for j in range(1, depth + 1):
        # acc_k = A acc_k (shifted) + w_{k+j-1}: the j-step error starting at k
        acc = acc[:W.shape[0] - j + 1] @ A.T + W[j - 1:] if j > 1 else W.copy()
        out.append(np.abs(acc[:, [3, 4, 5, 6]]).max(axis=0))
    return np.array(out)


def tube(design, wmax, steps=200):
    """``sum_i |C Phi^i| wmax``: the output error a bounded one-step error can accumulate."""
    nx = design.A.shape[0]
    Phi = design.A - design.B @ design.K
    C = np.zeros((4, nx))
    C[0, 3], C[1, 4], C[2, 5], C[3, 6] = 1.0, 1.0, 1.0, 1.0
    M, acc = np.eye(nx), np.zeros(4)
    for _ in range(steps):
        acc += np.abs(C @ M) @ wmax
        M = Phi @ M
    return acc


def measure(name, overrides):
    sc = load_scenario(DIAGRAMS / f"{name}.yaml", overrides=list(overrides))
    built = build(sc)
    r = simulate(built)
    d = built.controller.design
    W, near = one_step_errors(r, d)
    wmax = np.abs(W).max(axis=0)
    js = j_step_errors(W, d, 3)
    wnear = np.abs(W[near]).max(axis=0) if near.any() else np.zeros_like(wmax)
    return dict(case=name + "".join(" " + o for o in overrides),
                j_step={f"j{j + 1}": [float(v) for v in js[j]] for j in range(js.shape[0])},
                max_abs={n: float(wmax[i]) for n, i in zip(NAMES, IDX)},
                near_limits={n: float(wnear[i]) for n, i in zip(NAMES, IDX)},
                near_steps=int(near.sum()),
                tube={n: float(v) for n, v in zip(NAMES[:4], tube(d, wmax))},
                steps=int(W.shape[0])), wmax, d


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="steps,stopping,figure8,ramp")
    ap.add_argument("--ramp-nr", default="10,25,35")
    ap.add_argument("--set", action="append", default=[], help="extra override for every run")
    ap.add_argument("--out", type=Path, default=None,
                    help="also write the printed rows to OUT/model_error.jsonl")
    ap.add_argument("--smoke", action="store_true",
                    help="one short case (the y step, 2.6 s: the step is at 2 s), a quick check")
    a = ap.parse_args(argv)
    if a.smoke:
        a.cases, a.set = "steps", a.set + ["duration=2.6"]
        CASES["steps"] = CASES["steps"][:1]
    todo = []
    for c in a.cases.split(","):
        if c == "ramp":
            todo += [("mpc_ramp", (f"controller.nc={n}", f"controller.nr={n}"))
                     for n in a.ramp_nr.split(",")]
        else:
            todo += CASES[c]
    rows, worst, design = [], None, None
    for name, ov in todo:
        row, wmax, design = measure(name, tuple(ov) + tuple(a.set))
        rows.append(row)
        worst = wmax if worst is None else np.maximum(worst, wmax)
        print(json.dumps(row), flush=True)
    summary = {"worst_max_abs": {n: float(worst[i]) for n, i in zip(NAMES, IDX)},
               "worst_tube": {n: float(v) for n, v in zip(NAMES[:4], tube(design, worst))}}
    print(json.dumps(summary), flush=True)
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        tmp = a.out / "model_error.jsonl.tmp"
        tmp.write_text("".join(json.dumps(r) + "\n" for r in rows + [summary]))
        tmp.replace(a.out / "model_error.jsonl")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
