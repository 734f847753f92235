"""A campaign's robots that identify themselves first (the spec's ``calibrate:``,
`cmd_drake.campaign.calibrate`): the identified model is close to the drawn
plant and is the run's model; a calibration that cannot identify falls back to
the nominal model and says so; bad input in the section is one line."""

import contextlib
import io
import tempfile
import unittest
from pathlib import Path

from cmd_drake.campaign.calibrate import calibration_seed
from cmd_drake.campaign.draws import draw_run, scenario_for_run
from cmd_drake.campaign.execute import execute_run
from cmd_drake.campaign.spec import CampaignError, load_campaign
from cmd_drake.cli import main

REPO = Path(__file__).resolve().parents[1]
BALANCE = REPO / "diagrams" / "balance.yaml"
BALANCE_EKF = REPO / "diagrams" / "balance_ekf.yaml"
EXCITATION = REPO / "diagrams" / "identify_excitation.yaml"
FITTED = ("m_p", "h_p", "I_pbx", "I_pby", "I_pbz", "k_vr", "r_w")


def _spec_text(calibrate: str, mismatch="{m_p: 0.15, h_p: 0.15, I_pbx: 0.15, r_w: 0.15}"):
    return (f"name: t\nbase: {BALANCE_EKF}\noverrides: ['duration=1.0']\nseed: 3\n"
            f"mismatch: {{apply_to: plant, relative: {mismatch}}}\n{calibrate}")


