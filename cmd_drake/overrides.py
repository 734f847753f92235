"""Command-line overrides of a scenario's YAML fields: ``--set KEY=VALUE`` (a
dotted key into nested mappings, the value YAML) and ``--scenario-text YAML``
(merged field by field over the file, as Drake's hardware_sim does it).  They
edit the raw mapping before it is loaded, so an override is typed and checked
exactly like the file (`cmd_drake.scenario.load_scenario`);
`cmd_drake.scenario.override_scenario` loads them over a scenario built in
code (e.g. `cmd-drake track`'s)."""

import copy
from typing import Sequence

from cmd_drake.errors import ScenarioError
from cmd_drake.fileio import load_yaml


def _one_line(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _parse_override(text: str, source: str):
    """``"a.b.c=VALUE"`` -> (["a", "b", "c"], value parsed as YAML)."""
    import yaml
    if "=" not in text:
        raise ScenarioError(f"{source}: --set {text!r}: expected KEY=VALUE "
                            f"(e.g. controller.R=10)")
    key, value = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(p.strip() for p in parts):
        raise ScenarioError(f"{source}: --set {text!r}: empty field name in {key!r}")
    try:
        parsed = load_yaml(value) if value.strip() else None
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: --set {key}: not valid YAML ({_one_line(e)})") from None
    return [p.strip() for p in parts], parsed


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def apply_overrides(raw: dict, overrides: Sequence[str] = (), scenario_text: str = None,
                    source: str = "scenario") -> dict:
    """The raw scenario mapping with ``scenario_text`` (YAML, merged field by
    field, as hardware_sim's ``--scenario_text``) and then each ``KEY=VALUE``
    of ``overrides`` applied (a dotted key into nested mappings)."""
    import yaml
    raw = copy.deepcopy(raw)
    if scenario_text:
        try:
            over = load_yaml(scenario_text)
        except yaml.YAMLError as e:
            raise ScenarioError(f"--scenario-text: not valid YAML ({_one_line(e)})") from None
        if over is not None and not isinstance(over, dict):
            raise ScenarioError("--scenario-text: must be a mapping of scenario fields")
        raw = _merge(raw, over or {})
    for text in overrides:
        parts, value = _parse_override(text, source)
        node = raw
        for i, p in enumerate(parts[:-1]):
            child = node.get(p)
            if child is None or isinstance(child, str):
                # e.g. estimator: ekf -> a mapping with its type kept
                child = {} if child is None else {"type": child}
                node[p] = child
            if not isinstance(child, dict):
                raise ScenarioError(f"--set {'.'.join(parts)}: {'.'.join(parts[:i + 1])} "
                                    f"is not a mapping")
            node = child
        node[parts[-1]] = value
    return raw
