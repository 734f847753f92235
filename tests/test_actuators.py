"""Wheel-motor effects and their compensation (thesis 4.3)."""

import math
import unittest

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cmd_drake.errors import ParameterError
from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.model.motors import (
    CoggingModel,
    CoggingParameters,
    MotorCompensationParameters,
    WheelMotorParameters,
    kinetic_friction,
)
from cmd_drake.params import CmdParameters, load_typed
from cmd_drake.systems.actuators import MotorCompensation, WheelMotors
from cmd_drake.systems.plant import CmdPlant

P = CmdParameters.prototype()
RNG = np.random.default_rng(20240504)


def _random_states(n, rng=RNG):
    X = rng.uniform(-1, 1, (n, 8))
    X[:, 3] *= 0.5
    theta = rng.uniform(-20, 20, (n, P.n_w))
    return X, theta


def _eval(system, command, x, theta):
    ctx = system.CreateDefaultContext()
    system.GetInputPort("torque_command").FixValue(ctx, np.asarray(command, dtype=float))
    system.GetInputPort("state").FixValue(ctx, np.asarray(x, dtype=float))
    system.GetInputPort("wheel_angles").FixValue(ctx, np.asarray(theta, dtype=float))
    return system.get_output_port(0).Eval(ctx).copy()


class TestWheelMotors(unittest.TestCase):

    def test_ports_and_feedthrough(self):
        for system, out in ((WheelMotors(P), "wheel_torques"),
                            (MotorCompensation(P), "compensated_command")):
            self.assertEqual(system.GetOutputPort(out).size(), 4)
            for name, size in (("torque_command", 4), ("state", 8), ("wheel_angles", 4)):
                port = system.GetInputPort(name)
                self.assertEqual(port.size(), size)
                self.assertTrue(system.HasDirectFeedthrough(port.get_index(), 0))

    def test_no_dependence_on_time_or_own_state(self):
        motors = WheelMotors(P)
        ctx = motors.CreateDefaultContext()
        x, theta = _random_states(1)
        for name, value in (("torque_command", [0.01, 0.02, -0.03, 0.0]),
                            ("state", x[0]), ("wheel_angles", theta[0])):
            motors.GetInputPort(name).FixValue(ctx, np.asarray(value))
        a = motors.get_output_port(0).Eval(ctx).copy()
        ctx.SetTime(12.5)  # a time-dependent cache would be invalidated and recomputed
        b = motors.get_output_port(0).Eval(ctx).copy()
        np.testing.assert_array_equal(a, b)

    def test_closed_loop_with_plant_builds_and_runs(self):
        b = DiagramBuilder()
        plant = b.AddSystem(CmdPlant(P))
        comp = b.AddSystem(MotorCompensation(P))
        motors = b.AddSystem(WheelMotors(P))
        cmd = b.AddSystem(ConstantVectorSource(np.array([0.01, -0.01, 0.02, 0.0])))
        b.Connect(cmd.get_output_port(0), comp.GetInputPort("torque_command"))
        b.Connect(comp.get_output_port(0), motors.GetInputPort("torque_command"))
        b.Connect(motors.get_output_port(0), plant.get_input_port(0))
        for s in (comp, motors):
            b.Connect(plant.GetOutputPort("state"), s.GetInputPort("state"))
            b.Connect(plant.GetOutputPort("wheel_angles"), s.GetInputPort("wheel_angles"))
        diagram = b.Build()  # no algebraic loop
        sim = Simulator(diagram)
        sim.AdvanceTo(0.1)
        x = plant.GetOutputPort("state").Eval(plant.GetMyContextFromRoot(sim.get_context()))
        self.assertTrue(np.all(np.isfinite(x)))
        self.assertGreater(np.abs(x).max(), 1e-4)

    def test_saturation(self):
        x, theta = np.zeros(8), np.zeros(4)
        limit = P.motor.controller_torque_limit
        self.assertAlmostEqual(limit, 0.1845)
        on = WheelMotors(P, WheelMotorParameters.ideal(saturation=True))
        np.testing.assert_allclose(_eval(on, [1.0, -1.0, 0.05, -0.05], x, theta),
                                   [limit, -limit, 0.05, -0.05])
        custom = WheelMotors(P, WheelMotorParameters.ideal(saturation=True, torque_limit=0.1))
        np.testing.assert_allclose(_eval(custom, [1.0, -1.0, 0.05, -0.2], x, theta),
                                   [0.1, -0.1, 0.05, -0.1])
        off = WheelMotors(P, WheelMotorParameters.ideal())
        np.testing.assert_array_equal(_eval(off, [1.0, -1.0, 0.05, -0.05], x, theta),
                                      [1.0, -1.0, 0.05, -0.05])

    def test_cogging_period_is_2pi_over_48(self):
        model = CoggingModel(CoggingParameters(), P.n_w)
        theta = RNG.uniform(-10, 10, (50, 4))
        np.testing.assert_allclose(model(theta + 2 * math.pi / 48), model(theta), atol=1e-15)
        # not periodic at any shorter step: half a period flips the sign
        np.testing.assert_allclose(model(theta + math.pi / 48), -model(theta), atol=1e-15)
        # one revolution sampled finely: the spectrum's only line is at 48 cycles/rev
        N = 4096
        grid = np.arange(N) * 2 * math.pi / N
        tau = np.array([model(np.full(4, a))[0] for a in grid])
        spectrum = np.abs(np.fft.rfft(tau)) * 2 / N
        self.assertEqual(int(np.argmax(spectrum)), 48)
        self.assertAlmostEqual(spectrum[48], 2.5e-3, places=12)
        spectrum[48] = 0
        self.assertLess(spectrum.max(), 1e-15)

    def test_cogging_in_angle_relative_to_body(self):
        motors = WheelMotors(P, WheelMotorParameters.ideal(cogging=True))
        x = np.zeros(8)
        x[3] = 0.3  # pendulum pitched: the cogging angle is theta_i - theta_p
        theta = np.array([0.3, 0.3 + 0.01, 1.0, -2.0])
        out = _eval(motors, np.zeros(4), x, theta)
        expected = 2.5e-3 * np.sin(48 * (theta - 0.3))
        np.testing.assert_allclose(out, expected, atol=1e-15)
        self.assertEqual(out[0], 0.0)

    def test_multi_harmonic_and_offsets(self):
        cog = CoggingParameters(harmonics=[48, 96, 24], amplitudes=[2e-3, 5e-4, 3e-4],
                                phases=[0.1, -0.4, 1.0], wheel_offsets=[0.0, 0.1, 0.2, 0.3])
        model = CoggingModel(cog, 4)
        th = np.array([0.5, 0.5, 0.5, 0.5])
        ref = [sum(a * math.sin(n * (t + o) + ph) for n, a, ph in
                   zip(cog.harmonics, cog.amplitudes, cog.phases))
               for t, o in zip(th, cog.wheel_offsets)]
        np.testing.assert_allclose(model(th), ref, atol=1e-16)

    def test_friction_opposes_relative_motion(self):
        motors = WheelMotors(P, WheelMotorParameters.ideal(friction=True))
        kin = CmdKinematics(P)
        X, theta = _random_states(200)
        for x, th in zip(X, theta):
            tau = _eval(motors, np.zeros(4), x, th)
            rates = kin.encoder_rates(x[4:])
            np.testing.assert_array_equal(np.sign(tau), -np.sign(rates))
            self.assertTrue(np.all(np.abs(tau) <= 3.5e-3))
            # dissipative: the friction power sum tau_i dtheta_e,i is negative
            self.assertLess(float(tau @ rates), 0.0)
        # far from zero speed it is the kinetic friction of the prototype
        np.testing.assert_allclose(kinetic_friction([10.0, -10.0, 0.3, 0.0], 3.5e-3, 0.1),
                                   [-3.5e-3, 3.5e-3, -3.5e-3 * math.tanh(3.0), 0.0])
        # the pendulum's own pitch rate turns the wheels relative to the body
        x = np.zeros(8)
        x[7] = 2.0
        np.testing.assert_allclose(_eval(motors, np.zeros(4), x, np.zeros(4)),
                                   np.full(4, 3.5e-3 * math.tanh(20.0)))

    def test_switches(self):
        X, theta = _random_states(20)
        cmd = RNG.uniform(-0.3, 0.3, (20, 4))
        lim = P.motor.controller_torque_limit
        cog = CoggingModel(CoggingParameters(), 4)
        kin = CmdKinematics(P)
        for sat in (False, True):
            for c in (False, True):
                for f in (False, True):
                    motors = WheelMotors(P, WheelMotorParameters(saturation=sat, cogging=c,
                                                                 friction=f))
                    for x, th, u in zip(X, theta, cmd):
                        expected = np.clip(u, -lim, lim) if sat else u.copy()
                        if c:
                            expected = expected + cog(th - x[3])
                        if f:
                            expected = expected + kinetic_friction(
                                kin.encoder_rates(x[4:]), 3.5e-3, 0.1)
                        np.testing.assert_allclose(_eval(motors, u, x, th), expected,
                                                   atol=1e-15)

    def test_compensation_cancels_the_motor_model(self):
        motors = WheelMotors(P, WheelMotorParameters(saturation=False))
        comp = MotorCompensation(P, MotorCompensationParameters(
            model=WheelMotorParameters(saturation=False)))
        X, theta = _random_states(100)
        cmd = RNG.uniform(-0.1, 0.1, (100, 4))
        for x, th, u in zip(X, theta, cmd):
            np.testing.assert_allclose(_eval(motors, _eval(comp, u, x, th), x, th), u,
                                       atol=1e-16)
        # each half of the compensation cancels only its own effect
        only_cog = MotorCompensation(P, MotorCompensationParameters(friction=False))
        x, th, u = X[0], theta[0], cmd[0]
        residual = _eval(motors, _eval(only_cog, u, x, th), x, th) - u
        np.testing.assert_allclose(residual, kinetic_friction(
            CmdKinematics(P).encoder_rates(x[4:]), 3.5e-3, 0.1), atol=1e-16)
        off = MotorCompensation(P, MotorCompensationParameters(cogging=False, friction=False))
        np.testing.assert_array_equal(_eval(off, u, x, th), u)

    def test_bad_parameters_and_yaml(self):
        with self.assertRaisesRegex(ParameterError, "motors.kinetic_friction"):
            WheelMotorParameters(kinetic_friction=-1.0)
        with self.assertRaisesRegex(ParameterError, "motors.friction_rate_width"):
            WheelMotorParameters(friction_rate_width=0.0)
        with self.assertRaisesRegex(ParameterError, "cogging.harmonics"):
            CoggingParameters(harmonics=[48, 0], amplitudes=[1e-3, 1e-3], phases=[0, 0])
        with self.assertRaisesRegex(ParameterError, "equal lengths"):
            CoggingParameters(harmonics=[48], amplitudes=[1e-3, 1e-3], phases=[0])
        with self.assertRaisesRegex(ParameterError, "wheel_offsets"):
            WheelMotors(P, WheelMotorParameters(
                cogging_model=CoggingParameters(wheel_offsets=[0.0, 0.1])))
        text = ("saturation: false\nkinetic_friction: 0.004\n"
                "cogging_model:\n  harmonics: [48, 96]\n  amplitudes: [0.002, 0.0005]\n"
                "  phases: [0.0, 0.5]\n")
        m = load_typed(WheelMotorParameters, text=text)
        self.assertEqual(m.cogging_model.harmonics, [48, 96])
        self.assertFalse(m.saturation)
        WheelMotors(P, m)
        with self.assertRaisesRegex(ParameterError, "friction_rate_width"):
            load_typed(WheelMotorParameters, text="friction_rate_width: -1\n")


