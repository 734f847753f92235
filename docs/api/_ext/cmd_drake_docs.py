"""Generated pages of the cmd_drake API reference (a Sphinx extension).

At ``builder-inited`` it writes, into ``docs/api/_generated/`` (not committed):

- ``scenario_reference.rst``: every YAML field of a scenario, of every
  controller, reference and estimator type and of every nested section, with
  its type, default, unit and description, read from the typed dataclasses
  themselves (`scenario_schema`), so the reference cannot drift from the code
  (the units: ``cmd_drake_units.py`` beside this file);
- ``readme.md``: the README, its relative links made relative to that folder,
  so the build resolves (and, with ``-W``, checks) every link the README has;
- one page per room of the package (`ROOMS`), an ``automodule`` for every
  module found in it, so a new module is documented without editing the docs.

`RepositoryFileLinks` turns a Markdown link to a repository file outside the
docs into a download of it (a missing file stays a warning).

Run alone (``python docs/api/_ext/cmd_drake_docs.py OUT_DIR``) it writes the
same files.  `scenario_tables` is what ``tests/test_docstrings.py`` checks for
coverage.
"""

import dataclasses
import inspect
import math
import os
import re
import sys
import typing
from pathlib import Path

from cmd_drake_units import field_unit

try:  # Sphinx is needed only to build; the page generators run without it
    from sphinx import addnodes
    from sphinx.transforms import SphinxTransform
except ImportError:
    SphinxTransform = object

ROOT = Path(__file__).resolve().parents[3]

#: room page -> (title, what it holds, module globs under cmd_drake/)
ROOMS = {
    "params": ("Parameters", "The robot's physical parameters (Appendix B, Table 4.1).",
               ["params.py"]),
    "model": ("Model", "Kinematics and dynamics of the CMD (thesis ch. 3), pure math.",
              ["model/*.py"]),
    "analysis": ("Analysis", "Linearisation, controllability and accessibility (3.2.2).",
                 ["analysis/*.py"]),
    "systems": ("Drake systems", "The LeafSystems: plant, controllers, sensors, EKF, sources.",
                ["systems/*.py"]),
    "planning": ("Planning", "Differential flatness and trajectory optimisation (ch. 7).",
                 ["planning/*.py"]),
    "control": ("Control", "Control laws and designs (ch. 5-7), pure math.",
                ["control/*.py"]),
    "estimation": ("Estimation", "Sensor kinematics and the EKF (4.5-4.6), pure math.",
                   ["estimation/*.py"]),
    "calibration": ("Calibration", "Sensor calibration from logs and simulated (4.4-4.5); the "
                    "robot's parameters identified from a log (cmd-drake identify).",
                    ["calibration/*.py", "identify.py"]),
    "wiring": ("Scenarios and the wiring layer",
               "Scenario files, their configs and the one place that builds diagrams.",
               ["scenario.py", "overrides.py", "config/*.py", "diagram.py", "results.py",
                "signal_logs.py", "layout.py", "metrics.py"]),
    "cli": ("Command line and runs", "``cmd-drake``, runs and their output files.",
            ["cli.py", "cli_common.py", "runner.py", "scenarios_index.py", "fileio.py", "teleop.py",
             "progress.py", "kernel_cache.py", "disk_cache.py", "runtime.py", "validation.py",
             "errors.py"]),
    "campaign": ("Campaigns", "Many seeded runs: spec, draws, ledger, engines, report; the "
                 "paired tests that rank a comparison.",
                 ["campaign/*.py", "significance.py"]),
    "design": ("Design analysis and co-design",
               "Layouts of the CMD (thesis 3.3): accelerations, sets, power, optimisation.",
               ["design/*.py"]),
    "navigation": ("Navigation on maps",
                   "Maps, IRIS free-space regions, the CMD as a model file, cmd-drake navigate.",
                   ["navigation/*.py", "model_file.py", "navigate.py"]),
    "rosbridge": ("ROS 2 recordings, Foxglove and replay",
                  "Runs as ROS 2 MCAP recordings, the live Foxglove view, logs replayed "
                  "through the EKF.", ["rosbridge/*.py"]),
    "visualization": ("Visualisation", "Meshcat, replays and plots.",
                      ["visualization/*.py"]),
    "export": ("Export to C", "The designed controllers as dependency-free C99 (cmd-drake export).",
               ["export/*.py"]),
}

