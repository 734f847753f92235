"""The layout rules of the architecture (docs/api/guide/architecture.md): one wiring layer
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
        hits, planning_models = [], []
        for path in (list(PACKAGE.rglob("*.py")) + list((ROOT / "examples").glob("*.py"))
                     + list((ROOT / "benchmarks").glob("*.py"))):
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if re.search(r"(?<!Robot)DiagramBuilder\(", line):
                    hits.append(f"{path.relative_to(ROOT)}:{i}")
                elif "RobotDiagramBuilder(" in line:
                    planning_models.append(str(path.relative_to(ROOT)))
        # one module (the closed loop and the discrete plant's inner diagram)
        self.assertEqual(sorted({h.split(":")[0] for h in hits}), ["cmd_drake/diagram.py"], hits)
        # The one exception, on purpose: the collision checker's MultibodyPlant for IRIS
        # (Drake's RobotDiagramBuilder, the checker's own model; never a closed loop).
        self.assertLessEqual(set(planning_models), {"cmd_drake/navigation/regions.py"},
                             planning_models)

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


class ArchitectureTableTest(unittest.TestCase):
    """The architecture page's table (docs/api/guide/architecture.md) names every
    room and module of the package."""

    def test_every_module_is_in_the_table(self):
        text = (ROOT / "docs" / "api" / "guide" / "architecture.md").read_text()
        table = text[text.index("| room | what |"):]
        table = table[:table.index("\n\n")]
        rows = table.splitlines()
        for room in sorted(p for p in PACKAGE.iterdir() if p.is_dir() and
                           (p / "__init__.py").exists()):
            row = [r for r in rows if f"`cmd_drake/{room.name}/`" in r or
                   f"`{room.name}/`" in r]
            with self.subTest(room=room.name):
                self.assertTrue(row, f"cmd_drake/{room.name}/ is not in the table")
                for module in sorted(room.glob("*.py")):
                    if module.stem != "__init__":
                        self.assertIn(f"`{module.stem}", " ".join(row), module.name)
        for module in sorted(PACKAGE.glob("*.py")):
            if module.stem not in ("__init__", "__main__", "_lazy"):
                with self.subTest(module=module.name):
                    self.assertIn(f"{module.name}`", table)


if __name__ == "__main__":
    unittest.main()
