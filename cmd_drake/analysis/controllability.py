"""Controllability of the linearised CMD (thesis 3.2.2, (3.2.41-43), Theorem 1).

The Kalman matrix ``Co = [B, AB, ..., A^(n-1) B]`` (3.2.41) of the
linearisation about an equilibrium (3.2.42) has full rank ``n = 8`` for the
prototype and other sensible layouts; ``h_p = 0`` (CoM on the wheel axis)
drops it to 7.  Full rank of the linearisation at an equilibrium makes the
nonlinear CMD small-time locally controllable (STLC) there.

Numerical rank (the tolerance used throughout this package)
------------------------------------------------------------
The columns of ``Co`` differ by powers of the eigenvalues of ``A`` and by the
input units, its rows by the state units (m, rad, m/s, rad/s), so the raw
singular values span many decades (1 .. 1.5e-7 for the prototype) and a plain
``eps``-relative test is unit dependent.  `numerical_rank` therefore first
equilibrates the matrix with diagonal scalings, which never change the exact
rank:

1. every column is scaled to unit 2-norm (input / vector-field scale);
2. entries below ``rtol`` times their column's largest entry are set to zero:
   they are rounding residue (e.g. ``A[4, 3] = -3.8e-18`` in the prototype's
   ``A``), which the row scaling would otherwise amplify;
3. every non-zero row is scaled to unit 2-norm (state units);

and then counts the singular values above ``rtol * sigma_max``.  Step 2
assumes that genuine entries lie within a factor ``1 / rtol`` of their
column's largest one, i.e. that the state units are not absurdly disparate; a
diagonal rescaling of rows and columns by up to 1e3 each leaves the rank
unchanged (tested), whereas a plain SVD rank is unit dependent.  The default
``KALMAN_RTOL = 1e-9`` sits between the rounding level of exact (AutoDiff)
Jacobians (about 1e-15 relative; the exactly uncontrollable ``h_p = 0`` mode
gives 2e-16 after equilibration) and the smallest genuine equilibrated singular
value measured (0.12-0.19 for the n_w = 3, 4, 5 layouts of the tests, 0.02 with
the text's friction and inertia variants): six decades of margin either side.
Every result carries the equilibrated singular values, so the gap can be read
off.

As a cross-check the PBH test ``rank [A - lambda I, B] < n`` is applied to
every eigenvalue; it names the uncontrollable modes (for ``h_p = 0``: one of
the zero eigenvalues, i.e. a combination of the pose coordinates).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cmd_drake.analysis.linearization import as_model, linearize

#: Relative rank tolerance for exact (AutoDiff) matrices, see the module notes.
KALMAN_RTOL = 1e-9
#: A real part above ``EIG_RTOL * max(1, max |lambda|)`` counts as positive.
EIG_RTOL = 1e-9


@dataclass(frozen=True)
class RankResult:
    """A numerical rank with the evidence for it.

    Attributes
    ----------
    rank : int
    singular_values : (k,) ndarray
        Singular values of the equilibrated matrix, descending, divided by the largest.
    rtol : float
        Relative tolerance used.
    """

    rank: int
    singular_values: np.ndarray
    rtol: float

    @property
    def smallest_kept(self) -> float:
        """The smallest relative singular value counted in the rank (nan if rank 0)."""
        return float(self.singular_values[self.rank - 1]) if self.rank else math.nan

    @property
    def largest_dropped(self) -> float:
        """The largest relative singular value below the tolerance (0 if none)."""
        sv = self.singular_values
        return float(sv[self.rank]) if self.rank < sv.size else 0.0


def equilibrate(matrix, rtol: float = KALMAN_RTOL) -> np.ndarray:
    """Column- then row-normalised copy of ``matrix`` (steps 1-3 of the module notes)."""
    M = np.array(matrix, dtype=complex if np.iscomplexobj(matrix) else float, copy=True)
    if M.ndim != 2:
        raise ValueError(f"matrix: must be 2-D, got shape {M.shape}")
    cn = np.linalg.norm(M, axis=0)
    nz = cn > 0
    M[:, nz] /= cn[nz]
    colmax = np.max(np.abs(M), axis=0, initial=0.0)
    M[np.abs(M) <= rtol * colmax[None, :]] = 0.0
    rn = np.linalg.norm(M, axis=1)
    nz = rn > 0
    M[nz, :] /= rn[nz, None]
    return M


def numerical_rank(matrix, rtol: float = KALMAN_RTOL) -> RankResult:
    """Scale-aware numerical rank (see the module notes).

    Parameters
    ----------
    matrix : (n, m) array_like
    rtol : float
        Singular values of the equilibrated matrix above ``rtol * sigma_max`` count.
    """
    if not (0.0 < rtol < 1.0):
        raise ValueError(f"rtol: must lie in (0, 1), got {rtol!r}")
    E = equilibrate(matrix, rtol)
    if E.size == 0:
        return RankResult(0, np.zeros(0), rtol)
    sv = np.linalg.svd(E, compute_uv=False)
    if sv[0] == 0.0:
        return RankResult(0, np.zeros_like(sv), rtol)
    sv = sv / sv[0]
    return RankResult(int(np.sum(sv > rtol)), sv, rtol)


def controllability_matrix(A, B) -> np.ndarray:
    """Kalman controllability matrix ``[B, AB, ..., A^(n-1) B]``  (3.2.41)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    if A.shape != (n, n) or B.ndim != 2 or B.shape[0] != n:
        raise ValueError(f"A, B: need A (n x n) and B (n x m), got {A.shape} and {B.shape}")
    blocks = [B]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    return np.hstack(blocks)