#: Modules that no room lists on purpose: the package itself (on the index page)
#: and its own plumbing.
UNLISTED = {"cmd_drake", "cmd_drake.__main__", "cmd_drake._lazy"}

#: What the dataclasses cannot say of a few top-level fields (their YAML forms).
_TOP_LEVEL = {
    "controller": ("mapping with a ``type``", None),
    "reference": ("mapping with a ``type``, or null", None),
    "estimator": ("``none``, a mapping with a ``type`` or the bare type (``ekf``)", None),
    "simulator": ("mapping (SimulatorConfig) or null", None),
}

# ----------------------------------------------------------------------------
# The schema
# ----------------------------------------------------------------------------
def scenario_schema():
    """``[(section, cls, note)]``: every table of the scenario reference, in order.

    ``section`` is the YAML path of the mapping the class reads (``""`` for
    the top level, ``controller (type: lqr)``, ``estimator.filter``, ...).
    """
    from pydrake.systems.analysis import SimulatorConfig

    from cmd_drake.config import CONTROLLERS, ESTIMATORS, REFERENCES
    from cmd_drake.config.actuators import ActuatorsConfig
    from cmd_drake.params import CmdParameters
    from cmd_drake.scenario import Scenario
    tables = [("", Scenario, "The top level of a scenario file.")]
    queue = []
    for kind, registry in (("controller", CONTROLLERS), ("reference", REFERENCES),
                           ("estimator", ESTIMATORS)):
        for name, cls in registry.items():
            queue.append((f"{kind} (type: {name})", cls, None))
    queue.append(("plant", CmdParameters, "The simulated robot; ``model`` takes the same "
                  "fields (what the model-based parts assume, over ``plant``'s values)."))
    queue.append(("actuators", ActuatorsConfig, None))
    queue.append(("simulator", SimulatorConfig, "Drake's ``SimulatorConfig`` "
                  "(``ApplySimulatorConfig``); the defaults are the scenario's "
                  "(:func:`cmd_drake.scenario.default_simulator_config`), not Drake's."))
    # Other sections of the top level (e.g. ``pushes[i]``); ``model`` is ``plant``'s
    # table, listed above.
    for f in fields_of(Scenario):
        nested = _nested_class(f.type)
        if nested is not None and f.name not in ("model", "simulator"):
            queue.append((f.name + ("[i]" if _is_list(f.type) else ""), nested, None))
    seen = set()
    while queue:
        section, cls, note = queue.pop(0)
        if (section, cls) in seen:
            continue
        seen.add((section, cls))
        tables.append((section, cls, note))
        for f in fields_of(cls):
            nested = _nested_class(f.type)
            if nested is not None:
                sub = f"{section}.{f.name}" if section else f.name
                if _is_list(f.type):
                    sub += "[i]"
                queue.append((sub, nested, None))
    return tables


@dataclasses.dataclass
class Field:
    """One YAML field: name, type, default text, unit, description, and where
    the unit came from (`cmd_drake_units.field_unit`)."""

    name: str
    type: object
    default: str
    unit: str
    doc: str
    unit_source: str = ""


