"""The compiled (numba) kernels against the readable definitions they evaluate
(issue 9): the plant derivative, the LQR and TVLQR errors, the backstepping
update and the wheel motors.  Rounding-level agreement (the kernels sum small
products left to right where numpy uses BLAS)."""

import math
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.control import backstepping_kernel as bk, kernels as ck
from cmd_drake.control.regulation import regulation_error
from cmd_drake.control.tvlqr import tracking_error
from cmd_drake.model import kernels as mk
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.model.motors import CoggingModel, CoggingParameters, WheelMotorParameters, kinetic_friction
from cmd_drake.params import CmdParameters
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.actuators import WheelMotors
from cmd_drake.systems.discrete_controller import saturate

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
RNG = np.random.default_rng(9)


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PlantKernelTest(unittest.TestCase):

    def test_plant_derivative_is_the_model(self):
        for params in (CmdParameters.prototype(),
                       CmdParameters.prototype(alpha=[0.9, -0.7, 0.8], l=[-0.09, 0.01, 0.1])):
            m = CmdModel(params)
            for _ in range(200):
                s = RNG.normal(size=8 + m.n_w)
                tau = 0.1 * RNG.normal(size=m.n_w)
                ref = np.concatenate([m.state_derivative(s[:8], tau), m.wheel_rates(s[4:8])])
                got = m.plant_derivative(s, tau)
                np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
                np.testing.assert_array_equal(m.plant_derivative(s, tau, False), got[:8])
                generic = m.forward_dynamics_generic(s[:4], s[4:8], tau).astype(float)
                np.testing.assert_allclose(got[4:8], generic, rtol=1e-11, atol=1e-11)

    def test_dv_scalar_is_deterministic_and_matches_forward_dynamics(self):
        m = CmdModel()
        p, v, tau = RNG.normal(size=4), RNG.normal(size=4), RNG.normal(size=4)
        r = (m.F @ v + m.B @ tau).tolist()
        a = m._dv_scalar(math.sin(p[3]), math.cos(p[3]), *v.tolist(), *r)
        self.assertEqual(a, mk.dv_scalar(m.kernel_constants(), math.sin(p[3]),
                                         math.cos(p[3]), *v.tolist(), *r))
        np.testing.assert_array_equal(np.array(a), m.forward_dynamics(p, v, tau))


class ControlKernelTest(unittest.TestCase):

    def test_regulation_error_bits(self):
        for _ in range(200):
            x, r = RNG.normal(size=8) * 3, RNG.normal(size=8) * 3
            X, Y, phi, th, vx, vy, dphi, dth = x
            d = phi - r[2]
            cd, sd = math.cos(d), math.sin(d)
            c, s = math.cos(phi), math.sin(phi)
            dx, dy = X - r[0], Y - r[1]
            ref = [c * dx + s * dy, -s * dx + c * dy, _wrap(d), th - r[3],
                   vx - (cd * r[4] + sd * r[5]), vy - (-sd * r[4] + cd * r[5]),
                   dphi - r[6], dth - r[7]]
            np.testing.assert_array_equal(regulation_error(x, r), ref)
            e0 = [c * X + s * Y, -s * X + c * Y, _wrap(phi), th, vx, vy, dphi, dth]
            np.testing.assert_array_equal(regulation_error(x), e0)

    def test_tracking_error_and_tvlqr_step(self):
        K = RNG.normal(size=(4, 11))
        for _ in range(100):
            x, r, integral = RNG.normal(size=8) * 3, RNG.normal(size=8) * 3, RNG.normal(size=3)
            ff = 0.01 * RNG.normal(size=4)
            e = tracking_error(x, r, integral)
            c, s = math.cos(x[2]), math.sin(x[2])
            self.assertEqual(e[0], c * integral[0] + s * integral[1])
            self.assertEqual(e[5], _wrap(r[2] - x[2]))
            np.testing.assert_array_equal(e[6:], r[3:] - x[3:])
            tau, nxt = ck.tvlqr_step(x, r, ff, integral, K, 0.1, 0.002)
            np.testing.assert_allclose(tau, saturate(ff + K @ e, 0.1), rtol=0, atol=1e-13)
            np.testing.assert_array_equal(nxt, integral + 0.002 * np.array(
                [r[0] - x[0], r[1] - x[1], _wrap(r[2] - x[2])]))

    def test_lqr_torques(self):
        K = RNG.normal(size=(4, 8))
        out = np.empty(4)
        for limit in (0.1, math.inf):
            x, r = RNG.normal(size=8), RNG.normal(size=8)
            ff = 0.01 * RNG.normal(size=4)
            ck.lqr_torques(x, r, K, ff, limit, out)
            np.testing.assert_allclose(out, saturate(ff - K @ regulation_error(x, r), limit),
                                       rtol=0, atol=1e-13)


