"""Accuracy of ``cmd-drake identify`` on simulated robots with +-20 % mismatch.

For each seed: the plant's ``m_p, h_p, I_pbx, I_pby, I_pbz, k_vw, k_vr, k_rw,
r_w`` are drawn uniformly within +-20 % of the prototype (redrawn until the inertias
are those of a body: each below the sum of the other two; the controller
and the EKF keep the prototype: ``--set model.NAME=nominal``), the
excitation scenario ``diagrams/identify_excitation.yaml`` is run with that
seed, and the parameters are identified from its ``run.mcap`` (the
sensors: encoders, the filter's lean and rates, the torque commands) and
from its ``log.npz`` (the logged state and wheel angles).  Prints each
parameter's error per seed and the largest over the seeds, and whether the
truth lies in the reported 95 % interval.

    python benchmarks/bench_identify.py --seeds 5 [--out DIR] [--set KEY=VALUE ...]
    python benchmarks/bench_identify.py --substitute [--out DIR] [--set KEY=VALUE ...]

``--set``: overrides of the excitation run (e.g. the 20 s version:
``--set duration=20.0 --set reference.duration_s=20.0 --set
reference.min_frequency_hz=0.15``).

``--substitute``: the identified model used as ``model:``.  The robots: the
seeds' drawn robots (every parameter off) and the prototype with ``r_w``
+20 % (0.0357 m).  Each is identified from its excitation run's
``run.mcap``; then ``diagrams/balance_ekf.yaml`` (same seed) is run on it
with the prototype as the model (before) and with the identified model
(after, its ``set_model.txt``); prints the final position error, the
lean-estimate error and the dead-reckoning error of both, and how many
runs break the bounds of ``balance_robustness`` (0.005 rad rms lean
estimate, 25 cm) each way.
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("m_p", "h_p", "I_pbx", "I_pby", "I_pbz", "k_vw", "k_vr", "k_rw", "r_w")


def cli(*args):
    out = subprocess.run([sys.executable, "-m", "cmd_drake", *args], cwd=ROOT,
                         capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"cmd-drake {' '.join(args)}: {out.stderr.strip()}")
    return out.stdout


def draw(seed, nominal):
    """The +-20 % robot of ``seed`` (module docstring)."""
    rng = np.random.default_rng(seed)
    while True:   # a physical body: each inertia below the sum of the other two
        truth = {k: getattr(nominal, k) * (1 + rng.uniform(-0.2, 0.2)) for k in NAMES}
        ix, iy, iz = truth["I_pbx"], truth["I_pby"], truth["I_pbz"]
        if min(iy + iz - ix, ix + iz - iy, ix + iy - iz) > 0:
            return truth


def substitute(base, nominal, first, seeds, extra=()):
    robots = {f"seed {s} robot (all 9 drawn)": draw(s, nominal) for s in range(first, first + seeds)}
    robots["r_w +20 % (0.0357 m)"] = {"r_w": 0.0357}
    broken = {"model = prototype": 0, "model = identified": 0}
    keys = ("final_position_error_m", "rms_theta_p_estimate_error_rad",
            "final_position_estimate_error_m")
    for i, (label, truth) in enumerate(robots.items()):
        plant = [f"--set=plant.{k}={v!r}" for k, v in truth.items()]
        model = [f"--set=model.{k}={getattr(nominal, k)!r}" for k in NAMES]
        d = base / f"substitute{i}"
        cli("run", "diagrams/identify_excitation.yaml", *plant, *model, *extra, "--out",
            str(d / "exc"), "-q")
        cli("identify", str(d / "exc" / "run.mcap"), "--out", str(d / "id"))
        fitted = (d / "id" / "set_model.txt").read_text().split()
        print(f"\n{label}: balance_ekf.yaml, random_seed 0")
        for name, sets in (("model = prototype", model), ("model = identified", model + fitted)):
            cli("run", "diagrams/balance_ekf.yaml", *plant, *sets, "--out", str(d / name[8:]),
                "-q")
            r = json.loads((d / name[8:] / "summary.json").read_text())
            print(f"  {name:<20} final position error {100 * r[keys[0]]:6.2f} cm   "
                  f"lean-estimate error {r[keys[1]]:.5f} rad rms   "
                  f"position estimate error {100 * r[keys[2]]:6.2f} cm   upright {r['upright']}",
                  flush=True)
            # the balance_robustness campaign's bounds: 0.005 rad rms lean estimate, 25 cm
            broken[name] += int(r[keys[1]] > 0.005 or r[keys[0]] > 0.25 or not r["upright"])
    print(f"\nruns breaking the campaign's bounds (0.005 rad rms lean estimate, 25 cm, upright) of "
          f"{len(robots)}: " + ", ".join(f"{k}: {v}" for k, v in broken.items()))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--out", default=None)
    ap.add_argument("--substitute", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args()
    extra = [f"--set={x}" for x in a.set]
    from cmd_drake.params import CmdParameters
    nominal = CmdParameters.prototype()
    base = Path(a.out or tempfile.mkdtemp())
    if a.substitute:
        return substitute(base, nominal, a.first_seed, a.seeds, extra)
    errors = {"mcap": [], "npz": []}
    inside = {"mcap": [], "npz": []}
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        truth = draw(seed, nominal)
        sets = [f"--set=plant.{k}={v!r}" for k, v in truth.items()]
        sets += [f"--set=model.{k}={getattr(nominal, k)!r}" for k in NAMES]
        run = base / f"seed{seed}"
        cli("run", "diagrams/identify_excitation.yaml", *sets, *extra, f"--set=random_seed={seed}",
            "--out", str(run), "-q")
        for kind, log in (("mcap", run / "run.mcap"), ("npz", run / "log.npz")):
            cli("identify", str(log), "--out", str(run / f"id_{kind}"))
            res = json.loads((run / f"id_{kind}" / "identification.json").read_text())
            err, ok = {}, {}
            for k in NAMES:
                p = res["parameters"][k]
                err[k] = 100 * (p["estimate"] / truth[k] - 1) if p["excited"] else None
                ok[k] = (p["ci95"] is not None and p["ci95"][0] <= truth[k] <= p["ci95"][1]) \
                    if p["excited"] else None
            errors[kind].append(err)
            inside[kind].append(ok)
            print(f"seed {seed} {kind}: " + " ".join(
                f"{k} {'n/e' if e is None else f'{e:+.2f}%'}" for k, e in err.items()), flush=True)
    for kind in ("mcap", "npz"):
        print(f"\n{kind}: largest |error| over {a.seeds} seeds (n/e: not excited in some run); "
              f"truth inside the 95 % interval")
        for k in NAMES:
            es = [e[k] for e in errors[kind]]
            got = [abs(e) for e in es if e is not None]
            cover = [o[k] for o in inside[kind] if o[k] is not None]
            print(f"  {k:<6} {max(got) if got else float('nan'):6.2f} %   excited "
                  f"{len(got)}/{len(es)}   in 95% CI {sum(cover)}/{len(cover)}")


if __name__ == "__main__":
    main()
