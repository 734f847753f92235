"""Writing output files atomically.

A file is written to a temporary file in the same directory, which then
replaces the target with ``os.replace`` (atomic on POSIX and Windows), so a
reader never sees a half-written file and a failure leaves the target as it
was.  The temporary file is created like ``open(path, "w")`` would create the
target (mode ``0o666`` less the umask).
"""

from __future__ import annotations

import os
import secrets
from contextlib import contextmanager
from pathlib import Path


def _create_temporary(path: Path):
    """A new, exclusively created file next to ``path``: ``(fd, temporary path)``."""
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL
                           | getattr(os, "O_BINARY", 0), 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"{path}: no free temporary file name next to it")


@contextmanager
def atomic_open(path, mode: str = "w", **kwargs):
    """Open ``path`` for writing, atomically (module docstring).

    Parameters
    ----------
    path : str or Path
        The target; its directory must exist.
    mode : "w" or "wb"
        Text or binary.
    **kwargs
        Passed to `open` (e.g. ``encoding``).

    Yields
    ------
    file object
        Write to it inside the ``with`` block; the target is replaced when the
        block ends without an exception.  On an exception the temporary file
        is removed and the exception propagates.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode: must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    fd, tmp = _create_temporary(path)
    try:
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_atomically(path, data, **kwargs) -> Path:
    """Write ``data`` (str or bytes) to ``path`` atomically; returns ``Path(path)``."""
    with atomic_open(path, "wb" if isinstance(data, bytes) else "w", **kwargs) as f:
        f.write(data)
    return Path(path)