class BacksteppingKernelTest(unittest.TestCase):
    """One update of the compiled kernel against `BacksteppingLaw`'s Python
    `rates`, `advance`, `lyapunov` and the PFL's torques."""

    def test_every_mode(self):
        for name in ("body_velocity", "inertial_velocity", "position"):
            sc = load_scenario(DIAGRAMS / f"{name}.yaml")
            law = sc.controller.make_controller(sc.plant)[0].law
            args = (*law._kernel_ss, *law._kernel_model)
            checked = 0
            for _ in range(60):
                x = np.concatenate([RNG.uniform(-1, 1, 3), RNG.uniform(-0.2, 0.2, 1),
                                    RNG.uniform(-0.5, 0.5, 3), RNG.uniform(-0.3, 0.3, 1)])
                s = np.concatenate([RNG.uniform(-0.3, 0.3, 2), [x[3] + RNG.uniform(-0.02, 0.02)],
                                    RNG.uniform(-0.3, 0.3, 3) if name == "position"
                                    else np.zeros(3)])
                ref3 = law.reference_triple(np.concatenate(
                    [RNG.uniform(-1, 1, 3), [0.0], RNG.uniform(-0.5, 0.5, 3), [0.0]]))
                th = law.steady_lean(x)
                with self.subTest(mode=name, x=x.tolist()):
                    s_ref, n = law.advance(x, s, ref3, th, law.period)
                    tau, s_next, diag, status = bk.step(law._kernel_parameters, x, s, ref3, th,
                                                        *args, *law._kernel_input)
                    self.assertEqual(status, bk.OK)
                    w = np.array([s[0], s[1], law.inner_loop(x, s[2])])
                    np.testing.assert_allclose(tau, law.pfl.torques(x, w), rtol=1e-12,
                                               atol=1e-14)
                    np.testing.assert_allclose(s_next, s_ref, rtol=1e-12, atol=1e-14)
                    np.testing.assert_allclose(diag[2:4], law.lyapunov(x, s, ref3, th),
                                               rtol=1e-12)
                    self.assertEqual(diag[-1], n)
                    np.testing.assert_allclose(bk.rates(law._kernel_parameters, x, s, ref3, th,
                                                        *args), law.rates(x, s, ref3, th),
                                               rtol=1e-12, atol=1e-12)
                    guessed = law._steady_lean_fast(x, th + 1e-3)
                    self.assertAlmostEqual(guessed, law.ss_model.lean(
                        x, 0.0 if name == "body_velocity" else -x[4] * x[6], guess=th + 1e-3),
                        delta=1e-14)
                    checked += 1
            self.assertGreater(checked, 50)


class MotorKernelTest(unittest.TestCase):

    def test_multi_harmonic_motors(self):
        P = CmdParameters.prototype()
        cog = CoggingParameters(harmonics=[48, 96, 12], amplitudes=[2e-3, 5e-4, 1e-4],
                                phases=[0.1, -0.4, 2.0], wheel_offsets=[0.0, 0.3, -0.2, 1.0])
        motors = WheelMotors(P, WheelMotorParameters(cogging_model=cog, torque_limit=0.05))
        model = CoggingModel(cog, P.n_w)
        for _ in range(50):
            x = RNG.uniform(-1, 1, 8)
            theta = RNG.uniform(-20, 20, 4)
            u = RNG.uniform(-0.1, 0.1, 4)
            theta_e, rate = motors.relative_motion(x, theta)
            ref = np.clip(u, -0.05, 0.05) + model(theta_e) + kinetic_friction(rate, 3.5e-3, 0.1)
            np.testing.assert_allclose(motors.torques(u, x, theta), ref, rtol=0, atol=1e-16)


