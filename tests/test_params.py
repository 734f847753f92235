"""Tests of `cmd_drake.params`: validation, prototype values, YAML round trip.

Prototype values are those of the thesis' Appendix B ``substituteParameters``
(lines 927-950 of the listing), with ``h_cm = 0.07`` m as in the author's code
(oracle README, item 2).
"""

import math
import os
import tempfile
import unittest
import warnings

from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters, MotorParameters

FIVE_WHEELS = dict(alpha=[0.5, -0.7, 0.8, -0.4, 1.0], l=[-0.15, -0.06, 0.02, 0.07, 0.16])


def _close(a, b, rel=1e-15):
    return math.isclose(a, b, rel_tol=rel, abs_tol=0.0)


class TestValidation(unittest.TestCase):
    """Each rule of `CmdParameters.validate` raises a ParameterError naming the field."""

    def assertRejected(self, field_regex, **changes):
        with self.assertRaisesRegex(ParameterError, field_regex):
            CmdParameters.prototype(**changes)

    def test_parameter_error_is_value_error(self):
        self.assertTrue(issubclass(ParameterError, ValueError))

    def test_at_least_three_wheels(self):
        self.assertRejected(r"^alpha: .*n_w >= 3", alpha=[0.5, -0.5], l=[-0.1, 0.1])
        self.assertRejected(r"^alpha: .*n_w >= 3", alpha=[], l=[])
        # three is enough
        self.assertEqual(CmdParameters.prototype(alpha=[0.5, -0.5, 0.6], l=[-0.1, 0.0, 0.1]).n_w, 3)

    def test_lengths_agree(self):
        self.assertRejected(r"^l: has 3 entries but alpha has 4", l=[-0.1, 0.0, 0.1])
        self.assertRejected(r"^l: has 5 entries but alpha has 4", l=[-0.2, -0.1, 0.0, 0.1, 0.2])

    def test_alpha_strictly_inside_open_quadrants(self):
        base = [math.pi / 4, -math.pi / 4, math.pi / 4, -math.pi / 4]
        for bad in (0.0, -0.0, math.pi / 2, -math.pi / 2, 2.0, -3.0):
            alpha = list(base)
            alpha[2] = bad
            with self.subTest(alpha_2=bad):
                self.assertRejected(r"^alpha\[2\]: must lie strictly inside", alpha=alpha)
        # just inside the limits is accepted
        for ok in (1e-6, -1e-6, math.pi / 2 - 1e-6, -(math.pi / 2 - 1e-6)):
            alpha = list(base)
            alpha[2] = ok
            self.assertEqual(CmdParameters.prototype(alpha=alpha).alpha[2], ok)

    def test_distinct_wheel_positions(self):
        self.assertRejected(r"^l: wheel positions must be distinct",
                            l=[-0.105, 0.063, 0.063, 0.105])

    def test_roller_radius_between_zero_and_wheel_radius(self):
        self.assertRejected(r"^r_r: must be positive", r_r=0.0)
        self.assertRejected(r"^r_r: must be positive", r_r=-0.001)
        self.assertRejected(r"^r_r: the roller radius must be smaller", r_r=0.02975)
        self.assertRejected(r"^r_r: the roller radius must be smaller", r_r=0.05)
        self.assertRejected(r"^r_w: must be positive", r_w=0.0)

    def test_positive_masses_inertias_and_gravity(self):
        for name in ("m_p", "m_w", "I_pbx", "I_pby", "I_pbz", "I_wx", "I_wyz", "g"):
            for bad in (0.0, -1.0):
                with self.subTest(field=name, value=bad):
                    self.assertRejected(rf"^{name}: must be positive", **{name: bad})

    def test_friction_non_negative(self):
        for name in ("k_vw", "k_vr", "k_rw"):
            with self.subTest(field=name):
                self.assertRejected(rf"^{name}: friction coefficients must be >= 0",
                                    **{name: -1e-6})
                self.assertEqual(getattr(CmdParameters.prototype(**{name: 0.0}), name), 0.0)

    def test_finite_numbers_only(self):
        for name in ("r_w", "r_r", "m_p", "m_w", "h_p", "I_pbx", "I_wx", "k_vr", "g"):
            for bad in (math.nan, math.inf, -math.inf):
                with self.subTest(field=name, value=bad):
                    self.assertRejected(rf"^{name}: must be a finite number", **{name: bad})
        for name in ("alpha", "l"):
            value = list(getattr(CmdParameters(), name))
            value[1] = math.nan
            with self.subTest(field=name):
                self.assertRejected(rf"^{name}: every entry must be finite", **{name: value})
            value[1] = math.inf
            self.assertRejected(rf"^{name}: every entry must be finite", **{name: value})

    def test_not_numbers(self):
        self.assertRejected(r"^m_p: must be a number", m_p="2.64")
        self.assertRejected(r"^m_p: must be a number", m_p=True)
        self.assertRejected(r"^alpha: must be a list of numbers", alpha=["a", "b", "c", "d"])
        self.assertRejected(r"^l: must be a flat list", l=[[0.1, 0.2], [0.3, 0.4]])

    def test_options(self):
        self.assertRejected(r"^pendulum_inertia: must be 'com' or 'text'", pendulum_inertia="wheel")
        self.assertRejected(r"^pendulum_inertia: must be 'com' or 'text'", pendulum_inertia=None)
        self.assertRejected(r"^roller_self_friction: must be true or false", roller_self_friction=1)
        self.assertEqual(CmdParameters.prototype(pendulum_inertia="text").pendulum_inertia, "text")

    def test_motor(self):
        self.assertRejected(r"^motor\.torque_constant: must be positive",
                            motor=MotorParameters(torque_constant=0.0))
        self.assertRejected(r"^motor\.stall_torque: must be a finite number",
                            motor=MotorParameters(stall_torque=math.nan))
        self.assertRejected(r"^motor: must be a motor parameter mapping",
                            motor={"torque_constant": 1})

    def test_h_p_zero_allowed_but_warns(self):
        with self.assertWarnsRegex(UserWarning, r"h_p = 0.*rank 7"):
            params = CmdParameters.prototype(h_p=0.0)
        self.assertEqual(params.h_p, 0.0)
        self.assertRejected(r"^h_p: the CoM height must be >= 0", h_p=-0.01)
        # a positive h_p does not warn
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            CmdParameters.prototype(h_p=0.05)

    def test_replace_validates(self):
        with self.assertRaisesRegex(ParameterError, r"^r_w: must be positive"):
            CmdParameters().replace(r_w=-1.0)

    def test_error_messages_are_one_line(self):
        for changes in (dict(r_r=0.1), dict(alpha=[0.0, 0.1, 0.2, 0.3]), dict(l=[0, 0, 1, 2]),
                        dict(m_p=math.nan)):
            with self.assertRaises(ParameterError) as cm:
                CmdParameters.prototype(**changes)
            self.assertNotIn("\n", str(cm.exception))


