"""The sensors (thesis 4.5) as the package samples them: `SensorSuite`.

Per sensor (encoders, gyroscope, accelerometer): ports, quantisation, noise
statistics, the bias random walk, the error models and their per-run draws,
and the kinematics of noise-free sensors against finite differences of a
simulated CmdPlant run.  The randomness is Drake's, in the Context: the
suite's ``noise`` and ``errors`` inputs come from ``RandomSource`` systems
(`add_random_sources`) and a seed is ``SetRandomContext(context,
RandomGenerator(seed))``; unconnected, the sensors are noise- and error-free.
"""

import math
import unittest

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cmd_drake.errors import ParameterError
from cmd_drake.estimation.sensor_kinematics import (
    pendulum_rates,
    point_position,
    specific_force,
    world_to_pendulum,
)
from cmd_drake.params import CmdParameters, load_typed
from cmd_drake.systems.plant import CmdPlant
from cmd_drake.systems.sensor_suite import SensorSuite, add_random_sources
from cmd_drake.systems.sensors import (
    N_ERROR_DRAWS,
    AccelerometerParameters,
    EncoderParameters,
    GyroscopeParameters,
    SensorErrors,
    draw_sensor_errors,
)

P = CmdParameters.prototype()
H = 1e-3  # sample period of the default sensors
TAU = np.array([0.03, -0.02, 0.015, 0.005])
X0 = np.array([0.0, 0.0, 0.3, 0.05, 0.2, -0.1, 2.0, 0.5])
MOUNT = [0.02, -0.03, 0.12]


def _suite(params=P, encoders=None, gyroscope=None, accelerometer=None, **kw):
    """A `SensorSuite`; the sensors not under test keep their defaults."""
    return SensorSuite(params, encoders, gyroscope, accelerometer, **kw)


def _sample_once(suite, inputs, port):
    """Run the initialization event of a standalone suite with fixed inputs
    (``state``, ``wheel_angles``, ``wheel_torques``; zeros by default) and
    return the output ``port``."""
    ctx = suite.CreateDefaultContext()
    n = suite.n_w
    values = {"state": np.zeros(8), "wheel_angles": np.zeros(n), "wheel_torques": np.zeros(n)}
    values.update(inputs)
    for name, value in values.items():
        suite.GetInputPort(name).FixValue(ctx, np.asarray(value, dtype=float))
    sim = Simulator(suite, ctx)
    sim.Initialize()
    return suite.GetOutputPort(port).Eval(ctx).copy()


def _static_diagram(suite, state, ports, wheel_angles=None):
    """A suite fed a constant state (wheels at ``wheel_angles``, default 0;
    no torque) with its random sources; ``(diagram, loggers of ports)``."""
    b = DiagramBuilder()
    sensor = b.AddSystem(suite)
    n = suite.n_w
    wheels = np.zeros(n) if wheel_angles is None else wheel_angles
    for name, value in (("state", state), ("wheel_angles", wheels),
                        ("wheel_torques", np.zeros(n))):
        src = b.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        b.Connect(src.get_output_port(0), sensor.GetInputPort(name))
    add_random_sources(b, sensor)
    loggers = [LogVectorOutput(sensor.GetOutputPort(p), b, publish_period=suite.period)
               for p in ports]
    return b.Build(), loggers


def _run(diagram, loggers, duration, seed):
    """Simulate ``diagram`` for ``duration`` with the Context drawn from
    ``seed``; the logs (sample k at row k, the initialization sample
    dropped)."""
    sim = Simulator(diagram)
    diagram.SetRandomContext(sim.get_mutable_context(), RandomGenerator(seed))
    sim.Initialize()
    sim.AdvanceTo(duration)
    return [lg.FindLog(sim.get_context()).data().T[1:] for lg in loggers]


def _static_run(suite, state, duration, ports, seed=0, wheel_angles=None):
    """`_run` of `_static_diagram`."""
    return _run(*_static_diagram(suite, state, ports, wheel_angles), duration, seed)


