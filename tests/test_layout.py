"""`cmd_drake.layout.VectorLayout`: the named map of a flat state vector."""

import unittest

import numpy as np

from cmd_drake.layout import VectorLayout


class TestVectorLayout(unittest.TestCase):

    def test_fields_groups_and_offset(self):
        L = VectorLayout(("x", 5), ("t", None), ("one", 1), ("P", 4))
        self.assertEqual((L.x, L.t, L.one, L.P, L.size),
                         (slice(0, 5), 5, slice(6, 7), slice(7, 11), 11))
        self.assertEqual(L.span("x", "t"), slice(0, 6))
        self.assertEqual(L.group("head", "x", "one"), slice(0, 7))
        v = np.arange(L.size, dtype=float)
        np.testing.assert_array_equal(v[L.head], np.arange(7))
        self.assertEqual(v[L.t], 5.0)
        M = L.offset(10)
        self.assertEqual((M.x, M.t, M.P, M.head, M.size),
                         (slice(10, 15), 15, slice(17, 21), slice(10, 17), 11))

    def test_names_are_unique(self):
        with self.assertRaisesRegex(ValueError, "'x'"):
            VectorLayout(("x", 1), ("x", 2))
        with self.assertRaisesRegex(ValueError, "'size'"):
            VectorLayout(("size", 1))
        L = VectorLayout(("a", 1), ("b", 1))
        with self.assertRaisesRegex(ValueError, "'a'"):
            L.group("a", "a", "b")


if __name__ == "__main__":
    unittest.main()
