"""The EKF survives pushes (issue 11): the accelerometer's chi-square gates
(per reading and on the innovation's low pass), the bias-step detector's
persistence and the compensation's trust
(`EkfParameters.accelerometer_gate_probability`, ``accelerometer_persistent_gate``,
``bias_step_persistence_s``, ``compensation_tilt_scale``;
`cmd_drake.estimation.kernels.detect_bias_step`).

A push's unexplained specific force reads as tilt for as long as it lasts
(0.1 s in the campaigns).  Before, the detector re-opened the pitch and the
bias at the first samples of it and the lean estimate followed the pushed
reading (measured below: 0.4 rad off); now its pitch test must hold for
0.15 s without a break, so a push is at most one late reset, after the
reading is clean again.  Measured on 200 runs of
diagrams/campaigns/balance_robustness.yaml: 62 -> 147 succeed, 27 -> 0 fall
(docs/api/guide/campaigns.md).
"""

import dataclasses
import math
import unittest

import numpy as np

from cmd_drake.estimation.ekf import EkfCore
from cmd_drake.estimation.ekf_parameters import EkfParameters
from cmd_drake.params import CmdParameters
from cmd_drake.runner import DIAGRAMS, run_scenario
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.push import Push

P = CmdParameters.prototype()
#: The detector as it was before (no gate, a reset at the first sample over the threshold).
LEGACY = dict(accelerometer_gate_probability=0.0, bias_step_persistence_s=0.0,
              accelerometer_persistent_gate=0.0)
#: The per-reading gate and the persistence, without the gate on the innovation's low pass.
PER_READING = dict(accelerometer_persistent_gate=0.0)


def _pulse_run(**changes):
    """Held still at theta_p = 0.1 rad for 5 s; at 3 s the accelerometer reads
    an extra 5 m/s^2 along b_y for 0.1 s (a push's unexplained specific force;
    the gyro sees nothing).  Returns (bias resets, max |lean estimate error|
    from 3 s)."""
    rng = np.random.default_rng(1)
    th = 0.1
    a0 = P.g * np.array([0.0, math.sin(th), math.cos(th)])
    core = EkfCore(P, EkfParameters(**changes))
    s = core.initial_state([0, 0, 0, th, 0, 0, 0, 0])
    err = []
    for k in range(5000):
        a = a0 + 0.1 * rng.standard_normal(3)
        if 3000 <= k < 3100:
            a[1] += 5.0
        core.step(s, k * 1e-3, np.zeros(4), 1.75e-3 * rng.standard_normal(3), a)
        err.append(s[0] - th)
    return int(core.diagnostics(s)[4]), float(np.max(np.abs(err[3000:])))


class TransientTest(unittest.TestCase):
    """A 0.1 s accelerometer transient is not a bias step."""

    def test_a_pulse_does_not_pull_the_lean_estimate(self):
        resets, err = _pulse_run()
        self.assertLessEqual(resets, 1)
        self.assertLess(err, 0.03)                  # measured 0.0006 rad (0.020 without
        #                                             the low-pass gate)
        resets_old, err_old = _pulse_run(**LEGACY)
        self.assertEqual(resets_old, 2)
        self.assertGreater(err_old, 0.2)            # measured 0.40 rad

    def test_the_persistent_gate_skips_the_pulse(self):
        resets, err = _pulse_run()
        resets_pr, err_pr = _pulse_run(**PER_READING)
        self.assertEqual(resets, 0)
        self.assertLess(err, 0.25 * err_pr)         # measured 0.0006 vs 0.020 rad

    def test_gate_parameters_are_checked(self):
        from cmd_drake.errors import ParameterError
        for bad in (dict(accelerometer_gate_probability=1.0),
                    dict(accelerometer_gate_probability=-0.1),
                    dict(bias_step_persistence_s=-1.0),
                    dict(accelerometer_gate_holdoff_s=math.nan),
                    dict(accelerometer_persistent_gate=-1.0),
                    dict(accelerometer_persistent_gate_time_s=0.0),
                    dict(compensation_tilt_scale=math.inf),
                    dict(compensation_trust_cap=0.5),
                    dict(compensation_trust_cap=math.nan),
                    dict(compensation_trust_cap="25"),
                    dict(bias_reset_pitch_factor=-1.0),
                    dict(bias_reset_pitch_factor=math.inf)):
            name = next(iter(bad))
            with self.assertRaisesRegex(ParameterError, rf"^ekf\.{name}"):
                EkfParameters(**bad)

    def test_gate_skips_an_outlier_and_holds_the_detector(self):
        # one reading 90 degrees off: far outside the chi-square gate
        core = EkfCore(P, EkfParameters())
        s = core.initial_state()
        for k in range(300):
            core.step(s, k * 1e-3, np.zeros(4), np.zeros(3),
                      np.array([0.0, 0.0, P.g]) + 0.01 * np.sin(k) * np.ones(3))
        th = s[0]
        t = 0.3
        core.step(s, t, np.zeros(4), np.zeros(3), np.array([0.0, P.g, 0.0]))
        self.assertEqual(core.diagnostics(s)[6], 1)
        self.assertAlmostEqual(s[0], th, delta=1e-6)
        self.assertEqual(s[core.layout.hold], t + EkfParameters().accelerometer_gate_holdoff_s)
        from tests.ekf_oracle import ReferenceEkf
        oracle = ReferenceEkf(core)
        ref = core.initial_state()
        for k in range(300):
            oracle.step(ref, k * 1e-3, np.zeros(4), np.zeros(3),
                        np.array([0.0, 0.0, P.g]) + 0.01 * np.sin(k) * np.ones(3))
        oracle.step(ref, t, np.zeros(4), np.zeros(3), np.array([0.0, P.g, 0.0]))
        np.testing.assert_allclose(ref, s, rtol=0, atol=1e-12)


