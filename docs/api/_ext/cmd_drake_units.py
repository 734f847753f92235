"""The unit column of the scenario reference (used by ``cmd_drake_docs``).

Every field gets a unit cell, never a blank one (``tests/test_docstrings.py``
fails on a blank).  `field_unit` takes, in this order:

1. ``metadata["unit"]`` of the dataclass field, i.e.
   ``field(default=..., metadata={"unit": "1/(N m)^2"})``: how the config code
   states a unit its description does not;
2. `EXTERNAL_UNITS`, for classes whose field declarations are not edited for
   the documentation: Drake's own ``SimulatorConfig``, and the parameter
   classes declared beside their LeafSystems in ``cmd_drake/systems/``;
3. `NO_UNIT` (``—``) when the type holds no number: a string, a switch, a
   choice, a file, a section (a mapping of its own) or a list of those;
4. the description: a comment that starts with the unit (``# N m / A``) or
   one in parentheses (``Std of the drawn bias (m/s^2)``);
5. the name, by the package's conventions (SI, radians): `NAME_UNITS`, then
   the suffixes of `SUFFIX_UNITS` (``rate_hz``, ``time_s``, ``height_m``).

A number with none of these has an empty unit: the test names it.  The
conventions of the cells (the page's introduction says them too): ``1`` is a
pure number (a count, a probability, a factor); a weight of a quadratic cost
is per (unit of what it weighs)^2, so the cost is a pure number; a list gives
one unit per entry, in the entries' order.
"""

import dataclasses
import enum
import re
import typing
from pathlib import PurePath

#: The unit cell of a field that holds no number.
NO_UNIT = "\u2014"

#: Units of fields whose classes' declarations are not edited for the docs,
#: by ``module.Class`` and field name.  Each entry must name a field of the
#: scenario reference (the test checks it).
EXTERNAL_UNITS = {
    "pydrake.systems.analysis.SimulatorConfig": {
        "accuracy": "1 (relative)",                 # the integrator's target accuracy
        "target_realtime_rate": "1 (ratio to real time)",
    },
    "cmd_drake.systems.push.Push": {
        "force_n": "N",                             # [f_x, f_y] (N), its validate()
        "torque_nm": "N m",
    },
    "cmd_drake.systems.sensors.EncoderParameters": {
        "counts_per_rev": "counts per revolution",
    },
    "cmd_drake.systems.sensors.GyroscopeParameters": {
        "bias_random_walk": "rad/s/sqrt(s)",        # b+ = b + bias_random_walk sqrt(dt) w
        "scale": "1", "misalignment": "1",          # S and M of (4.5.2): factors
        "scale_error_max": "1 (fraction)", "cross_axis_max": "1 (fraction)",
    },
    "cmd_drake.systems.sensors.AccelerometerParameters": {
        "scale": "1", "misalignment": "1",          # S and M of (4.5.3)
        "scale_error_max": "1 (fraction)", "cross_axis_max": "1 (fraction)",
    },
    "cmd_drake.systems.faults.SensorFault": {
        "channels": "\u2014 (indices)", "axis": "\u2014 (index)",
        "magnitude": "rad/s (gyro_bias_step), m/s^2 (accelerometer_vibration)",
    },
}

#: Units of fields whose name says it by the package's conventions (SI, radians),
#: used only when neither the field's metadata nor its description gives one.
NAME_UNITS = {
    "duration": "s", "torque_limit": "N m", "initial_state": "m, m, rad, rad, m/s, m/s, "
    "rad/s, rad/s", "target": "m, m, rad", "g": "m/s^2", "t": "s", "x": "m", "y": "m",
    "phi": "rad", "center": "m", "size": "m", "height": "m", "max_step_size": "s",
    "start_time": "s",
}
SUFFIX_UNITS = (("_hz", "Hz"), ("_rad_s", "rad/s"), ("_mps", "m/s"), ("_m_s", "m/s"),
                ("_Nm", "N m"), ("_rad", "rad"), ("_s", "s"), ("_m", "m"), ("_deg", "deg"))
_UNIT_WORDS = {"m", "mm", "rad", "s", "ms", "Hz", "N", "kg", "A", "Ohm", "V", "W", "g", "deg",
               "sqrt(s)", "sqrt(Hz)", "counts", "lines", "per", "rev", "revolution"}


def holds_number(tp) -> bool:
    """Whether a field of type ``tp`` holds a number (and so needs a unit).

    No: ``str``, ``bool``, ``None``, a path, an enum, a section (a dataclass
    or a Drake config) and the top level's YAML forms (given as text), and
    unions and lists of only those.  Anything else, including a type not
    recognised, counts as a number: it must be given a unit explicitly.
    """
    if isinstance(tp, str) or tp in (str, bool, type(None)):
        return False
    if isinstance(tp, type):
        return not (dataclasses.is_dataclass(tp) or hasattr(tp, "__fields__")
                    or issubclass(tp, (enum.Enum, PurePath)))
    args = typing.get_args(tp)
    if typing.get_origin(tp) is typing.Literal:
        return any(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args)
    return any(holds_number(a) for a in args) if args else True


def field_unit(cls, name: str, tp, doc: str, metadata) -> tuple:
    """``(unit, source)`` of field ``name`` of ``cls``; ``source`` is one of
    ``metadata``, ``external``, ``type``, ``doc``, ``name`` (module docstring),
    or ``""`` with an empty unit when nothing gives one."""
    if metadata and metadata.get("unit"):
        return str(metadata["unit"]), "metadata"
    external = EXTERNAL_UNITS.get(f"{cls.__module__}.{cls.__qualname__}", {})
    if name in external:
        return external[name], "external"
    if not holds_number(tp):
        return NO_UNIT, "type"
    unit = _doc_unit(doc)
    if unit:
        return unit, "doc"
    unit = _name_unit(name)
    return (unit, "name") if unit else ("", "")


def _is_unit(text: str) -> bool:
    words = re.split(r"[ /*^()\-0-9.]+", text.strip())
    words = [w for w in words if w]
    return bool(words) and all(w in _UNIT_WORDS for w in words) and len(text) < 24


def _top_parentheses(text: str):
    """The contents of the outermost parentheses of ``text``."""
    depth, start = 0, 0
    for i, c in enumerate(text):
        if c == "(":
            if depth == 0:
                start = i + 1
            depth += 1
        elif c == ")" and depth:
            depth -= 1
            if depth == 0:
                yield text[start:i].strip()


def _without_value(text: str) -> str:
    """``0.1 N m`` -> ``N m``: a default written before its unit is no unit."""
    return re.sub(r"^[-+]?\d[\d.eE+-]*\s+(?=\S)", "", text)


def _doc_unit(doc: str) -> str:
    head = re.split(r"[,;]", doc, maxsplit=1)[0].strip()
    if head and _is_unit(head):  # an inline comment that starts with the unit
        return head
    for inner in _top_parentheses(doc):
        first = _without_value(re.split(r"[,;]", inner)[0].strip())
        if "(" not in inner and _is_unit(first):
            return first
        if _is_unit(inner):
            return _without_value(inner)
    return ""


def _name_unit(name: str) -> str:
    if name in NAME_UNITS:
        return NAME_UNITS[name]
    for suffix, unit in SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return ""