def fields_of(cls):
    """The `Field` rows of a dataclass or of a Drake config class (``__fields__``)."""
    docs = field_docs(cls)
    rows = []
    if dataclasses.is_dataclass(cls):
        hints = typing.get_type_hints(cls)
        from cmd_drake.scenario import Scenario
        for f in dataclasses.fields(cls):
            if f.name.startswith("_"):
                continue
            doc = docs.get(f.name, "")
            tp = hints.get(f.name, f.type)
            if cls is Scenario and f.name in _TOP_LEVEL:
                tp, extra = _TOP_LEVEL[f.name]
                doc = doc or extra or ""
            unit, source = field_unit(cls, f.name, tp, doc, f.metadata)
            rows.append(Field(f.name, tp, _default_text(f), unit, doc, source))
    else:  # pydrake's serializable structs
        from pydrake.systems.analysis import SimulatorConfig

        from cmd_drake.scenario import default_simulator_config
        scenario_defaults = cls is SimulatorConfig
        instance = default_simulator_config(1.0) if scenario_defaults else cls()
        for f in cls.__fields__:
            doc = " ".join((getattr(cls, f.name).__doc__ or "").split())
            doc = _first_sentence(doc)
            default = _value_text(getattr(instance, f.name))
            if scenario_defaults and f.name == "max_step_size":
                default = "the control period"
            unit, source = field_unit(cls, f.name, f.type, doc, {})
            rows.append(Field(f.name, f.type, default, unit, doc, source))
    return rows


def _nested_class(tp):
    """The config class a field holds (itself, in a list, or optional), if any."""
    for arg in (tp, *typing.get_args(tp)):
        for inner in (arg, *typing.get_args(arg)):
            if isinstance(inner, type) and (dataclasses.is_dataclass(inner)
                                            or hasattr(inner, "__fields__")):
                return inner
    return None


def _is_list(tp) -> bool:
    return typing.get_origin(tp) in (list, typing.List) or any(
        typing.get_origin(a) in (list, typing.List) for a in typing.get_args(tp))


def type_text(tp) -> str:
    """A field's type as the YAML sees it (``list of float``, ``float or null``)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is type(None):
        return "null"
    if origin is typing.Union:
        return " or ".join(type_text(a) for a in args)
    if origin in (list, typing.List, tuple, typing.Tuple):
        return f"list of {type_text(args[0])}" if args else "list"
    if origin in (dict, typing.Dict):
        return f"mapping of {type_text(args[0])} to {type_text(args[1])}" if args else "mapping"
    if isinstance(tp, str):
        return tp
    if isinstance(tp, type):
        if dataclasses.is_dataclass(tp) or hasattr(tp, "__fields__"):
            return f"mapping ({tp.__name__})"
        return tp.__name__
    return str(tp).replace("typing.", "")


def _value_text(v) -> str:
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (list, tuple)):
        if len(v) > 10:
            return f"[{', '.join(_value_text(x) for x in v[:4])}, ... ({len(v)} entries)]"
        return "[" + ", ".join(_value_text(x) for x in v) + "]"
    if dataclasses.is_dataclass(v) or hasattr(type(v), "__fields__"):
        return "(its own defaults)"
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "{}" if not v else repr(v)
    if hasattr(v, "tolist"):
        return _value_text(v.tolist())
    return repr(v) if isinstance(v, str) else str(v)


def _default_text(f) -> str:
    if f.default is not dataclasses.MISSING:
        return _value_text(f.default)
    if f.default_factory is not dataclasses.MISSING:
        try:
            return _value_text(f.default_factory())
        except Exception:
            return "(computed)"
    return "required"


# ----------------------------------------------------------------------------
# Descriptions, from the code's own documentation (units: cmd_drake_units)
# ----------------------------------------------------------------------------
def field_docs(cls) -> dict:
    """name -> one-line description of each field of ``cls`` (and its bases), from
    (in this order) the inline comment after the field, the class docstring's
    Attributes / Parameters entry or definition-list item, the module
    docstring's table row or item, or the first sentence naming it."""
    from numpydoc.docscrape import NumpyDocString
    out = {}
    for klass in reversed([k for k in cls.__mro__ if k is not object]):
        names = set(getattr(klass, "__annotations__", {}))
        if not names:
            continue
        doc = inspect.getdoc(klass) or ""
        module_doc = inspect.getdoc(sys.modules.get(klass.__module__)) or ""
        found = {}
        try:
            parsed = NumpyDocString(doc)
            for section in ("Attributes", "Parameters"):
                for p in parsed[section]:
                    for n in (s.strip() for s in p.name.split(",")):
                        found.setdefault(n, _first_sentence(" ".join(p.desc)))
        except Exception:
            pass
        for text in (doc, module_doc):
            for n, d in _definition_items(text).items():
                found.setdefault(n, d)
        found.update(_inline_comments(klass))
        every = {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) \
            else names
        stars = {k[:-1]: v for k, v in found.items() if k.endswith("*")}
        for n in names:
            d = found.get(n) or next((v for k, v in stars.items() if n.startswith(k)), "") \
                or _clause_naming(doc, n, every - {n})
            if d:
                out[n] = re.sub(r"^\(required\)\s*", "", d)
            else:
                out.setdefault(n, "")
    return out


