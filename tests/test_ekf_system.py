"""The EKF (thesis 4.6) as a filter and as a Drake system, and the combined
sensor system: one step against the model functions of
`cmd_drake.estimation.ekf_model` (which match the author's code), the dead
reckoning against the exact arc, convergence on synthetic readings, rejection
of non-finite readings, ports, parameters, and the filter system on the
sensors' measurements."""

import math
import unittest

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cmd_drake.config.ekf import EkfEstimatorConfig
from cmd_drake.config.random_drive import RandomDriveReference
from cmd_drake.errors import ParameterError
from cmd_drake.estimation import ekf_model
from cmd_drake.estimation.ekf import DIAGNOSTICS, EkfCore
from cmd_drake.estimation.ekf_parameters import AUTHOR_Q, EkfParameters
from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.params import CmdParameters, load_typed
from cmd_drake.systems.ekf import CmdEkf
from cmd_drake.systems.plant import CmdPlant
from cmd_drake.systems.sensor_suite import SensorSuite, add_random_sources
from cmd_drake.systems.sensors import AccelerometerParameters, EncoderParameters, GyroscopeParameters
from tests.ekf_oracle import ReferenceEkf

P = CmdParameters.prototype()
DT = 1e-3
G = P.g


def _reference_step(x, Pm, u, theta_prev, z_enc, a, dt, ekf: EkfParameters, params=P):
    """One EKF step written from ekf_model's f, F, h, H and measurement_noise."""
    model = ekf_model.EkfMeasurementModel(params, b_r=ekf.b_r)
    xp = ekf_model.f(x, u, dt)
    F = ekf_model.F(x, u, dt)
    Pp = F @ Pm @ F.T + np.diag(ekf.Q)
    z = np.concatenate([z_enc, ekf_model.accelerometer_measurement(a), [0.0]])
    H = model.H(xp, u, theta_prev, dt)
    R = ekf_model.measurement_noise(params.n_w, ekf.r_encoder, ekf.r_accelerometer,
                                    ekf.r_pseudo, a_norm=float(np.linalg.norm(a)), g=G,
                                    K=ekf.accelerometer_gain)
    S = H @ Pp @ H.T + R
    K = Pp @ H.T @ np.linalg.inv(S)
    return xp + K @ (z - model.h(xp, u, theta_prev, dt)), (np.eye(5) - K @ H) @ Pp


