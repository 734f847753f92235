"""Checks of configuration values: one-line messages ``<field>: <reason>``.

Shared by the scenario loader, the controller and reference configs it
registers (`cmd_drake.scenario`, `cmd_drake.systems.*`, `cmd_drake.config.*`)
and the sensor, fault and filter parameters.  Each check raises ``error``
(default `ScenarioError`; the parameter dataclasses pass `ParameterError`)
and returns the checked value as a float or array.
"""

import math

import numpy as np

from cmd_drake.errors import ScenarioError

_REAL = (int, float, np.integer, np.floating)


def _number(where, value, positive, nonnegative, allow_inf, error) -> float:
    """The one number check behind `finite_number`, `real_number` and
    `check_number`: ``float(value)`` unless it is not a real number (a bool is
    not; numpy scalars are), NaN, infinite (unless ``allow_inf``), ``<= 0``
    with ``positive`` or ``< 0`` with ``nonnegative``."""
    if isinstance(value, bool) or not isinstance(value, _REAL):
        raise error(f"{where}: must be a number, got {value!r}")
    if math.isnan(value) or (not allow_inf and not math.isfinite(value)):
        raise error(f"{where}: must be a finite number, got {value!r}" if not allow_inf
                    else f"{where}: must be a number, got {value!r}")
    if positive and not value > 0:
        raise error(f"{where}: must be positive, got {value!r}")
    if nonnegative and not value >= 0:
        raise error(f"{where}: must be >= 0, got {value!r}")
    return float(value)


def finite_number(where, value, positive=False, nonnegative=False, *,
                  error=ScenarioError) -> float:
    """``float(value)`` unless it is not a finite real number (a bool is
    not), optionally ``> 0`` (``positive``) or ``>= 0`` (``nonnegative``)."""
    return _number(where, value, positive, nonnegative, False, error)


#: The fastest any part of a run may update or sample (Hz; a period of 1 us):
#: `check_rate`'s bound on every rate of a scenario (controller, estimator,
#: sensors, references, logs) and the shortest ``simulator.max_step_size``.
MAX_RATE_HZ = 1e6
#: The most updates a run may take: its ``duration`` times its fastest rate
#: (the controller, the estimator, the logs, the integrator's ``1 /
#: max_step_size``) is at most this (`cmd_drake.scenario.Scenario` checks it;
#: e.g. at most 1e6 s at 1 kHz).  More would run for days.
MAX_UPDATES = 1e9


def check_rate(where, value, *, error=ScenarioError) -> float:
    """``float(value)`` for a rate in Hz: a finite number ``> 0`` and at most
    `MAX_RATE_HZ` (a faster update is beyond any run's step budget, and
    ``1 / value`` is the period the run steps at); otherwise a one-line
    ``error`` naming ``where``."""
    value = _number(where, value, True, False, False, error)
    if value > MAX_RATE_HZ:
        raise error(f"{where}: must be at most {MAX_RATE_HZ:g} Hz (a period of at least "
                    f"{1.0 / MAX_RATE_HZ:g} s), got {value!r}")
    return value


def finite_vector(where, value, n, *, error=ScenarioError) -> list:
    """The ``n`` numbers of ``value`` as floats, unless it holds another count
    or one is not finite (named ``where[i]``)."""
    if len(value) != n:
        raise error(f"{where}: needs {n} numbers, got {len(value)}")
    return [finite_number(f"{where}[{i}]", v, error=error) for i, v in enumerate(value)]


def real_number(where, value, positive=False, *, error=ScenarioError) -> float:
    """``float(value)`` unless it is not a real number or NaN (infinity is
    allowed: e.g. an unlimited torque or a fault lasting to the end),
    optionally ``> 0``."""
    return _number(where, value, positive, False, True, error)


def finite_array(where, value, shape, *, error=ScenarioError) -> np.ndarray:
    """``value`` as a float array of ``shape`` (e.g. ``(3,)``, ``(3, 3)``),
    unless it does not hold numbers, has another shape or a non-finite entry."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(f"{where}: must hold numbers, got {value!r}") from None
    if arr.shape != tuple(shape) or not np.all(np.isfinite(arr)):
        raise error(f"{where}: must be {' x '.join(map(str, shape))} finite numbers, "
                    f"got {value!r}")
    return arr


def count(where, value, minimum=0, *, error=ScenarioError) -> int:
    """``int(value)`` unless it is not an integer ``>= minimum`` (a bool is
    not; e.g. a seed, ``minimum = 0``)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        what = {0: "a non-negative integer", 1: "a positive integer"}.get(
            minimum, f"an integer >= {minimum}")
        raise error(f"{where}: must be {what}, got {value!r}")
    return int(value)


# ----------------------------------------------------------------------------
# Checks of robot, controller and planner arguments (`ParameterError` by default)
# ----------------------------------------------------------------------------
def check_number(where, value, *, positive=False, nonnegative=False, allow_inf=False,
                 error=None) -> float:
    """``float(value)`` if ``value`` is a real number (not a bool; numpy
    scalars count) that is finite (or infinite, with ``allow_inf``: e.g. an
    unlimited torque), optionally ``> 0`` (``positive``) or ``>= 0``
    (``nonnegative``).  Otherwise a one-line ``error`` (an exception class,
    default `ParameterError`) naming ``where``: ``must be a number``,
    ``must be a finite number``, ``must be positive`` or ``must be >= 0`` --
    the messages of `finite_number` and `real_number` (the scenario loader's
    checks, `ScenarioError` by default): one check, one wording.
    """
    from cmd_drake.errors import ParameterError
    return _number(where, value, positive, nonnegative, allow_inf,
                   ParameterError if error is None else error)


def positive_int_argument(text) -> int:
    """An argparse ``type``: ``text`` as an integer >= 1, else argparse's one-line
    error (``argument --runs: must be a positive integer, got '0'``)."""
    import argparse
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value
