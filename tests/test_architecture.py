"""The layering rule of docs/api/guide/architecture.md: parameters -> model (pure math) ->
Drake systems -> one wiring layer -> runs.

The pure-math layers never import the systems, visualisation or wiring layers
(not even inside a function), and never build a Simulator or a diagram.
"""

import ast
import unittest
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "cmd_drake"
PURE = ["params.py", "validation.py", "errors.py", "model", "control", "planning", "analysis"]
LATER_LAYERS = ("cmd_drake.systems", "cmd_drake.visualization", "cmd_drake.scenario",
                "cmd_drake.runner", "cmd_drake.cli")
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


class LayeringTest(unittest.TestCase):

    def test_the_pure_math_modules_exist(self):
        self.assertGreaterEqual(len(list(_pure_modules())), 20)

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


if __name__ == "__main__":
    unittest.main()
