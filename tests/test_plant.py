"""CmdPlant: ports, scalar conversion, linearisation and a short simulation."""

import unittest
import warnings

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import LinearQuadraticRegulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize

from cmd_drake import CmdModel, CmdParameters
from cmd_drake.systems.plant import CmdPlant, CmdPlant_

LAYOUTS = {
    3: dict(alpha=[np.pi / 4, -np.pi / 4, np.pi / 4], l=[-0.1, 0.0, 0.1]),
    4: dict(),
    5: dict(alpha=[0.5, -0.7, 0.8, -0.4, 1.0], l=[-0.15, -0.06, 0.02, 0.07, 0.16]),
}


def _finite_difference_linearization(plant, x0, u0, h=1e-6):
    ctx = plant.CreateDefaultContext()
    port = plant.get_input_port(0)
    deriv = plant.AllocateTimeDerivatives()

    def f(x, u):
        ctx.SetContinuousState(x)
        port.FixValue(ctx, u)
        plant.CalcTimeDerivatives(ctx, deriv)
        return deriv.get_vector().CopyToVector()

    n, m = len(x0), len(u0)
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        A[:, i] = (f(x0 + e, u0) - f(x0 - e, u0)) / (2 * h)
    for j in range(m):
        e = np.zeros(m)
        e[j] = h
        B[:, j] = (f(x0, u0 + e) - f(x0, u0 - e)) / (2 * h)
    return A, B


class TestPlantPorts(unittest.TestCase):

    def test_ports_and_sizes(self):
        plant = CmdPlant(CmdParameters.prototype())
        self.assertEqual(plant.num_input_ports(), 2)
        self.assertEqual(plant.get_input_port(0).get_name(), "wheel_torques")
        self.assertEqual(plant.get_input_port(0).size(), 4)
        # the optional push (tests/test_push.py), after the torques: Linearize and
        # the LQR designs take the first input
        self.assertEqual(plant.get_input_port(1).get_name(), "disturbance")
        self.assertEqual(plant.get_input_port(1).size(), 4)
        self.assertEqual(plant.GetOutputPort("state").size(), 8)
        self.assertEqual(plant.GetOutputPort("wheel_angles").size(), 4)
        ctx = plant.CreateDefaultContext()
        self.assertEqual(ctx.num_continuous_states(), 12)
        # Outputs do not depend on the input (no algebraic loops).
        self.assertFalse(plant.HasDirectFeedthrough(0, 0))
        self.assertFalse(plant.HasDirectFeedthrough(1, 0))
        self.assertFalse(plant.HasDirectFeedthrough(0, 1))

    def test_without_wheel_angles(self):
        plant = CmdPlant(CmdParameters.prototype(), wheel_angles=False)
        self.assertEqual(plant.CreateDefaultContext().num_continuous_states(), 8)
        self.assertFalse(plant.HasOutputPort("wheel_angles"))

    def test_state_output_and_derivatives_match_model(self):
        """The fused hot path equals the model's reference evaluation, for
        every layout and both text variants."""
        variants = [dict(layout, **opts) for layout in LAYOUTS.values()
                    for opts in ({}, dict(roller_self_friction=True, pendulum_inertia="text"))]
        rng = np.random.default_rng(1)
        for kwargs in variants:
            with self.subTest(**{k: str(v) for k, v in kwargs.items()}):
                params = CmdParameters.prototype(**kwargs)
                n = params.n_w
                plant = CmdPlant(params)
                model = CmdModel(params)
                ctx = plant.CreateDefaultContext()
                x = rng.uniform(-1, 1, 8)
                theta = rng.uniform(-3, 3, n)
                tau = rng.uniform(-0.1, 0.1, n)
                plant.SetState(ctx, x, theta)
                plant.get_input_port(0).FixValue(ctx, tau)
                np.testing.assert_allclose(plant.GetOutputPort("state").Eval(ctx), x)
                np.testing.assert_allclose(plant.GetOutputPort("wheel_angles").Eval(ctx), theta)
                d = plant.EvalTimeDerivatives(ctx).CopyToVector()
                np.testing.assert_allclose(d[:8], model.state_derivative(x, tau), rtol=1e-13,
                                           atol=1e-13)
                np.testing.assert_allclose(d[8:], model.kinematics.wheel_rates(x[4:]),
                                           rtol=1e-13, atol=1e-13)
                # ... and the scalar-generic path used under AutoDiffXd.
                np.testing.assert_allclose(
                    np.asarray(model.forward_dynamics_generic(x[:4], x[4:], tau), dtype=float),
                    d[4:8], rtol=1e-12, atol=1e-12)