class TestFilterStep(unittest.TestCase):

    def test_one_step_matches_the_model_functions(self):
        rng = np.random.default_rng(3)
        for n_w, params in ((4, P), (3, P.replace(alpha=[0.6, -0.7, 0.8], l=[-0.1, 0.02, 0.1]))):
            with self.subTest(n_w=n_w):
                ekf = EkfParameters(acceleration_compensation="none", b_r=0.004,
                                    accelerometer_gain=2.0, velocity_model="body")
                core = EkfCore(params, ekf)
                s = core.initial_state()
                x = np.array([0.2, 0.3, -0.1, 0.01, -0.02])
                s[0:5] = x
                A = rng.standard_normal((5, 5))
                Pm = A @ A.T * 1e-2 + np.eye(5) * 1e-3
                s[core.layout.P] = Pm.ravel()
                theta_prev = rng.uniform(-3, 3, n_w)
                s[core.layout.theta] = theta_prev
                s[core.layout.t], s[core.layout.t_enc], s[core.layout.init] = 0.5, 0.5, 1
                u = np.array([0.4, 0.3, -1.2])
                z_enc = theta_prev + rng.normal(0, 0.01, n_w)
                a = np.array([0.3, G * math.sin(0.21) + 0.5, G * math.cos(0.21) - 0.2])
                self.assertEqual(core.step(s, 0.5 + DT, z_enc, u, a), 1)
                x_ref, P_ref = _reference_step(x, Pm, u, theta_prev, z_enc, a, DT, ekf, params)
                np.testing.assert_allclose(s[0:5], x_ref, rtol=0, atol=1e-12)
                np.testing.assert_allclose(core.covariance(s), P_ref, rtol=0, atol=1e-12)
                np.testing.assert_allclose(s[core.layout.theta], z_enc)
                self.assertEqual(s[core.layout.steps], 1)

    def test_gap_scales_q_and_uses_the_elapsed_time(self):
        ekf = EkfParameters(acceleration_compensation="none", initial_covariance=1e-3,
                            velocity_model="body")
        core = EkfCore(P, ekf)
        s = core.initial_state()
        s[core.layout.t], s[core.layout.t_enc], s[core.layout.init] = 0.0, 0.0, 1
        Pm = core.covariance(s).copy()
        x = s[0:5].copy()
        u, a = np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, G])
        core.step(s, 3 * DT, np.zeros(4), u, a)
        x_ref, P_ref = _reference_step(x, Pm, u, np.zeros(4), np.zeros(4), a, 3 * DT,
                                       ekf.replace(Q=list(3 * np.asarray(ekf.Q))))
        np.testing.assert_allclose(s[0:5], x_ref, atol=1e-12)
        np.testing.assert_allclose(core.covariance(s), P_ref, atol=1e-10)

    def test_non_finite_readings_are_rejected_and_counted(self):
        # A non-finite gyro reading (the filter's input) skips the whole step;
        # a non-finite encoder or accelerometer reading only its own rows.
        # Each is counted, none reaches the state.  (Repeated accelerometer
        # readings are taken as stuck by default: off here, the readings are
        # constant.)
        core = EkfCore(P, EkfParameters(reject_repeated_accelerometer=False))
        s = core.initial_state()
        good = (np.zeros(4), np.zeros(3), np.array([0.0, 0.0, G]))
        self.assertEqual(core.step(s, 0.0, *good, np.zeros(4)), 0)   # first sample: held
        before = s.copy()
        self.assertEqual(core.step(s, DT, good[0], np.array([np.inf, 0, 0.0]), good[2],
                                   np.zeros(4)), -1)
        self.assertEqual(s[core.layout.rejected], 1)
        mask = np.ones(len(s), bool)
        mask[core.layout.rejected] = False
        np.testing.assert_array_equal(s[mask], before[mask])
        # the next good gyro reading spans the gap (2 periods)
        self.assertEqual(core.step(s, 2 * DT, *good, np.zeros(4)), 1)
        self.assertEqual(s[core.layout.t], 2 * DT)
        # an encoder NaN: step done, encoder rows skipped, previous angles kept
        theta_before = s[core.layout.theta].copy()
        self.assertEqual(core.step(s, 3 * DT, np.array([0, np.nan, 0, 0.0]), *good[1:],
                                   np.zeros(4)), 1)
        np.testing.assert_array_equal(s[core.layout.theta], theta_before)
        self.assertEqual((s[core.layout.rejected], s[core.layout.skip_enc]), (2, 1))
        # the next finite angles only re-synchronise (no increment over a gap)
        moved = np.full(4, 0.5)
        self.assertEqual(core.step(s, 4 * DT, moved, *good[1:], np.zeros(4)), 1)
        self.assertEqual(s[core.layout.skip_enc], 2)
        np.testing.assert_array_equal(s[core.layout.theta], moved)
        self.assertLess(np.max(np.abs(s[1:3])), 1e-6)      # not read as a 0.5 rad jump
        # an accelerometer -inf: its rows skipped
        self.assertEqual(core.step(s, 5 * DT, moved, good[1], np.array([0, -np.inf, G]),
                                   np.zeros(4)), 1)
        self.assertEqual((s[core.layout.rejected], s[core.layout.skip_acc]), (3, 1))
        self.assertTrue(np.all(np.isfinite(s)))
        self.assertEqual(s[core.layout.steps], 4)
        self.assertEqual(core.step(s, 5 * DT, *good, np.zeros(4)), 0)  # same time stamp
        self.assertEqual(core.diagnostics(s), [4, 3, 2, 1, 0, 0, 0])

    def test_stale_encoder_time_stamp_skips_the_rows(self):
        # A dropout: the held angles come with their old time stamp.  The
        # filter must skip them, not read a zero increment ("stopped").
        Wm = CmdKinematics(P).wheel_matrix
        v = np.array([0.4, 0.0, 0.0])
        rate = Wm @ v
        core = EkfCore(P, EkfParameters(acceleration_compensation="none"))
        s = core.initial_state([0, 0, 0, 0, 0.4, 0, 0, 0])
        a = np.array([0.0, 0.0, G])
        for k in range(300):
            core.step(s, k * DT, rate * k * DT, np.zeros(3), a)
        self.assertAlmostEqual(s[1], 0.4, delta=1e-3)
        held, t_held = rate * 299 * DT, 299 * DT
        for k in range(300, 400):                           # 100 ms dropout
            core.step(s, k * DT, held, np.zeros(3), a, t_encoder=t_held)
        self.assertAlmostEqual(s[1], 0.4, delta=1e-3)        # still moving
        self.assertEqual(s[core.layout.skip_enc], 100)
        for k in range(400, 500):
            core.step(s, k * DT, rate * k * DT, np.zeros(3), a)
        self.assertEqual(s[core.layout.skip_enc], 101)            # one re-synchronisation
        self.assertAlmostEqual(s[1], 0.4, delta=1e-3)
        # reading the held angles as fresh data would have stopped it (at this
        # speed the innovation gate would catch the zero increments too: off)
        core2 = EkfCore(P, EkfParameters(acceleration_compensation="none",
                                         encoder_gate_sigmas=0.0))
        s2 = core2.initial_state([0, 0, 0, 0, 0.4, 0, 0, 0])
        for k in range(300):
            core2.step(s2, k * DT, rate * k * DT, np.zeros(3), a)
        for k in range(300, 400):
            core2.step(s2, k * DT, held, np.zeros(3), a)
        self.assertLess(abs(s2[1]), 0.05)

    def test_dead_reckoning_integrates_the_arc_exactly(self):
        # Constant twist, upright, ideal readings: the pose must follow the
        # exact arc of (x, y) under R(phi(t)) (vx, vy), phi(t) = phi0 + w t.
        vx, vy, w, phi0 = 0.3, -0.2, 1.5, 0.4
        core = EkfCore(P, EkfParameters(acceleration_compensation="none", initial_covariance=1e-12,
                                        Q=[1e-20] * 5, velocity_model="body"))
        s = core.initial_state([0.0, 0.0, phi0, 0.0, vx, vy, w, 0.0])
        Wm = CmdKinematics(P).wheel_matrix
        rate = Wm @ np.array([vx, vy, w])
        n = 2000
        for k in range(n + 1):
            core.step(s, k * DT, rate * k * DT, np.array([0.0, 0.0, w]), np.array([0, 0, G]))
        T = n * DT
        phi = phi0 + w * T
        x = (vx * (math.sin(phi) - math.sin(phi0)) + vy * (math.cos(phi) - math.cos(phi0))) / w
        y = (-vx * (math.cos(phi) - math.cos(phi0)) + vy * (math.sin(phi) - math.sin(phi0))) / w
        est = core.estimate(s)
        np.testing.assert_allclose(est[:3], [x, y, phi], atol=1e-9)
        np.testing.assert_allclose(est[4:8], [vx, vy, w, 0.0], atol=1e-9)

    def test_wheel_scale_must_be_finite_and_positive(self):
        core = EkfCore(P, EkfParameters())
        s = core.initial_state()
        for bad in (0.0, -1.0, math.inf, math.nan):
            with self.assertRaisesRegex(ParameterError, "^wheel_scale: must be finite and > 0"):
                core.set_calibration(s, wheel_scale=bad)

    def test_wheel_scale_reads_larger_wheels(self):
        # Readings of a robot whose wheels are 20 % larger than the filter's
        # model: with k_w = r_w / r_w_true the arc is the true one (as with
        # the model's own wheels above); with k_w = 1 the velocity and the
        # pose are 1 / 1.2 of it.  Compiled and reference step alike.
        vx, vy, w, phi0 = 0.3, -0.2, 1.5, 0.4
        true = CmdParameters.prototype(r_w=1.2 * P.r_w)
        rate = CmdKinematics(true).wheel_matrix @ np.array([vx, vy, w])
        n = 2000
        for k_w, scale in ((1.0 / 1.2, 1.0), (1.0, 1.0 / 1.2)):
            core = EkfCore(P, EkfParameters(acceleration_compensation="none",
                                            initial_covariance=1e-12, Q=[1e-20] * 5,
                                            velocity_model="body"))
            ests = []
            for step in (core.step, ReferenceEkf(core).step):
                s = core.initial_state([0.0, 0.0, phi0, 0.0, scale * vx, scale * vy, w, 0.0])
                core.set_calibration(s, wheel_scale=k_w)
                self.assertEqual(core.calibration(s)["wheel_scale"], k_w)
                for k in range(n + 1):
                    step(s, k * DT, rate * k * DT, np.array([0.0, 0.0, w]), np.array([0, 0, G]))
                ests.append(core.estimate(s))
            T = n * DT
            phi = phi0 + w * T
            x = (vx * (math.sin(phi) - math.sin(phi0)) + vy * (math.cos(phi) - math.cos(phi0))) / w
            y = (-vx * (math.cos(phi) - math.cos(phi0)) + vy * (math.sin(phi) - math.sin(phi0))) / w
            for est in ests:
                np.testing.assert_allclose(est[:2], [scale * x, scale * y], atol=1e-6)
                np.testing.assert_allclose(est[4:6], [scale * vx, scale * vy], atol=1e-6)
            np.testing.assert_allclose(ests[0], ests[1], atol=1e-12)
        # with the acceleration compensation (the model given k_w (vx, vy)):
        # compiled and reference step alike, and k_w changes the estimate
        out = {}
        for k_w in (1.0, 1.0 / 1.2):
            core = EkfCore(P, EkfParameters())
            for name, step in (("step", core.step), ("oracle", ReferenceEkf(core).step)):
                s = core.initial_state([0.0, 0.0, 0.0, 0.05, 0.2, 0.1, 0.3, 0.0])
                core.set_calibration(s, wheel_scale=k_w)
                r = np.random.default_rng(2)
                for k in range(300):
                    step(s, k * DT, rate * k * DT + 1e-4 * r.standard_normal(4),
                         np.array([0.0, 0.0, w]) + 1e-3 * r.standard_normal(3),
                         np.array([0.0, G * math.sin(0.05), G * math.cos(0.05)]),
                         tau=0.02 * np.ones(4))
                out[k_w, name] = s[:5].copy()
            np.testing.assert_allclose(out[k_w, "step"], out[k_w, "oracle"], atol=1e-9)
        self.assertGreater(np.abs(out[1.0, "step"] - out[1.0 / 1.2, "step"]).max(), 1e-3)

    def test_innovation_of_the_compiled_step_is_the_oracles(self):
        # EkfCore.step(..., innovation=...) (the compiled step, what the replay
        # reports) gives the oracle's y, S and rows used, step by step, with a
        # gated encoder row and an absent accelerometer reading among them.
        core = EkfCore(P, EkfParameters())
        oracle = ReferenceEkf(core)
        r = np.random.default_rng(5)
        s1 = core.initial_state([0.0, 0.0, 0.0, 0.05, 0.2, 0.1, 0.3, 0.0])
        s2 = s1.copy()
        seen_gate = seen_missing = 0
        for k in range(400):
            theta = 0.2 * k * DT + 1e-4 * r.standard_normal(4)
            if k == 250:
                theta[1] += 0.5                      # a jump: that row is gated
            accel = np.array([0.0, G * math.sin(0.05), G * math.cos(0.05)])
            if k % 97 == 5:
                accel[:] = np.nan                    # no accelerometer rows
            gyro = np.array([0.0, 0.0, 0.3]) + 1e-3 * r.standard_normal(3)
            a, b = {}, {}
            core.step(s1, k * DT, theta, gyro, accel, tau=0.02 * np.ones(4), innovation=a)
            oracle.step(s2, k * DT, theta, gyro, accel, tau=0.02 * np.ones(4), innovation=b)
            self.assertEqual(sorted(a), sorted(b))
            if not a:
                continue
            np.testing.assert_array_equal(a["active"], b["active"])
            np.testing.assert_allclose(a["y"], b["y"], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(a["S"], b["S"], rtol=1e-9, atol=1e-15)
            seen_gate += int(not a["active"][:4].all() and np.isfinite(accel).all())
            seen_missing += int(not a["active"][4:6].any())
        self.assertGreater(seen_gate, 0)
        self.assertGreater(seen_missing, 0)

    def test_inertial_velocity_model_predicts_the_rotation(self):
        # "inertial": the prediction rotates (vx, vy) by -dt dphi, with F the
        # Jacobian of that map (checked by finite differences of one predict).
        ekf = EkfParameters(acceleration_compensation="none", Q=[0.0] * 5)
        core = EkfCore(P, ekf)

        def predict(x5, u):
            s = core.initial_state()
            s[0:5] = x5
            s[core.layout.P] = np.eye(5).ravel() * 1e-300       # no update: K ~ 0
            s[core.layout.t], s[core.layout.t_enc], s[core.layout.init] = 0.0, 0.0, 1
            core.step(s, DT, np.zeros(4), u, np.array([0.0, 0.0, G]))
            return s[0:5].copy()

        x5, u = np.array([0.3, 0.8, -0.5, 0.01, 0.02]), np.array([0.2, 1.1, 2.5])
        d = DT * (math.sin(0.3) * (1.1 - 0.02) + math.cos(0.3) * 2.5)
        expected = [0.3 + DT * (0.2 - 0.01), math.cos(d) * 0.8 + math.sin(d) * -0.5,
                    -math.sin(d) * 0.8 + math.cos(d) * -0.5, 0.01, 0.02]
        np.testing.assert_allclose(predict(x5, u), expected, atol=1e-12)
        # the covariance is propagated with that map's Jacobian
        s = core.initial_state()
        s[0:5] = x5
        s[core.layout.t], s[core.layout.t_enc], s[core.layout.init] = 0.0, 0.0, 1
        P0 = np.diag([1.0, 2.0, 3.0, 4.0, 5.0])
        s[core.layout.P] = P0.ravel()
        J = np.column_stack([(predict(x5 + e, u) - predict(x5 - e, u)) / 2e-6
                             for e in 1e-6 * np.eye(5)])
        # no update either: every R huge, for the compiled step (its
        # constants) and the Python oracle (its matrices)
        oracle = ReferenceEkf(core)
        oracle._Rm[np.diag_indices(core.n_z)] = 1e300
        oracle._r_acc = 1e300
        from cmd_drake.estimation import kernels as ek
        core._kc[[ek.K_RENC, ek.K_RACC, ek.K_RPSEUDO]] = 1e300
        for step in (core.step, oracle.step):
            s1 = s.copy()
            step(s1, DT, np.zeros(4), u, np.array([0.0, 0.0, G]))
            np.testing.assert_allclose(core.covariance(s1), J @ P0 @ J.T, atol=1e-7)

    def test_converges_on_synthetic_readings_from_the_origin(self):
        # Held at theta_p = 0.2 (by hand: no torque information, so no model
        # compensation) with biased, noisy gyro and noisy accelerometer: from
        # the origin and P_0 = 1e2 I, theta_p and both biases converge.
        rng = np.random.default_rng(0)
        th, b = 0.2, np.array([0.02, -0.015, 0.0])
        core = EkfCore(P, EkfParameters())
        s = core.initial_state()
        enc = np.full(4, 0.3)
        g_p = G * np.array([0.0, math.sin(th), math.cos(th)])
        errs = []
        for k in range(3000):
            core.step(s, k * DT, enc, b + 1.75e-3 * rng.standard_normal(3),
                      g_p + 0.1 * rng.standard_normal(3), None)
            errs.append(s[0] - th)
        errs = np.array(errs)
        self.assertLess(np.max(np.abs(errs[200:])), 0.01)           # within 0.2 s
        self.assertLess(np.sqrt(np.mean(errs[1000:] ** 2)), 0.002)
        np.testing.assert_allclose(s[3:5], b[:2], rtol=0.1)
        self.assertLess(np.max(np.abs(s[1:3])), 0.01)               # at rest


    def test_model_compensation_leaves_gravity(self):
        # With the true state and torques, the compensated reading of an
        # ideal accelerometer is g (0, sin theta_p, cos theta_p) (4.5.3).
        from cmd_drake.estimation.sensor_kinematics import specific_force
        from cmd_drake.model.dynamics import CmdModel
        core = EkfCore(P, EkfParameters(accelerometer_position=[0.01, -0.02, 0.12]))
        x = np.array([0.0, 0.0, 0.3, 0.25, 0.4, -0.3, 1.2, -0.8])
        tau = np.array([0.05, -0.03, 0.02, 0.01])
        dv = CmdModel(P).forward_dynamics(x[:4], x[4:], tau)
        a = specific_force(x, dv, [0.01, -0.02, 0.12], G)
        s = core.initial_state(x)
        b_p, b_q = 0.01, -0.02
        s[3:5] = [b_p, b_q]                         # biases, removed from the rates
        s[0] = x[3] - DT * x[7]                     # theta_p one step before the sample
        u = np.array([x[7] + b_p, math.sin(x[3]) * x[6] + b_q, math.cos(x[3]) * x[6]])
        from cmd_drake.estimation.kernels import body_specific_force
        L = core.layout
        comp = a - np.array(body_specific_force(
            core._pack, tau, core._kc, DT, s[L.theta_p], s[L.vx], s[L.vy], u[0] - b_p,
            u[1] - b_q, u[2] - s[L.b_r]))
        np.testing.assert_allclose(comp, G * np.array([0, math.sin(x[3]), math.cos(x[3])]),
                                   atol=1e-9)


class TestParameters(unittest.TestCase):

    def test_defaults_and_author_values(self):
        self.assertEqual(EkfParameters().initial_covariance, 100.0)   # Fig 4.20
        a = EkfParameters.author()
        self.assertEqual(tuple(a.Q), AUTHOR_Q)
        self.assertEqual((a.r_encoder, a.r_accelerometer, a.r_pseudo), (100.0, 10.0, 10.0))
        np.testing.assert_array_equal(np.diag(a.Q), ekf_model.PROCESS_NOISE)

    def test_bad_values_name_the_field(self):
        for kw, field_name in ((dict(Q=[1, 2, 3]), "ekf.Q"), (dict(Q=[1, 1, 1, 1, -1]), "ekf.Q"),
                               (dict(r_encoder=0.0), "ekf.r_encoder"),
                               (dict(rate_hz=float("nan")), "ekf.rate_hz"),
                               (dict(gyro_correction=np.zeros((3, 3)).tolist()),
                                "ekf.gyro_correction"),
                               (dict(acceleration_compensation="magic"),
                                "ekf.acceleration_compensation"),
                               (dict(initial_bias=[0.0]), "ekf.initial_bias")):
            with self.subTest(field=field_name):
                with self.assertRaisesRegex(ParameterError, "^" + field_name.replace(".", r"\.")):
                    EkfParameters(**kw)

    def test_estimator_config_loads_from_yaml(self):
        text = ("filter: {r_pseudo: 0.5, Q: [1, 2, 3, 4, 5]}\n"
                "gyroscope: {noise_std: 0.002}\n")
        c = load_typed(EkfEstimatorConfig, text=text)
        self.assertEqual(c.filter.r_pseudo, 0.5)
        self.assertEqual(c.filter.Q, [1, 2, 3, 4, 5])
        self.assertEqual(c.gyroscope.noise_std, 0.002)
        enc, gyro, acc = c.sensor_parameters()
        self.assertEqual((enc, gyro.noise_std, acc), (c.encoders, 0.002, c.accelerometer))
        with self.assertRaisesRegex(ParameterError, r"^estimator\.seed: moved: the run's seed "
                                                    r"is the scenario's random_seed"):
            EkfEstimatorConfig(seed=3).validate()

    def test_calibration_corrections(self):
        from cmd_drake.calibration import AccelerometerCalibration, PendulumCalibration
        cal = AccelerometerCalibration(bias=[0.01, -0.02, 0.03], scale=[1.01, 0.99, 1.02])
        e = EkfParameters().with_accelerometer_calibration(cal, g=9.81)
        np.testing.assert_allclose(e.accelerometer_correction, cal.matrix)
        np.testing.assert_allclose(e.accelerometer_bias, 9.81 * np.array(cal.bias))
        pend = PendulumCalibration(gyro_scale=1.04)
        e = EkfParameters().with_pendulum_calibration(pend)
        np.testing.assert_allclose(e.gyro_correction, np.diag([1 / 1.04, 1, 1]))


class TestSystems(unittest.TestCase):

    def test_ekf_ports_and_no_feedthrough(self):
        ekf = CmdEkf(P)
        for name, size in (("measurements", 4 + 10), ("torque_command", 4), ("sensor_errors", 30),
                           ("calibration_seed", 1)):
            self.assertEqual(ekf.GetInputPort(name).size(), size)
        for name, size in (("estimated_state", 8), ("bias_estimates", 3), ("covariance", 5),
                           ("diagnostics", len(DIAGNOSTICS))):
            self.assertEqual(ekf.GetOutputPort(name).size(), size)
        self.assertFalse(ekf.HasAnyDirectFeedthrough())
        self.assertEqual(ekf.period, 1e-3)
        with self.assertRaisesRegex(ParameterError, r"^ekf\.calibration"):
            CmdEkf(P, calibration="perfect")
        with self.assertRaisesRegex(ParameterError, r"^ekf\.calibration: 'fitted' needs"):
            CmdEkf(P, calibration="fitted")

    def test_estimate_is_propagated_to_the_current_time(self):
        core = EkfCore(P, EkfParameters())
        s = core.initial_state([1.0, 2.0, 0.5, 0.1, 0.3, -0.2, 0.7, 0.4])
        s[core.layout.init], s[core.layout.t] = 1, 2.0
        e0, e1 = core.estimate(s), core.estimate(s, 2.002)
        self.assertAlmostEqual(e1[3] - e0[3], 0.002 * 0.4)
        self.assertAlmostEqual(e1[2] - e0[2], 0.002 * 0.7)
        c, sn = math.cos(0.5), math.sin(0.5)
        np.testing.assert_allclose(e1[:2] - e0[:2], 0.002 * np.array([c * 0.3 + sn * 0.2,
                                                                      sn * 0.3 - c * 0.2]))
        np.testing.assert_array_equal(e1[4:], e0[4:])

    def test_the_filter_runs_ekfcore_on_the_sensors_measurements(self):
        # SensorSuite -> CmdEkf in a diagram: the filter's state is EkfCore
        # stepped on the logged measurements (a logger at t_k sees what the
        # filter processes at t_k: the sample of t_{k-1}) with the command it
        # read one update earlier, bit for bit.
        tau = np.array([0.03, -0.02, 0.015, 0.005])
        b = DiagramBuilder()
        plant = b.AddSystem(CmdPlant(P))
        src = b.AddSystem(ConstantVectorSource(tau))
        b.Connect(src.get_output_port(0), plant.get_wheel_torques_input_port())
        suite = b.AddSystem(SensorSuite(P, EncoderParameters(noise_std=1e-4),
                                        GyroscopeParameters(), AccelerometerParameters()))
        add_random_sources(b, suite)
        ekf = b.AddSystem(CmdEkf(P, EkfParameters(accelerometer_position=[0.0, 0.0, 0.1])))
        b.Connect(plant.get_state_output_port(), suite.get_state_input_port())
        b.Connect(plant.get_wheel_angles_output_port(), suite.get_wheel_angles_input_port())
        b.Connect(src.get_output_port(0), suite.get_wheel_torques_input_port())
        b.Connect(suite.get_measurements_output_port(), ekf.get_measurements_input_port())
        b.Connect(src.get_output_port(0), ekf.get_torque_command_input_port())
        log = LogVectorOutput(suite.get_measurements_output_port(), b, DT)
        diagram = b.Build()
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        diagram.SetRandomContext(ctx, RandomGenerator(5))
        plant.SetState(plant.GetMyMutableContextFromRoot(ctx), [0, 0, 0.3, 0.05, 0.2, -0.1, 2, 0.5],
                       np.zeros(4))
        sim.Initialize()
        sim.AdvanceTo(0.2)
        m = log.FindLog(ctx).data().T
        self.assertEqual(len(m), 201)
        M = suite.measurement_layout
        core = ekf.core
        s = core.initial_state()
        for k, row in enumerate(m[:-1]):                 # the updates at t_0 .. t_199
            core.step(s, row[M.sample_time], row[M.encoder_angles], row[M.gyro_rates],
                      row[M.specific_force], [0.0] * 4 if k == 0 else tau.tolist(),
                      row[M.t_encoders])
        got = ekf.GetMyContextFromRoot(ctx).get_discrete_state(0).value()
        self.assertEqual(s[core.layout.steps], 198)        # t_0: first sample, t_1: same stamp
        L = core.layout
        kept = np.r_[L.tau, L.next.start:L.next.stop]
        np.testing.assert_array_equal(np.delete(got, kept), np.delete(s, kept))
        np.testing.assert_array_equal(got[L.tau], tau)
        # the held estimate: for the next update time, 0.2 s (the context's time:
        # the updates there have not run), so equal to the propagated output now
        self.assertEqual(ctx.get_time(), 0.2)
        ekf_ctx = ekf.GetMyContextFromRoot(ctx)
        np.testing.assert_array_equal(got[L.next], core.estimate(s, 0.2))
        np.testing.assert_array_equal(
            ekf.get_filter_state_output_port().Eval(ekf_ctx)[L.next],
            ekf.get_estimated_state_output_port().Eval(ekf_ctx))


class TestRandomDrive(unittest.TestCase):

    def test_starts_and_ends_at_rest_at_the_origin(self):
        ref = RandomDriveReference(duration_s=20.0)
        ref.validate()
        u = np.random.default_rng(2).uniform(size=ref.n_draws)
        for t in (0.0, 20.0, 25.0):
            np.testing.assert_allclose(ref.state(t, u), np.zeros(8), atol=1e-12)
        t = np.linspace(0, 20, 2001)
        pose, rate = ref.pose_and_rate(t, u)
        self.assertGreater(np.max(np.abs(pose[:, :2])), 0.1)
        np.testing.assert_allclose(np.gradient(pose, t, axis=0)[5:-5], rate[5:-5], atol=2e-3)
        x = ref.state(7.3, u)
        phi = x[2]
        _, r = ref.pose_and_rate([7.3], u)
        np.testing.assert_allclose(x[4:6], [[math.cos(phi), math.sin(phi)],
                                            [-math.sin(phi), math.cos(phi)]] @ r[0, :2])
        self.assertFalse(np.allclose(ref.state(7.3, 1.0 - u), x))

    def test_the_drive_is_drawn_in_the_context(self):
        # the reference's RandomSource ("drive_draws", added with the source by the
        # wiring layer) draws the terms: each seed its drive, the same seed the
        # same, and the output is the pure drive of those draws
        from cmd_drake.config.lqr import LqrControllerConfig
        from cmd_drake.diagram import build, make_simulator
        from cmd_drake.scenario import Scenario
        ref = RandomDriveReference(duration_s=20.0)
        built = build(Scenario(name="drive", duration=8.0, controller=LqrControllerConfig(),
                               reference=ref))
        source = built.reference_source
        draws = built.diagram.GetSubsystemByName("drive_draws")
        out = {}
        for seed in (4, 4, 5):
            sim = make_simulator(built, RandomGenerator(seed))
            ctx = sim.get_mutable_context()
            u = draws.get_output_port().Eval(draws.GetMyContextFromRoot(ctx)).copy()
            sim.AdvanceTo(7.3)                                  # the source redraws at t = 0
            y = source.get_output_port().Eval(source.GetMyContextFromRoot(ctx))
            np.testing.assert_allclose(y, ref.state(7.3, u), rtol=0, atol=1e-12)
            self.assertFalse(np.array_equal(
                u, draws.get_output_port().Eval(draws.GetMyContextFromRoot(ctx))))
            out.setdefault(seed, []).append(y)
        np.testing.assert_array_equal(out[4][0], out[4][1])
        self.assertFalse(np.allclose(out[4][0], out[5][0]))
        self.assertEqual(source.get_draws_input_port().size(), ref.n_draws)


if __name__ == "__main__":
    unittest.main()