class TestPrototype(unittest.TestCase):
    """The defaults are Appendix B's ``substituteParameters``."""

    def test_appendix_b_values(self):
        P = CmdParameters.prototype()
        self.assertEqual(P, CmdParameters())
        self.assertEqual(P.n_w, 4)
        self.assertTrue(_close(P.h_p, 4 * 0.145 * 0.07 / (3.22 - 4 * 0.145) + 0.07))
        self.assertTrue(_close(P.h_p, 0.08537878787878788))   # oracle README
        self.assertTrue(_close(P.m_p, 3.22 - 4 * 0.145))
        self.assertTrue(_close(P.m_p, 2.64))
        self.assertTrue(_close(P.r_w, 0.0595 / 2))
        self.assertTrue(_close(P.r_w, 0.02975))
        expected = dict(m_w=0.145, r_r=0.0055, I_pbx=0.0315, I_pby=0.0534, I_pbz=0.0271,
                        I_wx=5.12e-5, I_wyz=0.00011, k_vw=2.33e-5, k_vr=1.01e-4, k_rw=1.97e-4,
                        g=9.81)
        for name, value in expected.items():
            with self.subTest(field=name):
                self.assertEqual(getattr(P, name), value)
        self.assertEqual(P.alpha, [math.pi / 4, -math.pi / 4, math.pi / 4, -math.pi / 4])
        self.assertEqual(P.l, [-0.105, -0.063, 0.063, 0.105])
        self.assertFalse(P.roller_self_friction)
        self.assertEqual(P.pendulum_inertia, "com")

    def test_h_cm_option(self):
        # Section 4.4 measured 0.072 m (oracle README item 2)
        P = CmdParameters.prototype(h_cm=0.072)
        self.assertTrue(_close(P.h_p, 4 * 0.145 * 0.072 / (3.22 - 4 * 0.145) + 0.072))
        self.assertEqual(CmdParameters.prototype(h_cm=0.072, h_p=0.1).h_p, 0.1)

    def test_motor_table_4_1(self):
        m = CmdParameters().motor
        self.assertEqual(m.torque_constant, 0.0369)
        self.assertEqual(m.terminal_resistance, 0.608)
        self.assertEqual(m.nominal_torque, 0.128)
        self.assertEqual(m.stall_torque, 1.46)
        self.assertTrue(_close(m.controller_torque_limit, 0.0369 * 5.0))


