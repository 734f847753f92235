"""The table of wheel motors the co-design chooses from (``motors.yaml``).

Each motor has a torque constant ``K_t`` (N m/A), terminal resistance ``R``
(Ohm), stall torque (N m) and mass (kg).  The torque a wheel can use is
``min(stall_torque, K_t I_max)`` with ``I_max`` the motor controller's current
limit (the prototype's ESCON 50/5: 5 A, so 0.1845 N m for the prototype motor).
"""


import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from cmd_drake.errors import ParameterError

#: The table shipped with the package.
DEFAULT_TABLE = Path(__file__).with_name("motors.yaml")


@dataclass
class Motor:
    """One motor of the table."""

    name: str = ""
    K_t: float = 0.0369
    R: float = 0.608
    stall_torque: float = 1.46
    mass: float = 0.110
    source: str = ""

    def validate(self) -> None:
        """Every number finite and positive; raise `ParameterError` naming it."""
        for f in ("K_t", "R", "stall_torque", "mass"):
            value = getattr(self, f)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(f"motors.{self.name or '?'}.{f}: must be a positive "
                                     f"finite number, got {value!r}")

    def torque_limit(self, current_limit: float) -> float:
        """``min(stall_torque, K_t * current_limit)`` (N m)."""
        return min(self.stall_torque, self.K_t * current_limit)


@dataclass
class MotorTable:
    """The YAML file's schema: a list of motors."""

    motors: list[Motor] = field(default_factory=list)

    def validate(self) -> None:
        """At least one motor, distinct names."""
        if not self.motors:
            raise ParameterError("motors: the table is empty")
        names = [m.name for m in self.motors]
        if len(set(names)) != len(names):
            raise ParameterError("motors: names must be distinct")


#: The tables read: ``(path, mtime_ns, size)`` -> their motors.
_TABLES: dict = {}


def load_motors(filename=None) -> list[Motor]:
    """The motors of ``filename`` (default: the shipped table), as new objects.

    A file is parsed once while it is unchanged (same modification time and
    size): the design optimisation asks for the table at every cost evaluation."""
    from cmd_drake.params import load_typed
    try:
        st = Path(filename or DEFAULT_TABLE).stat()
        key = (str(Path(filename or DEFAULT_TABLE).resolve()), st.st_mtime_ns, st.st_size)
    except OSError:   # load_typed says what is wrong with it
        key = None
    motors = _TABLES.get(key)
    if motors is None:
        motors = load_typed(MotorTable, filename=filename or DEFAULT_TABLE).motors
        if key is not None:
            _TABLES[key] = motors
    return [replace(m) for m in motors]


def prototype_motor() -> Motor:
    """The prototype's motor (the table's first row, Table 4.1)."""
    return load_motors()[0]