class SelfCalibrationTest(unittest.TestCase):
    """Run 0 of a spec whose robot is drawn up to 15 % off the prototype."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        path = Path(cls.tmp.name) / "spec.yaml"
        path.write_text(_spec_text(f"calibrate: {{excitation: {EXCITATION}}}\n"))
        cls.spec = load_campaign(path)
        cls.record = execute_run(cls.spec, 0)
        cls.plant = scenario_for_run(cls.spec, draw_run(cls.spec, 0), None).plant

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_the_identified_model_is_the_plant(self):
        cal = self.record["calibration"]
        self.assertEqual(cal["status"], "identified", cal["reason"])
        self.assertEqual(cal["seed"], calibration_seed(self.record["seed"]))
        self.assertNotEqual(cal["seed"], self.record["seed"])
        for k in FITTED:
            with self.subTest(parameter=k):
                self.assertNotIn(k, cal["not_excited"])
                self.assertLess(abs(cal["model"][k] / getattr(self.plant, k) - 1), 0.02)
                self.assertAlmostEqual(cal["error"][k], cal["model"][k] / getattr(self.plant, k)
                                       - 1, places=12)
        drawn = self.record["params"]["mismatch"]
        self.assertGreater(max(abs(f - 1) for f in drawn.values()), 0.05)   # a real mismatch
        self.assertEqual(self.record["metrics"]["calibration_fallback"], 0)
        self.assertEqual(self.record["status"], "ok", self.record["violations"])

    def test_the_run_uses_it(self):
        from cmd_drake.campaign.calibrate import calibrate_scenario
        scenario = scenario_for_run(self.spec, draw_run(self.spec, 0), None)
        calibrated, cal = calibrate_scenario(self.spec, scenario, self.record["seed"])
        self.assertEqual(cal, self.record["calibration"])
        for k in FITTED:
            self.assertEqual(getattr(calibrated.model_params, k), cal["model"][k])
        self.assertEqual(calibrated.plant, scenario.plant)

    def test_without_calibrate_the_record_and_identity_are_as_before(self):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "spec.yaml"
            path.write_text(_spec_text(""))
            plain = load_campaign(path)
        self.assertIsNone(plain.calibrate)
        self.assertNotIn("calibrate", plain.results_fields())
        self.assertIn("calibrate", self.spec.results_fields())
        self.assertNotEqual(plain.identity(), self.spec.identity())


class BundledSpecsTest(unittest.TestCase):

    def test_the_variants_draw_the_original_s_robots(self):
        folder = REPO / "diagrams" / "campaigns"
        original = load_campaign(folder / "balance_robustness.yaml")
        variants = {name: load_campaign(folder / f"{name}.yaml") for name in (
            "balance_robustness_calibrated", "balance_robustness_5cm",
            "balance_robustness_5cm_calibrated")}
        for name, spec in variants.items():
            with self.subTest(spec=name):
                for k in (0, 7, 999):
                    self.assertEqual(draw_run(spec, k), draw_run(original, k))
                self.assertEqual(spec.calibrate is not None, name.endswith("calibrated"))
                bound = spec.success.max["final_position_error_m"]
                self.assertEqual(bound, 0.05 if "5cm" in name else 0.25)
                others = {k: v for k, v in spec.success.max.items()
                          if k != "final_position_error_m"}
                self.assertEqual(others, {k: v for k, v in original.success.max.items()
                                          if k != "final_position_error_m"})
        self.assertEqual(variants["balance_robustness_calibrated"].calibrate.excitation,
                         str(EXCITATION))


class FallbackTest(unittest.TestCase):

    def test_an_excitation_too_short_to_identify_keeps_the_nominal_model(self):
        with tempfile.TemporaryDirectory() as d:
            short = Path(d) / "short.yaml"
            short.write_text(EXCITATION.read_text().replace("duration: 8.0", "duration: 0.03"))
            path = Path(d) / "spec.yaml"
            path.write_text(_spec_text(f"calibrate: {{excitation: {short}}}\n",
                                       mismatch="{m_p: 0.1}"))
            record = execute_run(load_campaign(path), 0)
        cal = record["calibration"]
        self.assertEqual(cal["status"], "nominal")
        self.assertIn("samples", cal["reason"])
        self.assertIsNone(cal["model"])
        self.assertEqual(record["metrics"]["calibration_fallback"], 1)
        self.assertNotEqual(record["status"], "error", record.get("message"))


class BadCalibrateTest(unittest.TestCase):
    """One line naming the field and the reason, exit 2, nothing written."""

    def test_bad_sections(self):
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            slow_log = d / "slow_log.yaml"
            slow_log.write_text(EXCITATION.read_text().replace("log_rate_hz: 1000.0",
                                                               "log_rate_hz: 100.0"))
            cases = {
                "calibrate: yes\n": "calibrate: must be a mapping",
                "calibrate: {}\n": "calibrate.excitation: must be the path",
                "calibrate: {excitaton: x.yaml}\n": "calibrate.excitaton: unknown field",
                "calibrate: {window_s: 0.01}\n": "calibrate.excitation: must be the path of a "
                                                  "scenario file",
                f"calibrate: {{excitation: {d / 'none.yaml'}}}\n": "calibrate.excitation: ",
                f"calibrate: {{excitation: {BALANCE}}}\n": "calibrate.excitation: balance.yaml "
                                                           "has no estimator",
                f"calibrate: {{excitation: {slow_log}}}\n": "calibrate.excitation: "
                                                            "slow_log.yaml logs at 100 Hz",
                f"calibrate: {{excitation: {EXCITATION}, window_s: -1}}\n":
                    "calibrate.window_s: must be > 0",
            }
            out = d / "out"
            for body, expected in cases.items():
                with self.subTest(body=body):
                    path = d / "spec.yaml"
                    path.write_text(_spec_text(body))
                    with self.assertRaises(CampaignError) as cm:
                        load_campaign(path)
                    self.assertIn(expected, str(cm.exception))
                    err = io.StringIO()
                    with contextlib.redirect_stdout(io.StringIO()), \
                            contextlib.redirect_stderr(err):
                        code = main(["campaign", str(path), "--out", str(out)])
                    self.assertEqual(code, 2)
                    lines = err.getvalue().strip().splitlines()
                    self.assertEqual(len(lines), 1, err.getvalue())
                    self.assertIn(expected, lines[0])
                    self.assertTrue(lines[0].endswith(str(cm.exception)), lines[0])
                    self.assertFalse(out.exists())


if __name__ == "__main__":
    unittest.main()
