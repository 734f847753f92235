"""The shared value checks (`cmd_drake.validation`): messages, exception class, options."""

import math
import unittest

import numpy as np

from cmd_drake.errors import DomainError, ParameterError, ScenarioError
from cmd_drake.validation import check_number, finite_number, real_number


class CheckNumberTest(unittest.TestCase):

    def test_returns_a_float_of_any_real_scalar(self):
        for value in (2, 2.0, np.float32(2.0), np.int64(2), np.float64(2.0)):
            with self.subTest(value=value):
                out = check_number("a", value)
                self.assertIs(type(out), float)
                self.assertEqual(out, 2.0)

    def test_messages_name_the_field_and_the_reason(self):
        cases = [("x", {}, r"^a: must be a number"), (True, {}, r"^a: must be a number"),
                 (None, {}, r"^a: must be a number"), (math.nan, {}, r"^a: must be a finite number"),
                 (math.inf, {}, r"^a: must be a finite number"), (0.0, {"positive": True},
                                                          r"^a: must be positive"),
                 (-1e-9, {"nonnegative": True}, r"^a: must be >= 0")]
        for value, options, pattern in cases:
            with self.subTest(value=value, options=options):
                with self.assertRaisesRegex(ParameterError, pattern):
                    check_number("a", value, **options)
        self.assertEqual(check_number("a", 0.0, nonnegative=True), 0.0)

    def test_allow_inf(self):
        self.assertEqual(check_number("a", math.inf, positive=True, allow_inf=True), math.inf)
        with self.assertRaisesRegex(ParameterError, r"^a: must be a number"):
            check_number("a", math.nan, allow_inf=True)
        with self.assertRaisesRegex(ParameterError, r"^a: must be positive"):
            check_number("a", -math.inf, positive=True, allow_inf=True)

    def test_the_exception_class_is_the_callers(self):
        for error in (ParameterError, ScenarioError, DomainError):
            with self.subTest(error=error.__name__):
                with self.assertRaises(error):
                    check_number("a", math.nan, error=error)

    def test_params_reexports_it(self):
        from cmd_drake import params
        self.assertIs(params.check_number, check_number)


class ScenarioChecksTest(unittest.TestCase):

    def test_finite_and_real_number(self):
        with self.assertRaisesRegex(ScenarioError, r"^f: must be a finite number"):
            finite_number("f", math.inf)
        with self.assertRaisesRegex(ScenarioError, r"^f: must be >= 0"):
            finite_number("f", -1.0, nonnegative=True)
        real_number("r", math.inf, positive=True)
        with self.assertRaisesRegex(ScenarioError, r"^r: must be a number"):
            real_number("r", math.nan)


if __name__ == "__main__":
    unittest.main()
