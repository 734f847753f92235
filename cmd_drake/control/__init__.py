"""cmd_drake.control: controllers of the CMD, pure math (no Drake systems).

- `PartialFeedbackLinearization` (thesis 5.1): input and state transforms, feedback,
  torques; the steady-state lean (5.3.2-5.3.13) in `cmd_drake.control.steady_state`.
- `cmd_drake.control.backstepping_laws`: the backstepping laws of 5.3 and 5.5 as
  pure functions; `cmd_drake.control.inertial_velocity_law` the law of 5.4.
- `design_lqr`, `linearize_upright`, `LqrDesign` (`cmd_drake.control.lqr`): the
  discrete LQR balance design; `design_tvlqr`, `TvlqrDesign`
  (`cmd_drake.control.tvlqr`): the TVLQR tracking gains of 7.2;
  `cmd_drake.control.mpc`: the first dual-mode MPC (pseudo-reference);
  `cmd_drake.control.mpc_preview`: the thesis' MPC of 6.1 (reference preview,
  c_inf, the Lyapunov cost, the maximal admissible set of the autonomous model)
  with its output constraints and slack schemes (`mpc_constraints`), the
  maximal admissible set's LP algorithm (`terminal_set`) and the QP back ends
  (`qp_solvers`: Clarabel, OSQP, DAQP, ProxQP).
- The Drake systems built on them live in `cmd_drake.systems` (`lqr`, `tvlqr`,
  `backstepping`, `mpc`).

Names are imported on first use, so ``import cmd_drake.control`` stays cheap.
"""

from cmd_drake._lazy import lazy_getattr

_LAZY = {
    "PartialFeedbackLinearization": "cmd_drake.control.pfl",
    "lean_for": "cmd_drake.control.steady_state",
    "steady_lean": "cmd_drake.control.steady_state",
    "steady_lean_rate": "cmd_drake.control.steady_state",
    "steady_velocity_set": "cmd_drake.control.steady_state",
    "steady_velocity_boundary": "cmd_drake.control.steady_state",
    "BodyVelocityGains": "cmd_drake.control.backstepping_laws",
    "PositionGains": "cmd_drake.control.backstepping_laws",
    "body_velocity_law": "cmd_drake.control.backstepping_laws",
    "position_law": "cmd_drake.control.backstepping_laws",
    "InertialVelocityGains": "cmd_drake.control.inertial_velocity_law",
    "inertial_velocity_law": "cmd_drake.control.inertial_velocity_law",
    "LqrDesign": "cmd_drake.control.lqr",
    "design_lqr": "cmd_drake.control.lqr",
    "linearize_upright": "cmd_drake.control.lqr",
    "TvlqrDesign": "cmd_drake.control.tvlqr",
    "design_tvlqr": "cmd_drake.control.tvlqr",
    "PreviewMpcSettings": "cmd_drake.control.mpc_preview",
    "design_preview_mpc": "cmd_drake.control.mpc_preview",
}


__getattr__ = lazy_getattr(__name__, _LAZY)


__all__ = list(_LAZY)
