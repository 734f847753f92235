"""``estimator: ekf``: the thesis' sensors and extended Kalman filter (4.5-4.6).

The config (`EkfEstimatorConfig`) and its wiring (`add_ekf_estimator`) live in
`cmd_drake.config.ekf` for now; this module gives it the `EstimatorConfig`
hooks and registers it.
"""

from cmd_drake.config.registry import register_estimator
from cmd_drake.config.ekf import EkfEstimatorConfig, add_ekf_estimator, estimation_summary


def _add_to(self, builder, plant, applied_torques, params, initial_state, commanded_torques):
    """Wire sensors and filter (plant -> sensors -> EKF); returns the `EkfEstimator`."""
    return add_ekf_estimator(builder, plant, applied_torques, params, self, initial_state,
                             commanded_torques=commanded_torques)


if not hasattr(EkfEstimatorConfig, "add_to"):
    EkfEstimatorConfig.add_to = _add_to
    EkfEstimatorConfig.summary = staticmethod(estimation_summary)
register_estimator("ekf")(EkfEstimatorConfig)