# ---------------------------------------------------------------------------
# Fig 4.10: a wheel-speed PI loop shows the cogging ripple; compensation removes it.
# ---------------------------------------------------------------------------
class _WheelRig(LeafSystem):
    """The robot lifted with all wheels turning together at rate omega (a test
    rig): n I_wx domega = sum tau_i - n k_vw omega.  Reports the CMD state a
    pure body-y motion at that wheel rate would have (``vy = -r_w omega``,
    so ``W v = omega`` for every wheel, 3.1.5) and the wheel angles."""

    def __init__(self, params):
        LeafSystem.__init__(self)
        self.p = params
        n = params.n_w
        self.DeclareContinuousState(2)  # theta, omega
        self._tau = self.DeclareVectorInputPort("wheel_torques", n)
        ticket = {self.all_state_ticket()}
        self.DeclareVectorOutputPort("state", 8, self._state, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("wheel_angles", n, self._angles,
                                     prerequisites_of_calc=ticket)

    def _state(self, context, out):
        th, w = context.get_continuous_state_vector().CopyToVector()
        r = self.p.r_w
        out.SetFromVector([0, -r * th, 0, 0, 0, -r * w, 0, 0])

    def _angles(self, context, out):
        th = context.get_continuous_state_vector().GetAtIndex(0)
        out.SetFromVector(np.full(self.p.n_w, th))

    def DoCalcTimeDerivatives(self, context, derivatives):
        th, w = context.get_continuous_state_vector().CopyToVector()
        tau = self._tau.Eval(context)
        n = self.p.n_w
        dw = (tau.sum() - n * self.p.k_vw * w) / (n * self.p.I_wx)
        derivatives.get_mutable_vector().SetFromVector([w, dw])


class _SpeedPI(LeafSystem):
    """Discrete PI on the wheel rate (1 kHz), the same command to every wheel."""

    def __init__(self, params, kp, ti, setpoint, dt=1e-3):
        LeafSystem.__init__(self)
        self.kp, self.ti, self.r, self.dt, self.n = kp, ti, setpoint, dt, params.n_w
        self.W = CmdKinematics(params).wheel_matrix
        self._x = self.DeclareVectorInputPort("state", 8)
        self._s = self.DeclareDiscreteState(2)  # integral, held command
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)
        self.DeclareVectorOutputPort("torque_command", self.n, self._out,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, ds):
        x = self._x.Eval(context)
        w = (self.W @ x[4:7])[0]
        integral = context.get_discrete_state(self._s).GetAtIndex(0) + (self.r - w) * self.dt
        ds.get_mutable_vector(self._s).SetFromVector(
            [integral, self.kp * ((self.r - w) + integral / self.ti)])

    def _out(self, context, out):
        out.SetFromVector(np.full(self.n, context.get_discrete_state(self._s).GetAtIndex(1)))


