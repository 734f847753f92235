"""The layer order of docs/api/guide/architecture.md ("The layers").

The order is import-linter's ``layers`` contract in ``pyproject.toml``, over
every top-level unit of the package, imports inside functions counted (grimp's
graph); `ContractTest` runs ``lint-imports`` on the package and on copies of
it with a deliberate upward import and an unlisted unit, which must fail.
`GeneratedDocsTest` checks that the layer tables of the README and the
architecture page and the import graph in the docs are the ones the code
gives now (docs/api/_ext/cmd_drake_layers.py).  The AST checks below repeat
the contract's core without the tool: the pure-math units never import a
later layer (not even inside a function) nor build a Simulator or a diagram,
no module takes another module's ``_private`` name, and every name is
imported from the module that defines it (no stale re-exports).
"""

import ast
import os
import shutil
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cmd_drake"
PURE = ["params.py", "validation.py", "errors.py", "fileio.py", "model", "control", "planning",
        "analysis", "estimation", "calibration", "navigation", "metrics.py", "model_file.py"]
LATER_LAYERS = tuple(f"cmd_drake.{unit}" for unit in (
    "systems", "signal_logs", "visualization", "config", "overrides", "scenario",
    "scenarios_index", "results", "diagram", "runner", "cli_common", "campaign", "design",
    "navigate", "teleop", "cli"))
SYSTEM_NAMES = {"Simulator", "DiagramBuilder", "LeafSystem", "LeafSystem_"}


def _pure_modules():
    for entry in PURE:
        path = PACKAGE / entry
        yield from (sorted(path.rglob("*.py")) if path.is_dir() else [path])


