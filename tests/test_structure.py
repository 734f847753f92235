"""The layout rules of the architecture (docs/api/guide/architecture.md): one wiring layer
(`cmd_drake.diagram`) builds the closed loop, systems/ holds LeafSystems and two
named sub-diagrams of Drake primitives (`SUB_DIAGRAMS`), configs neither build
nor simulate.  (The layer order is checked in test_architecture.py.)"""

import ast
import re
import unittest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cmd_drake"
#: The systems that are sub-diagrams (a DiagramBuilder of Drake primitives and
#: their own LeafSystem, never a closed loop), besides the wiring layer's builds.
SUB_DIAGRAMS = ["cmd_drake/systems/discrete_plant.py", "cmd_drake/systems/trajectory_reference.py"]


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
        # the wiring layer (the closed loop) and the two sub-diagrams of systems/
        self.assertEqual(sorted({h.split(":")[0] for h in hits}),
                         sorted(["cmd_drake/diagram.py"] + SUB_DIAGRAMS), hits)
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
                if path.relative_to(ROOT).as_posix() not in SUB_DIAGRAMS:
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

    def test_every_row_names_files_that_exist(self):
        """The first column's files and folders exist (a moved or deleted module
        leaves no row behind); a short name is relative to the first one's folder."""
        text = (ROOT / "docs" / "api" / "guide" / "architecture.md").read_text()
        table = text[text.index("| room | what |"):]
        rows = table[:table.index("\n\n")].splitlines()[2:]
        self.assertGreater(len(rows), 20)
        for row in rows:
            names = re.findall(r"`([^`]+)`", row.split("|")[1])
            base = Path(names[0].rstrip("/")).parent
            for name in names:
                path = Path(name) if name.startswith("cmd_drake/") or name == names[0] \
                    else base / name
                with self.subTest(row=names[0], name=name):
                    self.assertTrue((ROOT / path).exists(), f"{path}: no such file or folder")


if __name__ == "__main__":
    unittest.main()
