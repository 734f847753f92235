"""Physical parameters of a Collinear Mecanum Drive.

`CmdParameters` holds every constant the model needs, for any number of
wheels ``n_w >= 3``.  Its defaults are the thesis prototype, as listed in
Appendix B's ``substituteParameters`` (with ``h_cm = 0.07`` m, as in the
author's code; Section 4.4 measured 0.072 m, see `CmdParameters.prototype`).

Symbols follow the thesis:

===========  ==============================================================
``alpha``    roller angle of each wheel (rad), strictly inside (-pi/2, 0) or
             (0, pi/2) so that cot(alpha) exists and is non-zero (Remark 1)
``l``        position of each wheel centre along the body x axis (m)
``r_w``      wheel radius to the roller contact point (m)
``r_r``      roller radius (m)
``m_p``      pendulum (body) mass, without wheels (kg)
``m_w``      mass of one wheel (kg)
``h_p``      height of the pendulum CoM above the wheel axis (m)
``I_pb*``    pendulum inertias about its CoM (kg m^2), see the conventions' item 5
``I_wx``     wheel inertia about its rotation axis (kg m^2)
``I_wyz``    wheel inertia about a diameter (kg m^2)
``k_vw``     viscous friction body-to-wheel joint (N m s/rad)
``k_vr``     viscous friction wheel-to-roller joint (N m s/rad)
``k_rw``     rolling friction roller-to-ground, about the wheel axis (N m s/rad)
``g``        gravitational acceleration (m/s^2)
===========  ==============================================================

The motor data are those of Table 4.1 (Maxon 397172).
"""

import dataclasses
import math
import warnings
from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.errors import ParameterError
from cmd_drake.validation import check_number

_PROTOTYPE_TOTAL_MASS = 3.22  # kg, Appendix B
_PROTOTYPE_WHEEL_MASS = 0.145  # kg
_PROTOTYPE_H_CM = 0.07  # m, CoM height of the whole robot (author's code)


def _prototype_h_p(h_cm: float, n_w: int = 4) -> float:
    """Pendulum CoM height from the whole robot's CoM height (Appendix B).

    The wheels' CoM lies on the wheel axis, so
    ``h_p = n_w m_w h_cm / m_p + h_cm`` with ``m_p = m_total - n_w m_w``.
    """
    m_p = _PROTOTYPE_TOTAL_MASS - n_w * _PROTOTYPE_WHEEL_MASS
    return n_w * _PROTOTYPE_WHEEL_MASS * h_cm / m_p + h_cm


#: The range of the robot's dimensional parameters (SI units): every scalar and
#: every entry of ``l`` at most `MAX_MAGNITUDE` in size, every positive-only
#: one (radii, masses, inertias, ``g``, the motor data) at least `MIN_POSITIVE`,
#: so that the model's products and inverses (``m_p h_p^2``, ``1 / r_w``, the
#: inverse mass matrix, the linearisation) stay finite in double precision.
MAX_MAGNITUDE = 1e12
MIN_POSITIVE = 1e-12


def _check_range(name, value, positive) -> None:
    """`MAX_MAGNITUDE` / `MIN_POSITIVE` for one checked number (one line naming ``name``)."""
    if abs(value) > MAX_MAGNITUDE:
        raise ParameterError(f"{name}: must be at most {MAX_MAGNITUDE:g} in size (SI units; "
                             f"larger values overflow the model's products), got {value!r}")
    if positive and value < MIN_POSITIVE:
        raise ParameterError(f"{name}: must be at least {MIN_POSITIVE:g} (SI units; smaller "
                             f"values underflow the model's products), got {value!r}")


class TypedYaml:
    """YAML round trip of a validated dataclass (mixin).

    `to_yaml` is Drake's ``yaml_dump_typed``; `from_yaml` / `load` are
    `load_typed` (missing fields keep their defaults, then every nested
    dataclass's ``validate()``), raising ``_yaml_error`` (a class attribute,
    default `ParameterError`) with a one-line message; `save` writes the YAML
    atomically (`cmd_drake.fileio.write_atomically`).
    """

    _yaml_error = ParameterError

    def to_yaml(self) -> str:
        """The dataclass as a YAML document (exact round trip via `from_yaml`)."""
        from pydrake.common.yaml import yaml_dump_typed
        return yaml_dump_typed(self)

    def save(self, filename) -> None:
        """Write `to_yaml` to ``filename`` atomically."""
        from cmd_drake.fileio import write_atomically
        write_atomically(filename, self.to_yaml())

    @classmethod
    def from_yaml(cls, text: str = None, *, filename=None, child_name=None):
        """Load from YAML text or a file (optionally its ``child_name`` entry);
        missing fields keep their defaults.  Raises ``cls._yaml_error`` on a bad field."""
        return load_typed(cls, text=text, filename=filename, child_name=child_name,
                          error=cls._yaml_error)

    @classmethod
    def load(cls, filename):
        """`from_yaml` of a file."""
        return cls.from_yaml(filename=filename)