def _imports(tree):
    """(module, names) of every import statement, at any depth."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, ()
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module, tuple(a.name for a in node.names)


def lint_imports(folder: Path):
    """``lint-imports`` run on the package and ``pyproject.toml`` in ``folder``:
    (exit status, output)."""
    tool = Path(sys.executable).with_name("lint-imports")
    if not tool.exists():
        found = shutil.which("lint-imports")
        if found is None:
            raise AssertionError("lint-imports not found: install the test extras "
                                 "(pip install -e '.[test]': import-linter)")
        tool = Path(found)
    env = dict(os.environ, PYTHONPATH=str(folder))
    done = subprocess.run([str(tool), "--no-cache", "--config", str(folder / "pyproject.toml")],
                          cwd=folder, env=env, capture_output=True, text=True, timeout=600)
    return done.returncode, done.stdout + done.stderr


def _copy(folder: Path) -> Path:
    """A copy of the package and its pyproject.toml in ``folder``."""
    shutil.copytree(PACKAGE, folder / "cmd_drake",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy(ROOT / "pyproject.toml", folder / "pyproject.toml")
    return folder


class ContractTest(unittest.TestCase):
    """The import-linter contracts hold, and fail when broken."""

    def test_the_contracts_are_kept(self):
        status, out = lint_imports(ROOT)
        self.assertEqual(status, 0, out)
        self.assertIn("0 broken", out)
        self.assertIn("every unit of cmd_drake in one layer order, no upward import KEPT", out)

    def test_an_upward_import_inside_a_function_breaks_it(self):
        with tempfile.TemporaryDirectory() as d:
            folder = _copy(Path(d))
            geometry = folder / "cmd_drake" / "model" / "geometry.py"
            geometry.write_text(geometry.read_text() + (
                "\n\ndef _run_upwards():\n"
                "    from cmd_drake.runner import run_scenario\n"
                "    return run_scenario\n"))
            status, out = lint_imports(folder)
        self.assertNotEqual(status, 0, out)
        self.assertIn("every unit of cmd_drake in one layer order, no upward import BROKEN", out)
        self.assertIn("cmd_drake.model.geometry -> cmd_drake.runner", out)
        self.assertIn("the pure-math units import no Drake system, scenario, wiring or command "
                      "BROKEN", out)

    def test_two_units_of_one_layer_may_not_import_each_other(self):
        with tempfile.TemporaryDirectory() as d:
            folder = _copy(Path(d))
            teleop = folder / "cmd_drake" / "teleop.py"
            teleop.write_text(teleop.read_text() + "\n\ndef _sideways():\n"
                              "    from cmd_drake import navigate\n    return navigate\n")
            status, out = lint_imports(folder)
        self.assertNotEqual(status, 0, out)
        self.assertIn("cmd_drake.teleop -> cmd_drake.navigate", out)

    def test_a_unit_outside_the_layers_breaks_it(self):
        with tempfile.TemporaryDirectory() as d:
            folder = _copy(Path(d))
            (folder / "cmd_drake" / "unlisted.py").write_text('"""A unit in no layer."""\n')
            status, out = lint_imports(folder)
        self.assertNotEqual(status, 0, out)
        self.assertIn("cmd_drake.unlisted", out)


class GeneratedDocsTest(unittest.TestCase):
    """The layer tables and the import graph in the docs are generated from the
    contract and the code, and current."""

    @classmethod
    def setUpClass(cls):
        sys.path.insert(0, str(ROOT / "docs" / "api" / "_ext"))
        try:
            import cmd_drake_layers
        finally:
            sys.path.pop(0)
        cls.layers = cmd_drake_layers

    def test_every_unit_is_in_one_layer(self):
        units = sorted(p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
                       if (p.suffix == ".py" and p.stem != "__init__")
                       or (p.is_dir() and (p / "__init__.py").exists()))
        listed = [u for layer in self.layers.contract_layers() for u in layer]
        self.assertEqual(sorted(listed), units)

    def test_no_unit_imports_a_unit_of_its_layer_or_above(self):
        layers = self.layers.contract_layers()
        rank = {u: k for k, layer in enumerate(layers) for u in layer}
        edges = self.layers.unit_graph()
        self.assertGreater(sum(len(v) for v in edges.values()), 100)
        for a, imported in edges.items():
            for b in imported:
                with self.subTest(unit=a, imports=b):
                    self.assertGreater(rank[b], rank[a], f"{a} imports {b}")

    def test_tables_and_graph_are_current(self):
        self.assertEqual(self.layers.stale(), [],
                         "regenerate: python docs/api/_ext/cmd_drake_layers.py")

    def test_the_graph_is_drawn_from_the_dot_file(self):
        svg = self.layers.SVG_FILE.read_text()
        for layer in self.layers.contract_layers():
            for unit in layer:
                with self.subTest(unit=unit):
                    self.assertIn(f"<title>{unit}</title>", svg)
        edges = self.layers.unit_graph()
        for a in sorted(edges)[:5]:
            for b in sorted(edges[a]):
                self.assertIn(f"<title>{a}&#45;&gt;{b}</title>", svg)


class LayeringTest(unittest.TestCase):

    def test_the_pure_math_modules_exist(self):
        self.assertGreaterEqual(len(list(_pure_modules())), 40)

    def test_pure_math_never_imports_a_later_layer(self):
        for path in _pure_modules():
            rel = path.relative_to(PACKAGE.parent).as_posix()
            tree = ast.parse(path.read_text(), filename=rel)
            for module, names in _imports(tree):
                with self.subTest(module=rel, imports=module):
                    self.assertFalse(module.startswith(LATER_LAYERS),
                                     f"{rel} imports {module}")
                    self.assertFalse(SYSTEM_NAMES & set(names),
                                     f"{rel} imports {sorted(SYSTEM_NAMES & set(names))}")

    def test_no_module_takes_another_modules_private_name(self):
        for path in sorted(PACKAGE.rglob("*.py")):
            rel = path.relative_to(PACKAGE.parent).as_posix()
            for module, names in _imports(ast.parse(path.read_text(), filename=rel)):
                if module.startswith("cmd_drake"):
                    private = [n for n in names if n.startswith("_") and not n.startswith("__")]
                    with self.subTest(module=rel, imports=module):
                        self.assertEqual(private, [], f"{rel} imports {module}.{private}")

    def test_every_name_is_imported_from_the_module_that_defines_it(self):
        """No module passes on a name it imports itself (a stale re-export);
        a package's ``__init__`` may (its public API)."""
        def names(module):
            path = ROOT / Path(*module.split("."))
            if not path.with_suffix(".py").is_file():
                return None                     # a package (its __init__) or not ours
            tree = ast.parse(path.with_suffix(".py").read_text())
            defined = {n.name for n in tree.body
                       if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}
            for n in tree.body:
                targets = n.targets if isinstance(n, ast.Assign) else \
                    [n.target] if isinstance(n, ast.AnnAssign) else []
                defined |= {x.id for tg in targets for x in ast.walk(tg) if isinstance(x, ast.Name)}
            imported = {a.asname or a.name for m, a in
                        ((m, a) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                         for m, a in ((n.module, a) for a in n.names))}
            return imported - defined
        cache = {}
        files = [p for room in ("cmd_drake", "tests", "examples", "benchmarks")
                 for p in sorted((ROOT / room).rglob("*.py"))]
        self.assertGreater(len(files), 200)
        wrong, checked = [], 0
        for path in files:
            rel = path.relative_to(ROOT).as_posix()
            for node in ast.walk(ast.parse(path.read_text(), filename=rel)):
                if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                        and node.module.startswith("cmd_drake."):
                    if node.module not in cache:      # each module parsed once
                        cache[node.module] = names(node.module) or set()
                    for alias in node.names:
                        checked += 1
                        if alias.name in cache[node.module]:
                            wrong.append(f"{rel}: {alias.name} is imported into "
                                         f"{node.module}, not defined there")
        self.assertGreater(checked, 500)
        self.assertEqual(wrong, [])


if __name__ == "__main__":
    unittest.main()