def _drawn_errors(suite, seeds):
    """The run's `SensorErrors` the suite reports for each Context seed (one
    diagram, re-randomised per seed)."""
    diagram, _ = _static_diagram(suite, np.zeros(8), ())
    ctx = diagram.CreateDefaultContext()
    sctx = suite.GetMyContextFromRoot(ctx)
    out = []
    for seed in seeds:
        diagram.SetRandomContext(ctx, RandomGenerator(seed))
        out.append(SensorErrors.from_vector(suite.get_sensor_errors_output_port().Eval(sctx)))
    return out


def _simulated_run(suite, duration=0.4, accuracy=1e-10, seed=None):
    """CmdPlant under constant torques from X0 (it leans and spins), with the
    suite (noise- and error-free, or with its random sources drawn from
    ``seed``); returns (states at t_k, gyro rates at t_k, accel at t_k,
    encoder angles at t_k), t_k = k H."""
    b = DiagramBuilder()
    plant = b.AddSystem(CmdPlant(P))
    src = b.AddSystem(ConstantVectorSource(TAU))
    b.Connect(src.get_output_port(0), plant.get_input_port(0))
    state = plant.GetOutputPort("state")
    lx = LogVectorOutput(state, b, publish_period=H)
    b.AddSystem(suite)
    b.Connect(state, suite.get_state_input_port())
    b.Connect(src.get_output_port(0), suite.get_wheel_torques_input_port())
    b.Connect(plant.GetOutputPort("wheel_angles"), suite.get_wheel_angles_input_port())
    logs = [LogVectorOutput(suite.GetOutputPort(name), b, publish_period=H)
            for name in ("gyro_rates", "specific_force", "encoder_angles")]
    if seed is not None:
        add_random_sources(b, suite)
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    if seed is not None:
        diagram.SetRandomContext(ctx, RandomGenerator(seed))
    sim.get_mutable_integrator().set_target_accuracy(accuracy)
    plant.SetState(plant.GetMyMutableContextFromRoot(ctx), X0, np.zeros(P.n_w))
    sim.Initialize()
    sim.AdvanceTo(duration)
    X = lx.FindLog(ctx).data().T[:-1]
    # A logger publishing at t_k sees the sample of t_{k-1}: drop row 0.
    out = [lg.FindLog(ctx).data().T[1:] for lg in logs]
    return (X, *out)


def _richardson_second_difference(y, h):
    """Second derivative at rows 2..N-3 with O(h^4) error."""
    d1 = (y[2:] - 2 * y[1:-1] + y[:-2]) / h ** 2
    d2 = (y[4:] - 2 * y[2:-2] + y[:-4]) / (4 * h ** 2)
    return (4 * d1[1:-1] - d2) / 3


def _richardson_first_difference(y, h):
    d1 = (y[2:] - y[:-2]) / (2 * h)
    d2 = (y[4:] - y[:-4]) / (4 * h)
    return (4 * d1[1:-1] - d2) / 3