def _mismatched_model(gain=0.8, phase_deg=10.0):
    """The compensation's motor model when it is identified imperfectly:
    cogging amplitudes and the friction offset ``gain`` times the motor's, the
    cogging phases shifted by ``phase_deg`` (in the cogging's own period)."""
    true = WheelMotorParameters()
    cog = true.cogging_model
    return WheelMotorParameters(
        cogging_model=CoggingParameters(
            harmonics=list(cog.harmonics), amplitudes=[gain * a for a in cog.amplitudes],
            phases=[ph + math.radians(phase_deg) for ph in cog.phases],
            wheel_offsets=list(cog.wheel_offsets)),
        kinetic_friction=gain * true.kinetic_friction,
        friction_rate_width=true.friction_rate_width)


def _speed_loop(compensate, duration=2.5, kp=2e-3, setpoint=3.0, model=None):
    """The Fig 4.10 rig under the speed PI; ``model``: the compensation's motor
    model (default: the motor's own, `WheelMotorParameters()`)."""
    b = DiagramBuilder()
    rig = b.AddSystem(_WheelRig(P))
    pi = b.AddSystem(_SpeedPI(P, kp=kp, ti=6.0, setpoint=setpoint))
    motors = b.AddSystem(WheelMotors(P))
    comp = b.AddSystem(MotorCompensation(P, MotorCompensationParameters(
        cogging=compensate, friction=compensate,
        model=WheelMotorParameters() if model is None else model)))
    b.Connect(rig.GetOutputPort("state"), pi.GetInputPort("state"))
    b.Connect(pi.get_output_port(0), comp.GetInputPort("torque_command"))
    b.Connect(comp.get_output_port(0), motors.GetInputPort("torque_command"))
    b.Connect(motors.get_output_port(0), rig.get_input_port(0))
    for s in (comp, motors):
        b.Connect(rig.GetOutputPort("state"), s.GetInputPort("state"))
        b.Connect(rig.GetOutputPort("wheel_angles"), s.GetInputPort("wheel_angles"))
    log = LogVectorOutput(rig.GetOutputPort("state"), b, publish_period=1e-3)
    sim = Simulator(b.Build())
    ctx = sim.get_mutable_context()
    rig_ctx = rig.GetMyMutableContextFromRoot(ctx)
    rig_ctx.SetContinuousState([0.0, setpoint])
    sim.AdvanceTo(duration)
    data = log.FindLog(ctx)
    t = data.sample_times()
    omega = -data.data()[5] / P.r_w
    keep = t > 1.0
    t, omega = t[keep], omega[keep]
    # ripple: what remains after removing the slow PI transient (a quadratic)
    residual = omega - np.polyval(np.polyfit(t, omega, 2), t)
    return t, omega, residual