def _inline_comments(klass) -> dict:
    try:
        source = inspect.getsource(klass)
    except (OSError, TypeError):
        return {}
    out = {}
    for line in source.splitlines():
        m = re.match(r"^\s{4}(\w+)\s*:[^#]*#\s*(.+)$", line)
        if m and "noqa" not in m.group(2):
            out[m.group(1)] = m.group(2).strip()
    return out


def _definition_items(text) -> dict:
    """``name`` items of definition lists (the name on its own line, the text
    indented below) and rows of simple tables (``name``, spaces, text)."""
    out = {}
    lines = text.splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"^(\s*)``(\w+\*?)``(.*)$", line)
        if not m:
            continue
        indent, name, rest = m.groups()
        if rest.strip() and re.match(r"^\s{2,}\S", rest):  # a table row
            body = [rest.strip()]
            for nxt in lines[i + 1:]:
                if nxt.startswith(" " * (len(indent) + 4)) and nxt.strip() and \
                        not nxt.strip().startswith(("``", "===")):
                    body.append(nxt.strip())
                else:
                    break
            out.setdefault(name, _first_sentence(" ".join(body)))
        elif not rest.strip() or re.match(r"^\s*\(", rest):  # a definition-list item
            body = []
            for nxt in lines[i + 1:]:
                if nxt.startswith(indent + "    ") and nxt.strip():
                    body.append(nxt.strip())
                else:
                    break
            if body:
                extra = rest.strip()
                out.setdefault(name, _first_sentence((extra + " " if extra else "")
                                                     + " ".join(body)))
    return out


def _first_sentence(text: str) -> str:
    text = " ".join(text.split())
    m = re.search(r"(?<![ .]e)(?<!i\.e)(?<!e\.g)(?<!\bvs)\.\s+(?=[A-Z`(])", text)
    return text[:m.start() + 1] if m else text


def _clause_naming(doc: str, name: str, others) -> str:
    """The part of the docstring's first sentence naming ``name`` that is about
    it: from its name to the next other field's name (or the sentence's end)."""
    text = " ".join(doc.split())
    for sentence in re.split(r"(?<=[.;])\s+(?=[A-Z`])", text):
        at = sentence.find(f"``{name}``")
        if at < 0:
            continue
        clause = sentence[at:]
        names = "|".join(re.escape(o) for o in others)
        m = re.search(rf"(?:,|;|\band|\bor|/)\s+``(?:{names})``", clause[2:]) if others else None
        if m:
            clause = clause[:m.start() + 2]
        clause = re.sub(r"[\s,;(]*(and|or|/)?\s*$", "", clause).rstrip(" ,;")
        if clause.count("(") > clause.count(")"):
            clause += ")" * (clause.count("(") - clause.count(")"))
        return clause
    return ""


# ----------------------------------------------------------------------------
# The pages
# ----------------------------------------------------------------------------
def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|") or " "


def scenario_tables():
    """``[(section, cls, note, [Field, ...])]`` of the scenario reference."""
    return [(s, cls, note, fields_of(cls)) for s, cls, note in scenario_schema()]