@dataclass
class MotorParameters:
    """Wheel motor data, Table 4.1 (Maxon 397172 external-rotor BLDC)."""

    torque_constant: float = 0.0369  # N m / A
    terminal_resistance: float = 0.608  # Ohm
    nominal_torque: float = 0.128  # N m
    stall_torque: float = 1.46  # N m
    nominal_current: float = 3.21  # A
    controller_current_limit: float = 5.0  # A, ESCON 50/5 rating
    encoder_lines: int = 2048  # lines per revolution
    encoder_counts_per_rev: int = 8192  # counts per revolution; quadrature: 4 per line

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ParameterError(f"motor.{f.name}: must be a finite number, got {value!r}")
            if value <= 0:
                raise ParameterError(f"motor.{f.name}: must be positive, got {value!r}")
            if isinstance(value, float):
                _check_range(f"motor.{f.name}", value, positive=True)

    @property
    def controller_torque_limit(self) -> float:
        """Torque the motor controllers' current rating allows (0.18 N m)."""
        return self.torque_constant * self.controller_current_limit


@dataclass
class CmdParameters(TypedYaml):
    """Parameters of a CMD robot with ``n_w`` collinear Mecanum wheels.

    Defaults are the thesis prototype (Appendix B).  Construction validates
    every field and raises `ParameterError` (a ValueError) naming the field
    and the reason; the dimensional ones lie within `MAX_MAGNITUDE` and
    (positive-only ones) `MIN_POSITIVE`, SI units.  ``h_p == 0`` is allowed but warns: the linearisation is
    then only rank 7 controllable (Section 3.2.2).

    Modelling options (where the thesis text and the author's code differ;
    the defaults follow the code, see docs/api/guide/conventions.md):

    ``roller_self_friction``
        False (code, Appendix A.3): the roller's own viscous term
        ``-k_vr dOmega_i`` is left out of the projected friction.  True:
        the term of Section 3.2 is included (F[0,0] -6.49 -> -33.2 N s/m).
    ``pendulum_inertia``
        ``"com"`` (code, Appendix A.3): ``I_pb*`` are inertias about the
        pendulum CoM, so ``M[3,3] = I_pbx + m_p h_p^2``.  ``"text"``: the
        text's parallel-axis move of ``I_p`` to the wheel axis *and* the
        CoM's kinetic energy, i.e. ``m_p h_p^2`` counted twice.

    YAML (`TypedYaml`): `to_yaml`, `save`, `from_yaml`, `load`; fields missing
    from a file keep the prototype's values.
    """

    alpha: List[float] = field(
        default_factory=lambda: [math.pi / 4, -math.pi / 4, math.pi / 4, -math.pi / 4])
    l: List[float] = field(default_factory=lambda: [-0.105, -0.063, 0.063, 0.105])
    r_w: float = 0.0595 / 2
    r_r: float = 0.0055
    m_p: float = _PROTOTYPE_TOTAL_MASS - 4 * _PROTOTYPE_WHEEL_MASS
    m_w: float = _PROTOTYPE_WHEEL_MASS
    h_p: float = _prototype_h_p(_PROTOTYPE_H_CM)
    I_pbx: float = 0.0315
    I_pby: float = 0.0534
    I_pbz: float = 0.0271
    I_wx: float = 5.12e-5
    I_wyz: float = 0.00011
    k_vw: float = 2.33e-5
    k_vr: float = 1.01e-4
    k_rw: float = 1.97e-4
    g: float = 9.81
    motor: MotorParameters = field(default_factory=MotorParameters)
    roller_self_friction: bool = False
    pendulum_inertia: str = "com"

    def __post_init__(self):
        self.validate()

    # ------------------------------------------------------------------
    @property
    def n_w(self) -> int:
        """Number of wheels (the length of ``alpha`` and ``l``)."""
        return len(self.alpha)

    @classmethod
    def prototype(cls, h_cm: float = _PROTOTYPE_H_CM, **overrides) -> "CmdParameters":
        """The thesis prototype (Appendix B ``substituteParameters``).

        Parameters
        ----------
        h_cm : float
            CoM height of the whole robot.  0.07 m as in the author's code
            (the default); Section 4.4 measured 0.072 m.
        **overrides
            Any other field, e.g. ``h_p=0.0``.
        """
        kwargs = dict(h_p=_prototype_h_p(h_cm))
        kwargs.update(overrides)
        return cls(**kwargs)

    # ------------------------------------------------------------------
    def validate(self) -> None:
        """Check every field; raise `ParameterError` naming the first bad one."""
        for name in ("alpha", "l"):
            seq = getattr(self, name)
            try:
                arr = np.asarray(seq, dtype=float)
            except (TypeError, ValueError):
                raise ParameterError(f"{name}: must be a list of numbers, got {seq!r}") from None
            if arr.ndim != 1:
                raise ParameterError(f"{name}: must be a flat list of numbers, got {seq!r}")
            if not np.all(np.isfinite(arr)):
                raise ParameterError(f"{name}: every entry must be finite, got {list(arr)}")
            setattr(self, name, [float(x) for x in arr])
        n_w = len(self.alpha)
        if n_w < 3:
            raise ParameterError(
                f"alpha: a CMD needs n_w >= 3 wheels (Remark 1), got {n_w}")
        if len(self.l) != n_w:
            raise ParameterError(
                f"l: has {len(self.l)} entries but alpha has {n_w}; the lengths must agree")
        for i, a in enumerate(self.alpha):
            if not (0.0 < abs(a) < math.pi / 2):
                raise ParameterError(
                    f"alpha[{i}]: must lie strictly inside (-pi/2, 0) or (0, pi/2) so that "
                    f"cot(alpha) exists and is non-zero, got {a!r}")
        for i, x in enumerate(self.l):
            _check_range(f"l[{i}]", x, positive=False)
        l_sorted = sorted(self.l)
        for a, b in zip(l_sorted, l_sorted[1:]):
            if b - a < 1e-9:
                raise ParameterError(f"l: wheel positions must be distinct, {a!r} appears twice")
        cot = 1.0 / np.tan(np.asarray(self.alpha))
        if np.linalg.matrix_rank(np.vstack([cot, np.ones(n_w), self.l])) < 3:
            raise ParameterError(
                "alpha: with these l, cot(alpha_i) is an affine function of l_i, so the wheels "
                "cannot produce independent x force, y force and yaw torque (Lambda of 3.2.28 "
                "has rank < 3); mix roller handedness, e.g. alternate the signs of alpha")
        scalars = ("r_w", "r_r", "m_p", "m_w", "h_p", "I_pbx", "I_pby", "I_pbz", "I_wx",
                   "I_wyz", "k_vw", "k_vr", "k_rw", "g")
        for name in scalars:
            setattr(self, name, check_number(name, getattr(self, name)))
        for name in ("r_w", "r_r", "m_p", "m_w", "I_pbx", "I_pby", "I_pbz", "I_wx", "I_wyz", "g"):
            if getattr(self, name) <= 0:
                raise ParameterError(f"{name}: must be positive, got {getattr(self, name)!r}")
        for name in scalars:
            _check_range(name, getattr(self, name),
                         positive=name not in ("h_p", "k_vw", "k_vr", "k_rw"))
        if not self.r_r < self.r_w:
            raise ParameterError(
                f"r_r: the roller radius must be smaller than the wheel radius r_w = {self.r_w!r}, "
                f"got {self.r_r!r}")
        for name in ("k_vw", "k_vr", "k_rw"):
            if getattr(self, name) < 0:
                raise ParameterError(f"{name}: friction coefficients must be >= 0, got "
                                     f"{getattr(self, name)!r}")
        if self.h_p < 0:
            raise ParameterError(f"h_p: the CoM height must be >= 0, got {self.h_p!r}")
        if self.pendulum_inertia not in ("com", "text"):
            raise ParameterError(
                f"pendulum_inertia: must be 'com' or 'text', got {self.pendulum_inertia!r}")
        if not isinstance(self.roller_self_friction, bool):
            raise ParameterError(
                f"roller_self_friction: must be true or false, got {self.roller_self_friction!r}")
        if not isinstance(self.motor, MotorParameters):
            raise ParameterError(f"motor: must be a motor parameter mapping, got {self.motor!r}")
        self.motor.validate()
        if self.h_p == 0:
            # One fixed warning location, so Python's default filter shows it
            # once per process however many copies are validated.
            warnings.warn(
                "h_p = 0: the pendulum CoM lies on the wheel axis and the upright "
                "linearisation loses controllability (rank 7 of 8, thesis 3.2.2)",
                stacklevel=1)

    # ------------------------------------------------------------------
    def replace(self, **changes) -> "CmdParameters":
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def load_typed(schema, *, text=None, filename=None, child_name=None, error=ParameterError):
    """`yaml_load_typed` with one-line errors, then each dataclass's validate().

    A file is read with `cmd_drake.fileio.read_text` (missing, binary or not
    UTF-8: one line naming it); keys the schema does not know are named with
    the fields it does (`unknown_fields`), like the scenario loader does;
    every other error of Drake's loader names the (dotted) field it rejected.
    """
    from pydrake.common.yaml import yaml_load_typed
    if filename is not None:
        from cmd_drake.fileio import read_text
        text = read_text(filename, "YAML file", "YAML", error)
    prefix = f"{filename}: " if filename is not None else ""
    data = _safe_yaml(text, child_name, prefix, error)
    unknown = unknown_fields(schema, data)
    if unknown is not None:
        where, names, known = unknown
        raise error(f"{prefix}{', '.join(where + n for n in names)}: unknown "
                    f"field{'s' if len(names) > 1 else ''} (known: {', '.join(known)})")
    try:
        obj = yaml_load_typed(schema=schema, data=text, child_name=child_name)
    except Exception as e:  # yaml and type errors from Drake's loader
        where = _first_bad_key(schema, data, "") if data is not None else None
        msg = " ".join(str(e).split())
        prefix = ": ".join(str(x) for x in (filename, where) if x) or "yaml"
        raise error(f"{prefix}: {msg}") from None
    _validate_tree(obj)
    return obj