def _first_reset(params, vibration=None, steps=34000):
    """(time of the first reset, growth of P[0, 0] over that step, accelerometer
    readings gated) after a 0.05 rad/s pitch-gyro bias step at 30 s, the
    encoders lost with it; ``vibration``: ``(start, end, std)`` of accelerometer
    noise (m/s^2 per axis; 1e-3 otherwise).  (None, None, gated) without a reset."""
    core = EkfCore(P, params)
    s, L = core.initial_state(), core.layout
    rng = np.random.default_rng(0)
    for k in range(steps):
        t = k * 1e-3
        step = t >= 30.0
        std = vibration[2] if vibration is not None and vibration[0] <= t < vibration[1] \
            else 1e-3
        before, p00 = s[L.resets], core.covariance(s)[0, 0]
        core.step(s, t, np.full(P.n_w, np.nan) if step else np.zeros(P.n_w),
                  np.array([0.05 if step else 0.0, 0.0, 0.0]),
                  np.array([0.0, 0.0, P.g]) + std * rng.standard_normal(3),
                  tau=np.zeros(P.n_w), t_encoder=t)
        if s[L.resets] > before:
            return t, core.covariance(s)[0, 0] - p00, core.diagnostics(s)[6]
    return None, None, core.diagnostics(s)[6]


class ResetPitchTest(unittest.TestCase):
    """`EkfParameters.bias_reset_pitch_factor`: a b_p reset opens the pitch's
    variance by the factor times the pitch residual squared; the detection
    itself does not depend on it."""

    @staticmethod
    def _reset(factor):
        """(time of the first reset, growth of P[0, 0] over that step) (`_first_reset`)."""
        return _first_reset(EkfParameters(bias_reset_pitch_factor=factor))[:2]

    def test_the_factor_scales_the_pitch_variance_at_a_reset(self):
        runs = {f: self._reset(f) for f in (0.0, 4.0, 64.0)}
        times = {t for t, _ in runs.values()}
        self.assertEqual(len(times), 1, runs)            # the same step for every factor
        self.assertIsNotNone(next(iter(times)))
        jumps = [runs[f][1] for f in (0.0, 4.0, 64.0)]
        self.assertLess(jumps[0], 1e-5)                  # no opening: the update only
        self.assertGreater(jumps[1], 1e-4)
        self.assertGreater(jumps[2], 8 * jumps[1])       # measured 12.9x (the update follows)


class VibrationHoldTest(unittest.TestCase):
    """`EkfParameters.accelerometer_gate_holdoff_s` and `bias_step_persistence_s`:
    accelerometer vibration is gated reading after reading, and each gated
    reading holds the bias-step detector; a bias step under the vibration is
    reset soon after the vibration ends with the defaults (0.05 s, 0.1 s), not
    the 0.5 s hold-off and 0.15 s later of the values before."""

    @staticmethod
    def _first_reset(**kw):
        """(time of the first reset, accelerometer readings gated) for the bias
        step of `_first_reset` under 0.6 s of vibration (3 m/s^2 per axis)."""
        t, _, gated = _first_reset(EkfParameters(**kw), vibration=(30.0, 30.6, 3.0))
        return t, gated

    def test_a_step_under_vibration_is_reset_soon_after_it(self):
        t, gated = self._first_reset()
        self.assertGreater(gated, 100)                   # the vibration is gated (574)
        self.assertIsNotNone(t)
        self.assertLess(t, 30.6 + 0.3)                   # measured 30.803
        t_old, _ = self._first_reset(accelerometer_gate_holdoff_s=0.5,
                                     bias_step_persistence_s=0.15)
        self.assertGreater(t_old, 30.6 + 0.6)            # measured 31.292


