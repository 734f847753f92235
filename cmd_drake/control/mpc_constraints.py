"""Output constraints and slack-sharing schemes of the thesis' MPC (6.1.6-6.1.8), pure math.

Output constraints
------------------
The predicted state is kept within (all softened, `SLACK_GROUPS`):

* ``|theta_p| <= theta_p_max`` (group 0);
* the body velocity ``(vx, vy)`` inside a polygon of ``facets`` sides
  inscribed in the ellipse ``(vx/vx_max)^2 + (vy/vy_max)^2 <= 1`` (the
  thesis' figure beside 6.1.30 draws M = 4, 8, 16; the vertices lie at the
  angles ``2 pi m / M``, so for M = 8 there are vertices on both axes and
  ``|vx| <= vx_max``, ``|vy| <= vy_max`` hold at the vertices).  A facet
  whose outward normal is nearer the vx axis belongs to slack group 1 (vx),
  the others to group 2 (vy): the thesis weights four slacks (theta_p, vx,
  vy, dphi) but does not say how the polygon's facets share them;
* ``|dphi| <= dphi_max`` (group 3).

Each row is normalised to a bound of 1 (the author's code does this for the
polygon; here every output row) so that one absolute tolerance suits the
maximal admissible set's LPs.

Slack schemes
-------------
A softened row ``g' x_{k+d} <= 1 + s`` of the maximal admissible set (depth
``d``: the predicted step it constrains) gets its slack ``s`` from the scheme
(`SLACK_SCHEMES`; thesis 6.1.8, items 1-8, and the author's code's variants).
``n_i`` and ``n_block`` are the scheme's horizons, counted as the author's slack
shift counts them: "per step for k <= n_i" covers the first ``n_i`` constraint
instants ``d = 0 .. n_i - 1``, ``d = 0`` being the current state, whose rows the
QP drops (no decision changes them).  So the preset's "individual to n_i = 3
for theta_p and vy" gives theta_p and vy their own slacks at d = 1, 2, and vx
and dphi (individual at d = 0 only) the shared slack from d = 1 on.  (Counting
``d = 1 .. n_i`` instead let vx overshoot its limit by 14 % in Fig 6.7's x
step: a slack weighted 1e-5 on the first predicted step makes that constraint
free in closed loop.)  Slacks that
end up in no row are dropped (as the author's code trims them).  Weights:
``individual`` (per group) for the per-step and blocked slacks (times the
block length for a block, as in the author's code), ``shared`` for the slack
shared over the rest of the horizon.  All slack costs are quadratic (the
``S_s`` of (6.1.28)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import ParameterError

#: Slack groups (the four slack weights of the thesis' presets).
SLACK_GROUPS = ("theta_p", "vx", "vy", "dphi")

#: Every slack-sharing scheme, by name (thesis 6.1.8; the author's code's names in snake case).
SLACK_SCHEMES = {
    "none": "no softening: every output row hard",
    "individual": "one slack per row of the maximal admissible set (thesis: 65 rows, 44 -> 109 DoF)",
    "individual_to_nc": "one slack per constraint per step for d < n_c, hard after (item 2)",
    "shared": "one slack per constraint shared over the entire horizon (item 3)",
    "individual_to_ni": "one slack per constraint per step for d < n_i, hard after",
    "individual_to_nc_then_shared": "per step for d < n_c, one shared for d >= n_c (item 5)",
    "blocked_to_nc_then_shared": "one per n_block steps for d < n_c, one shared for d >= n_c "
                                 "(item 6)",
    "individual_to_ni_then_shared": "per step for d < n_i, one shared for d >= n_i (item 7)",
    "individual_to_ni_blocked_to_nc_then_shared": "per step for d < n_i, per n_block steps "
                                                  "for n_i <= d < n_c, shared for d >= n_c "
                                                  "(item 8)",
    "individual_to_ni_for_theta_p_and_vy_then_shared":
        "theta_p and vy: per step for d < n_i; vx and dphi: shared from d = 1; then one shared "
        "per constraint (the thesis' simulation preset)",
    "shared_to_nc_then_shared": "one shared for d < n_c, another shared for d >= n_c",
}


def output_rows(theta_p_max, vx_max, vy_max, dphi_max, facets: int = 8):
    """The output constraint rows on the state: ``(Gy (m, 8), group (m,))`` with
    ``Gy x <= 1`` (module docstring); infinite limits drop their rows."""
    rows, groups = [], []
    for sgn in (1.0, -1.0):
        if math.isfinite(theta_p_max):
            g = np.zeros(8)
            g[3] = sgn / theta_p_max
            rows.append(g)
            groups.append(0)
    if math.isfinite(vx_max) and math.isfinite(vy_max):
        ang = 2.0 * math.pi * np.arange(facets + 1) / facets
        vert = np.column_stack([vx_max * np.cos(ang), vy_max * np.sin(ang)])
        for m in range(facets):
            p, q = vert[m], vert[m + 1]
            n = np.array([q[1] - p[1], -(q[0] - p[0])])  # outward (counter-clockwise vertices)
            b = float(n @ p)
            g = np.zeros(8)
            g[4:6] = n / b
            rows.append(g)
            groups.append(1 if abs(n[0] / vx_max) >= abs(n[1] / vy_max) - 1e-12 else 2)
    for sgn in (1.0, -1.0):
        if math.isfinite(dphi_max):
            g = np.zeros(8)
            g[6] = sgn / dphi_max
            rows.append(g)
            groups.append(3)
    if not rows:
        return np.zeros((0, 8)), np.zeros(0, int)
    return np.array(rows), np.array(groups, int)


@dataclass
class SlackLayout:
    """Which slack each softened row uses: ``row_slack[k]`` (-1: hard) and the
    slacks' quadratic ``weights``, ``group`` and ``label`` (``"theta_p@3"``,
    ``"vy@shared"``, ``"row17"``, ...)."""

    row_slack: np.ndarray
    weights: np.ndarray
    group: np.ndarray
    label: list

    @property
    def n(self) -> int:
        return int(self.weights.size)


def _key(scheme, g, d, nc, ni, nb):
    """The slack key of group g at depth d (None: hard), and its weight kind
    ``("individual" | "shared", multiplier)``.  Depths count as the author's
    slack shift does: the first ``n`` constraint instants are ``d = 0 .. n-1``,
    ``d = 0`` the current state (whose rows the QP drops)."""
    if scheme == "none":
        return None, None
    if scheme == "shared":
        return ("shared",), ("shared", 1)
    if scheme == "individual_to_nc":
        return ((d,), ("individual", 1)) if d < nc else (None, None)
    if scheme == "individual_to_ni":
        return ((d,), ("individual", 1)) if d < ni else (None, None)
    if scheme == "individual_to_nc_then_shared":
        return ((d,), ("individual", 1)) if d < nc else (("shared",), ("shared", 1))
    if scheme == "individual_to_ni_then_shared":
        return ((d,), ("individual", 1)) if d < ni else (("shared",), ("shared", 1))
    if scheme == "blocked_to_nc_then_shared":
        if d < nc:
            return ("block", d // nb), ("individual", nb)
        return ("shared",), ("shared", 1)
    if scheme == "individual_to_ni_blocked_to_nc_then_shared":
        if d < ni:
            return (d,), ("individual", 1)
        if d < nc:
            return ("block", (d - ni) // nb), ("individual", nb)
        return ("shared",), ("shared", 1)
    if scheme == "individual_to_ni_for_theta_p_and_vy_then_shared":
        last = ni if g in (0, 2) else 1
        return ((d,), ("individual", 1)) if d < last else (("shared",), ("shared", 1))
    if scheme == "shared_to_nc_then_shared":
        return (("horizon",), ("individual", nc)) if d < nc else (("shared",), ("shared", 1))
    raise ParameterError(f"slack_scheme: unknown scheme {scheme!r} (known: "
                         f"{', '.join(SLACK_SCHEMES)})")


def slack_layout(scheme: str, group, depth, soft, nc: int, ni: int, n_block: int,
                 individual_weights, shared_weights) -> SlackLayout:
    """Assign slacks to the rows of a maximal admissible set.

    Parameters
    ----------
    scheme : one of `SLACK_SCHEMES`.
    group, depth : (m,) each row's slack group (`SLACK_GROUPS`) and depth.
    soft : (m,) bool, the rows that may be softened (the output rows).
    nc, ni, n_block : horizons of the schemes.
    individual_weights, shared_weights : 4 quadratic weights each (per group).
    """
    if scheme not in SLACK_SCHEMES:
        raise ParameterError(f"slack_scheme: unknown scheme {scheme!r} (known: "
                             f"{', '.join(SLACK_SCHEMES)})")
    w = {"individual": np.asarray(individual_weights, float),
         "shared": np.asarray(shared_weights, float)}
    m = len(group)
    row_slack = np.full(m, -1, int)
    index, weights, groups, labels = {}, [], [], []
    for k in range(m):
        if not soft[k]:
            continue
        g, d = int(group[k]), int(depth[k])
        if scheme == "individual":
            key, kind = ("row", k), ("individual" if d <= nc else "shared", 1)
        else:
            key, kind = _key(scheme, g, d, nc, ni, n_block)
        if key is None:
            continue
        full = (g,) + tuple(key)
        if full not in index:
            index[full] = len(weights)
            weights.append(w[kind[0]][g] * kind[1])
            groups.append(g)
            tail = "@".join(str(v) for v in key)
            labels.append(f"{SLACK_GROUPS[g]}@{tail}")
        row_slack[k] = index[full]
    return SlackLayout(row_slack=row_slack, weights=np.array(weights, float),
                       group=np.array(groups, int), label=labels)
