"""Command-line overrides of a scenario's YAML fields: ``--set KEY=VALUE`` (a
dotted key into nested mappings, the value YAML) and ``--scenario-text YAML``
(merged field by field over the file, as Drake's hardware_sim does it).  They
edit the raw mapping before it is loaded, so an override is typed and checked
exactly like the file (`cmd_drake.scenario.load_scenario`); `override_scenario`
loads them over a scenario built in code (e.g. `cmd-drake track`'s)."""

import copy
import dataclasses
from typing import Sequence

from cmd_drake.errors import ScenarioError


def _yaml(text):
    from cmd_drake.scenario import _yaml as load
    return load(text)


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
        parsed = _yaml(value) if value.strip() else None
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
            over = _yaml(scenario_text)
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


def override_scenario(scenario, overrides: Sequence[str] = (),
                      scenario_text: str = None, source: str = "scenario"):
    """``scenario`` with ``KEY=VALUE`` overrides and ``scenario_text`` (YAML)
    loaded over its current values, typed and checked as in a file (a section
    without a ``type`` is loaded over the scenario's own section)."""
    from cmd_drake.config.ekf import EkfEstimatorConfig
    from cmd_drake.scenario import (
        _RENAMED,
        _SCALAR_NAMES,
        CONTROLLERS,
        REFERENCES,
        ActuatorsConfig,
        CmdParameters,
        Scenario,
        _check_types,
        _load_section,
        _load_variant,
        _ScalarFields,
        _simulator_schema,
    )
    raw = apply_overrides({}, overrides, scenario_text, source)
    if not raw:
        return scenario
    known = [f.name for f in dataclasses.fields(Scenario)]
    changes = {}
    for key, value in raw.items():
        if key in _RENAMED:
            raise ScenarioError(f"{source}: {key}: renamed: {_RENAMED[key]}")
        if key not in known:
            raise ScenarioError(f"{source}: {key}: unknown field (known: {', '.join(known)})")
        current = getattr(scenario, key)
        registry = {"controller": CONTROLLERS, "reference": REFERENCES}.get(key)
        if registry is not None:
            if isinstance(value, dict) and "type" not in value and current is not None:
                changes[key] = _load_section(type(current), value, key, source, defaults=current)
            else:
                changes[key] = _load_variant(registry, value, key, source, key)
        elif key == "estimator":
            if isinstance(value, dict):
                kind = value.get("type", scenario.estimator if scenario.estimator != "none"
                                 else "ekf")
                body = {k: v for k, v in value.items() if k != "type"}
                changes["ekf"] = _load_section(EkfEstimatorConfig, body, key, source,
                                               defaults=scenario.ekf)
                value = kind
            changes["estimator"] = value
        elif key == "simulator":
            changes[key] = _load_section(_simulator_schema(), value, key, source,
                                         defaults=scenario.simulator_config())
        elif key == "model":
            changes[key] = None if value is None else _load_section(
                CmdParameters, value, key, source,
                defaults=current if current is not None else scenario.plant)
        elif key in ("plant", "actuators", "ekf"):
            schema = {"plant": CmdParameters, "actuators": ActuatorsConfig,
                      "ekf": EkfEstimatorConfig}[key]
            changes[key] = None if value is None and key == "actuators" else _load_section(
                schema, value, key, source, defaults=current if current is not None else schema())
        else:
            scalars = _ScalarFields(**{n: getattr(scenario, n) for n in _SCALAR_NAMES})
            try:
                _check_types(_ScalarFields, key, value, key)
            except ScenarioError as e:
                raise ScenarioError(f"{source}: {e}") from None
            changes[key] = getattr(_load_section(_ScalarFields, {key: value}, "", source,
                                                 defaults=scalars), key)
    try:
        return scenario.replace(**changes)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}") from None