class TestEncoders(unittest.TestCase):

    def test_ports_and_no_feedthrough(self):
        suite = _suite()
        for name, size in (("state", 8), ("wheel_angles", 4), ("wheel_torques", 4)):
            self.assertEqual(suite.GetInputPort(name).size(), size)
        for name, size in (("measurements", 14), ("encoder_angles", 4), ("gyro_rates", 3),
                           ("specific_force", 3), ("sample_time", 1), ("reading_times", 3),
                           ("gyro_bias", 3), ("sampled_state", 8)):
            self.assertEqual(suite.GetOutputPort(name).size(), size)
        # no output depends directly on an input (no algebraic loop through
        # the plant), except the run's errors before they are latched
        for i in range(suite.num_input_ports()):
            for o in range(suite.num_output_ports()):
                expected = (suite.get_input_port(i).get_name(),
                            suite.get_output_port(o).get_name()) == ("errors", "sensor_errors")
                self.assertEqual(suite.HasDirectFeedthrough(i, o), expected)
        self.assertEqual(suite.GetInputPort("noise").size(), 12 + 4)
        self.assertEqual(suite.GetInputPort("errors").size(), N_ERROR_DRAWS)
        self.assertEqual(suite.GetOutputPort("sensor_errors").size(), SensorErrors.SIZE)
        self.assertEqual(suite.period, 1e-3)

    def test_quantisation_step_is_2pi_over_8192(self):
        enc = _suite()
        self.assertEqual(enc.counts_per_rev, 8192)
        self.assertEqual(enc.encoder_step, 2 * math.pi / 8192)
        step = enc.encoder_step
        theta_p = 0.0123
        # Sweep wheel 0 across ~10 counts in sub-count increments.
        angles = 1.0 + np.linspace(0.0, 10.3 * step, 97)
        readings = []
        for a in angles:
            out = _sample_once(enc, {"state": [0, 0, 0, theta_p, 0, 0, 0, 0],
                                     "wheel_angles": [a, -a, 2 * a, 0.0]}, "encoder_angles")
            readings.append(out)
        readings = np.array(readings)
        counts = readings / step
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
        theta_e = angles - theta_p
        # to the nearest count: |reading - true| <= step / 2
        self.assertTrue(np.all(np.abs(readings[:, 0] - theta_e) <= step / 2 + 1e-12))
        levels = np.unique(np.round(counts[:, 0]))
        self.assertGreaterEqual(len(levels), 10)
        np.testing.assert_array_equal(np.diff(levels), 1.0)
        steps = np.diff(np.unique(readings[:, 0]))
        np.testing.assert_allclose(steps, 2 * math.pi / 8192, rtol=1e-9)
        # reads theta_i - theta_p: wheel 3 is at 0, so -theta_p quantised
        np.testing.assert_allclose(readings[:, 3], step * math.floor(-theta_p / step + 0.5))

    def test_at_rest_at_zero_the_encoders_read_mid_count(self):
        # A robot at rest at theta_i - theta_p = 0 sits in the middle of a count,
        # not on its edge: a rounding-sized motion either way reads the same.
        enc = _suite()
        step = enc.encoder_step
        for a in (0.0, 1e-16, -1e-16, 0.49 * step, -0.49 * step):
            with self.subTest(angle=a):
                out = _sample_once(enc, {"state": [0] * 8, "wheel_angles": [a, -a, 0.0, 0.0]},
                                   "encoder_angles")
                np.testing.assert_array_equal(out, 0.0)
        out = _sample_once(enc, {"state": [0] * 8, "wheel_angles": [0.51 * step, -0.51 * step,
                                                                    0.0, 0.0]},
                           "encoder_angles")
        np.testing.assert_allclose(out[:2], [step, -step], rtol=1e-12)

    def test_counts_override_and_held_between_samples(self):
        enc = _suite(encoders=EncoderParameters(counts_per_rev=100), rate_hz=200.0)
        self.assertEqual(enc.encoder_step, 2 * math.pi / 100)
        X, _, _, E = _simulated_run(enc, duration=0.05)
        # Logged at 1 kHz, sampled at 200 Hz: each sample held for 5 log rows.
        changes = np.flatnonzero(np.any(np.diff(E, axis=0) != 0, axis=1)) + 1
        self.assertTrue(np.all(changes % 5 == 0), changes)
        self.assertGreater(len(changes), 3)

    def test_encoders_follow_simulated_wheels(self):
        enc = _suite()
        X, _, _, E = _simulated_run(enc, duration=0.2)
        # integrate the true encoder rates W v - dtheta_p from the logged states
        from cmd_drake.model.kinematics import CmdKinematics
        kin = CmdKinematics(P)
        rates = np.array([kin.encoder_rates(x[4:]) for x in X])
        from scipy.integrate import cumulative_trapezoid
        theta_e = -X[0, 3] + cumulative_trapezoid(rates, dx=H, axis=0, initial=0.0)
        # to the nearest count, plus the motion within a held sample (measured
        # 2e-6 rad; the trapezoidal integral of the logged rates lags by that)
        err = E - theta_e
        self.assertTrue(np.all(np.abs(err) <= enc.encoder_step / 2 + 1e-5))
        self.assertGreater(np.max(np.abs(err)), 0.4 * enc.encoder_step)   # quantised

    def test_noise_is_drawn_in_the_context(self):
        # the angle noise is the suite's "encoders" noise channels: the same
        # Context seed gives the same readings, another seed others
        diagram, loggers = _static_diagram(_suite(encoders=EncoderParameters(noise_std=1e-2)),
                                           np.zeros(8), ("encoder_angles",),
                                           wheel_angles=[0.1, 0.2, 0.3, 0.4])
        (a,), (b,), (c,) = (_run(diagram, loggers, 0.01, seed) for seed in (3, 3, 4))
        np.testing.assert_array_equal(a, b)
        self.assertFalse(np.array_equal(a, c))
        self.assertGreater(np.ptp(a, axis=0).min(), 0)          # it is noise
        # a fixed noise input: theta + noise_std * n, then quantised
        enc = _suite(encoders=EncoderParameters(noise_std=1e-2))
        n = np.zeros(enc.noise_layout.size)
        n[enc.noise_layout.encoders] = [1.0, -1.0, 0.5, 0.0]
        got = _sample_once(enc, {"wheel_angles": [0.1, 0.2, 0.3, 0.4], "noise": n},
                           "encoder_angles")
        step = enc.encoder_step
        np.testing.assert_array_equal(
            got, step * np.floor((np.array([0.1, 0.2, 0.3, 0.4]) + 1e-2 * n[-4:]) / step + 0.5))

    def test_bad_parameters(self):
        with self.assertRaisesRegex(ParameterError, "encoders.counts_per_rev"):
            _suite(encoders=EncoderParameters(counts_per_rev=0))
        with self.assertRaisesRegex(ParameterError, "encoders.rate_hz"):
            _suite(encoders=EncoderParameters(rate_hz=-1.0))
        with self.assertRaisesRegex(ParameterError, "sensors.rate_hz"):
            _suite(rate_hz=0.0)

    def test_general_wheel_count(self):
        p3 = CmdParameters.prototype(alpha=[0.7, -0.7, 0.7], l=[-0.1, 0.0, 0.1])
        enc = _suite(p3)
        out = _sample_once(enc, {"wheel_angles": [0.5, 1.0, -1.0]}, "encoder_angles")
        self.assertEqual(out.shape, (3,))


