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


def read_csv_header(csv_path) -> str:
    """The first line of a CSV log (its header), or a one-line
    `CalibrationError` naming the file (and line 1 if it is not text)."""
    path = Path(csv_path)
    try:
        with open(path, "rb") as f:
            return f.readline().decode()
    except FileNotFoundError:
        raise CalibrationError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise CalibrationError(f"{path}: is a directory, not a CSV file") from None
    except UnicodeDecodeError:
        raise CalibrationError(f"{path}: line 1: not text (UTF-8)") from None
    except OSError as e:
        raise CalibrationError(f"{path}: cannot be read ({e.strerror or e})") from None


def read_csv_columns(csv_path, columns: Sequence[str], min_rows: int) -> np.ndarray:
    """Read the named columns of a CSV log with a header line.

    Parameters
    ----------
    csv_path : str or Path
        The file; its first line is a comma-separated header.  Blank lines and
        ``#`` comments are skipped.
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
        Missing file, missing columns, a line with too few values, a
        non-numeric or non-finite value, or fewer than ``min_rows`` rows.  An
        error in a line names the file and the line as a text editor numbers
        it (1-based, the header is line 1): ``FILE: line N: ...``.
    """
    path = Path(csv_path)
    header_line = read_csv_header(path)
    header = [name.strip() for name in header_line.strip().split(",")]
    missing = [c for c in columns if c not in header]
    if missing:
        raise CalibrationError(
            f"{path}: missing column(s) {', '.join(missing)}; expected a header with "
            f"{','.join(columns)}, got {header_line.strip()[:80]!r}")
    usecols = [header.index(c) for c in columns]
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=usecols, ndmin=2)
    except ValueError as e:  # numpy numbers rows its own way: find the file line
        _raise_bad_line(path, header, usecols)
        reason = " ".join(str(e).split())
        raise CalibrationError(f"{path}: not a numeric table ({reason})") from None
    bad = ~np.all(np.isfinite(data), axis=1)
    if np.any(bad):
        _raise_bad_line(path, header, usecols, row=int(np.argmax(bad)))
    if data.shape[0] < min_rows:
        raise CalibrationError(
            f"{path}: has {data.shape[0]} data rows, at least {min_rows} are needed")
    return data


def _data_lines(path: Path):
    """``(line number, fields)`` of the data lines after the header, numbered
    as in the file (1-based, the header is line 1), skipping what
    ``np.loadtxt`` skips: blank lines and ``#`` comments."""
    with open(path, "rb") as f:
        f.readline()
        for number, raw in enumerate(f, start=2):
            try:
                text = raw.decode()
            except UnicodeDecodeError:
                raise CalibrationError(f"{path}: line {number}: not text (UTF-8)") from None
            text = text.split("#", 1)[0].strip()
            if text:
                yield number, [v.strip() for v in text.split(",")]


def _raise_bad_line(path: Path, header, usecols, row=None):
    """Raise the `CalibrationError` of the first bad line (or of data row
    ``row``, 0-based, found non-finite), naming its file line."""
    names = [header[i] for i in usecols]
    for k, (number, fields) in enumerate(_data_lines(path)):
        if len(fields) <= max(usecols):
            raise CalibrationError(
                f"{path}: line {number}: not a numeric table: {len(fields)} value(s), "
                f"expected {len(header)} ({','.join(header)})")
        for i, name in zip(usecols, names):
            try:
                if "_" in fields[i]:  # Python's float() takes 1_000, numpy does not
                    raise ValueError
                value = float(fields[i])
            except ValueError:
                what = f"{fields[i]!r} in column {name} is not a number" if fields[i] else \
                    f"column {name} is empty"
                raise CalibrationError(
                    f"{path}: line {number}: not a numeric table: {what}") from None
            if row is not None and k == row and not np.isfinite(value):
                raise CalibrationError(
                    f"{path}: line {number}: non-finite value {fields[i]!r} in column {name}")


from cmd_drake.calibration.accelerometer import (  # noqa: E402
    AccelerometerCalibration,
    calibrate_accelerometer,
    fit_accelerometer,
)
from cmd_drake.calibration.pendulum import (  # noqa: E402
    PendulumCalibration,
    calibrate_pendulum,
    fit_pendulum,
    simulate_pendulum,
)

__all__ = [
    "CalibrationError", "read_csv_columns", "read_csv_header",
    "AccelerometerCalibration", "calibrate_accelerometer", "fit_accelerometer",
    "PendulumCalibration", "calibrate_pendulum", "fit_pendulum", "simulate_pendulum",
]
