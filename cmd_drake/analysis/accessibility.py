"""Lie-bracket accessibility of the nonlinear CMD (thesis 3.2.2, (3.2.44-57)).

In the reduced input ``u = Lambda tau`` (3.2.28; body x force, body y force,
yaw torque) the CMD is control affine (3.2.44)

    x_dot = f(x) + sum_{j=1..3} g_j(x) u_j

with the drift ``f(x) = x_dot(x, tau = 0)`` (kinematics, Coriolis, gravity
*and friction* ``F v``, (3.2.45)) and the input fields
``g_j(x) = [0; M(theta_p)^-1 B_hat e_j]`` (3.2.46), which depend on ``theta_p``
only.  The Lie bracket of two vector fields is

    [X, Y](x) = dY/dx(x) X(x) - dX/dx(x) Y(x)                      (3.2.47)

and the distributions of (3.2.54-57) are built level by level:

    Q0 = span{g_1, g_2, g_3}
    Q1 = Q0 + span{[f, g_j]}                                        (3.2.56)
    Q(k+1) = Q(k) + span{[X, Y] : X in {f} u gens(Q(k)), Y in gens(Q(k))}

so ``Q2`` contains ``[f, [f, g_j]]``, ``[g_i, [f, g_j]]``, ``[[f, g_i], [f, g_j]]``
and the (here identically zero) ``[g_i, g_j]``; the thesis' set (3.2.57)
``{g_1..3, [f, g_1..3], [g_1, [f, g_1]], [[f, g_1], [f, g_3]]}`` is a subset of
``Q2``.  Full rank ``n = 8`` of the accessibility distribution at ``x`` is
small-time local accessibility (STLA) from ``x``.

How the brackets are evaluated
------------------------------
``method="autodiff"`` (the default).  The Jacobians of the primitive fields
``f`` and ``g_j`` are exact: AutoDiffXd through
`CmdModel.forward_dynamics_generic`.  A depth-1 bracket such as ``[f, g_j]`` is
therefore exact to rounding.  pydrake has no nested (second-order) AutoDiff, so
the Jacobian of a *bracket* (needed for ``[g_1, [f, g_1]]`` and deeper) is taken
by central differences of that bracket's exact value, with the step
``h_k = FD_STEP * max(1, |x_k|)``, ``FD_STEP = eps^(1/3) = 6.1e-6`` (the
optimum for central differences: truncation ``O(h^2)`` and rounding
``O(eps / h)`` balance at about ``eps^(2/3) = 4e-11`` relative).  Depth-2
brackets agree with the exact symbolic ones to better than 1e-10 relative
(5e-11 measured for ``[[f, g1], [f, g3]]`` at a random state; checked in the
tests).  Each further level of nesting adds one more central difference of a
central-difference result, so the error grows by roughly ``1 / h`` per level;
beyond depth 2 treat small singular values with care.

``method="symbolic"`` (exact, slow).  The fields are built as
`pydrake.symbolic.Expression` s of the 8 state variables and differentiated
symbolically with `pydrake.symbolic.Jacobian`; a bracket's value is its factors'
exact Jacobians and values evaluated at the state and multiplied, exact to rounding,
but the expressions grow quickly (millions of characters at depth 2; the
times are in benchmarks/BENCHMARKS.md, "Costs once quoted in docstrings").  Use
it to cross-check depth <= 2.

Rank tolerance: `cmd_drake.analysis.controllability.numerical_rank` with
``ACCESSIBILITY_RTOL = 1e-7``: three decades above the central-difference error
of depth-2 brackets, and far below the smallest genuine equilibrated singular
value measured (0.29-0.53 at the report's states for the prototype).

Results (prototype, n_w = 3, 4, 5 layouts): rank Q0 = 3, Q1 = 6, Q2 = 8 at the
equilibria and at random states, and the thesis set (3.2.57) alone has rank 8,
so the CMD is STLA.  With ``h_p = 0`` the linearisation is only rank 7 (the
uncontrollable direction mixes y, vy and dtheta_p: the y force and the pitch
share the input ``sum tau``), yet the bracket rank is still 8: ``[g_1, [f, g_3]]``
is a pure vy acceleration from combining x force and yaw torque (the
centripetal term ``dphi mu_x``), which the pitch does not feel when ``h_p = 0``.
That is accessibility, not the linear STLC test of Theorem 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence, Tuple, Union

import numpy as np

from cmd_drake.analysis.controllability import numerical_rank
from cmd_drake.analysis.linearization import (
    as_model,
    autodiff_jacobian,
    equilibrium_state,
    state_derivative_generic,
)
from cmd_drake.errors import DomainError

#: Relative rank tolerance of the accessibility distributions (see module notes).
ACCESSIBILITY_RTOL = 1e-7
#: Relative central-difference step for Jacobians of brackets: eps^(1/3).
FD_STEP = float(np.finfo(float).eps) ** (1.0 / 3.0)
#: The vector fields of (3.2.57).
THESIS_SET = ("g1", "g2", "g3", "[f,g1]", "[f,g2]", "[f,g3]", "[g1,[f,g1]]", "[[f,g1],[f,g3]]")

Bracket = Union[str, Tuple["Bracket", "Bracket"]]
_PRIMITIVES = ("f", "g1", "g2", "g3")
_METHODS = ("autodiff", "symbolic")


# ---------------------------------------------------------------- bracket trees
def bracket_name(node: Bracket) -> str:
    """``"[f,g1]"`` style name of a bracket tree (a primitive name or a pair)."""
    if isinstance(node, str):
        return node
    a, b = node
    return f"[{bracket_name(a)},{bracket_name(b)}]"


def parse_bracket(text: str) -> Bracket:
    """Inverse of `bracket_name`: ``"[g1,[f,g1]]"`` -> ``("g1", ("f", "g1"))``."""
    s = text.replace(" ", "")
    node, rest = _parse(s, text)
    if rest:
        raise DomainError(f"bracket: unexpected {rest!r} at the end of {text!r}")
    return node


def _parse(s, text):
    if s.startswith("["):
        a, rest = _parse(s[1:], text)
        if not rest.startswith(","):
            raise DomainError(f"bracket: expected ',' in {text!r}")
        b, rest = _parse(rest[1:], text)
        if not rest.startswith("]"):
            raise DomainError(f"bracket: expected ']' in {text!r}")
        return (a, b), rest[1:]
    for name in _PRIMITIVES:
        if s.startswith(name):
            return name, s[len(name):]
    raise DomainError(f"bracket: expected one of f, g1, g2, g3 or '[' in {text!r}, got {s[:8]!r}")


def bracket_depth(node: Bracket) -> int:
    """Nesting depth: 0 for f, g_j; 1 for [f, g_j]; 2 for [g_1, [f, g_1]] and [[f,g1],[f,g3]]."""
    if isinstance(node, str):
        return 0
    return 1 + max(bracket_depth(node[0]), bracket_depth(node[1]))


def _as_node(node) -> Bracket:
    return parse_bracket(node) if isinstance(node, str) else node


def bracket_levels(max_level: int = 2) -> list[list[Bracket]]:
    """The new generators of ``Q0, Q1, ..., Q(max_level)`` (module notes), in order.

    Brackets equal up to sign (``[X, Y] = -[Y, X]``) appear once; ``[X, X]`` never.
    """
    if max_level < 0:
        raise DomainError(f"max_level: must be >= 0, got {max_level!r}")
    levels = [[f"g{j}" for j in (1, 2, 3)]]
    if max_level >= 1:
        levels.append([("f", f"g{j}") for j in (1, 2, 3)])
    seen = {bracket_name(n) for lev in levels for n in lev}
    seen_pairs = {frozenset((bracket_name(a), bracket_name(b))) for a, b in levels[-1]}
    for _ in range(2, max_level + 1):
        gens = [n for lev in levels for n in lev]
        new = []
        for X in ["f"] + gens:
            for Y in gens:
                key = frozenset((bracket_name(X), bracket_name(Y)))
                if bracket_name(X) == bracket_name(Y) or key in seen_pairs:
                    continue
                seen_pairs.add(key)
                node = (X, Y)
                if bracket_name(node) not in seen:
                    seen.add(bracket_name(node))
                    new.append(node)
        levels.append(new)
    return levels


# ---------------------------------------------------------------- the fields
class ControlAffineForm:
    """``x_dot = f(x) + sum_j g_j(x) u_j`` with ``u = Lambda tau``  (3.2.44-46).

    Parameters
    ----------
    params_or_model : CmdParameters, CmdModel or None (prototype)
    """

    def __init__(self, params_or_model=None):
        self.model = as_model(params_or_model)
        self.n = 8
        self.m = 3

    def drift(self, x) -> np.ndarray:
        """``f(x)`` (3.2.45): the state derivative with zero input, friction included."""
        return state_derivative_generic(self.model, x, np.zeros(self.model.n_w))

    def input_field(self, x, j: int) -> np.ndarray:
        """``g_j(x) = [0; M^-1 B_hat e_j]`` (3.2.46), ``j`` in 1..3.

        Evaluated as ``x_dot(p, 0, Lambda^+ e_j) - x_dot(p, 0, 0)`` through
        `CmdModel.forward_dynamics_generic` (the model is affine in tau and
        ``B Lambda^+ = B_hat``); with ``v = 0`` only the gravity term cancels.
        ``g_j`` does not depend on ``v``, so its Jacobian columns 5..8 are zero.
        """
        if j not in (1, 2, 3):
            raise DomainError(f"j: input fields are g1, g2, g3, got {j!r}")
        x = np.asarray(x)
        z = np.concatenate([x[:4], np.zeros(4)])
        tau = self.model.Lambda_pinv[:, j - 1]
        return (state_derivative_generic(self.model, z, tau)
                - state_derivative_generic(self.model, z, np.zeros(self.model.n_w)))

    def field(self, name: str, x) -> np.ndarray:
        """A primitive field ``"f"``, ``"g1"``, ``"g2"`` or ``"g3"`` (any scalar type)."""
        if name == "f":
            return self.drift(x)
        if name in ("g1", "g2", "g3"):
            return self.input_field(x, int(name[1]))
        raise DomainError(f"field: expected f, g1, g2 or g3, got {name!r}")

    def input_matrix(self, x) -> np.ndarray:
        """``[g_1, g_2, g_3](x)`` (8 x 3, float)."""
        x = np.asarray(x, dtype=float)
        return np.column_stack([np.asarray(self.input_field(x, j), dtype=float) for j in (1, 2, 3)])


class LieBracketEvaluator:
    """Values of Lie brackets of ``f, g_1, g_2, g_3`` at a state (3.2.47).

    Parameters
    ----------
    form : ControlAffineForm, CmdParameters, CmdModel or None
    method : {"autodiff", "symbolic"}
        See the module notes.
    step : float, optional
        Relative central-difference step of the ``"autodiff"`` method (default `FD_STEP`).
    """

    def __init__(self, form=None, method: str = "autodiff", step: float | None = None):
        if method not in _METHODS:
            raise DomainError(f"method: must be one of {', '.join(_METHODS)}, got {method!r}")
        self.form = form if isinstance(form, ControlAffineForm) else ControlAffineForm(form)
        self.method = method
        self.step = FD_STEP if step is None else float(step)
        if not (0.0 < self.step < 1.0):
            raise DomainError(f"step: must lie in (0, 1), got {step!r}")
        self._cache = {}
        self._sym = None  # (variables, {name: expression vector}, {name: jacobian})

    # -- public
    def value(self, node, x) -> np.ndarray:
        """The vector field ``node`` (a name such as ``"[g1,[f,g1]]"`` or a tree) at ``x``."""
        node = _as_node(node)
        x = self._check_state(x)
        if self.method == "symbolic":
            return self._sym_value(node, x)
        return self._value(node, x).copy()

    def jacobian(self, node, x) -> np.ndarray:
        """d(node)/dx at ``x`` (8 x 8)."""
        node = _as_node(node)
        x = self._check_state(x)
        if self.method == "symbolic":
            return self._sym_eval(self._sym_jac(node), x)
        return self._jacobian(node, x).copy()

    def matrix(self, nodes: Sequence, x) -> np.ndarray:
        """The fields ``nodes`` at ``x`` as the columns of an (8 x k) matrix."""
        cols = [self.value(n, x) for n in nodes]
        self._cache.clear()
        return np.column_stack(cols) if cols else np.zeros((8, 0))

    # -- autodiff + central differences
    _CACHE_LIMIT = 50000  # entries; values and Jacobians at perturbed states are memoised

    def _check_state(self, x):
        if len(self._cache) > self._CACHE_LIMIT:
            self._cache.clear()
        x = np.asarray(x, dtype=float).ravel()
        if x.shape != (8,) or not np.all(np.isfinite(x)):
            raise DomainError(f"x: must be 8 finite numbers [p, v], got shape {x.shape}")
        return x

    def _primitive(self, name, x):
        key = ("p", name, x.tobytes())
        hit = self._cache.get(key)
        if hit is None:
            hit = autodiff_jacobian(lambda z: self.form.field(name, z), x)
            self._cache[key] = hit
        return hit

    def _value(self, node, x):
        if isinstance(node, str):
            return self._primitive(node, x)[0]
        key = ("v", bracket_name(node), x.tobytes())
        hit = self._cache.get(key)
        if hit is None:
            X, Y = node
            hit = (self._jacobian(Y, x) @ self._value(X, x)
                   - self._jacobian(X, x) @ self._value(Y, x))
            self._cache[key] = hit
        return hit

    def _jacobian(self, node, x):
        if isinstance(node, str):
            return self._primitive(node, x)[1]
        key = ("j", bracket_name(node), x.tobytes())
        hit = self._cache.get(key)
        if hit is None:
            hit = np.empty((8, 8))
            for k in range(8):
                h = self.step * max(1.0, abs(x[k]))
                xp, xm = x.copy(), x.copy()
                xp[k] += h
                xm[k] -= h
                hit[:, k] = (self._value(node, xp) - self._value(node, xm)) / (xp[k] - xm[k])
            self._cache[key] = hit
        return hit

    # -- symbolic
    def _sym_setup(self):
        if self._sym is None:
            from pydrake.symbolic import Expression, Variable
            variables = np.array([Variable(f"x{i + 1}") for i in range(8)])
            xe = np.array([Expression(v) for v in variables])
            self._sym = (variables, {n: self.form.field(n, xe) for n in _PRIMITIVES}, {})
        return self._sym

    def _sym_jac(self, node):
        from pydrake.symbolic import Jacobian
        variables, exprs, jacs = self._sym_setup()
        name = bracket_name(node)
        if name not in jacs:
            jacs[name] = Jacobian(self._sym_expr(node), variables)
        return jacs[name]

    def _sym_expr(self, node):
        variables, exprs, _ = self._sym_setup()
        name = bracket_name(node)
        if name not in exprs:
            X, Y = node
            exprs[name] = (self._sym_jac(Y) @ self._sym_expr(X)
                           - self._sym_jac(X) @ self._sym_expr(Y))
        return exprs[name]

    def _sym_value(self, node, x):
        """A field's value from exact symbolic Jacobians: ``[X, Y](x) = dY(x) X(x) - dX(x) Y(x)``
        with each factor evaluated at ``x`` (the bracket's own expression, far larger than
        its factors', is never built)."""
        if isinstance(node, str):
            return self._sym_eval(self._sym_expr(node), x)
        X, Y = node
        return (self._sym_eval(self._sym_jac(Y), x) @ self._sym_value(X, x)
                - self._sym_eval(self._sym_jac(X), x) @ self._sym_value(Y, x))

    def _sym_eval(self, expr, x):
        from pydrake.symbolic import Evaluate
        variables = self._sym_setup()[0]
        env = {v: float(xi) for v, xi in zip(variables, x)}
        e = np.asarray(expr, dtype=object)
        shape = e.shape
        return np.asarray(Evaluate(e.reshape(-1, 1), env), dtype=float).reshape(shape)


# ---------------------------------------------------------------- ranks
@dataclass(frozen=True)
class AccessibilityResult:
    """Ranks of the distributions ``Q0, Q1, ...`` at one state.

    Attributes
    ----------
    x : (8,) ndarray
    level_ranks : list of int
        ``rank Q0, rank Q1, ...`` (cumulative), up to the first full-rank level.
    rank : int
        The rank reached (``8`` = STLA from ``x``).
    basis : list of str
        Greedy choice, in level order, of brackets whose values span the reached rank.
    singular_values : (k,) ndarray
        Relative equilibrated singular values of the last distribution.
    thesis_set_rank : int
        Rank of the set (3.2.57).
    rtol : float
    """

    x: np.ndarray
    level_ranks: list
    rank: int
    basis: list
    singular_values: np.ndarray
    thesis_set_rank: int
    rtol: float

    @property
    def smallest_kept(self) -> float:
        return float(self.singular_values[self.rank - 1]) if self.rank else math.nan

    @property
    def full(self) -> bool:
        return self.rank == 8


def accessibility_rank(params_or_evaluator=None, x=None, *, max_level: int = 2,
                       rtol: float = ACCESSIBILITY_RTOL, method: str = "autodiff",
                       include_thesis_set: bool = True) -> AccessibilityResult:
    """Rank of the accessibility distribution at ``x`` (3.2.54-57).

    Parameters
    ----------
    params_or_evaluator : LieBracketEvaluator, ControlAffineForm, CmdParameters, CmdModel or None
    x : (8,) array_like, optional
        The state; default the upright equilibrium.
    max_level : int
        Highest distribution ``Q(max_level)`` built (stops early at full rank).
    rtol : float
        Relative rank tolerance (`numerical_rank`).
    method : {"autodiff", "symbolic"}
        Used when a new evaluator is made.
    include_thesis_set : bool
        Also compute the rank of the set (3.2.57) (``-1`` if not).
    """
    ev = (params_or_evaluator if isinstance(params_or_evaluator, LieBracketEvaluator)
          else LieBracketEvaluator(params_or_evaluator, method=method))
    x = equilibrium_state() if x is None else ev._check_state(x)
    n = 8
    level_ranks, nodes, cols = [], [], []
    sv = np.zeros(0)
    for level in bracket_levels(max_level):
        for node in level:
            nodes.append(node)
            cols.append(ev.value(node, x))
        r = numerical_rank(np.column_stack(cols), rtol)
        level_ranks.append(r.rank)
        sv = r.singular_values
        if r.rank == n:
            break
    basis, chosen = [], []
    current = 0
    for node, col in zip(nodes, cols):
        trial = chosen + [col]
        rk = numerical_rank(np.column_stack(trial), rtol).rank
        if rk > current:
            chosen, current = trial, rk
            basis.append(bracket_name(node))
        if current == level_ranks[-1]:
            break
    thesis_rank = -1
    if include_thesis_set:
        thesis_rank = numerical_rank(ev.matrix(THESIS_SET, x), rtol).rank
    ev._cache.clear()
    return AccessibilityResult(x=x, level_ranks=level_ranks, rank=level_ranks[-1], basis=basis,
                               singular_values=sv, thesis_set_rank=thesis_rank, rtol=rtol)


def random_states(n: int, seed: int = 0) -> np.ndarray:
    """``n`` seeded random states: x, y in [-1, 1] m, phi in [-pi, pi], theta_p in
    [-0.5, 0.5] rad, velocities in [-1, 1] m/s or rad/s."""
    rng = np.random.default_rng(seed)
    lo = np.array([-1, -1, -math.pi, -0.5, -1, -1, -1, -1], dtype=float)
    return rng.uniform(lo, -lo, size=(n, 8))


def accessibility_summary(params=None, *, n_random: int = 3, seed: int = 0,
                          method: str = "autodiff", max_level: int = 2) -> dict:
    """Accessibility ranks at the upright and hanging equilibria and random states.

    Returns
    -------
    dict
        ``states``: a list of dicts (``label``, ``x``, ``level_ranks``, ``rank``,
        ``thesis_set_rank``, ``smallest_kept``, ``basis``); ``rank``: the smallest
        rank over the states; ``basis``: the greedy bracket list at the upright
        equilibrium; ``thesis_set``: the names of (3.2.57); ``method``, ``rtol``,
        ``fd_step``.
    """
    ev = LieBracketEvaluator(params, method=method)
    states = [("upright equilibrium", equilibrium_state(0.0)),
              ("hanging equilibrium", equilibrium_state(math.pi))]
    states += [(f"random state {k + 1}", x) for k, x in enumerate(random_states(n_random, seed))]
    rows = []
    for label, x in states:
        r = accessibility_rank(ev, x, max_level=max_level)
        rows.append({"label": label, "x": [float(v) for v in x], "level_ranks": r.level_ranks,
                     "rank": r.rank, "thesis_set_rank": r.thesis_set_rank,
                     "smallest_kept": r.smallest_kept, "basis": r.basis})
    # pad level ranks so the table has one column per level
    width = max(len(r["level_ranks"]) for r in rows)
    for r in rows:
        ranks = r["level_ranks"]
        r["level_ranks"] = ranks + [ranks[-1]] * (width - len(ranks))
    return {"states": rows, "rank": min(r["rank"] for r in rows), "basis": rows[0]["basis"],
            "thesis_set": list(THESIS_SET), "method": method, "rtol": ACCESSIBILITY_RTOL,
            "fd_step": FD_STEP if method == "autodiff" else None}