class TestFig410Ripple(unittest.TestCase):

    def test_cogging_ripple_and_its_compensation(self):
        t, omega, ripple_off = _speed_loop(compensate=False)
        _, omega_on, ripple_on = _speed_loop(compensate=True)
        std_off, std_on = ripple_off.std(), ripple_on.std()
        # Without compensation: a visible ripple (Fig 4.10 after t = 8 s) at the
        # cogging frequency 48 * omega / (2 pi) ~ 22.9 Hz.
        self.assertGreater(std_off, 0.05)
        freqs = np.fft.rfftfreq(len(ripple_off), d=1e-3)
        peak = freqs[np.argmax(np.abs(np.fft.rfft(ripple_off)))]
        self.assertAlmostEqual(peak, 48 * np.mean(omega) / (2 * math.pi), delta=1.0)
        # With compensation (model = motor): the ripple shrinks by orders of magnitude.
        self.assertLess(std_on, 1e-3 * std_off)
        # and friction no longer pulls the speed below the setpoint
        self.assertLess(abs(np.mean(omega_on) - 3.0), abs(np.mean(omega) - 3.0))

    def test_mismatched_compensation_reduces_the_ripple_partially(self):
        """The case above cancels algebraically (model = motor).  With the
        compensation's cogging amplitude and friction offset at 80 % of the
        motor's and its cogging phase 10 degrees off, the cogging left over is
        |1 - 0.8 exp(i 10 deg)| = 0.254 of the motor's.  Measured: ripple std
        0.394 rad/s uncompensated (mean speed 1.60 rad/s: friction drags it
        down), 0.0655 rad/s mismatched (mean 2.71 rad/s), 1.3e-6 rad/s exact:
        a reduction to 0.166 (the wheel inertia also filters the faster
        cogging more: 0.254 x 12.2 Hz / 20.7 Hz = 0.15)."""
        _, omega_off, ripple_off = _speed_loop(compensate=False)
        _, omega_mm, ripple_mm = _speed_loop(compensate=True, model=_mismatched_model())
        ratio = ripple_mm.std() / ripple_off.std()
        self.assertGreater(ratio, 0.08)   # partial: far from the exact case's 3e-6
        self.assertLess(ratio, 0.3)       # but clear (measured 0.166)
        # the ripple left is still the cogging's, at 48 omega / (2 pi)
        freqs = np.fft.rfftfreq(len(ripple_mm), d=1e-3)
        peak = freqs[np.argmax(np.abs(np.fft.rfft(ripple_mm)))]
        self.assertAlmostEqual(peak, 48 * np.mean(omega_mm) / (2 * math.pi), delta=1.0)
        # 80 % of the friction offset: the speed gets closer to the setpoint, not onto it
        self.assertLess(abs(np.mean(omega_mm) - 3.0), 0.5 * abs(np.mean(omega_off) - 3.0))
        self.assertGreater(abs(np.mean(omega_mm) - 3.0), 0.1)   # measured 0.29 rad/s


if __name__ == "__main__":
    unittest.main()