class TestGyroscope(unittest.TestCase):

    def test_measurements_hold_the_readings_and_their_time(self):
        # the filter's input is the taps in one vector, stamped one period
        # behind a logger (it sees the sample of t_{k-1} at t_k)
        suite = _suite(encoders=EncoderParameters(noise_std=1e-4))
        b = DiagramBuilder()
        plant = b.AddSystem(CmdPlant(P))
        src = b.AddSystem(ConstantVectorSource(TAU))
        b.Connect(src.get_output_port(0), plant.get_wheel_torques_input_port())
        b.AddSystem(suite)
        b.Connect(plant.get_state_output_port(), suite.get_state_input_port())
        b.Connect(plant.get_wheel_angles_output_port(), suite.get_wheel_angles_input_port())
        b.Connect(src.get_output_port(0), suite.get_wheel_torques_input_port())
        names = ("measurements", "encoder_angles", "gyro_rates", "specific_force",
                 "sample_time", "reading_times")
        logs = {n: LogVectorOutput(suite.GetOutputPort(n), b, H) for n in names}
        sim = Simulator(b.Build())
        ctx = sim.get_mutable_context()
        plant.SetState(plant.GetMyMutableContextFromRoot(ctx), X0, np.zeros(4))
        sim.Initialize()
        sim.AdvanceTo(0.05)
        data = {n: lg.FindLog(ctx).data() for n, lg in logs.items()}
        M = suite.measurement_layout
        fields = {"encoder_angles": M.encoder_angles, "gyro_rates": M.gyro_rates,
                  "specific_force": M.specific_force, "reading_times": M.reading_times,
                  "sample_time": slice(M.sample_time, M.sample_time + 1)}
        for n, sl in fields.items():
            self.assertGreater(np.ptp(data[n]), 0)
            np.testing.assert_array_equal(data["measurements"][sl], data[n])
        times = logs["sample_time"].FindLog(ctx).sample_times()
        np.testing.assert_allclose(data["sample_time"][0, 2:], times[2:] - H, atol=1e-12)
        np.testing.assert_array_equal(data["reading_times"], np.repeat(data["sample_time"], 3, 0))

    def test_same_seed_identical_different_seed_different(self):
        def run(seed):
            X, G, A, _ = _simulated_run(_suite(), duration=0.05, accuracy=1e-6, seed=seed)
            return G, A
        g1, a1 = run(7)
        g2, a2 = run(7)
        g3, a3 = run(8)
        np.testing.assert_array_equal(g1, g2)
        np.testing.assert_array_equal(a1, a2)
        self.assertGreater(np.abs(g1 - g3).max(), 1e-4)
        self.assertGreater(np.abs(a1 - a3).max(), 1e-3)

    def test_the_same_diagram_runs_any_seed_again(self):
        # nothing random lives on the systems: one diagram, simulations in
        # any order, each seed its own readings
        diagram, loggers = _static_diagram(_suite(), np.zeros(8), ("gyro_rates",))
        runs = [_run(diagram, loggers, 0.02, seed)[0] for seed in (5, 6, 5)]
        self.assertEqual(runs[0].shape[0], 20)
        np.testing.assert_array_equal(runs[0], runs[2])
        self.assertFalse(np.array_equal(runs[0], runs[1]))
        # and a default Context (no SetRandomContext) is reproducible too
        a, b = (Simulator(diagram) for _ in range(2))
        for sim in (a, b):
            sim.AdvanceTo(0.01)
        np.testing.assert_array_equal(loggers[0].FindLog(a.get_context()).data(),
                                      loggers[0].FindLog(b.get_context()).data())

    def test_run_errors_are_latched_at_initialization(self):
        # the errors' RandomSource (interval 1e9 s) draws again at t = 0; the
        # suite keeps the errors the run started with, and reports them
        suite = _suite()
        diagram, _ = _static_diagram(suite, np.zeros(8), ())
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        diagram.SetRandomContext(ctx, RandomGenerator(3))
        sctx = suite.GetMyContextFromRoot(ctx)
        before = suite.get_sensor_errors_output_port().Eval(sctx).copy()
        source = diagram.GetSubsystemByName("sensor_errors")
        u0 = source.get_output_port().Eval(source.GetMyContextFromRoot(ctx)).copy()
        np.testing.assert_array_equal(before, suite.draw_errors(u0).to_vector())
        sim.AdvanceTo(0.01)
        u1 = source.get_output_port().Eval(source.GetMyContextFromRoot(ctx))
        self.assertFalse(np.array_equal(u0, u1))                 # the source moved on
        np.testing.assert_array_equal(suite.get_sensor_errors_output_port().Eval(sctx), before)

    def test_drawn_errors_within_mpu9250_bounds(self):
        draws = _drawn_errors(_suite(), range(20))
        S = np.array([g.gyro_scale for g in draws])
        M = np.array([g.gyro_misalignment for g in draws])
        self.assertTrue(np.all(np.abs(S - 1) <= 0.03))
        off = ~np.eye(3, dtype=bool)
        self.assertTrue(np.all(np.abs(M[:, off]) <= 0.02))
        np.testing.assert_array_equal(M[:, np.eye(3, dtype=bool)], 1.0)
        # they do vary with the seed and use most of the range
        self.assertGreater(np.ptp(S), 0.03)
        self.assertGreater(np.ptp(M[:, off]), 0.02)
        # the transform of the uniform draws: ends of the ranges, none at 0.5
        p = GyroscopeParameters()
        lo = draw_sensor_errors(p, p.ideal(), np.zeros(N_ERROR_DRAWS))
        np.testing.assert_allclose(lo.gyro_scale, 0.97)
        np.testing.assert_allclose(lo.gyro_misalignment[off], -0.02)
        self.assertTrue(np.all(np.isfinite(lo.gyro_initial_bias)))
        mid = draw_sensor_errors(p, p.ideal(), np.full(N_ERROR_DRAWS, 0.5))
        np.testing.assert_array_equal(mid.gyro_scale, 1.0)
        np.testing.assert_array_equal(mid.gyro_misalignment, np.eye(3))
        np.testing.assert_array_equal(mid.gyro_initial_bias, 0.0)
        # the bias is N(0, bias_std^2): its draws over many runs
        u = np.random.default_rng(0).uniform(size=(4000, N_ERROR_DRAWS))
        b = np.array([draw_sensor_errors(p, p.ideal(), ui).gyro_initial_bias for ui in u])
        np.testing.assert_allclose(b.std(axis=0), p.bias_std, rtol=0.05)

    def test_explicit_linear_model_inverts_as_in_4_5_2(self):
        S = [1.02, 0.97, 1.01]
        M = [[1.0, 0.015, -0.01], [0.02, 1.0, 0.005], [-0.012, 0.018, 1.0]]
        b = [0.01, -0.02, 0.03]
        gyro = _suite(gyroscope=GyroscopeParameters.ideal(scale=S, misalignment=M, bias=b))
        x = np.array([0, 0, 0, 0.3, 0, 0, 1.5, -0.7])
        u = np.random.default_rng(1).uniform(size=N_ERROR_DRAWS)   # given errors win
        m = _sample_once(gyro, {"state": x, "errors": u}, "gyro_rates")
        # (4.5.2): Omega = M S^-1 (m - b)
        omega = np.array(M) @ np.diag(1 / np.array(S)) @ (m - b)
        np.testing.assert_allclose(omega, pendulum_rates(x), rtol=0, atol=1e-14)
        np.testing.assert_allclose(pendulum_rates(x),
                                   [-0.7, math.sin(0.3) * 1.5, math.cos(0.3) * 1.5])
        # the exact correction (calibrated: ideal) inverts S M^-1
        np.testing.assert_allclose(gyro.draw_errors(u).gyro_correction(),
                                   np.array(M) @ np.diag(1 / np.array(S)), atol=1e-15)

    def test_white_noise_std(self):
        sigma = 2e-3
        gyro = _suite(gyroscope=GyroscopeParameters.ideal(noise_std=sigma))
        x = np.array([0, 0, 0, 0.0, 0, 0, 0.0, 0.0])
        (G,) = _static_run(gyro, x, 10.0, ("gyro_rates",), seed=11)
        self.assertGreaterEqual(len(G), 9999)
        std = G.std(axis=0)
        np.testing.assert_allclose(std, sigma, rtol=0.1)
        np.testing.assert_allclose(G.mean(axis=0), 0.0, atol=4 * sigma / math.sqrt(len(G)))
        # white: lag-1 autocorrelation ~ 0
        r1 = [np.corrcoef(G[:-1, i], G[1:, i])[0, 1] for i in range(3)]
        self.assertLess(np.max(np.abs(r1)), 0.05)

    def test_bias_random_walk_variance_grows_linearly(self):
        rw = 1e-3  # rad/s / sqrt(s)
        gyro = _suite(gyroscope=GyroscopeParameters.ideal(bias_random_walk=rw))
        (R, B) = _static_run(gyro, np.zeros(8), 20.0, ("gyro_rates", "gyro_bias"), seed=2)
        # the rate output carries the bias exactly (no noise, ideal scale)
        np.testing.assert_array_equal(R, B)
        for lag in (1, 10, 100):
            d = B[lag::lag] - B[:-lag:lag]  # non-overlapping increments
            var = d.var()
            expected = rw ** 2 * lag * H
            self.assertAlmostEqual(var / expected, 1.0, delta=0.15, msg=f"lag {lag}")
        # mean zero: it is a walk about its start
        self.assertLess(abs(np.mean(np.diff(B, axis=0))), 4 * rw * math.sqrt(H) / math.sqrt(len(B)))

    def test_noise_free_gyro_against_simulated_kinematics(self):
        X, G, _, _ = _simulated_run(_suite(gyroscope=GyroscopeParameters.ideal()))
        self.assertGreater(np.ptp(X[:, 3]), 0.5)   # it really leans and yaws
        self.assertGreater(np.ptp(X[:, 2]), 0.3)
        # integrate the gyro (Simpson) and compare with theta_p, phi
        from scipy.integrate import simpson
        s, c = np.sin(X[:, 3]), np.cos(X[:, 3])
        dphi = s * G[:, 1] + c * G[:, 2]
        self.assertAlmostEqual(simpson(G[:, 0], dx=H), X[-1, 3] - X[0, 3], delta=1e-8)
        self.assertAlmostEqual(simpson(dphi, dx=H), X[-1, 2] - X[0, 2], delta=1e-8)
        # and pointwise against (Richardson) finite differences of the angles
        np.testing.assert_allclose(G[2:-2, 0], _richardson_first_difference(X[:, 3], H),
                                   rtol=0, atol=1e-7)
        np.testing.assert_allclose(dphi[2:-2], _richardson_first_difference(X[:, 2], H),
                                   rtol=0, atol=1e-7)
        # the rate about b_y (the EKF's pseudo-measurement) is zero
        np.testing.assert_allclose(c * G[:, 1] - s * G[:, 2], 0.0, atol=1e-12)

    def test_conventions_match_the_ekf_model(self):
        from cmd_drake.estimation import ekf_model
        gyro = _suite(gyroscope=GyroscopeParameters.ideal())
        for x in (np.array([0, 0, 0.4, 0.3, 0.1, -0.2, 1.5, -0.7]),
                  np.array([0, 0, -2.0, -0.8, 0.0, 0.3, -0.6, 2.0])):
            u = _sample_once(gyro, {"state": x}, "gyro_rates")
            x_ekf = np.array([x[3], x[4], x[5], 0.0, 0.0])
            dtheta_p, dphi, omega_by = ekf_model.body_rates(x_ekf, u)
            np.testing.assert_allclose([dtheta_p, dphi, omega_by], [x[7], x[6], 0.0],
                                       atol=1e-14)
        # the EKF's gravity rows: (a_y, a_z)/|.| = (sin, cos) theta_p when only gravity acts
        x = np.array([0, 0, 0, 0.3, 0, 0, 0, 0])
        f = specific_force(x, np.zeros(4), [0, 0, 0.1], P.g)
        np.testing.assert_allclose(ekf_model.accelerometer_measurement(f),
                                   [math.sin(0.3), math.cos(0.3)], atol=1e-15)

    def test_bad_parameters(self):
        with self.assertRaisesRegex(ParameterError, "gyroscope.noise_std"):
            _suite(gyroscope=GyroscopeParameters(noise_std=-1.0))
        with self.assertRaisesRegex(ParameterError, "gyroscope.misalignment"):
            _suite(gyroscope=GyroscopeParameters(misalignment=[[2, 0, 0], [0, 1, 0], [0, 0, 1]]))
        with self.assertRaisesRegex(ParameterError, "gyroscope.bias"):
            _suite(gyroscope=GyroscopeParameters(bias=[0.0, 1.0]))

    def test_yaml(self):
        text = "noise_std: 0.002\nbias: [0.01, 0.0, -0.01]\n"
        p = load_typed(GyroscopeParameters, text=text)
        self.assertEqual(p.bias, [0.01, 0.0, -0.01])
        self.assertIsNone(p.scale)
        gyro = _suite(gyroscope=p)
        np.testing.assert_array_equal(gyro.draw_errors().gyro_initial_bias, [0.01, 0.0, -0.01])
        with self.assertRaisesRegex(ParameterError, "noise_std"):
            load_typed(GyroscopeParameters, text="noise_std: -3\n")
        # the per-sensor seed is gone: the run's seed is the Context's
        with self.assertRaisesRegex(ParameterError, r"^seed: .*unknown"):
            load_typed(GyroscopeParameters, text="seed: 4\n")


