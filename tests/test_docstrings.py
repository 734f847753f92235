"""Every public name of cmd_drake has a docstring, and the API reference's
scenario reference lists every YAML field of every scenario type.

Public: a module, or a module-level class or function whose name does not
start with ``_`` (read from the source with `ast`: no imports, fast).  Public
methods of public classes are held to the same rule, except Drake's port
accessors (``get_<name>_input_port`` / ``get_<name>_output_port``, documented by
the system's Ports section), a `typing.Protocol`'s stubs (the protocol's
docstring names its hooks) and overrides of a documented method of a
cmd_drake base class; the methods that lacked one when this test was written
are listed in ``tests/data/undocumented_methods.txt`` (a list that may only
shrink: a method listed there that gains a docstring must leave it).
"""

import ast
import re
import sys
import typing
import unittest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cmd_drake"
KNOWN_METHODS = ROOT / "tests" / "data" / "undocumented_methods.txt"
PORT_ACCESSOR = re.compile(r"^get_\w+_(input|output)_port$")


def _trees():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path, ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _where(path, node=None) -> str:
    return f"{path.relative_to(ROOT).as_posix()}:{node.lineno if node else 1}"


def missing_docstrings():
    """``(names, methods)``: the modules, classes and functions without a docstring,
    and the public methods without one, each as ``path:line: kind qualified.name``
    / ``path: Class.method``."""
    names, methods = [], []
    classes = {}   # class name -> (base names, {method: documented})
    found = []
    for path, tree in _trees():
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        if module.endswith(".__init__"):
            module = module[:-len(".__init__")]
        if not ast.get_docstring(tree):
            names.append(f"{_where(path)}: module {module}")
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                    and not node.name.startswith("_") and not ast.get_docstring(node):
                names.append(f"{_where(path, node)}: function {module}.{node.name}")
            if isinstance(node, ast.ClassDef):
                bases = [b.id if isinstance(b, ast.Name) else getattr(b, "attr", "")
                         for b in node.bases]
                own = {}
                for sub in node.body:
                    if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        own[sub.name] = bool(ast.get_docstring(sub))
                classes.setdefault(node.name, (bases, own))
                if node.name.startswith("_"):
                    continue
                if not ast.get_docstring(node):
                    names.append(f"{_where(path, node)}: class {module}.{node.name}")
                found.append((path, node, bases))

    def documented_in_a_base(bases, method, seen=()):
        for b in bases:
            if b in classes and b not in seen:
                base_bases, own = classes[b]
                if own.get(method) or documented_in_a_base(base_bases, method, seen + (b,)):
                    return True
        return False

    for path, node, bases in found:
        if "Protocol" in bases:
            continue
        for sub in node.body:
            if not isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            if sub.name.startswith("_") or ast.get_docstring(sub) or \
                    PORT_ACCESSOR.match(sub.name) or documented_in_a_base(bases, sub.name):
                continue
            methods.append(f"{path.relative_to(ROOT).as_posix()}: {node.name}.{sub.name}")
    return names, methods


def known_undocumented_methods():
    """The methods listed in ``tests/data/undocumented_methods.txt``."""
    if not KNOWN_METHODS.is_file():
        return set()
    return {line.strip() for line in KNOWN_METHODS.read_text().splitlines()
            if line.strip() and not line.startswith("#")}


