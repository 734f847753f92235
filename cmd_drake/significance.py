"""Paired significance tests for ranking controllers that met the same draws.

Every cell of a comparison task is seeded with the same campaign seed, so
run k of one controller and run k of another met the same initial state,
mismatch, faults, pushes and sensor noise: the runs are *paired* by their
index, and a paired test is the right one (it tests the per-draw
differences, which removes the spread the draws themselves cause).

- `mcnemar_exact`: the exact (binomial) McNemar test of two success rates on
  the discordant pairs: ``b`` draws where only the first succeeded, ``c``
  where only the second did; under equal rates each discordant pair is a
  fair coin, ``p = min(1, 2 P[Bin(b + c, 1/2) <= min(b, c)])``.
- `wilcoxon_paired`: the Wilcoxon signed-rank test of a continuous
  statistic (`scipy.stats.wilcoxon`, two-sided, zero differences dropped) on
  the pairs where both runs have a value; an infinite value (a run that
  never arrived) is later than every finite one.
- `holm`: Holm's step-down adjustment of a family of p-values (the
  comparisons of one criterion), which keeps the family-wise error rate at
  the level ``alpha`` with no assumption about how the tests depend on each
  other.
- `significance_ranks`: ranks from point estimates and adjusted pairwise
  p-values: a controller's rank is 1 + the number of controllers that are
  better by the point estimate *and* significantly different from it, so
  controllers that are statistically tied share a rank.

Pure math on plain numbers (numpy, scipy); nothing here knows a campaign.
"""

import math
from dataclasses import dataclass
from typing import Dict, FrozenSet, Hashable, Optional, Sequence, Tuple

import numpy as np

#: The family-wise significance level the comparison reports at.
ALPHA = 0.05


@dataclass(frozen=True)
class PairedTest:
    """One paired comparison of two controllers.

    ``test``: ``"mcnemar"`` or ``"wilcoxon"``; ``pairs``: the paired runs
    used; ``statistic``: the smaller discordant count (McNemar) or the
    signed-rank statistic W (Wilcoxon); ``p``: the two-sided p-value before
    any adjustment; ``only_first`` and ``only_second``: McNemar's discordant
    counts (``None`` for Wilcoxon); ``nonzero``: Wilcoxon's pairs with a
    non-zero difference (``None`` for McNemar).
    """

    test: str
    pairs: int
    statistic: float
    p: float
    only_first: Optional[int] = None
    only_second: Optional[int] = None
    nonzero: Optional[int] = None


def mcnemar_exact(only_first: int, only_second: int) -> float:
    """Two-sided exact McNemar p-value from the discordant counts ``b``
    (only the first succeeded) and ``c`` (only the second did); 1 when there
    is no discordant pair."""
    b, c = int(only_first), int(only_second)
    if b < 0 or c < 0:
        raise ValueError("discordant counts must be >= 0")
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def mcnemar_paired(first: Sequence[bool], second: Sequence[bool]) -> PairedTest:
    """The exact McNemar test of two paired success sequences (pair i: the
    same draw for both)."""
    if len(first) != len(second):
        raise ValueError("paired sequences must have the same length")
    b = sum(bool(x) and not bool(y) for x, y in zip(first, second))
    c = sum(bool(y) and not bool(x) for x, y in zip(first, second))
    return PairedTest("mcnemar", len(first), float(min(b, c)), mcnemar_exact(b, c),
                      only_first=b, only_second=c)


def paired_differences(first: Sequence[float], second: Sequence[float]) -> np.ndarray:
    """``first - second`` over the pairs where both are numbers (NaN: no
    value, dropped).  One infinite side gives a difference of the largest
    finite float with that sign (all such differences tie, larger than any
    finite one); both infinite with the same sign give 0."""
    x = np.asarray(first, dtype=float)
    y = np.asarray(second, dtype=float)
    if x.shape != y.shape:
        raise ValueError("paired sequences must have the same length")
    keep = ~(np.isnan(x) | np.isnan(y))
    x, y = x[keep], y[keep]
    d = np.zeros_like(x)
    both = np.isfinite(x) & np.isfinite(y)
    d[both] = x[both] - y[both]
    one = np.isfinite(x) != np.isfinite(y)
    big = np.finfo(float).max / 4                # |d| ranks tie among themselves, no overflow
    d[one] = np.where(np.isinf(x[one]), np.sign(x[one]), -np.sign(y[one])) * big
    # both infinite: equal signs differ by nothing; opposite signs by the largest amount
    opposite = np.isinf(x) & np.isinf(y) & (np.sign(x) != np.sign(y))
    d[opposite] = np.sign(x[opposite]) * big
    return d


def wilcoxon_paired(first: Sequence[float], second: Sequence[float]) -> PairedTest:
    """The two-sided Wilcoxon signed-rank test of ``first - second``
    (`paired_differences`; zero differences dropped, as Wilcoxon did); p = 1
    when no difference is non-zero."""
    from scipy import stats
    d = paired_differences(first, second)
    nonzero = int(np.count_nonzero(d))
    if nonzero == 0:
        return PairedTest("wilcoxon", int(d.size), 0.0, 1.0, nonzero=0)
    result = stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided")
    return PairedTest("wilcoxon", int(d.size), float(result.statistic), float(result.pvalue),
                      nonzero=nonzero)


def holm(pvalues: Sequence[float]) -> list:
    """Holm-adjusted p-values, in the order given: the i-th smallest of m is
    multiplied by (m - i + 1), made non-decreasing along that order and
    capped at 1.  Rejecting where the adjusted value is below alpha is
    Holm's step-down procedure."""
    p = [float(v) for v in pvalues]
    for v in p:
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"p-value {v} is not in [0, 1]")
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    adjusted = [0.0] * m
    running = 0.0
    for step, i in enumerate(order):
        running = max(running, min(1.0, (m - step) * p[i]))
        adjusted[i] = running
    return adjusted


def significance_ranks(values: Dict[Hashable, float], better: str,
                       adjusted: Dict[FrozenSet, float],
                       alpha: float = ALPHA) -> Tuple[dict, list]:
    """Ranks that only separate what is significant.

    ``values``: ``{name: point estimate}`` (``None``: not ranked; inf is the
    worst when lower is better); ``better``: ``"lower"`` or ``"higher"``;
    ``adjusted``: ``{frozenset({a, b}): adjusted p}`` for every pair of ranked
    names.  Returns ``(ranks, order)``: ``order``, the ranked names best
    first by the point estimate (its ties in the order given); ``ranks[c]``,
    1 + the number of names strictly better than ``c`` by the point estimate
    whose adjusted p with ``c`` is below ``alpha``, or the rank of the name
    before it in ``order`` if that is larger (ranks never improve down the
    order, which pairwise tests alone do not promise).  With every pair
    significant these are the competition ranks 1, 2, 3, ...; with none,
    every name is 1.
    """
    if better not in ("lower", "higher"):
        raise ValueError(f"better must be 'lower' or 'higher', not {better!r}")
    present = [c for c, v in values.items() if v is not None]
    sign = 1.0 if better == "lower" else -1.0
    order = sorted(present, key=lambda c: sign * values[c])    # stable: the given order on ties

    def strictly_better(a, b):
        return sign * values[a] < sign * values[b]

    ranks, floor = {}, 1
    for c in order:
        own = 1 + sum(1 for d in present if d != c and strictly_better(d, c)
                      and adjusted[frozenset((c, d))] < alpha)
        floor = max(floor, own)
        ranks[c] = floor
    return ranks, order
