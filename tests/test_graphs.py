"""Every committed diagram graph ``diagrams/<name>.svg`` equals a fresh render
of ``diagrams/<name>.yaml`` (`cmd_drake.runner.render_graph`, canonical node
numbering and edge order, so the SVG is reproducible).

Skipped only when graphviz ``dot`` is missing (CI installs graphviz); a
scenario reading ../shared (``track_trj.yaml``: the author's ``gap1.trj``) is
skipped with a message only when that file is absent, and otherwise read from
the tests' ../shared (``CMD_DRAKE_SHARED``), not relative to the current directory.  Regenerate with
``python -m cmd_drake.runner --render-graphs``.
"""

import re
import shutil
import tempfile
import unittest
from pathlib import Path

from cmd_drake.runner import DIAGRAMS, render_graph
from cmd_drake.scenario import load_scenario
from tests._shared import SHARED, require

REGENERATE = "stale graph: regenerate with  python -m cmd_drake.runner --render-graphs"


def _shared_files(yaml_text):
    """The ../shared files a scenario YAML names (``../shared/...`` values, not comments)."""
    code = "\n".join(line.split("#", 1)[0] for line in yaml_text.splitlines())
    return [SHARED / m for m in re.findall(r"\.\./shared/([^\s,\]}'\"]+)", code)]


def _load(yaml_file):
    """The scenario, with a ``../shared/...`` reference file pointed at `SHARED`
    (the file `require` found), whatever the current directory."""
    scenario = load_scenario(yaml_file)
    file = getattr(scenario.reference, "file", None)
    if isinstance(file, str) and file.startswith("../shared/"):
        scenario.reference.file = str(SHARED / file[len("../shared/"):])
    return scenario


class CommittedGraphsTest(unittest.TestCase):

    def test_every_committed_graph_is_current(self):
        if shutil.which("dot") is None:
            self.skipTest("graphviz 'dot' is not installed (apt-get install graphviz)")
        scenarios = sorted(DIAGRAMS.glob("*.yaml"))
        self.assertGreaterEqual(len(scenarios), 15)  # the diagrams/ folder is found
        with tempfile.TemporaryDirectory() as d:
            for yaml_file in scenarios:
                with self.subTest(scenario=yaml_file.name):
                    for path in _shared_files(yaml_file.read_text()):
                        require(path)  # SkipTest for this subTest only
                    committed = yaml_file.with_suffix(".svg")
                    self.assertTrue(committed.is_file(), f"{committed.name} is missing; "
                                    f"{REGENERATE}")
                    fresh = render_graph(_load(yaml_file),
                                         Path(d) / f"{yaml_file.stem}.svg").read_text()
                    self.assertEqual(committed.read_text(), fresh,
                                     f"{committed.name}: {REGENERATE}")

    def test_track_trj_names_its_shared_file(self):
        """The skip above keys on the ``../shared/`` path in the YAML."""
        files = _shared_files((DIAGRAMS / "track_trj.yaml").read_text())
        self.assertEqual([p.relative_to(SHARED).as_posix() for p in files],
                         ["data/trajectories/gap1.trj"])


if __name__ == "__main__":
    unittest.main()