class DocstringsTest(unittest.TestCase):

    def test_every_public_module_class_and_function(self):
        names, _ = missing_docstrings()
        self.assertEqual(names, [], "\n" + "\n".join(
            [f"{len(names)} public names without a docstring (write a numpydoc docstring):"]
            + names))

    def test_every_public_method_or_known(self):
        _, methods = missing_docstrings()
        known = known_undocumented_methods()
        new = [m for m in methods if m not in known]
        self.assertEqual(new, [], "\n" + "\n".join(
            [f"{len(new)} public methods without a docstring (write one; port accessors "
             f"get_*_input/output_port are exempt):"] + new))
        gone = sorted(known - set(methods))
        self.assertEqual(gone, [], "\n" + "\n".join(
            ["documented or removed now: delete these lines from "
             f"{KNOWN_METHODS.relative_to(ROOT)}:"] + gone))

    def test_the_check_finds_what_it_should(self):
        import tempfile
        global PACKAGE
        old = PACKAGE
        with tempfile.TemporaryDirectory(dir=ROOT / "tests") as d:
            pkg = Path(d) / "cmd_drake"
            pkg.mkdir()
            (pkg / "a.py").write_text('"""Doc."""\n\ndef f():\n    pass\n\n\ndef _g():\n    pass\n\n\n'
                                      'class C:\n    """Doc."""\n\n    def m(self):\n        pass\n\n'
                                      '    def get_x_output_port(self):\n        pass\n')
            (pkg / "b.py").write_text("class D:\n    pass\n")
            PACKAGE = pkg
            try:
                names, methods = missing_docstrings()
            finally:
                PACKAGE = old
        rel = Path(d).relative_to(ROOT).as_posix()
        self.assertEqual(sorted(n.split(": ", 1)[1] for n in names),
                         ["class tests." + Path(d).name + ".cmd_drake.b.D",
                          "function tests." + Path(d).name + ".cmd_drake.a.f",
                          "module tests." + Path(d).name + ".cmd_drake.b"])
        self.assertEqual(methods, [f"{rel}/cmd_drake/a.py: C.m"])


#: What a docstring may not say: it names an issue, or states a measured time or
#: speed-up (those go to CHANGELOG.md and benchmarks/BENCHMARKS.md).  A time
#: that is part of the model (``Ts = 20 ms``, ``the first 50 ms``) is not a
#: cost: ``ms`` counts only next to a cost word or as a rate (``ms per ...``).
HISTORY_OR_TIMING = re.compile("|".join((
    r"\bissues?\s*#?\d+",                                   # issue 11, issue #11
    r"\b(before|after|since|until|in|from)\s+issue\b",      # before issue
    r"\bthe issue's\b",
    r"\d\s*(us|\u00b5s)\b",                                  # ~10 us: only ever a cost
    r"\d\s*ms\s+(per|a call|an update|each)\b",              # 3.7 ms per simulated second
    r"\b(costs?|takes|took)\b(?:[^.;]|\.(?=\d))*?\d\s*ms\b",              # a publish costs about 0.1 ms
    r"\d+(\.\d+)?\s*(x|times)\s+(faster|slower|cheaper|quicker)\b",   # 4x faster
    r"\bspeed-?ups?\b",
    r"\d\s*->\s*\d+(\.\d+)?\s*ms\b",                         # 1.0 -> 3.7 ms
)), re.I)


