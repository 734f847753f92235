"""Checks of scenario values: one-line `ScenarioError` messages naming the field.

Shared by the scenario loader and the controller and reference configs it
registers (`cmd_drake.scenario`, `cmd_drake.systems.*`).
"""

import math

from cmd_drake.errors import ScenarioError


def finite_number(where, value, positive=False, nonnegative=False):
    """Raise unless ``value`` is a finite real number (not a bool), optionally
    ``> 0`` (``positive``) or ``>= 0`` (``nonnegative``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise ScenarioError(f"{where}: must be positive, got {value!r}")
    if nonnegative and not value >= 0:
        raise ScenarioError(f"{where}: must be >= 0, got {value!r}")


def finite_vector(where, value, n):
    """Raise unless ``value`` holds exactly ``n`` finite numbers."""
    if len(value) != n:
        raise ScenarioError(f"{where}: needs {n} numbers, got {len(value)}")
    for i, v in enumerate(value):
        finite_number(f"{where}[{i}]", v)


def real_number(where, value, positive=False):
    """Raise unless ``value`` is a real number that is not NaN (infinity is
    allowed: e.g. an unlimited torque), optionally ``> 0``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ScenarioError(f"{where}: must be a number, got {value!r}")
    if positive and not value > 0:
        raise ScenarioError(f"{where}: must be positive, got {value!r}")


# ----------------------------------------------------------------------------
# Checks of robot, controller and planner arguments (`ParameterError` by default)
# ----------------------------------------------------------------------------
def check_number(where, value, *, positive=False, nonnegative=False, allow_inf=False,
                 error=None) -> float:
    """``float(value)`` if ``value`` is a real number (not a bool; numpy
    scalars count) that is finite (or infinite, with ``allow_inf``: e.g. an
    unlimited torque), optionally ``> 0`` (``positive``) or ``>= 0``
    (``nonnegative``).  Otherwise a one-line ``error`` (an exception class,
    default `ParameterError`) naming ``where``: ``must be a number``, ``must be finite``, ``must be positive`` or
    ``must be non-negative``.

    `finite_number` and `real_number` are the scenario loader's checks
    (`ScenarioError`, one message for "not a finite number").
    """
    import numbers

    from cmd_drake.errors import ParameterError
    error = ParameterError if error is None else error
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise error(f"{where}: must be a number, got {value!r}")
    value = float(value)
    if math.isnan(value) and allow_inf:
        raise error(f"{where}: must be a number, got {value!r}")
    if not allow_inf and not math.isfinite(value):
        raise error(f"{where}: must be finite, got {value!r}")
    if positive and value <= 0:
        raise error(f"{where}: must be positive, got {value!r}")
    if nonnegative and value < 0:
        raise error(f"{where}: must be non-negative, got {value!r}")
    return value
