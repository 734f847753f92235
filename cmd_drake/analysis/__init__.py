"""Analysis of the CMD model (thesis 3.2.2): exact linearisation about the
equilibria, Kalman controllability and stability of the linearisation, and the
Lie-bracket accessibility rank of the nonlinear control-affine model.

`controllability_report` collects all of it in a dict and
`format_controllability_report` prints it (``cmd-drake analyze controllability``).
"""

from cmd_drake.analysis.accessibility import (
    ACCESSIBILITY_RTOL,
    THESIS_SET,
    ControlAffineForm,
    LieBracketEvaluator,
    accessibility_rank,
    accessibility_summary,
    bracket_levels,
    bracket_name,
    parse_bracket,
)
from cmd_drake.analysis.controllability import (
    KALMAN_RTOL,
    RankResult,
    controllability_matrix,
    controllability_rank,
    controllability_report,
    format_controllability_report,
    numerical_rank,
    stability,
    uncontrollable_modes,
)
from cmd_drake.analysis.linearization import (
    Linearization,
    equilibrium_state,
    linearize,
    linearize_at,
    state_derivative_generic,
)

__all__ = [
    "Linearization", "equilibrium_state", "linearize", "linearize_at", "state_derivative_generic",
    "KALMAN_RTOL", "RankResult", "controllability_matrix", "controllability_rank",
    "controllability_report", "format_controllability_report", "numerical_rank", "stability",
    "uncontrollable_modes", "ACCESSIBILITY_RTOL", "THESIS_SET", "ControlAffineForm",
    "LieBracketEvaluator", "accessibility_rank", "accessibility_summary", "bracket_levels",
    "bracket_name", "parse_bracket",
]