def scenario_reference_rst() -> str:
    """The scenario reference page (reStructuredText)."""
    out = ["Scenario reference", "==================", "",
           "Every field of a scenario YAML file (``diagrams/*.yaml``, loaded by",
           ":func:`cmd_drake.scenario.load_scenario`), generated from the typed dataclasses",
           "when the documentation is built.  Defaults are what a field left out takes.",
           "Units are SI and radians (:doc:`../guide/conventions`).  In the unit column, \u2014 is",
           "no unit (a name, a switch, a choice, a file, a seed, an index or a section of",
           "its own); ``1`` a pure number (a count, a probability, a factor); a list has",
           "one unit per entry, in order; the weight of a quadratic cost is per (unit of",
           "what it weighs)^2, so that the cost is a pure number.  A relative path",
           "written in a scenario file is relative to that file.", ""]
    for section, cls, note, rows in scenario_tables():
        title = f"``{section}``" if section else "Top level"
        out += [title, "-" * len(title), ""]
        where = f"{cls.__module__}.{cls.__qualname__}"
        if where.startswith("cmd_drake."):
            out += [f"Read into :class:`{where}`.", ""]
        else:
            out += [f"Read into ``{where}``.", ""]
        if note:
            out += [note, ""]
        out += [".. list-table::", "   :header-rows: 1", "   :widths: 18 16 16 14 36", "",
                "   * - field", "     - type", "     - default", "     - unit",
                "     - description"]
        for f in rows:
            out += [f"   * - ``{f.name}``", f"     - {_cell(type_text(f.type))}",
                    f"     - ``{_cell(f.default)}``" if f.default not in ("required",)
                    else "     - required",
                    f"     - {_cell(f.unit)}", f"     - {_cell(_rst_safe(f.doc))}"]
        out.append("")
    return "\n".join(out) + "\n"


def _rst_safe(text: str) -> str:
    """Inline markup of a sentence cut from a docstring, made safe to render alone:
    single-backquoted names become literals (no cross-reference warnings)."""
    text = re.sub(r"(?<![`:])`([^`]+)`(?!`)", r"``\1``", text)
    if text.count("``") % 2:
        text = text.replace("``", "")
    text = re.sub(r"(?<!\\)\*", r"\\*", text)
    return text


#: A Markdown link or image target: ``](target)`` or ``](target "title")``.
_MD_TARGET = re.compile(r"(\]\()([^)\s]+)((?:\s+\"[^\"]*\")?\))")


def _is_relative(target: str) -> bool:
    return not (target.startswith(("#", "/")) or re.match(r"^[a-zA-Z][\w+.-]*:", target))


def markdown_links(text: str):
    """The relative link and image targets of a Markdown text, in order, without
    their ``#anchor`` (URLs, ``mailto:`` and in-page ``#`` links left out; code
    spans and fenced blocks are not links)."""
    prose = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    prose = re.sub(r"`[^`\n]*`", "", prose)
    return [m.group(2).split("#")[0] for m in _MD_TARGET.finditer(prose)
            if _is_relative(m.group(2)) and m.group(2).split("#")[0]]


def readme_md(directory) -> str:
    """The README as a page of the docs placed in ``directory``: the same text with
    its relative link and image targets (written from the repository root, as
    GitHub reads them) made relative to ``directory``, so that Sphinx resolves,
    and checks, every one of them."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    directory = Path(directory).resolve()

    def move(m):
        target = m.group(2)
        if not _is_relative(target):
            return m.group(0)
        path, _, anchor = target.partition("#")
        moved = Path(os.path.relpath(ROOT / path, directory)).as_posix()
        return m.group(1) + moved + ("#" + anchor if anchor else "") + m.group(3)

    return _MD_TARGET.sub(move, text)


class RepositoryFileLinks(SphinxTransform):
    """A Markdown link to a file of the repository outside the docs (``LICENSE``,
    ``benchmarks/BENCHMARKS.md``) becomes a download of that file.  MyST makes
    one of a file that is not a page already, except of a Markdown file, which
    it takes for a page of the docs that does not exist.  A link to a file that
    does not exist is left alone, so MyST warns about it and a ``-W`` build
    fails."""

    default_priority = 400

    def apply(self, **kwargs):
        srcdir = Path(self.env.srcdir).resolve()
        for node in list(self.document.findall(addnodes.pending_xref)):
            target = node.get("reftarget") or ""
            if (node.get("reftype") != "myst" or node.get("refdomain") != "doc"
                    or target in self.env.found_docs or not Path(target).is_absolute()):
                continue
            files = [Path(target + s) for s in self.config.source_suffix]
            found = [f for f in files if f.is_file()]
            if not found or srcdir in found[0].resolve().parents:
                continue
            here = Path(self.env.doc2path(self.env.docname)).parent
            download = addnodes.download_reference(
                "", "", *node.children, refdomain=None, reftype="myst", refexplicit=True,
                refdoc=self.env.docname,
                reftarget=Path(os.path.relpath(found[0], here)).as_posix())
            node.replace_self(download)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def room_modules(room: str):
    """The module names of a room (`ROOMS`), found on disk, in the globs' order (a
    package's ``__init__`` sorts first)."""
    names = [_module_name(p) for pattern in ROOMS[room][2]
             for p in sorted((ROOT / "cmd_drake").glob(pattern))]
    return list(dict.fromkeys(names))


