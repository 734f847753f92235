"""The TVLQR loop's reference path (issue 9): the trajectory reference (two
Drake ``TrajectorySource`` s) against the `ReferenceTrajectory`'s first-order
holds (bit for bit, also at the breaks and outside the range, where it
clamps) and against linear interpolation of the samples, and the TVLQR
update's compiled gain look-up against the Python rule it replaced (``round``
half to even, clamped)."""

import unittest

import numpy as np

from cmd_drake.control import kernels as ck

RNG = np.random.default_rng(90)


class TrajectoryReferenceTest(unittest.TestCase):

    def test_trajectory_reference_outputs(self):
        # Drake's TrajectorySource on the ReferenceTrajectory's first-order holds:
        # the holds' values bit for bit, clamped before and after the samples
        from cmd_drake.planning.trajectory import ReferenceTrajectory
        from cmd_drake.systems.trajectory_reference import TrajectoryReference
        times = np.arange(50) * 0.002
        traj = ReferenceTrajectory(times, RNG.normal(size=(50, 8)), RNG.normal(size=(50, 4)),
                                   RNG.normal(size=(50, 4)))
        source = TrajectoryReference(traj)
        context = source.CreateDefaultContext()
        self.assertEqual(source.get_output_port().get_name(), "reference")
        for t in np.r_[-0.01, times, 0.0031, 0.2]:
            context.SetTime(t)
            clamped = min(max(t, times[0]), times[-1])
            np.testing.assert_array_equal(source.get_output_port().Eval(context),
                                          traj.state_trajectory.value(t)[:, 0])
            np.testing.assert_array_equal(
                source.get_feedforward_output_port().Eval(context),
                traj.tau_trajectory.value(t)[:, 0])
            i = min(np.searchsorted(times, clamped, side="right") - 1, len(times) - 2)
            w = (clamped - times[i]) / (times[i + 1] - times[i])
            np.testing.assert_allclose(source.get_output_port().Eval(context),
                                       traj.states[i] + w * (traj.states[i + 1] - traj.states[i]),
                                       atol=1e-12)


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
