"""Every script in examples/ runs in its short headless mode (``--smoke``).

Each script runs in its own process (MPLBACKEND=Agg, a temporary output folder)
and must exit 0 and write at least one file into that folder.
"""

import os
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((REPO / "examples").glob("*.py"))


class ExamplesTest(unittest.TestCase):

    def test_there_are_examples(self):
        self.assertIn("balance_lqr.py", [p.name for p in EXAMPLES])

    def test_every_example_runs_headless(self):
        for script in EXAMPLES:
            with self.subTest(example=script.name), tempfile.TemporaryDirectory() as d:
                env = dict(os.environ, MPLBACKEND="Agg")
                p = subprocess.run([sys.executable, str(script), "--smoke", "--out", d],
                                   capture_output=True, text=True, timeout=300, env=env,
                                   cwd=d)
                self.assertEqual(p.returncode, 0, f"{script.name} failed:\n{p.stderr[-3000:]}")
                self.assertTrue(any(Path(d).iterdir()), f"{script.name} wrote nothing to --out")


if __name__ == "__main__":
    unittest.main()
