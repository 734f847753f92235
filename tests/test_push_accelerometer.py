"""The accelerometer feels the pushes (issue 11): the sensor suite's
``disturbance`` input, the compiled sample against the pure one and the
plant's own derivative, and in a closed loop (noise-free sensors, both plant
modes) the reading during a push against the specific force of the plant's
actual acceleration (the model with Q, and the logged state's finite
difference)."""

import unittest

import numpy as np
from pydrake.common import RandomGenerator

from cmd_drake.diagram import build, make_simulator
from cmd_drake.estimation import kernels as ek
from cmd_drake.estimation.sensor_kinematics import specific_force
from cmd_drake.params import CmdParameters
from cmd_drake.runner import DIAGRAMS
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.plant import CmdPlant
from cmd_drake.systems.sensor_suite import ERRORS_LAYOUT, SensorModels, SensorSuite

RNG = np.random.default_rng(111)
#: Noise-free, error-free sensors (the reading is the specific force itself).
IDEAL_ACC = ("estimator.accelerometer={noise_std: 0.0, bias: [0, 0, 0], scale: [1, 1, 1], "
             "misalignment: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}")


def _plant_dv(plant, context, x, tau, d):
    """The plant's own acceleration (its derivative's v part) under ``d``."""
    context.SetContinuousState(x)
    plant.get_wheel_torques_input_port().FixValue(context, tau)
    plant.get_disturbance_input_port().FixValue(context, d)
    return plant.EvalTimeDerivatives(context).CopyToVector()[4:8]


class PushedSampleTest(unittest.TestCase):
    """The sample with a push: pure = compiled = the plant's acceleration."""

    def test_sample_uses_the_plants_pushed_acceleration(self):
        models = SensorModels()
        plant = CmdPlant(wheel_angles=False)
        context = plant.CreateDefaultContext()
        errors = [0.0] * ERRORS_LAYOUT.size
        errors[ERRORS_LAYOUT.accel_distortion] = np.eye(3).ravel().tolist()
        errors[ERRORS_LAYOUT.gyro_distortion] = np.eye(3).ravel().tolist()
        noise = [0.0] * models.noise_layout.size
        r, g = models.accelerometer.position, models.params.g
        for _ in range(10):
            x = np.concatenate([RNG.uniform(-1, 1, 3), RNG.uniform(-0.5, 0.5, 1),
                                RNG.uniform(-1, 1, 4)])
            tau = RNG.uniform(-0.1, 0.1, 4)
            d = np.array([RNG.uniform(-20, 20), RNG.uniform(-20, 20), RNG.uniform(0, 0.3),
                          RNG.uniform(-1, 1)])
            theta = RNG.uniform(-3, 3, 4)
            acc = models.sample(0.0, x, theta, tau, noise, errors, d=d)[2]
            expected = specific_force(x, _plant_dv(plant, context, x, tau, d), r, g)
            np.testing.assert_allclose(acc, expected, rtol=0, atol=1e-10)
            unpushed = models.sample(0.0, x, theta, tau, noise, errors)[2]
            self.assertGreater(np.abs(np.subtract(acc, unpushed)).max(), 0.1)
            # a zero push is no push, bit for bit, in the pure and compiled samples
            zero = models.sample(0.0, x, theta, tau, noise, errors, d=np.zeros(4))[2]
            self.assertEqual(zero, unpushed)
            f0 = ek.specific_force(models._pack, tau, x[3], x[4], x[5], x[6], x[7], *r, g)
            fz = ek.specific_force_pushed(models._pack, tau, np.zeros(4), x[3], x[4], x[5],
                                          x[6], x[7], *r, g)
            self.assertEqual(f0, fz)
            fd = ek.specific_force_pushed(models._pack, tau, d, x[3], x[4], x[5], x[6], x[7],
                                          *r, g)
            np.testing.assert_allclose(fd, acc, rtol=0, atol=1e-12)

    def test_suite_port_is_optional_and_last(self):
        suite = SensorSuite(CmdParameters.prototype())
        port = suite.get_disturbance_input_port()
        self.assertEqual(port.size(), 4)
        self.assertEqual(port.get_index(), suite.num_input_ports() - 1)
        context = suite.CreateDefaultContext()
        self.assertFalse(port.HasValue(context))


