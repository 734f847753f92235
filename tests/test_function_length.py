"""No function or method of cmd_drake is longer than `MAX_LINES` lines (its
``def`` line to its last line, decorators left out, docstring included): a
longer one is split into named parts (read from the source with `ast`)."""

import ast
import unittest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cmd_drake"
MAX_LINES = 150


def long_functions(source: str, where: str, limit: int = MAX_LINES) -> list:
    """``(lines, "where:line name")`` of every function in ``source`` (nested
    ones and methods included) longer than ``limit`` lines."""
    out = []
    for node in ast.walk(ast.parse(source, filename=where)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = node.end_lineno - node.lineno + 1
            if n > limit:
                out.append((n, f"{where}:{node.lineno} {node.name}"))
    return out


def package_offenders(limit: int = MAX_LINES) -> list:
    """`long_functions` over every module of the package, longest first."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        out += long_functions(path.read_text(encoding="utf-8"),
                              path.relative_to(ROOT).as_posix(), limit)
    return sorted(out, reverse=True)


class FunctionLengthTest(unittest.TestCase):

    def test_no_function_over_the_limit(self):
        offenders = package_offenders()
        self.assertEqual(offenders, [], "\n" + "\n".join(
            [f"{len(offenders)} functions longer than {MAX_LINES} lines (split them into "
             f"named parts):"] + [f"  {n:4d} lines  {w}" for n, w in offenders]))

    def test_the_check_finds_a_long_function(self):
        body = "\n".join(f"        x{i} = {i}" for i in range(MAX_LINES))
        source = (f"def short():\n    return 1\n\n\nclass C:\n    def long(self):\n{body}\n\n"
                  f"    def fits(self):\n" + "\n".join(["        pass"] * (MAX_LINES - 1)) + "\n")
        self.assertEqual(long_functions(source, "m.py"), [(MAX_LINES + 1, "m.py:6 long")])
        # and the package is searched: some functions there pass a tiny limit
        self.assertGreater(len(package_offenders(limit=60)), 0)


if __name__ == "__main__":
    unittest.main()
