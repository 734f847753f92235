"""Every script in examples/ runs in its short headless mode (``--smoke``).

Each script's ``main`` runs in the test's process (matplotlib's Agg backend,
a temporary output folder, this checkout's cmd_drake) and must return 0 and
write at least one file into that folder.  ``gap_navigation.py`` runs as a
script in its own process, exactly what ``cmd-drake run
diagrams/gap_navigation.yaml`` runs.
"""

import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((REPO / "examples").glob("*.py"))


def _env():
    """Headless, importing this checkout's cmd_drake (not another installed one)."""
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)
    return dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=path)


def _without_timings(summary):
    """A summary without what only the clock decides (``*wall_s``, ``realtime_factor``)."""
    if isinstance(summary, dict):
        return {k: _without_timings(v) for k, v in summary.items()
                if not (k.endswith("wall_s") or k == "realtime_factor")}
    return summary


def _import_example(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", REPO / "examples" / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class ExamplesTest(unittest.TestCase):

    def test_there_are_examples(self):
        self.assertIn("balance_lqr.py", [p.name for p in EXAMPLES])

    def _runs_headless(self, script):
        # In this process (the book's figure tests run their scripts with runpy
        # the same way): its main() with the script's own arguments, from a
        # temporary folder, with matplotlib's Agg backend.  That the files also
        # run as scripts in their own process: GapNavigationExampleTest.
        import contextlib
        import io

        import matplotlib
        matplotlib.use("Agg")
        module = _import_example(script.name)
        cwd = os.getcwd()
        out, err = io.StringIO(), io.StringIO()
        with tempfile.TemporaryDirectory() as d:
            try:
                os.chdir(d)
                with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                    code = module.main(["--smoke", "--out", d])
            finally:
                os.chdir(cwd)
            self.assertIn(code, (0, None), f"{script.name} failed:\n{err.getvalue()[-3000:]}")
            self.assertTrue(any(Path(d).iterdir()), f"{script.name} wrote nothing to --out")


# One test per script (test_runs_headless_<name>), so that a parallel runner
# spreads them over its workers.
for _script in EXAMPLES:
    setattr(ExamplesTest, f"test_runs_headless_{_script.stem}",
            lambda self, script=_script: self._runs_headless(script))


class GapNavigationExampleTest(unittest.TestCase):
    """examples/gap_navigation.py is ``cmd-drake run diagrams/gap_navigation.yaml``."""

    def test_same_run_as_the_command_line(self):
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            runs = {
                "example": [sys.executable, str(REPO / "examples" / "gap_navigation.py"),
                            "--smoke", "--out", str(d / "example")],
                "cli": [sys.executable, "-m", "cmd_drake", "run",
                        str(REPO / "diagrams" / "gap_navigation.yaml"), "--duration", "0.3",
                        "--out", str(d / "cli")]}
            summaries = {}
            for name, argv in runs.items():
                p = subprocess.run(argv, capture_output=True, text=True, timeout=300,
                                   env=_env(), cwd=d)
                self.assertEqual(p.returncode, 0, f"{name}:\n{p.stderr[-3000:]}")
                summaries[name] = json.loads((d / name / "summary.json").read_text())
                files = sorted(f.name for f in (d / name).iterdir())
                self.assertEqual(files, sorted(summaries[name]["files"]))
            self.assertEqual(_without_timings(summaries["example"]),
                             _without_timings(summaries["cli"]))
            for name in ("path.png", "tracking.png", "top_view.png", "replay.html"):
                self.assertIn(name, summaries["cli"]["files"])

    def test_options_change_only_what_they_say(self):
        from cmd_drake.scenario import load_scenario
        example = _import_example("gap_navigation.py")
        scenario = load_scenario(REPO / "diagrams" / "gap_navigation.yaml")
        self.assertEqual(example.load(), scenario)
        self.assertEqual(example.load(smoke=True), scenario.replace(duration=0.3))
        changed = example.load(torque_limit=0.15)
        self.assertEqual(changed.torque_limit, 0.15)
        self.assertEqual(changed.replace(controller=scenario.controller), scenario)


if __name__ == "__main__":
    unittest.main()