def all_modules():
    """Every module of the package (``cmd_drake.x.y``)."""
    return [_module_name(p) for p in sorted((ROOT / "cmd_drake").rglob("*.py"))]


def room_rst(room: str) -> str:
    title, what, _ = ROOMS[room]
    out = [title, "=" * len(title), "", what, ""]
    for name in room_modules(room):
        out += [f"``{name}``", "-" * (len(name) + 4), "",
                f".. automodule:: {name}", "   :members:", "   :show-inheritance:", ""]
    return "\n".join(out) + "\n"


def generated_pages() -> list:
    """The file names `write_pages` writes (into ``docs/api/_generated/``)."""
    return ["readme.md", "scenario_reference.rst"] + [f"{room}.rst" for room in ROOMS]


def write_pages(directory) -> list:
    """Write every generated page into ``directory``; return the paths written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    pages = {"readme.md": readme_md(directory), "scenario_reference.rst": scenario_reference_rst()}
    for room in ROOMS:
        pages[f"{room}.rst"] = room_rst(room)
    assert list(pages) == generated_pages()
    for stale in directory.iterdir():   # a page no longer generated would be an orphan
        if stale.suffix in (".rst", ".md") and stale.name not in pages:
            stale.unlink()
    written = []
    for name, text in pages.items():
        path = directory / name
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")  # unchanged pages keep their mtime
        written.append(path)
    return written


def _builder_inited(app):
    write_pages(Path(app.srcdir) / "_generated")


_LITERAL = re.compile(r"(``.*?``|`[^`]*`_?|:\w+:`[^`]*`)")


def escape_bars(lines):
    """Docstrings write absolute values and norms as ``|x|`` in plain text; to
    reStructuredText those are substitution references.  Escape every ``|``
    outside literals and roles, except in grid tables and line blocks (their
    rows and borders, and lines that start with ``| ``).  Inside a simple
    table, where a backslash would push the text out of its column, the bar
    becomes U+2223 (a vertical bar that is not markup)."""
    out = []
    in_table = False
    for i, line in enumerate(lines):
        t = line.strip()
        if re.fullmatch(r"=+(\s+=+)+", t):  # a simple table's border
            last = i + 1 == len(lines) or not lines[i + 1].strip()
            in_table = not (in_table and last)
            out.append(line)
            continue
        if "|" not in line or t.startswith("| ") or re.match(r"^\+[-=+]+\+$", t) or (
                t.startswith("|") and t.endswith("|") and " | " in t):
            out.append(line)
            continue
        bar = "\u2223" if in_table else "\\\\|"
        parts = _LITERAL.split(line)
        out.append("".join(p if i % 2 else re.sub(r"(?<!\\)\|", bar, p)
                           for i, p in enumerate(parts)))
    return out


def _process_docstring(app, what, name, obj, options, lines):
    lines[:] = escape_bars(lines)


def setup(app):
    """The Sphinx extension's entry point."""
    app.connect("builder-inited", _builder_inited)
    app.add_transform(RepositoryFileLinks)
    # before napoleon (priority 500) turns the sections into reStructuredText
    app.connect("autodoc-process-docstring", _process_docstring, priority=400)
    return {"version": "1", "parallel_read_safe": True}


if __name__ == "__main__":
    for p in write_pages(sys.argv[1] if len(sys.argv) > 1 else ROOT / "docs/api/_generated"):
        print(p)