class PushedAccelerometerLoopTest(unittest.TestCase):
    """balance_push.yaml's first push (30 N forward at the CoM, moved to
    0.2 s) with noise-free sensors, in both plant modes."""

    PUSH = "pushes=[{time_s: 0.2, duration_s: 0.1, force_n: [0.0, 30.0]}]"

    def _run(self, mode):
        scenario = load_scenario(DIAGRAMS / "balance_push.yaml", overrides=[
            self.PUSH, IDEAL_ACC, "duration=0.4", f"plant_mode={mode}"])
        built = build(scenario)
        diagram = built.diagram
        suite = diagram.GetSubsystemByName("sensors")
        hold = diagram.GetSubsystemByName("push_hold")
        torques = diagram.GetSubsystemByName("lqr_controller").GetOutputPort("wheel_torques")
        sim = make_simulator(built, RandomGenerator(0))
        sim.Initialize()
        root = sim.get_context()
        dt = suite.period
        rows = []
        for k in range(150, 320):
            t = k * dt
            # before the sample at t: the torque and push held over (t - dt, t)
            sim.AdvanceTo((k - 0.5) * dt)   # = the last (k' + 0.5) dt, exactly
            tau = torques.Eval(torques.get_system().GetMyContextFromRoot(root)).copy()
            d = hold.get_output_port().Eval(hold.GetMyContextFromRoot(root)).copy()
            sim.AdvanceTo((k + 0.5) * dt)
            sc = suite.GetMyContextFromRoot(root)
            self.assertAlmostEqual(suite.get_sample_time_output_port().Eval(sc)[0], t, places=9)
            rows.append((t, tau, d, suite.get_sampled_state_output_port().Eval(sc).copy(),
                         suite.get_specific_force_output_port().Eval(sc).copy()))
        return suite, rows

    def _check(self, mode):
        suite, rows = self._run(mode)
        plant = CmdPlant(wheel_angles=False)
        context = plant.CreateDefaultContext()
        r, g = suite.accelerometer.position, suite.params.g
        pushed = [i for i, row in enumerate(rows) if row[2][1] != 0.0]
        self.assertEqual(len(pushed), 100)          # 0.1 s at the 1 ms tick
        model_err, fd_err, effect = [], [], []
        for i, (_t, tau, d, x, meas) in enumerate(rows):
            f_model = specific_force(x, _plant_dv(plant, context, x, tau, d), r, g)
            model_err.append(np.abs(meas - f_model).max())
            if i in pushed:
                f_free = specific_force(x, _plant_dv(plant, context, x, tau, np.zeros(4)), r, g)
                effect.append(np.abs(meas - f_free).max())
                # the logged state's backward difference: the mean acceleration
                # over the tick that ends at the sample (torque and push held)
                if i - 1 in pushed:
                    dv = (x[4:8] - rows[i - 1][3][4:8]) / suite.period
                    fd_err.append(np.abs(meas - specific_force(x, dv, r, g)).max())
        # the reading is the model with Q at the true state, to rounding
        self.assertLess(max(model_err), 1e-9)
        # and the plant's actual acceleration: O(dt) from the backward difference
        self.assertLess(max(fd_err), 5e-3)
        # the push's share (M^-1 Q: several m/s^2) that the old suite missed
        self.assertGreater(min(effect), 5.0)
        return max(model_err), max(fd_err), min(effect)

    def test_discrete_plant(self):
        self._check("discrete")

    def test_continuous_plant(self):
        self._check("continuous")


class PushedEkfRecoveryTest(unittest.TestCase):
    """balance_push.yaml as shipped: the EKF, now fed the pushed accelerometer
    (its own model cannot know the push), still keeps the robot up and its
    lean estimate recovers after both pushes."""

    def test_ekf_recovers(self):
        from cmd_drake.diagram import simulate
        built = build(load_scenario(DIAGRAMS / "balance_push.yaml"))
        result = simulate(built, seed=0)
        self.assertFalse(result.fell)
        t = result.times
        e = np.abs(result.estimation["estimated_state"][:, 3] - result.states[:, 3])
        # measured (seed 0): max 1.7e-2 rad in [1, 2) s (4e-4 when the
        # accelerometer missed the push), RMS 2.9e-4 rad over [5, 7) s
        self.assertLess(e.max(), 0.05)
        settled = (t >= 5.0) & (t < 7.0)
        self.assertLess(np.sqrt(np.mean(e[settled] ** 2)), 1.5e-3)


if __name__ == "__main__":
    unittest.main()