class TestAccelerometer(unittest.TestCase):

    def test_reads_plus_g_along_pz_at_rest_upright(self):
        acc = _suite(accelerometer=AccelerometerParameters.ideal())
        f = _sample_once(acc, {}, "specific_force")
        np.testing.assert_allclose(f, [0.0, 0.0, P.g], atol=1e-15)

    def test_pure_kinematics_cases(self):
        g = 9.81
        # tilted, not accelerating (dv given): gravity only, g (0, sin, cos)
        th = 0.4
        x = np.array([0, 0, 0, th, 0, 0, 0, 0])
        np.testing.assert_allclose(specific_force(x, np.zeros(4), [0, 0, 0.1], g),
                                   [0, g * math.sin(th), g * math.cos(th)], atol=1e-15)
        # steady yaw spin: centripetal toward the axis for a point off the axis
        w = 3.0
        x = np.array([0, 0, 0, 0, 0, 0, w, 0])
        np.testing.assert_allclose(specific_force(x, np.zeros(4), [0.05, 0, 0.1], g),
                                   [-0.05 * w ** 2, 0, g], atol=1e-14)
        # steady pitch rate: centripetal toward the wheel axis (-p_z)
        x = np.array([0, 0, 0, 0, 0, 0, 0, w])
        np.testing.assert_allclose(specific_force(x, np.zeros(4), [0, 0, 0.1], g),
                                   [0, 0, g - 0.1 * w ** 2], atol=1e-14)
        # pitch angular acceleration: Euler term alpha x r = (0, -ddtheta h, 0)
        np.testing.assert_allclose(
            specific_force(np.zeros(8), [0, 0, 0, 2.0], [0, 0, 0.1], g), [0, -0.2, g], atol=1e-15)
        # yaw rate with a body-x velocity: the omega x v term of the origin
        x = np.array([0, 0, 0, 0, 0.5, 0, w, 0])
        np.testing.assert_allclose(specific_force(x, np.zeros(4), [0, 0, 0], g),
                                   [0, 0.5 * w, g], atol=1e-15)

    def test_noise_free_accelerometer_against_finite_differences(self):
        acc = _suite(accelerometer=AccelerometerParameters.ideal(position=MOUNT))
        X, _, A, _ = _simulated_run(acc)
        self.assertGreater(np.abs(A - [0, 0, P.g]).max(), 3.0)  # far from static
        Pw = np.array([point_position(x, MOUNT) for x in X])
        a_world = _richardson_second_difference(Pw, H)
        f = np.array([world_to_pendulum(x[2], x[3]) @ (a + [0, 0, P.g])
                      for x, a in zip(X[2:-2], a_world)])
        np.testing.assert_allclose(A[2:-2], f, rtol=0, atol=1e-7)

    def test_vibration_noise_std(self):
        sigma = 0.2
        acc = _suite(accelerometer=AccelerometerParameters.ideal(noise_std=sigma))
        (A,) = _static_run(acc, np.zeros(8), 5.0, ("specific_force",), seed=9)
        np.testing.assert_allclose(A.std(axis=0), sigma, rtol=0.1)
        np.testing.assert_allclose(A.mean(axis=0), [0, 0, P.g], atol=4 * sigma / math.sqrt(len(A)))

    def test_bias_scale_misalignment(self):
        S = [1.02, 0.98, 1.03]
        M = [[1.0, 0.01, -0.02], [0.015, 1.0, 0.01], [0.0, -0.01, 1.0]]
        b = [0.1, -0.2, 0.05]
        acc = _suite(accelerometer=AccelerometerParameters.ideal(scale=S, misalignment=M, bias=b))
        m = _sample_once(acc, {}, "specific_force")
        np.testing.assert_allclose(np.array(M) @ np.diag(1 / np.array(S)) @ (m - b),
                                   [0, 0, P.g], atol=1e-14)
        Ta, ba = acc.draw_errors().accelerometer_correction()         # calibrated: ideal
        np.testing.assert_allclose(Ta, np.array(M) @ np.diag(1 / np.array(S)), atol=1e-15)
        np.testing.assert_array_equal(ba, b)
        drawn = _drawn_errors(_suite(), range(10))
        self.assertTrue(all(np.all(np.abs(a.accel_scale - 1) <= 0.03) for a in drawn))
        self.assertGreater(np.ptp([a.accel_bias for a in drawn]), 0.01)

    def test_from_calibration(self):
        class Cal:  # the fields of calibration.accelerometer.AccelerometerCalibration
            bias = [0.01, -0.02, 0.0]
            scale = [1.0, 1.01, 0.99]
            misalignment = np.eye(3)
            units = "g"
        p = AccelerometerParameters.from_calibration(Cal, g=P.g, noise_std=0.0)
        np.testing.assert_allclose(p.bias, np.array(Cal.bias) * P.g)
        self.assertEqual(p.scale, Cal.scale)
        _suite(accelerometer=p)

    def test_bad_parameters(self):
        with self.assertRaisesRegex(ParameterError, "accelerometer.position"):
            _suite(accelerometer=AccelerometerParameters(position=[0.0, math.nan, 0.1]))
        with self.assertRaisesRegex(ParameterError, "accelerometer.scale"):
            _suite(accelerometer=AccelerometerParameters(scale=[1.0, -1.0, 1.0]))


if __name__ == "__main__":
    unittest.main()