class TestScalarConversion(unittest.TestCase):

    def test_autodiff_and_symbolic_instantiations(self):
        plant = CmdPlant(CmdParameters.prototype())
        ad = plant.ToAutoDiffXd()
        self.assertIsInstance(ad, CmdPlant_[AutoDiffXd])
        self.assertEqual(ad.params.n_w, 4)
        sym = plant.ToSymbolic()
        ctx = sym.CreateDefaultContext()
        sym.get_input_port(0).FixValue(ctx, np.zeros(4))
        sym.EvalTimeDerivatives(ctx)  # evaluates symbolically without error

    def test_autodiff_linearization_equals_finite_difference(self):
        for n_w, layout in LAYOUTS.items():
            with self.subTest(n_w=n_w):
                plant = CmdPlant(CmdParameters.prototype(**layout))
                rng = np.random.default_rng(n_w)
                x0 = np.concatenate([rng.uniform(-0.5, 0.5, 8), rng.uniform(-1, 1, n_w)])
                u0 = rng.uniform(-0.05, 0.05, n_w)
                ctx = plant.CreateDefaultContext()
                ctx.SetContinuousState(x0)
                plant.get_input_port(0).FixValue(ctx, u0)
                lin = Linearize(plant, ctx, equilibrium_check_tolerance=np.inf)
                A_fd, B_fd = _finite_difference_linearization(plant, x0, u0)
                np.testing.assert_allclose(lin.A(), A_fd, rtol=1e-6, atol=1e-6 * np.abs(A_fd).max())
                np.testing.assert_allclose(lin.B(), B_fd, rtol=1e-6, atol=1e-6 * np.abs(B_fd).max())

    def test_drake_linearize_equals_the_analysis_linearisation(self):
        """Drake's Linearize on the plant equals cmd_drake.analysis.linearize
        at the upright and hanging equilibria."""
        from cmd_drake.analysis.linearization import linearize
        for n_w, layout in LAYOUTS.items():
            params = CmdParameters.prototype(**layout)
            plant = CmdPlant(params, wheel_angles=False)
            for theta_p in (0.0, np.pi):
                with self.subTest(n_w=n_w, theta_p=theta_p):
                    ctx = plant.CreateDefaultContext()
                    plant.SetState(ctx, [0.3, -0.2, 0.7, theta_p, 0, 0, 0, 0])
                    plant.get_input_port(0).FixValue(ctx, np.zeros(n_w))
                    lin = Linearize(plant, ctx)
                    ref = linearize(params, theta_p, x=0.3, y=-0.2, phi=0.7)
                    np.testing.assert_allclose(lin.A(), ref.A, rtol=1e-12, atol=1e-12)
                    np.testing.assert_allclose(lin.B(), ref.B, rtol=1e-12, atol=1e-12)

    def test_lqr_directly_on_the_plant(self):
        for n_w, layout in LAYOUTS.items():
            with self.subTest(n_w=n_w):
                plant = CmdPlant(CmdParameters.prototype(**layout), wheel_angles=False)
                ctx = plant.CreateDefaultContext()
                plant.get_input_port(0).FixValue(ctx, np.zeros(n_w))
                Q = np.diag([1, 1, 1, 0.1, 0.01, 0.01, 0.01, 0.01])
                controller = LinearQuadraticRegulator(plant, ctx, Q, 0.5 * np.eye(n_w))
                lin = Linearize(plant, ctx)
                K = -controller.D()
                eig = np.linalg.eigvals(lin.A() - lin.B() @ K)
                self.assertLess(np.max(eig.real), 0.0)
                # The open loop is unstable upright (3.2.2).
                self.assertGreater(np.max(np.linalg.eigvals(lin.A()).real), 1.0)


class TestSimulation(unittest.TestCase):

    def test_hanging_pendulum_swings_and_decays(self):
        """Zero torque: the hanging equilibrium (theta_p = pi) is stable, and a
        small swing about it decays through friction."""
        params = CmdParameters.prototype()
        builder = DiagramBuilder()
        plant = builder.AddSystem(CmdPlant(params))
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(4)))
        builder.Connect(zero.get_output_port(), plant.get_input_port(0))
        diagram = builder.Build()
        sim = Simulator(diagram)
        ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
        plant.SetState(ctx, [0, 0, 0, np.pi - 0.2, 0, 0, 0, 0])
        model = CmdModel(params)
        e0 = model.energy(plant.GetOutputPort("state").Eval(ctx))
        sim.AdvanceTo(3.0)
        x = plant.GetOutputPort("state").Eval(ctx)
        self.assertLess(abs(x[3] - np.pi), 0.2)
        self.assertLess(model.energy(x), e0)

    def test_h_p_zero_warns(self):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            CmdPlant(CmdParameters.prototype(h_p=0.0))
        self.assertTrue(any("controllability" in str(m.message) for m in w))


if __name__ == "__main__":
    unittest.main()
