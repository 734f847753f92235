"""cmd_drake.significance: the paired tests and ranks of the controller comparison,
against hand computations and scipy on constructed samples."""

import math
import unittest

import numpy as np
from scipy import stats

from cmd_drake import significance as sig


class TestMcNemar(unittest.TestCase):
    def test_hand_computed_values(self):
        # b = 1, c = 9: 2 * (C(10,0) + C(10,1)) / 2^10 = 22 / 1024
        self.assertEqual(sig.mcnemar_exact(1, 9), 22 / 1024)
        self.assertEqual(sig.mcnemar_exact(9, 1), 22 / 1024)
        # b = 0, c = 7: 2 / 2^7
        self.assertEqual(sig.mcnemar_exact(0, 7), 2 / 128)
        # b = 2, c = 3: 2 * (1 + 5 + 10) / 32 = 1 (capped)
        self.assertEqual(sig.mcnemar_exact(2, 3), 1.0)
        self.assertEqual(sig.mcnemar_exact(0, 0), 1.0)
        # b = 3, c = 12: 2 * (1 + 15 + 105 + 455) / 2^15
        self.assertAlmostEqual(sig.mcnemar_exact(3, 12), 2 * 576 / 32768, places=15)

    def test_agrees_with_the_binomial_test(self):
        for b, c in ((0, 1), (4, 17), (30, 41), (12, 12), (1, 60)):
            expected = stats.binomtest(b, b + c, 0.5).pvalue
            self.assertAlmostEqual(sig.mcnemar_exact(b, c), expected, places=12, msg=(b, c))

    def test_counts_only_discordant_pairs(self):
        first = [True, True, False, False, True, True, False]
        second = [True, False, True, False, False, False, False]
        t = sig.mcnemar_paired(first, second)
        self.assertEqual((t.only_first, t.only_second, t.pairs), (3, 1, 7))
        self.assertEqual(t.p, sig.mcnemar_exact(3, 1))
        # the concordant pairs do not move it
        t2 = sig.mcnemar_paired(first + [True] * 50 + [False] * 50,
                                second + [True] * 50 + [False] * 50)
        self.assertEqual(t2.p, t.p)

    def test_bad_input(self):
        with self.assertRaises(ValueError):
            sig.mcnemar_exact(-1, 3)
        with self.assertRaises(ValueError):
            sig.mcnemar_paired([True], [True, False])


class TestWilcoxon(unittest.TestCase):
    def test_all_positive_exact(self):
        # 7 positive differences of distinct size: W = 0, p = 2 / 2^7
        t = sig.wilcoxon_paired([1, 2, 3, 4, 5, 6, 7], [0] * 7)
        self.assertEqual(t.statistic, 0.0)
        self.assertAlmostEqual(t.p, 2 / 128, places=15)

    def test_matches_scipy_on_a_constructed_pair(self):
        rng = np.random.default_rng(3)
        x = rng.normal(1.0, 0.2, 100)
        y = x + rng.normal(0.03, 0.1, 100)          # a small shift under noise
        t = sig.wilcoxon_paired(x, y)
        ref = stats.wilcoxon(x, y)
        self.assertAlmostEqual(t.p, ref.pvalue, places=14)
        self.assertEqual(t.statistic, ref.statistic)
        self.assertEqual((t.pairs, t.nonzero), (100, 100))
        self.assertLess(t.p, 0.05)
        # no shift: not significant on this draw
        self.assertGreater(sig.wilcoxon_paired(x, x + rng.normal(0, 0.1, 100)).p, 0.05)

    def test_missing_values_are_dropped(self):
        x = [1.0, 2.0, float("nan"), 4.0, 5.5, 3.0, 2.5, 7.0]
        y = [0.5, 2.6, 1.0, 3.0, float("nan"), 1.0, 2.0, 1.0]
        t = sig.wilcoxon_paired(x, y)
        keep = [0, 1, 3, 5, 6, 7]
        ref = stats.wilcoxon([x[i] for i in keep], [y[i] for i in keep])
        self.assertEqual(t.pairs, 6)
        self.assertAlmostEqual(t.p, ref.pvalue, places=14)

    def test_never_is_later_than_any_arrival(self):
        # one side infinite: the largest differences, tied; both infinite: dropped as equal
        x = [3.0, 2.0, math.inf, 4.0, math.inf, 2.2, math.inf]
        y = [2.0, 2.5, 1.0, 3.1, math.inf, 2.0, 2.0]
        t = sig.wilcoxon_paired(x, y)
        d = np.array([1.0, -0.5, 1e6, 0.9, 0.0, 0.2, 1e6])     # 1e6: beyond every finite one
        ref = stats.wilcoxon(d)
        self.assertEqual((t.pairs, t.nonzero), (7, 6))
        self.assertAlmostEqual(t.p, ref.pvalue, places=14)
        self.assertEqual(t.statistic, ref.statistic)

    def test_no_difference(self):
        t = sig.wilcoxon_paired([1.0, 2.0], [1.0, 2.0])
        self.assertEqual((t.p, t.nonzero), (1.0, 0))