class EstimationKernelTest(unittest.TestCase):
    """The sensors' sample and the filter's step (`cmd_drake.estimation.kernels`)
    against `SensorModels.sample` and the Python oracle of the filter's step
    (tests/ekf_oracle.py)."""

    def test_specific_force_is_the_function(self):
        """The fused kernel is `specific_force` after `CmdModel.forward_dynamics`."""
        from cmd_drake.estimation import kernels as ek
        from cmd_drake.estimation.sensor_kinematics import specific_force
        m = CmdModel()
        r = [0.01, -0.02, 0.1]
        for _ in range(200):
            x, tau = RNG.normal(size=8), 0.1 * RNG.normal(size=4)
            got = ek.specific_force(m.kernel_pack, tau, x[3], x[4], x[5], x[6], x[7], *r, 9.81)
            want = specific_force(x, m.forward_dynamics(x[:4], x[4:], tau), r, 9.81)
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)

    def test_sensor_sample_is_the_model(self):
        from cmd_drake.estimation import kernels as ek
        from cmd_drake.systems.sensor_suite import ERRORS_LAYOUT, SensorModels, SensorSuite
        from cmd_drake.systems.sensors import EncoderParameters
        suite = SensorSuite(encoders=EncoderParameters(noise_std=1e-4))
        models = SensorModels(encoders=EncoderParameters(noise_std=1e-4))
        e = suite.draw_errors(RNG.uniform(size=24))
        errors = np.array(e.to_vector() + e.gyro_distortion.ravel().tolist()
                          + e.accel_distortion.ravel().tolist() + [1.0])
        self.assertEqual(errors.size, ERRORS_LAYOUT.size)
        walk = None
        B = suite.book_layout
        book = np.zeros(B.size)
        book[B.errors] = errors
        truth = book[B.truth]
        self.assertEqual((B.errors.start, B.noise_count, B.noise.start), (14, 63, 64))
        meas = np.zeros(suite.measurement_layout.size)
        for k in range(100):
            x, theta, tau = RNG.normal(size=8), RNG.normal(size=4), 0.1 * RNG.normal(size=4)
            noise = RNG.normal(size=suite.noise_layout.size)
            book[B.noise] = noise
            step = np.array([0.05, 0.0, 0.0]) if k % 3 == 0 else np.zeros(3)
            enc, gyro, acc, walk_ref, bias, _ = models.sample(0.001 * k, x, theta, tau,
                                                              noise.tolist(), errors.tolist(),
                                                              walk)
            if step[0]:
                bias = [bias[0] + 0.05, bias[1], bias[2]]
                gyro[0] += 0.05
            ek.sensor_sample(0.001 * k, x, theta, tau, book, B.noise.start, walk is None, step,
                             suite._kc, suite._pack, meas)
            np.testing.assert_array_equal(meas[:4], enc)
            np.testing.assert_allclose(meas[4:7], gyro, rtol=0, atol=1e-15)
            np.testing.assert_allclose(meas[7:10], acc, rtol=1e-14, atol=1e-13)
            np.testing.assert_array_equal(meas[10:], [0.001 * k] * 4)
            np.testing.assert_allclose(truth, bias + x.tolist() + walk_ref, rtol=0, atol=1e-16)
            walk = walk_ref

    def test_ekf_layout_offsets(self):
        from cmd_drake.estimation import kernels as ek
        from cmd_drake.estimation.ekf import EkfCore
        from cmd_drake.estimation.ekf_parameters import EkfParameters
        for n in (3, 4, 5):
            params = CmdParameters.prototype() if n == 4 else CmdParameters.prototype(
                alpha=[0.7, -0.7, 0.7, -0.7, 0.7][:n], l=list(np.linspace(-0.1, 0.1, n)))
            L = EkfCore(params, EkfParameters()).layout
            theta, tau, book, cal, P, size = ek.ekf_offsets(n)
            self.assertEqual((L.theta.start, L.tau.start, L.t_enc, L.Tg.start, L.P.start, L.size),
                             (theta, tau, book, cal, P, size))
            self.assertEqual((L.theta_p, L.b_q, L.px, L.phi, L.dtheta_p, L.dphi, L.t, L.init,
                              L.steps, L.rejected), (0, 4, 5, 7, 8, 9, 10, 11, 12, 13))
            self.assertEqual((L.gated, L.b_r), (book + 10, cal + 21))

    def test_ekf_step_is_the_oracle(self):
        """The readings a short closed loop with every fault type fed the
        filter, replayed through both steps from the same state, step by step."""
        from tests.test_estimation_regression import CASES
        factory, seed = CASES["balance_ekf_faults_seed0"][:2]
        a, core = self._against_the_oracle(factory().replace(duration=5.0), seed, {-1, 0, 1})
        L = core.layout
        self.assertGreater(a[L.resets] + a[L.gated] + a[L.skip_enc] + a[L.skip_acc], 0)

    def test_ekf_step_is_the_oracle_on_a_wheel_20_percent_larger(self):
        """The same on a robot whose wheels are 20 % larger than the model's:
        the fitted calibration's wheel scale (0.83) sets the compensation's
        model (`EkfCore.pack_for`) and the encoders' rows."""
        import dataclasses

        from tests.test_estimation_regression import CASES
        factory, seed = CASES["balance_ekf_fitted_seed2"][:2]
        scenario = factory().replace(duration=2.0)
        scenario = scenario.replace(plant=dataclasses.replace(
            scenario.plant, r_w=1.2 * scenario.plant.r_w), model=scenario.model_params)
        a, core = self._against_the_oracle(scenario, seed, {0, 1})
        self.assertAlmostEqual(a[core.layout.k_w], 1 / 1.2, delta=2e-3)

    def _against_the_oracle(self, scenario, seed, codes_expected):
        from tests.ekf_oracle import ReferenceEkf
        calls, first = [], []

        def reference(core, s, *args):
            return ReferenceEkf(core).step(s, *args)

        def spy(core, s, t, theta_e, gyro, accel, tau=None, t_encoder=None):
            if not first:
                first.append((core, s.copy()))
            calls.append((t, np.array(theta_e), np.array(gyro), np.array(accel),
                          None if tau is None else np.array(tau), t_encoder))
            return reference(core, s, t, theta_e, gyro, accel, tau, t_encoder)

        import cmd_drake.systems.ekf as system
        from cmd_drake.runner import run_scenario
        update = system._ekf_update

        def python_update(s, meas, tau, has_tau, t, period, kc, W, pack):   # the system, in Python
            n = W.shape[0]
            held = s[14 + n:14 + 2 * n].tolist() if has_tau else None
            if has_tau:
                s[14 + n:14 + 2 * n] = tau
            r = spy(core_of[0], s, float(meas[n + 6]), meas[:n], meas[n:n + 3],
                    meas[n + 3:n + 6], held, float(meas[n + 7]))
            L = core_of[0].layout     # the held estimate at the next update time
            s[L.next] = core_of[0].estimate(s, (np.floor(t / period + 0.5) + 1) * period)
            return r

        core_of = []
        init = system.CmdEkf._on_initialize

        def on_init(self, context, discrete_state):
            core_of[:] = [self.core]
            return init(self, context, discrete_state)

        system._ekf_update, system.CmdEkf._on_initialize = python_update, on_init
        try:
            run_scenario(scenario, plots=False, replay=False, seed=seed)
        finally:
            system._ekf_update, system.CmdEkf._on_initialize = update, init
        core, s0 = first[0]
        oracle = ReferenceEkf(core).step
        L = core.layout
        a, b = s0.copy(), s0.copy()
        codes = set()
        for t, te, gyro, acc, tau, t_enc in calls:
            r = oracle(a, t, te, gyro, acc, tau, t_enc)
            self.assertEqual(core.step(b, t, te, gyro, acc, tau, t_enc), r)
            codes.add(r)
            # a few ulp of the covariance's scale (P_0 = 100 for theta_p and
            # the velocities at the start: rounding there stays in the cross
            # terms, e.g. cov(vx, b_q), after P has shrunk), more where the
            # solve with S (encoder rows of R 1e-6, the accelerometer's 1e-2:
            # ill-conditioned) amplifies them
            np.testing.assert_allclose(b, a, rtol=1e-10, atol=2e-15 * max(
                1.0, np.max(np.abs(a[L.P])), np.max(np.abs(s0[L.P]))))
            b[:] = a
        self.assertEqual(codes, codes_expected)
        return a, core

    def test_ekf_step_parts_are_the_model_functions(self):
        """The kernel's prediction and measurement rows against `ekf_model`'s
        ``F`` and ``h, H`` (the body velocity model, no gate)."""
        from cmd_drake.estimation import ekf_model, kernels as ek
        from cmd_drake.estimation.ekf import EkfCore
        from cmd_drake.estimation.ekf_parameters import EkfParameters
        params = CmdParameters.prototype()
        core = EkfCore(params, EkfParameters(velocity_model="body"))
        kc = core._kc.copy()
        kc[ek.K_ACC_GATE] = 0.0
        n, dt, b_r = core.n_w, 1e-3, 0.004
        for _ in range(20):
            x = np.concatenate([RNG.uniform(-0.3, 0.3, 1), RNG.normal(size=2),
                                0.02 * RNG.normal(size=2)])
            u, theta_prev = RNG.normal(size=3), RNG.normal(size=n)
            z_enc = theta_prev + 0.01 * RNG.normal(size=n)
            a = np.array([0.3, 9.81 * math.sin(0.1), 9.81 * math.cos(0.1)])
            th, vx, vy, b_p, b_q = x
            qq, rr = u[1] - b_q, u[2] - b_r
            dthp, dphi, omega_by = ekf_model.body_rates(x, u, b_r)
            P = np.diag(RNG.uniform(0.1, 1.0, 5))
            P0 = P.copy()
            self.assertEqual(ek.predict_covariance(P, kc, dt, dt, th, vx, vy, qq, rr), (vx, vy))
            Fm = ekf_model.F(x, u, dt)
            np.testing.assert_allclose(P, Fm @ P0 @ Fm.T + np.diag(core.Q), rtol=1e-15,
                                       atol=1e-18)
            y, Hk = np.zeros(n + 3), np.zeros((n + 3, 5))
            s = np.zeros(14 + n)
            s[14:] = theta_prev
            meas = np.concatenate([z_enc, u, a])
            ek.encoder_rows(y, Hk, meas, s, 14, core.W, dt, dt, dt, dthp, vx, vy, dphi,
                            omega_by, math.sin(th))
            ayz = math.hypot(a[1], a[2])
            ek.accelerometer_rows(y, Hk, P, kc, n, a[0], a[1], a[2], ayz, math.sin(th),
                                  math.cos(th), 0.0, 0.0)
            h = ekf_model.h(x, u, theta_prev, dt, params, b_r)
            Hm = ekf_model.H(x, u, theta_prev, dt, params, b_r)
            np.testing.assert_allclose(y[:n], z_enc - h[:n], rtol=0, atol=1e-15)
            np.testing.assert_allclose(y[n:n + 2], a[1:] / ayz - h[n:n + 2], rtol=0, atol=1e-15)
            np.testing.assert_allclose(Hk[:n + 2], Hm[:n + 2], rtol=1e-14, atol=1e-17)

    def test_ekf_estimate_is_the_core_estimate(self):
        from cmd_drake.estimation import kernels as ek
        from cmd_drake.estimation.ekf import EkfCore
        from cmd_drake.estimation.ekf_parameters import EkfParameters
        core = EkfCore(CmdParameters.prototype(), EkfParameters())
        s = core.initial_state(RNG.normal(size=8))
        s[:10] = RNG.normal(size=10)
        s[core.layout.t], s[core.layout.init] = 0.25, 1.0
        out = np.empty(8)
        for t in (None, 0.2, 0.25, 0.2513):
            ek.ekf_estimate(s, 0.0 if t is None else t, t is not None, out)
            np.testing.assert_array_equal(out, core.estimate(s, t))


if __name__ == "__main__":
    unittest.main()
