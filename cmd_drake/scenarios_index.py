"""The bundled scenarios: where they are, their names and one line about each.

The scenario files live in the repository's top-level ``diagrams/`` folder
and ship inside the package as ``cmd_drake/diagrams`` (``setup.py`` maps the
folder into the wheel).  `diagrams_dir` finds them in either place: inside
the installed package (a wheel), or next to the package in a source checkout
(an editable install or ``PYTHONPATH``).

A scenario is named by its file stem (``gap_navigation`` for
``diagrams/gap_navigation.yaml``), or, in a subfolder of run scenarios
(`RUN_FOLDERS`), by its path below ``diagrams/`` without the suffix
(``navigation/corridor_door``); campaigns by their stem in
``diagrams/campaigns/``.  `resolve_scenario` turns what the user typed on
the command line into a path: an existing file is taken as it is, anything
else is looked up by name.
"""

from pathlib import Path
from typing import Dict, List, Optional

import yaml

from cmd_drake.errors import ScenarioError

__all__ = ["diagrams_dir", "scenario_files", "scenario_description", "resolve_scenario",
           "format_scenarios", "resolve_relative_paths", "PATH_FIELDS"]

#: The subfolders of ``diagrams/`` that hold other kinds of YAML than run
#: scenarios (campaign specs and the like); `scenario_files` lists them apart.
KIND_FOLDERS = ("campaigns", "maps", "design")

#: The subfolders of ``diagrams/`` that hold run scenarios too (listed and run
#: by name as ``<folder>/<stem>``).
RUN_FOLDERS = ("navigation",)


#: The scenario fields that name files (section, key): a relative path written in
#: a scenario file is relative to that file's folder.
PATH_FIELDS = (("reference", "file"), ("reference", "map"), ("reference", "regions_dir"),
               ("estimator", "accelerometer_calibration"),
               ("estimator", "pendulum_calibration"))


def resolve_relative_paths(raw: dict, folder: Path) -> dict:
    """A scenario file's fields with its relative paths made absolute.

    Parameters
    ----------
    raw : dict
        The file's YAML mapping (before overrides).
    folder : pathlib.Path
        The scenario file's folder.

    Returns
    -------
    dict
        ``raw`` with each relative `PATH_FIELDS` string joined to ``folder``;
        anything else (absolute, ``~``, not a string) is left for validation.
    """
    raw = dict(raw)
    for section, key in PATH_FIELDS:
        sub = raw.get(section)
        value = sub.get(key) if isinstance(sub, dict) else None
        if isinstance(value, str) and value.strip() and not value.startswith("~") \
                and not Path(value).is_absolute():
            raw[section] = dict(sub, **{key: str((folder / value).resolve())})
    return raw


def diagrams_dir() -> Path:
    """The folder of the bundled scenario files.

    Returns
    -------
    pathlib.Path
        ``cmd_drake/diagrams`` inside an installed wheel, otherwise the
        checkout's ``diagrams/`` next to the ``cmd_drake`` package.
    """
    package = Path(__file__).resolve().parent
    inside = package / "diagrams"
    if inside.is_dir():
        return inside
    return package.parent / "diagrams"


def scenario_files(kind: Optional[str] = None) -> Dict[str, Path]:
    """The bundled YAML files by name, sorted.

    Parameters
    ----------
    kind : str, optional
        None: the run scenarios (``diagrams/*.yaml``, then those of each
        `RUN_FOLDERS` subfolder); one of `KIND_FOLDERS` (e.g.
        ``"campaigns"``): the files of that subfolder.

    Returns
    -------
    dict of str to pathlib.Path
        Name -> path: the file stem, ``<folder>/<stem>`` in a `RUN_FOLDERS`
        subfolder.
    """
    folder = diagrams_dir() if kind is None else diagrams_dir() / kind
    if not folder.is_dir():
        return {}
    files = {p.stem: p for p in sorted(folder.glob("*.yaml"))}
    if kind is None:
        for sub in RUN_FOLDERS:
            files.update({f"{sub}/{p.stem}": p for p in sorted((folder / sub).glob("*.yaml"))})
    return files


def scenario_description(path) -> str:
    """The ``description:`` of a scenario file as one line ("" if it has none or
    cannot be read)."""
    try:
        raw = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return ""
    text = raw.get("description") if isinstance(raw, dict) else None
    return " ".join(str(text).split()) if text else ""


def resolve_scenario(text, kind: Optional[str] = None) -> Path:
    """The scenario file that ``text`` (a path or a bundled name) names.

    Parameters
    ----------
    text : str or path
        An existing file, or the name of a bundled scenario (as
        `scenario_files` names it, with or without ``.yaml``; the bare stem
        of a scenario in a `RUN_FOLDERS` subfolder too, when no other
        bundled scenario has it).
    kind : str, optional
        As for `scenario_files` (``"campaigns"`` for campaign specs).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ScenarioError
        One line naming ``text`` and the bundled names when it is neither a
        file nor a bundled name.
    """
    path = Path(text)
    if path.exists():
        return path
    files = scenario_files(kind)
    name = (path.with_suffix("") if path.suffix in (".yaml", ".yml") else path).as_posix()
    if name in files:
        return files[name]
    if len(path.parts) != 1:
        return path  # a path: the loader reports what is wrong with it
    stems = [p for n, p in files.items() if n.rsplit("/", 1)[-1] == name]
    if len(stems) == 1:
        return stems[0]
    names = ", ".join(files) or "none found"
    raise ScenarioError(f"{text}: no such file or bundled "
                        f"{'scenario' if kind is None else kind[:-1]} (bundled: {names}; "
                        f"'cmd-drake scenarios' lists them)")


def format_scenarios() -> str:
    """The ``cmd-drake scenarios`` listing: one line per bundled file (name and
    description), the run scenarios first, then each kind folder's."""
    lines: List[str] = []
    groups = [(None, "scenarios (cmd-drake run NAME)")]
    groups += [(k, "campaigns (cmd-drake campaign FILE)" if k == "campaigns" else k)
               for k in KIND_FOLDERS]
    for kind, title in groups:
        files = scenario_files(kind)
        if not files:
            continue
        if lines:
            lines.append("")
        lines.append(f"{title}, in {diagrams_dir() if kind is None else diagrams_dir() / kind}:")
        width = max(len(n) for n in files)
        for name, path in files.items():
            lines.append(f"  {name:<{width}}  {scenario_description(path)}".rstrip())
    return "\n".join(lines)


def add_parser(subparsers):
    """Register ``cmd-drake scenarios`` (list the bundled scenario files)."""
    subparsers.add_parser(
        "scenarios", help="list the bundled scenarios, one line each",
        description="List the scenario files that ship with cmd_drake (run one by name: "
                    "'cmd-drake run gap_navigation', 'cmd-drake run navigation/corridor_door') "
                    "and the bundled campaign specs, each with its description.")


def run(args) -> int:
    """``cmd-drake scenarios``: print `format_scenarios`."""
    print(format_scenarios())
    return 0