def history_or_timings(trees=None):
    """``path:line: text`` of every docstring line of the package that matches
    `HISTORY_OR_TIMING`."""
    out = []
    for path, tree in (trees if trees is not None else _trees()):
        nodes = [tree] + [n for n in ast.walk(tree) if isinstance(
            n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
        for node in nodes:
            doc = ast.get_docstring(node, clean=False)
            if not doc:
                continue
            first = node.body[0].lineno
            for i, line in enumerate(doc.splitlines()):
                if HISTORY_OR_TIMING.search(line):
                    out.append(f"{_where(path)[:-2]}:{first + i}: {line.strip()}")
    return out


class DocstringContractTest(unittest.TestCase):
    """Docstrings say what a thing is and promises: no issue numbers, no history,
    no measured timings (docs/api/guide and /work/shared/STYLE.md)."""

    def test_no_issue_or_timing_in_a_docstring(self):
        hits = history_or_timings()
        self.assertEqual(hits, [], "\n" + "\n".join(
            [f"{len(hits)} docstring lines name an issue or state a measured time or "
             f"speed-up (history goes to CHANGELOG.md, numbers to benchmarks/BENCHMARKS.md):"]
            + hits))

    def test_the_patterns_catch_offenders_and_spare_the_model(self):
        offenders = ["Before issue 11 this was a loop.", "(issue #9, part 2)",
                     "one compiled call (~10 us instead of ~190 us)",
                     "1.0 -> 3.7 ms per simulated second", "about 4x faster than LAPACK",
                     "A publish costs about 0.1 ms.", "SNOPT takes ~20-30 ms on these",
                     "a 3 times faster loop", "the speed-up is", "0.4 us per call",
                     "default, 0.1 s (the issue's encoder dropout)"]
        fine = ["Ts = 20 ms (50 Hz) is not printed in the extracted text",
                "With dt > 0 (the default, 2 ms = 500 Hz)", "the filter's first 50 ms",
                "lagged the true velocity by ~9 ms", "a measured specific force a_m",
                "theta is measured from the hanging equilibrium", "the 35 ms step",
                "a status (us, them)", "2 x 3 matrix", "bus 4"]
        for text in offenders:
            self.assertRegex(text, HISTORY_OR_TIMING)
        for text in fine:
            self.assertNotRegex(text, HISTORY_OR_TIMING)
        tree = ast.parse('"""Module."""\n\n\ndef f():\n    """Since issue 3: 5 us a call."""\n')
        self.assertEqual(history_or_timings([(PACKAGE / "probe.py", tree)]),
                         ["cmd_drake/probe.py:5: Since issue 3: 5 us a call."])


class ScenarioReferenceTest(unittest.TestCase):
    """docs/api's generated scenario reference has a row for every field of every
    scenario section, controller, reference and estimator type (found here by
    walking the registries and the dataclasses, independently of the generator)."""

    @classmethod
    def setUpClass(cls):
        sys.path.insert(0, str(ROOT / "docs" / "api" / "_ext"))
        try:
            import cmd_drake_docs
        finally:
            sys.path.pop(0)
        cls.docs = cmd_drake_docs
        cls.units = sys.modules["cmd_drake_units"]
        cls.rst = cmd_drake_docs.scenario_reference_rst()
        cls.tables = cmd_drake_docs.scenario_tables()

    def _table(self, title):
        heading = f"``{title}``" if title else "Top level"
        m = re.search(rf"^{re.escape(heading)}\n-+\n(.*?)(?=^\S[^\n]*\n-+\n|\Z)", self.rst,
                      re.S | re.M)
        self.assertIsNotNone(m, f"no table {heading!r} in the scenario reference")
        return set(re.findall(r"^   \* - ``(\w+)``$", m.group(1), re.M))

    def test_every_field_of_every_type(self):
        import dataclasses

        from pydrake.systems.analysis import SimulatorConfig

        from cmd_drake.config import CONTROLLERS, ESTIMATORS, REFERENCES
        from cmd_drake.scenario import Scenario
        top = {f.name for f in dataclasses.fields(Scenario)}
        self.assertEqual(self._table(""), top)
        checked = len(top)
        for kind, registry in (("controller", CONTROLLERS), ("reference", REFERENCES),
                               ("estimator", ESTIMATORS)):
            self.assertTrue(registry, kind)
            for name, cls in registry.items():
                with self.subTest(kind=kind, type=name):
                    fields = {f.name for f in dataclasses.fields(cls)
                              if not f.name.startswith("_")}
                    self.assertEqual(self._table(f"{kind} (type: {name})"), fields)
                    checked += len(fields)
        for title, cls in (("plant", Scenario.__dataclass_fields__["plant"].default_factory()),
                           ("simulator", SimulatorConfig)):
            names = ({f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls)
                     else {f.name for f in cls.__fields__})
            self.assertEqual(self._table(title), names)
            checked += len(names)
        self.assertGreater(checked, 150)

    def test_nested_sections(self):
        import dataclasses
        for section, _cls, _, rows in self.docs.scenario_tables():
            with self.subTest(section=section):
                for f in rows:
                    nested = self.docs._nested_class(f.type) if not isinstance(f.type, str) \
                        else None
                    if nested is None or not dataclasses.is_dataclass(nested):
                        continue
                    sub = f"{section}.{f.name}" if section else f.name
                    # the top level's model: has plant's fields
                    sub = {"model": "plant"}.get(sub, sub)
                    if self.docs._is_list(f.type):
                        sub += "[i]"
                    fields = {g.name for g in dataclasses.fields(nested)
                              if not g.name.startswith("_")}
                    self.assertEqual(self._table(sub), fields, sub)

    def test_types_defaults_units(self):
        rows = {f.name: f for s, _, _, fs in self.docs.scenario_tables() if s == "" for f in fs}
        self.assertEqual(rows["duration"].default, "required")
        self.assertEqual(rows["duration"].unit, "s")
        self.assertEqual(rows["log_rate_hz"].default, "100.0")
        self.assertEqual(rows["log_rate_hz"].unit, "Hz")
        plant = {f.name: f for s, _, _, fs in self.docs.scenario_tables() if s == "plant"
                 for f in fs}
        self.assertEqual((plant["r_w"].unit, plant["r_w"].default), ("m", "0.02975"))
        self.assertEqual(plant["I_pbx"].unit, "kg m^2")
        self.assertEqual(self.docs.type_text(rows["model"].type),
                         "mapping (CmdParameters) or null")

    def _rows(self):
        for section, cls, _, rows in self.tables:
            for f in rows:
                yield section, cls, f

    def test_every_field_has_a_unit(self):
        empty = [f"{s or '(top level)'}.{f.name} ({self.docs.type_text(f.type)}, "
                 f"{cls.__module__}.{cls.__qualname__})"
                 for s, cls, f in self._rows() if not f.unit.strip()]
        self.assertEqual(empty, [], "\n" + "\n".join(
            [f"{len(empty)} fields of the scenario reference have no unit: give each "
             f'field(..., metadata={{"unit": ...}}) (or its unit in parentheses in its '
             f"description; docs/api/_ext/cmd_drake_units.py says how units are found):"]
            + empty))
        # and the page shows them: every row's fourth cell (the unit) is not blank
        cells = re.findall(r"^   \* - ``(\w+)``\n     - .*\n     - .*\n     - (.*)$", self.rst,
                           re.M)
        self.assertEqual(len(cells), sum(1 for _ in self._rows()))
        self.assertEqual([n for n, unit in cells if not unit.strip()], [])

    def test_no_unit_only_where_no_number_is(self):
        """``—`` comes from the type for strings, switches and sections; a number
        says why it has no unit (``— (seed)``), explicitly."""
        no = self.units.NO_UNIT
        bare = []
        for s, _, f in self._rows():
            holds = self.units.holds_number(f.type)
            if f.unit_source == "type":
                self.assertFalse(holds, f"{s}.{f.name}")
                self.assertEqual(f.unit, no)
            elif holds and f.unit.startswith(no) and not f.unit.startswith(no + " ("):
                bare.append(f"{s}.{f.name}")
        self.assertEqual(bare, [], "numbers with a bare no-unit cell: say why, e.g. '— (seed)'")
        for tp, holds in ((str, False), (bool, False), (typing.Optional[str], False),
                          (typing.List[str], False), (typing.Union[bool, str], False),
                          (int, True), (typing.Optional[float], True),
                          (typing.List[typing.List[float]], True), (object, True)):
            with self.subTest(tp=tp):
                self.assertEqual(self.units.holds_number(tp), holds)

    def test_list_units_match_the_entries(self):
        """A list's unit written entry by entry has as many entries as its default."""
        def top_level_entries(unit):
            depth, parts, cur = 0, [], ""
            for c in unit:
                depth += (c == "(") - (c == ")")
                if c == "," and depth == 0:
                    parts.append(cur)
                    cur = ""
                else:
                    cur += c
            return parts + [cur]
        checked = 0
        for s, _, f in self._rows():
            if not self.docs._is_list(f.type) or not f.default.startswith("["):
                continue
            n = f.default.count(",") + 1 if "..." not in f.default else \
                int(re.search(r"\((\d+) entries\)", f.default).group(1))
            k = len(top_level_entries(f.unit))
            if k > 1 and n > 1:
                self.assertEqual(k, n, f"{s}.{f.name}: unit {f.unit!r}, default {f.default}")
                checked += 1
        self.assertGreaterEqual(checked, 8)

    def test_external_units_name_fields_of_the_reference(self):
        fields = {(f"{cls.__module__}.{cls.__qualname__}", f.name) for _, cls, f in self._rows()}
        for where, names in self.units.EXTERNAL_UNITS.items():
            for name in names:
                self.assertIn((where, name), fields, "a stale entry of EXTERNAL_UNITS")

    def test_units_chosen(self):
        rows = {(s, f.name): f.unit for s, _, f in self._rows()}
        self.assertEqual(rows[("", "random_seed")], "\u2014 (seed)")
        self.assertEqual(rows[("", "pushes")], "\u2014")   # a list of sections
        self.assertEqual(rows[("controller (type: lqr)", "R")], "1/(N m)^2")
        self.assertEqual(rows[("controller (type: lqr)", "Q")].split(", ")[3], "1/rad^2")
        self.assertEqual(rows[("controller (type: velocity_lqr)", "torque_limit")], "N m")
        self.assertEqual(rows[("controller (type: mpc)", "cinf_weight")][0], "1")
        self.assertEqual(rows[("controller (type: body_velocity).inner", "K_theta_p")], "1/s^2")
        self.assertEqual(rows[("estimator (type: ekf).filter", "accelerometer_correction")], "1")
        self.assertEqual(rows[("estimator (type: ekf).filter", "accelerometer_bias")], "m/s^2")
        self.assertEqual(rows[("simulator", "accuracy")], "1 (relative)")

    def test_the_unit_rules_find_what_they_should(self):
        import dataclasses

        @dataclasses.dataclass
        class Probe:
            """``a`` a weight, ``b`` the limit (0.1 N m), ``c`` the name."""
            a: float = 1.0
            b: float = 0.1
            c: str = ""
            d: float = dataclasses.field(default=2.0, metadata={"unit": "1/s"})
            rate_hz: float = 1.0
            inner: typing.Optional[typing.List[float]] = None
        got = {f.name: (f.unit, f.unit_source) for f in self.docs.fields_of(Probe)}
        self.assertEqual(got, {"a": ("", ""), "b": ("N m", "doc"),
                               "c": (self.units.NO_UNIT, "type"), "d": ("1/s", "metadata"),
                               "rate_hz": ("Hz", "name"), "inner": ("", "")})

    def test_every_module_is_on_a_room_page(self):
        listed = {m for room in self.docs.ROOMS for m in self.docs.room_modules(room)}
        missing = sorted(set(self.docs.all_modules()) - listed - self.docs.UNLISTED)
        self.assertEqual(missing, [], "modules on no page of the API reference: add their "
                                      "room (a glob) to ROOMS in docs/api/_ext/cmd_drake_docs.py")

    def test_bars_are_escaped_outside_literals(self):
        lines = ["max |theta_p| < ``|x|``", "", "====  ====", "a |x|  b", "====  ====", "",
                 "| a line block"]
        out = self.docs.escape_bars(lines)
        self.assertEqual(out[0], "max \\|theta_p\\| < ``|x|``")
        self.assertEqual(out[3], "a \u2223x\u2223  b")   # same width inside a simple table
        self.assertEqual(out[6], "| a line block")


if __name__ == "__main__":
    unittest.main()