class PushWithMismatchTest(unittest.TestCase):
    """diagrams/balance_push.yaml's loop, a 20 N forward push at the CoM for
    0.1 s at 1 s, on a robot 15 % lighter with its CoM 10 % lower than the
    filter and the controller assume."""

    def test_stays_up_and_the_lean_estimate_recovers(self):
        base = load_scenario(DIAGRAMS / "balance_push.yaml")
        plant = dataclasses.replace(base.plant, m_p=0.85 * base.plant.m_p,
                                    h_p=0.9 * base.plant.h_p)
        s = base.replace(duration=3.0, plant=plant, model=base.model_params,
                         pushes=[Push(time_s=1.0, duration_s=0.1, force_n=[0.0, 20.0])])
        r = run_scenario(s, plots=False, replay=False, seed=0)
        m = r.summary
        self.assertTrue(m["upright"])
        self.assertLess(m["max_abs_theta_p_rad"], 0.2)               # measured 0.14
        e = np.abs(r.estimation["estimated_state"][:, 3] - r.states[:, 3])
        self.assertLess(np.max(e[r.times >= 2.5]), 0.005)
        self.assertLessEqual(m["ekf_bias_resets"], 1)


class CompensationTrustTest(unittest.TestCase):
    """The accelerometer rows' variance grows with the model compensation's
    apparent tilt (`EkfParameters.compensation_tilt_scale`), up to
    `EkfParameters.compensation_trust_cap`."""

    def _innovation(self, tau, **changes):
        core = EkfCore(P, EkfParameters(**changes))
        s = core.initial_state()
        a = np.array([0.0, 0.0, P.g])
        core.step(s, 0.0, np.zeros(4), np.zeros(3), a, tau=np.asarray(tau))
        inn = {}
        core.step(s, 1e-3, np.zeros(4), np.zeros(3), a, tau=np.asarray(tau), innovation=inn)
        return core, s, inn["S"][4, 4]

    def test_the_rows_count_less_while_the_compensation_is_large(self):
        from cmd_drake.estimation.kernels import body_specific_force
        tau = [0.1, 0.1, 0.1, 0.1]
        core, s, S_scaled = self._innovation(tau)
        _, _, S_plain = self._innovation(tau, compensation_tilt_scale=0.0)
        _, _, S_still = self._innovation([0.0] * 4)
        # the compensation at the prior (theta_p = 0, at rest): its tilt across gravity
        f = body_specific_force(core._pack, np.asarray(tau), core._kc, 1e-3, 0.0,
                                0.0, 0.0, 0.0, 0.0, 0.0)
        c = f[1] / core.g
        self.assertGreater(abs(c), 0.05)            # a hard acceleration
        # S_a[0, 0] = P00 + r_acc trust at theta_p = 0, trust of the compensated reading
        a_c = np.array([0.0, 0.0, core.g]) - np.asarray(f)
        r_plain = core._r_acc * (1.0 + math.exp(core.K_a * abs(np.linalg.norm(a_c) - core.g)))
        P00 = S_plain - r_plain
        self.assertGreater(P00, 0.0)
        e = EkfParameters()
        factor = 1.0 + (c / e.compensation_tilt_scale) ** 2
        self.assertGreater(factor, e.compensation_trust_cap)    # this one is capped
        self.assertAlmostEqual((S_scaled - P00) / r_plain, e.compensation_trust_cap, places=6)
        _, _, S_uncapped = self._innovation(tau, compensation_trust_cap=math.inf)
        self.assertAlmostEqual((S_uncapped - P00) / r_plain, factor, places=6)
        _, _, S_wide = self._innovation(tau, compensation_tilt_scale=0.2)   # below the cap
        self.assertAlmostEqual((S_wide - P00) / r_plain, 1.0 + (c / 0.2) ** 2, places=6)
        _, _, S_still_plain = self._innovation([0.0] * 4, compensation_tilt_scale=0.0)
        self.assertEqual(S_still, S_still_plain)    # no compensation, no change


class MpcStartTest(unittest.TestCase):
    """The dual-mode MPC closed on the EKF, from rest, 1 m to the side (the
    comparison's point to point): with ``compensation_tilt_scale`` 0.02 and no
    cap on the factor it scales the accelerometer's variance by, the
    accelerometer counted so little during the saturated start that 14 of 100
    draws fell within 0.4 s; this one of them stays up with the default (0.02
    with `compensation_trust_cap` 25), and it falls uncapped (so the test can
    tell)."""

    SEED = 1814026777   # run 0 of the comparison's point to point for the MPC

    def run_seed(self, seed, **filter_changes):
        from cmd_drake.scenario import override_scenario
        s = load_scenario(DIAGRAMS / "campaigns/comparison/mpc_point_to_point.yaml")
        sets = [f"estimator.filter.{k}={v}" for k, v in filter_changes.items()]
        if sets:
            s = override_scenario(s, sets, source="test")
        return run_scenario(s.replace(duration=1.0), seed=seed, plots=False, replay=False)

    def test_upright_with_the_default_and_not_uncapped(self):
        e = EkfParameters()
        self.assertEqual((e.compensation_tilt_scale, e.compensation_trust_cap), (0.02, 25.0))
        self.assertFalse(self.run_seed(self.SEED).fell)
        self.assertTrue(self.run_seed(self.SEED, compensation_trust_cap=".inf").fell)


if __name__ == "__main__":
    unittest.main()
