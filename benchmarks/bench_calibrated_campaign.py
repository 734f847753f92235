"""Two campaigns of the same draws compared: without and with self-calibration.

Reads the ``results.jsonl`` of two ``cmd-drake campaign`` output folders (the
same spec but for ``calibrate:``, e.g. ``balance_robustness.yaml`` and
``balance_robustness_calibrated.yaml``), pairs their runs by index and prints,
for each: successes (with the Wilson 95 % interval), the failures by cause,
the true end-position error's distribution, the runs within 5 cm, the
success under the 5 cm variant's bounds (``balance_robustness_5cm*.yaml``: the
same runs judged with ``final_position_error_m <= 0.05``, which changes no
simulation), and for the calibrated one the fallbacks, the retries and the
identified model's error against the drawn plant.  Then the runs that changed
status between the two (paired, with the exact McNemar p).

    cmd-drake campaign diagrams/campaigns/balance_robustness.yaml --out A --runs 200 --workers 1
    cmd-drake campaign diagrams/campaigns/balance_robustness_calibrated.yaml --out B --runs 200 --workers 1
    python benchmarks/bench_calibrated_campaign.py A B
"""

import argparse
import json
import math
from pathlib import Path

import numpy as np

from cmd_drake.significance import mcnemar_exact

#: The bounds of balance_robustness.yaml (the 5 cm variant: the first one 0.05).
BOUNDS = {"final_position_error_m": 0.25, "final_abs_theta_p_rad": 0.01,
          "rms_theta_p_estimate_error_settled_rad": 0.005}
EXCITED = ("m_p", "h_p", "I_pbx", "I_pby", "I_pbz", "k_vr", "r_w")


def load(folder):
    out = {}
    for line in Path(folder, "results.jsonl").read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            out[r["run"]] = r
    return out


def wilson(k, n, z=1.959963984540054):
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


def judge(record, end_bound):
    """The causes a run fails for under the bounds with ``end_bound`` (m)."""
    if record["status"] == "error":
        return ["error"]
    m = record["metrics"]
    if not m.get("upright", False):
        return ["fell"]
    causes = []
    bounds = dict(BOUNDS, final_position_error_m=end_bound)
    for k, b in bounds.items():
        v = m.get(k)
        if v is None or v > b:
            causes.append(k)
    return causes


def describe(name, recs):
    n = len(recs)
    print(f"\n## {name}: {n} runs")
    for bound in (0.25, 0.05):
        fails = {k: judge(r, bound) for k, r in recs.items()}
        ok = sum(not f for f in fails.values())
        lo, hi = wilson(ok, n)
        print(f"  bounds with the end within {100 * bound:g} cm: success {ok}/{n} = "
              f"{100 * ok / n:.1f} % (Wilson 95 %: {100 * lo:.1f}-{100 * hi:.1f} %)")
        causes = {}
        for f in fails.values():
            for c in f:
                causes[c] = causes.get(c, 0) + 1
        print("    broken: " + (", ".join(f"{k} {v}" for k, v in sorted(causes.items()))
                                  or "none"))
    e = np.array([r["metrics"].get("final_position_error_m", np.nan) for r in recs.values()
                  if r["status"] != "error"], dtype=float)
    e = e[np.isfinite(e)]
    if len(e):
        q = np.percentile(e, [50, 90, 95, 99]) * 1000
        print(f"  true end-position error (mm): median {q[0]:.1f}, p90 {q[1]:.1f}, p95 {q[2]:.1f}, "
              f"p99 {q[3]:.1f}, max {1000 * e.max():.1f}; within 5 cm {100 * np.mean(e <= 0.05):.1f} %"
              f", within 2 cm {100 * np.mean(e <= 0.02):.1f} %")
    lean = np.array([r["metrics"].get("rms_theta_p_estimate_error_settled_rad", np.nan)
                     for r in recs.values() if r["status"] != "error"], dtype=float)
    lean = lean[np.isfinite(lean)]
    if len(lean):
        print(f"  settled lean-estimate RMS (mrad): median {1000 * np.median(lean):.2f}, "
              f"p90 {1000 * np.percentile(lean, 90):.2f}")
    cal = [r.get("calibration") for r in recs.values() if r.get("calibration")]
    if cal:
        fb = [c for c in cal if c["status"] != "identified"]
        retried = sum(c["attempts"] > 1 for c in cal)
        print(f"  calibration: identified {len(cal) - len(fb)}/{len(cal)}, fell back to the "
              f"nominal model {len(fb)}, retried gentler after a fall {retried}")
        reasons = {}
        for c in fb:
            reasons[c["reason"].split(" (")[0]] = reasons.get(c["reason"].split(" (")[0], 0) + 1
        for k, v in reasons.items():
            print(f"    fallback: {k}: {v}")
        errs = np.array([[abs(c["error"][k]) for k in EXCITED] for c in cal
                         if c["status"] == "identified" and not
                         set(EXCITED) & set(c["not_excited"])])
        if len(errs):
            print(f"  identified |error| vs the drawn plant, % (robots with all of "
                  f"{', '.join(EXCITED)} excited: {len(errs)}):")
            for i, k in enumerate(EXCITED):
                print(f"    {k:<6} median {100 * np.median(errs[:, i]):.2f}  p95 "
                      f"{100 * np.percentile(errs[:, i], 95):.2f}  max {100 * errs[:, i].max():.2f}")
        ne = {}
        for c in cal:
            for k in c["not_excited"]:
                ne[k] = ne.get(k, 0) + 1
        print("  not excited: " + ", ".join(f"{k} {v}" for k, v in sorted(ne.items())))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("without", help="campaign folder without calibrate:")
    ap.add_argument("with_", metavar="with", help="campaign folder with calibrate:")
    a = ap.parse_args()
    A, B = load(a.without), load(a.with_)
    common = sorted(set(A) & set(B))
    A, B = {k: A[k] for k in common}, {k: B[k] for k in common}
    for k in common:
        assert A[k]["params"] == B[k]["params"], f"run {k}: the draws differ"
    describe(f"without calibration ({a.without})", A)
    describe(f"with calibration ({a.with_})", B)
    for bound in (0.25, 0.05):
        fa = {k: not judge(A[k], bound) for k in common}
        fb = {k: not judge(B[k], bound) for k in common}
        gained = sum(fb[k] and not fa[k] for k in common)
        lost = sum(fa[k] and not fb[k] for k in common)
        print(f"\npaired, end within {100 * bound:g} cm: {gained} runs fail without and succeed "
              f"with calibration, {lost} the other way (exact McNemar p = "
              f"{mcnemar_exact(gained, lost):.2g})")


if __name__ == "__main__":
    main()
