"""The compiled kernels of the TVLQR loop's reference path (issue 9): the
trajectory source's first-order hold against Drake's
``PiecewisePolynomial.FirstOrderHold(...).value`` (bit for bit, also at the
breaks and outside the range, where it clamps), and the TVLQR update's gain
look-up against the Python rule it replaced (``round`` half to even, clamped)."""

import unittest

import numpy as np

from cmd_drake.control import kernels as ck

RNG = np.random.default_rng(90)


class FirstOrderHoldTest(unittest.TestCase):

    def test_first_order_hold_is_drakes(self):
        from pydrake.trajectories import PiecewisePolynomial
        for n, m, uniform in ((2, 1, False), (7, 3, False), (301, 8, True)):
            times = np.cumsum(np.r_[0.0, RNG.uniform(1e-3, 0.5, n - 1)]) if not uniform \
                else np.arange(n) * 1e-3 + 0.25
            values = RNG.normal(size=(n, m))
            pp = PiecewisePolynomial.FirstOrderHold(times, values.T)
            slopes = ck.first_order_hold_slopes(times, values)
            out = np.empty(m)
            queries = np.concatenate([times, RNG.uniform(times[0] - 1, times[-1] + 1, 500),
                                      (times[:-1] + times[1:]) / 2, [-np.inf, np.inf]])
            for t in queries:
                ck.first_order_hold_into(times, values, slopes, t, out)
                np.testing.assert_array_equal(out, pp.value(t)[:, 0], err_msg=f"t = {t}")

    def test_trajectory_source_outputs(self):
        from cmd_drake.planning.trajectory import ReferenceTrajectory
        from cmd_drake.systems.trajectory_source import TrajectoryReferenceSource
        times = np.arange(50) * 0.002
        traj = ReferenceTrajectory(times, RNG.normal(size=(50, 8)), RNG.normal(size=(50, 4)),
                                   RNG.normal(size=(50, 4)))
        source = TrajectoryReferenceSource(traj)
        context = source.CreateDefaultContext()
        for t in np.r_[-0.01, times, 0.0031, 0.2]:
            context.SetTime(t)
            np.testing.assert_array_equal(source.get_output_port().Eval(context),
                                          traj.state_trajectory.value(t)[:, 0])
            np.testing.assert_array_equal(
                source.get_feedforward_output_port().Eval(context),
                traj.tau_trajectory.value(t)[:, 0])


class TvlqrUpdateTest(unittest.TestCase):

    def test_gain_index_and_update(self):
        t0, period, last = 0.25, 0.002, 40
        K = RNG.normal(size=(last + 1, 4, 11))
        for t in np.r_[np.arange(-5, last + 5) * period + t0, t0 + period * (np.arange(20) + 0.5),
                       RNG.uniform(0, 1, 50)]:
            k = max(0, min(last, int(round((t - t0) / period))))
            self.assertEqual(ck.gain_index(t, t0, period, last), k)
            x, r, integral = RNG.normal(size=8), RNG.normal(size=8), RNG.normal(size=3)
            ff = 0.01 * RNG.normal(size=4)
            tau, nxt = ck.tvlqr_step(x, r, ff, integral, K[k], 0.1, period)
            tau2, nxt2 = np.empty(4), integral.copy()
            ck.tvlqr_update(x, r, ff, nxt2, K, t, t0, period, 0.1, tau2, nxt2)
            np.testing.assert_array_equal(tau2, tau)
            np.testing.assert_array_equal(nxt2, nxt)


if __name__ == "__main__":
    unittest.main()