def controllability_rank(A, B, rtol: float = KALMAN_RTOL) -> RankResult:
    """Numerical rank of the Kalman matrix (3.2.41); ``n`` means controllable."""
    return numerical_rank(controllability_matrix(A, B), rtol)


def uncontrollable_modes(A, B, rtol: float = KALMAN_RTOL) -> list[complex]:
    """Eigenvalues ``lambda`` of A failing the PBH test ``rank [A - lambda I, B] = n``.

    Repeated eigenvalues are tested once (rounded to 1e-9 relative).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    eigs = np.linalg.eigvals(A)
    scale = max(1.0, float(np.max(np.abs(eigs))))
    seen, bad = [], []
    for lam in eigs:
        if any(abs(lam - s) <= 1e-9 * scale for s in seen):
            continue
        seen.append(lam)
        P = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        if numerical_rank(P, rtol).rank < n:
            bad.append(complex(lam))
    return bad


@dataclass(frozen=True)
class Stability:
    """Eigenvalues of a linearisation and what they say."""

    eigenvalues: np.ndarray
    max_real: float
    tol: float
    n_positive: int = field(default=0)

    @property
    def unstable(self) -> bool:
        """Some eigenvalue has a positive real part."""
        return self.n_positive > 0

    @property
    def label(self) -> str:
        if self.unstable:
            return "unstable"
        if self.max_real < -self.tol:
            return "asymptotically stable"
        return "marginally stable"


def stability(A, rtol: float = EIG_RTOL) -> Stability:
    """Eigenvalues of ``A`` sorted by decreasing real part; a real part above
    ``rtol * max(1, max |lambda|)`` counts as positive."""
    eigs = np.linalg.eigvals(np.asarray(A, dtype=float))
    eigs = eigs[np.lexsort((-eigs.imag, -eigs.real))]
    tol = rtol * max(1.0, float(np.max(np.abs(eigs))))
    return Stability(eigenvalues=eigs, max_real=float(np.max(eigs.real)), tol=tol,
                     n_positive=int(np.sum(eigs.real > tol)))


# ---------------------------------------------------------------------- report
def _complex_list(values):
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


def controllability_report(params=None, *, rtol: float = KALMAN_RTOL, accessibility: bool = True,
                           n_random: int = 3, seed: int = 0, method: str = "autodiff") -> dict:
    """Controllability, stability and accessibility of a CMD (3.2.2).

    Parameters
    ----------
    params : CmdParameters, CmdModel or None (prototype)
    rtol : float
        Relative rank tolerance of the Kalman test (`numerical_rank`).
    accessibility : bool
        Also compute the Lie-bracket accessibility ranks (3.2.44-57).
    n_random : int
        Number of random states for the accessibility rank (seeded by ``seed``).
    method : {"autodiff", "symbolic"}
        How nested bracket Jacobians are evaluated, see `cmd_drake.analysis.accessibility`.

    Returns
    -------
    dict
        Plain Python values (``json.dumps`` works); complex numbers as ``[re, im]``.
        Keys: ``n_w``, ``n_states``, ``h_p``, ``rank_tolerance`` (a dict with
        ``kalman_rtol``, ``accessibility_rtol``, ``method``, ``description``),
        ``upright`` and ``hanging`` (each with ``theta_p``, ``kalman_rank``,
        ``kalman_rank_u``, ``singular_values``, ``uncontrollable_modes``,
        ``eigenvalues``, ``max_real``, ``n_positive``, ``stability``),
        ``controllable`` (both ranks full) and ``accessibility`` (see
        `cmd_drake.analysis.accessibility.accessibility_summary`) or None.
    """
    model = as_model(params)
    n = 8
    out = {
        "n_w": model.n_w,
        "n_states": n,
        "h_p": float(model.params.h_p),
        "rank_tolerance": {
            "kalman_rtol": rtol,
            "description": ("count of singular values > rtol * sigma_max after unit-norm "
                            "columns, zeroing entries < rtol of their column, unit-norm rows"),
        },
    }
    for name, theta_p in (("upright", 0.0), ("hanging", math.pi)):
        lin = linearize(model, theta_p)
        r = controllability_rank(lin.A, lin.B, rtol)
        r_u = controllability_rank(lin.A, lin.B_u, rtol)
        st = stability(lin.A)
        out[name] = {
            "theta_p": theta_p,
            "kalman_rank": r.rank,
            "kalman_rank_u": r_u.rank,
            "singular_values": [float(s) for s in r.singular_values[:n]],
            "smallest_kept": r.smallest_kept,
            "largest_dropped": r.largest_dropped,
            "uncontrollable_modes": _complex_list(uncontrollable_modes(lin.A, lin.B, rtol)),
            "eigenvalues": _complex_list(st.eigenvalues),
            "max_real": st.max_real,
            "n_positive": st.n_positive,
            "stability": st.label,
        }
    out["controllable"] = bool(out["upright"]["kalman_rank"] == n
                               and out["hanging"]["kalman_rank"] == n)
    if accessibility:
        from cmd_drake.analysis.accessibility import ACCESSIBILITY_RTOL, accessibility_summary
        out["rank_tolerance"]["accessibility_rtol"] = ACCESSIBILITY_RTOL
        out["rank_tolerance"]["method"] = method
        out["accessibility"] = accessibility_summary(model, n_random=n_random, seed=seed,
                                                     method=method)
    else:
        out["accessibility"] = None
    return out


def _fmt_complex(z, digits=4):
    re, im = z
    if abs(im) < 1e-12:
        return f"{re:+.{digits}g}"
    return f"{re:+.{digits}g}{im:+.{digits}g}j"


def format_controllability_report(report: dict) -> str:
    """A plain-text table of `controllability_report`.

    Used by ``cmd-drake analyze controllability``.
    """
    n = report["n_states"]
    lines = [
        f"CMD controllability (thesis 3.2.2): n_w = {report['n_w']}, h_p = {report['h_p']:.6g} m, "
        f"n = {n} states",
        "",
        f"{'equilibrium':<22}{'rank Co (tau)':>14}{'rank Co (u)':>13}{'min sv kept':>13}"
        f"{'max sv dropped':>16}  stability",
    ]
    for name, label in (("upright", "upright  theta_p = 0"), ("hanging", "hanging  theta_p = pi")):
        e = report[name]
        lines.append(f"{label:<22}{e['kalman_rank']:>11}/{n:<2}{e['kalman_rank_u']:>10}/{n:<2}"
                     f"{e['smallest_kept']:>13.3e}{e['largest_dropped']:>16.3e}  {e['stability']}"
                     f" ({e['n_positive']} eigenvalue(s) with Re > 0)")
    for name in ("upright", "hanging"):
        e = report[name]
        lines.append(f"  eigenvalues {name:<8}: "
                     + ", ".join(_fmt_complex(z) for z in e["eigenvalues"]))
        if e["uncontrollable_modes"]:
            lines.append(f"  uncontrollable modes (PBH) {name}: "
                         + ", ".join(_fmt_complex(z) for z in e["uncontrollable_modes"]))
    lines.append(f"  linearisation controllable at both equilibria (STLC there): "
                 f"{'yes' if report['controllable'] else 'no'}")
    tol = report["rank_tolerance"]
    lines.append(f"  Kalman rank tolerance: rtol = {tol['kalman_rtol']:.1e}")
    lines.append(f"    ({tol['description']})")
    acc = report.get("accessibility")
    if acc:
        if acc.get("method") == "autodiff":
            how = (f"AutoDiffXd, nested brackets by central differences "
                   f"(relative step {acc['fd_step']:.1e})")
        else:
            how = "exact symbolic Jacobians"
        lines += ["", "Lie-bracket accessibility (3.2.44-57), u = Lambda tau (3 inputs)",
                  f"  bracket Jacobians: {how}; rank rtol = {acc['rtol']:.1e}"]
        lines.append(f"{'state':<26}" + "".join(f"{'rank Q' + str(k):>10}" for k in
                                                 range(len(acc['states'][0]['level_ranks'])))
                     + f"{'rank (3.2.57)':>15}{'min sv':>11}")
        for s in acc["states"]:
            lines.append(f"{s['label']:<26}" + "".join(f"{r:>10}" for r in s["level_ranks"])
                         + f"{s['thesis_set_rank']:>15}{s['smallest_kept']:>11.2e}")
        lines.append(f"  rank reached: {acc['rank']} of {n}"
                     f" ({'full: STLA' if acc['rank'] == n else 'not full'})")
        lines.append("  brackets spanning it (greedy, equilibrium): " + ", ".join(acc["basis"]))
        lines.append("  thesis set (3.2.57): " + ", ".join(acc["thesis_set"]))
    return "\n".join(lines)
