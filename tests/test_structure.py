"""The layout rules of the README's architecture: one wiring layer
(`cmd_drake.diagram`), LeafSystems only in systems/, configs that neither build
nor simulate.  (The pure-math layers are checked in test_architecture.py.)"""

import ast
import re
import unittest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cmd_drake"


def modules(*rooms):
    for room in rooms:
        yield from sorted((PACKAGE / room).rglob("*.py"))


def imported(path):
    """Every module name imported by ``path`` (top level and inside functions)."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module
            yield from (f"{node.module}.{a.name}" for a in node.names)


class LayoutTest(unittest.TestCase):

    def test_one_place_builds_diagrams(self):
        hits = []
        for path in list(PACKAGE.rglob("*.py")) + list((ROOT / "examples").glob("*.py")):
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if "DiagramBuilder()" in line:
                    hits.append(f"{path.relative_to(ROOT)}:{i}")
        # one module (the closed loop and the discrete plant's inner diagram)
        self.assertEqual(sorted({h.split(":")[0] for h in hits}), ["cmd_drake/diagram.py"], hits)

    def test_systems_hold_leaf_systems_only(self):
        for path in modules("systems"):
            with self.subTest(module=path.name):
                text = path.read_text()
                names = set(imported(path))
                self.assertFalse({n for n in names if n.startswith("matplotlib")}, "plots")
                self.assertNotIn("pydrake.systems.framework.DiagramBuilder", names)
                self.assertNotIn("pydrake.systems.analysis.Simulator", names)
                self.assertIsNone(re.search(r"^def simulate\b", text, re.M), "simulate()")
                self.assertIsNone(re.search(r"class \w+Config\b", text), "a scenario config")
                self.assertNotIn("cmd_drake.config", " ".join(names), "imports configs")

    def test_configs_do_not_build_or_simulate(self):
        for path in modules("config"):
            with self.subTest(module=path.name):
                names = set(imported(path))
                self.assertNotIn("pydrake.systems.framework.DiagramBuilder", names)
                self.assertNotIn("pydrake.systems.analysis.Simulator", names)


if __name__ == "__main__":
    unittest.main()
