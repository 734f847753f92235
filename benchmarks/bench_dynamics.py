"""Forward-dynamics evaluations per second of `CmdModel` (thesis 3.2.34-36).

Compares, side by side in one run and on the same random states:

* ``forward_dynamics``          the float path (bias C v + G written out, one 4x4 solve);
* ``state_derivative``          the same plus the pose kinematics (what a simulator calls);
* ``forward_dynamics_generic``  the scalar-generic path with AutoDiffXd inputs
                                (gradients with respect to p, v and tau);
* ``generic, float``            the generic path fed plain floats (object arrays);
* ``naive``                     the baseline: build M, C (full matrix) and G with
                                `mass_matrix`, `coriolis`, `gravity`, then
                                ``np.linalg.solve(M, F v + B tau - C v - G)``.

Usage::

    python benchmarks/bench_dynamics.py --seconds 1 --n_w 4 --rounds 5

Timings depend on the machine and its load; nothing here asserts them.
"""

import argparse
import time

import numpy as np

from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters

LAYOUTS = {
    3: dict(alpha=[0.6, -0.9, 0.45], l=[-0.09, 0.01, 0.12]),
    4: dict(),
    5: dict(alpha=[0.5, -0.7, 0.8, -0.4, 1.0], l=[-0.15, -0.06, 0.02, 0.07, 0.16]),
}


def _rate(fn, samples, seconds):
    """Calls of ``fn(*sample)`` per second, cycling through ``samples`` for at
    least ``seconds`` of wall time."""
    n = 0
    k = len(samples)
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for i in range(64):
            fn(*samples[(n + i) % k])
        n += 64
        t = time.perf_counter()
        if t >= deadline:
            return n / (t - t0)


def make_cases(model, count=256, seed=0):
    """Random (p, v, tau) samples around the upright pose."""
    rng = np.random.default_rng(seed)
    cases = []
    for _ in range(count):
        p = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi), rng.uniform(-0.5, 0.5)]
        v = rng.uniform(-1, 1, 4)
        tau = rng.uniform(-0.18, 0.18, model.n_w)
        cases.append((p, v, tau))
    return cases


def naive_forward_dynamics(model, p, v, tau):
    """Baseline: assemble M, C, G, F, B and solve (3.2.36)."""
    rhs = (model.friction() @ v + model.input_matrix() @ tau - model.coriolis(p, v) @ v
           - model.gravity(p))
    return np.linalg.solve(model.mass_matrix(p), rhs)


def run(seconds=1.0, n_w=4, rounds=5):
    """Measure every method; return a list of (name, evaluations per second)
    and the methods' relative disagreement.

    The methods are timed in turn, ``rounds`` times for ``seconds / rounds``
    each, and the best rate of each is kept, so that a load spike from other
    processes hurts all methods alike rather than one of them."""
    from pydrake.autodiffutils import InitializeAutoDiff

    model = CmdModel(CmdParameters.prototype(**LAYOUTS[n_w]))
    cases = make_cases(model)
    x_cases = [(np.r_[p, v], tau) for p, v, tau in cases]
    ad_cases = []
    for p, v, tau in cases:
        z = InitializeAutoDiff(np.r_[p, v, tau]).ravel()
        ad_cases.append((z[:4], z[4:8], z[8:]))

    # the methods agree before they are timed
    ref = np.array([model.forward_dynamics(*c) for c in cases])
    naive = np.array([naive_forward_dynamics(model, *c) for c in cases])
    generic = np.array([model.forward_dynamics_generic(*c) for c in cases], dtype=float)
    scale = np.max(np.abs(ref))
    agreement = max(np.max(np.abs(naive - ref)), np.max(np.abs(generic - ref))) / scale

    methods = [
        ("naive (M, C, G + solve)", lambda p, v, tau: naive_forward_dynamics(model, p, v, tau),
         cases),
        ("forward_dynamics (float)", model.forward_dynamics, cases),
        ("state_derivative (float)", model.state_derivative, x_cases),
        ("forward_dynamics_generic (float)", model.forward_dynamics_generic, cases),
        (f"forward_dynamics_generic (AutoDiffXd, {8 + n_w} derivs)",
         model.forward_dynamics_generic, ad_cases),
    ]
    best = [0.0] * len(methods)
    for _ in range(rounds):
        for k, (_name, fn, samples) in enumerate(methods):
            best[k] = max(best[k], _rate(fn, samples, seconds / rounds))
    return [(m[0], rate) for m, rate in zip(methods, best)], agreement


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=1.0,
                        help="wall time per method (default 1 s)")
    parser.add_argument("--rounds", type=int, default=5,
                        help="interleaved rounds; the best rate is reported (default 5)")
    parser.add_argument("--n_w", type=int, default=4, choices=sorted(LAYOUTS),
                        help="number of wheels (default 4, the prototype)")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error("--seconds: must be positive")
    if args.rounds < 1:
        parser.error("--rounds: must be >= 1")
    results, agreement = run(args.seconds, args.n_w, args.rounds)
    baseline = results[0][1]
    print(f"CMD forward dynamics, n_w = {args.n_w}, {args.seconds:g} s per method in "
          f"{args.rounds} rounds, best round (methods agree to {agreement:.1e} relative)")
    print(f"{'method':<48} {'evals/s':>12} {'us/eval':>9} {'vs naive':>9}")
    for name, rate in results:
        print(f"{name:<48} {rate:12.0f} {1e6 / rate:9.2f} {rate / baseline:8.2f}x")
    return results


if __name__ == "__main__":
    main()