def _safe_yaml(text, child_name, prefix, error):
    """The YAML document (its ``child_name`` entry, None if it has none);
    ``error`` ``<prefix>not valid YAML (...)`` if it does not parse."""
    import yaml
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise error(f"{prefix}not valid YAML ({' '.join(str(e).split())})") from None
    if child_name is not None:
        return data.get(child_name) if isinstance(data, dict) else None
    return data


def unknown_fields(schema, data, prefix: str = ""):
    """The first mapping in ``data`` (parsed YAML) with keys the dataclass
    ``schema`` does not know, as ``(where, unknown keys, known fields)``
    (``where`` the dotted path of that mapping with a trailing dot, ``""`` at
    the top), or None.  Nested dataclasses and lists of them are walked."""
    import typing
    if not dataclasses.is_dataclass(schema) or not isinstance(data, dict):
        return None
    fields = {f.name: f for f in dataclasses.fields(schema)}
    unknown = [str(k) for k in data if k not in fields]
    if unknown:
        return prefix, unknown, list(fields)
    try:
        hints = typing.get_type_hints(schema)
    except Exception:
        return None
    for key, value in data.items():
        kind = hints.get(key)
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        if typing.get_origin(kind) is typing.Union and len(args) == 1:   # Optional[X]
            kind = args[0]
        if dataclasses.is_dataclass(kind):
            found = unknown_fields(kind, value, f"{prefix}{key}.")
        elif typing.get_origin(kind) is list and typing.get_args(kind) \
                and dataclasses.is_dataclass(typing.get_args(kind)[0]) and isinstance(value, list):
            item = typing.get_args(kind)[0]
            found = next((f for i, v in enumerate(value)
                          if (f := unknown_fields(item, v, f"{prefix}{key}[{i}]."))), None)
        else:
            found = None
        if found is not None:
            return found
    return None


def _first_bad_key(schema, data, prefix):
    from pydrake.common.yaml import yaml_dump, yaml_load_typed
    if not isinstance(data, dict) or not dataclasses.is_dataclass(schema):
        return None
    types = {f.name: f.type for f in dataclasses.fields(schema)}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if key not in types:
            return name
        try:
            yaml_load_typed(schema=schema, data=yaml_dump({key: value}))
        except Exception:
            sub = types[key]
            deeper = _first_bad_key(sub, value, name + ".") if dataclasses.is_dataclass(sub) else None
            return deeper or name
    return None


def _validate_tree(obj):
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            _validate_tree(getattr(obj, f.name))
        if hasattr(obj, "validate"):
            obj.validate()
    elif isinstance(obj, list):
        for item in obj:
            _validate_tree(item)