class TestYaml(unittest.TestCase):
    """`to_yaml` / `from_yaml` round trip exactly; bad files give one-line errors."""

    def assertRoundTrip(self, params):
        text = params.to_yaml()
        back = CmdParameters.from_yaml(text)
        self.assertEqual(back, params)
        # exact floats, not merely close ones
        for name in ("h_p", "r_w", "I_wx", "k_vr"):
            self.assertEqual(getattr(back, name).hex(), getattr(params, name).hex())
        self.assertEqual([a.hex() for a in back.alpha], [a.hex() for a in params.alpha])

    def test_round_trip_prototype(self):
        self.assertRoundTrip(CmdParameters.prototype())

    def test_round_trip_five_wheels_and_options(self):
        params = CmdParameters.prototype(
            h_cm=0.072, roller_self_friction=True, pendulum_inertia="text",
            I_wx=1.0 / 3.0 * 1e-4, k_vr=0.0, motor=MotorParameters(torque_constant=0.05),
            **FIVE_WHEELS)
        self.assertRoundTrip(params)
        self.assertEqual(CmdParameters.from_yaml(params.to_yaml()).n_w, 5)

    def test_file_round_trip(self):
        params = CmdParameters.prototype(**FIVE_WHEELS)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "cmd.yaml")
            params.save(path)
            self.assertEqual(CmdParameters.load(path), params)
            self.assertEqual(CmdParameters.from_yaml(filename=path), params)

    def test_missing_fields_keep_prototype(self):
        params = CmdParameters.from_yaml("r_w: 0.03\n")
        self.assertEqual(params, CmdParameters.prototype(r_w=0.03))

    def assertOneLineError(self, text, regex):
        with self.assertRaisesRegex(ParameterError, regex) as cm:
            CmdParameters.from_yaml(text)
        self.assertNotIn("\n", str(cm.exception))
        self.assertIsNone(cm.exception.__cause__)

    def test_unknown_key(self):
        self.assertOneLineError("r_w: 0.03\nwheel_radius: 0.03\n", r"wheel_radius")

    def test_invalid_value(self):
        self.assertOneLineError("r_w: -0.03\n", r"r_w: must be positive")
        self.assertOneLineError("alpha: [0.5, 0.0, 0.5, -0.5]\n", r"alpha\[1\]")
        self.assertOneLineError("motor: {torque_constant: -1.0}\n", r"motor\.torque_constant")
        self.assertOneLineError("pendulum_inertia: wheel\n", r"pendulum_inertia")
        self.assertOneLineError("roller_self_friction: 3\n", r"roller_self_friction")

    def test_value_of_wrong_type_names_the_field(self):
        # The loader's own message for an unparsable number ("could not convert
        # string to float") must still name the field.
        self.assertOneLineError("r_w: abc\n", r"r_w")

    def test_bad_file(self):
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "bad.yaml")
            with open(path, "w") as f:
                f.write("m_p: 2.0\nunknown_thing: 1\n")
            with self.assertRaisesRegex(ParameterError, r"bad\.yaml.*unknown_thing") as cm:
                CmdParameters.from_yaml(filename=path)
            self.assertNotIn("\n", str(cm.exception))
            with self.assertRaisesRegex(ParameterError, r"no such file"):
                CmdParameters.from_yaml(filename=os.path.join(d, "absent.yaml"))


if __name__ == "__main__":
    unittest.main()
