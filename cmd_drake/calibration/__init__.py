"""Sensor calibration and parameter identification from logged data (thesis 4.4-4.5).

* `calibrate_accelerometer` : bias, scale and misalignment of the accelerometer
  from slow rotations through many orientations, by an ellipsoid fit (4.5.3,
  Fig 4.19).
* `calibrate_pendulum` : inertia and damping of the pendulum body about the
  wheel axis from a free swing with the wheels held (physical pendulum,
  4.4.7, Fig 4.15), and the gyroscope's scale error about that axis against
  the wheel encoders (4.5.2).

Both return typed dataclasses that round-trip through YAML
(`cmd_drake.params.TypedYaml`: Drake's ``yaml_dump_typed`` /
`cmd_drake.params.load_typed`, files written atomically).  A log in the
wrong format raises `CalibrationError` with a one-line message.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from cmd_drake.errors import CmdError


class CalibrationError(CmdError, ValueError):
    """A calibration log or a calibration file is invalid (one-line message)."""


def read_csv_columns(csv_path, columns: Sequence[str], min_rows: int) -> np.ndarray:
    """Read the named columns of a CSV log with a header line.

    Parameters
    ----------
    csv_path : str or Path
        The file; its first line is a comma-separated header.
    columns : sequence of str
        Column names that must all be present (any order, extra columns are
        ignored).
    min_rows : int
        Fewest data rows accepted.

    Returns
    -------
    ndarray, shape (N, len(columns))
        The columns in the order requested, as floats.

    Raises
    ------
    CalibrationError
        Missing file, missing columns, a non-numeric or non-finite value, or
        fewer than ``min_rows`` rows.
    """
    path = Path(csv_path)
    try:
        with open(path) as f:
            header_line = f.readline()
    except FileNotFoundError:
        raise CalibrationError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CalibrationError(f"{path}: cannot be read as text ({e})") from None
    header = [name.strip() for name in header_line.strip().split(",")]
    missing = [c for c in columns if c not in header]
    if missing:
        raise CalibrationError(
            f"{path}: missing column(s) {', '.join(missing)}; expected a header with "
            f"{','.join(columns)}, got {header_line.strip()[:80]!r}")
    usecols = [header.index(c) for c in columns]
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=usecols, ndmin=2)
    except ValueError as e:
        reason = " ".join(str(e).split())
        raise CalibrationError(f"{path}: not a numeric table ({reason})") from None
    if data.shape[0] < min_rows:
        raise CalibrationError(
            f"{path}: has {data.shape[0]} data rows, at least {min_rows} are needed")
    bad = ~np.all(np.isfinite(data), axis=1)
    if np.any(bad):
        row = int(np.argmax(bad)) + 2  # 1-based line number, after the header
        raise CalibrationError(f"{path}: line {row} holds a non-finite value")
    return data


from cmd_drake.calibration.accelerometer import (  # noqa: E402
    AccelerometerCalibration, calibrate_accelerometer, fit_accelerometer)
from cmd_drake.calibration.pendulum import (  # noqa: E402
    PendulumCalibration, calibrate_pendulum, fit_pendulum, simulate_pendulum)

__all__ = [
    "CalibrationError", "read_csv_columns",
    "AccelerometerCalibration", "calibrate_accelerometer", "fit_accelerometer",
    "PendulumCalibration", "calibrate_pendulum", "fit_pendulum", "simulate_pendulum",
]