class TestHolm(unittest.TestCase):
    def test_step_down_by_hand(self):
        # sorted 0.005, 0.01, 0.03, 0.04 -> x4, x3, x2, x1 = 0.02, 0.03, 0.06, 0.04 -> monotone 0.06
        self.assertEqual(sig.holm([0.01, 0.04, 0.03, 0.005]),
                         [0.03, 0.06, 0.06, 0.02])

    def test_capped_and_monotone(self):
        self.assertEqual(sig.holm([0.5, 0.6]), [1.0, 1.0])
        self.assertEqual(sig.holm([0.2]), [0.2])
        self.assertEqual(sig.holm([]), [])
        adjusted = sig.holm([0.001, 0.02, 0.0201, 0.9])
        self.assertEqual(adjusted[0], 0.004)
        self.assertAlmostEqual(adjusted[1], 0.06)
        self.assertAlmostEqual(adjusted[2], 0.06)   # 0.0201 x 2 = 0.0402 < 0.06: raised
        self.assertEqual(adjusted[3], 0.9)

    def test_bad_p(self):
        with self.assertRaises(ValueError):
            sig.holm([0.1, 1.5])


class TestRanks(unittest.TestCase):
    def pairs(self, names, p):
        return {frozenset((a, b)): p for i, a in enumerate(names) for b in names[i + 1:]}

    def test_all_significant_gives_competition_ranks(self):
        v = {"a": 3.0, "b": 1.0, "c": 2.0, "d": None}
        ranks, order = sig.significance_ranks(v, "lower", self.pairs("abc", 0.001))
        self.assertEqual(ranks, {"b": 1, "c": 2, "a": 3})
        self.assertEqual(order, ["b", "c", "a"])

    def test_none_significant_ties_everything(self):
        v = {"a": 0.2, "b": 0.9, "c": 0.5}
        ranks, order = sig.significance_ranks(v, "higher", self.pairs("abc", 0.2))
        self.assertEqual(ranks, {"a": 1, "b": 1, "c": 1})
        self.assertEqual(order, ["b", "c", "a"])

    def test_a_tie_at_the_top(self):
        v = {"a": 1.0, "b": 1.1, "c": 5.0}
        p = self.pairs("abc", 0.001)
        p[frozenset("ab")] = 0.3
        ranks, _ = sig.significance_ranks(v, "lower", p)
        self.assertEqual(ranks, {"a": 1, "b": 1, "c": 3})

    def test_ranks_never_improve_down_the_order(self):
        # a < b < c; a-b significant, a-c and b-c not: c alone would be 1, is held at b's 2
        v = {"a": 1.0, "b": 2.0, "c": 3.0}
        p = {frozenset("ab"): 0.01, frozenset("ac"): 0.2, frozenset("bc"): 0.3}
        ranks, _ = sig.significance_ranks(v, "lower", p)
        self.assertEqual(ranks, {"a": 1, "b": 2, "c": 2})

    def test_infinite_is_worst_when_lower_is_better(self):
        ranks, order = sig.significance_ranks({"a": math.inf, "b": 3.0}, "lower",
                                              {frozenset("ab"): 0.01})
        self.assertEqual((ranks, order), ({"a": 2, "b": 1}, ["b", "a"]))

    def test_bad_direction(self):
        with self.assertRaises(ValueError):
            sig.significance_ranks({"a": 1.0}, "smaller", {})


if __name__ == "__main__":
    unittest.main()
