"""A cache on disk for results that are slow to compute and the same every time.

A result is stored under a name made of a hash of everything it was computed
from: the caller's key (its inputs, e.g. a scenario's reference and the
robot's parameters), the source code of the modules that compute it, the
numpy version and the BLAS kernel OpenBLAS was told to use
(``OPENBLAS_CORETYPE``: the kernels round differently in the last digits).
The same inputs and code give the same file; a change to any of them another.
So a run that finds its result there is the run that would have computed it,
to the bit (`tests/test_disk_cache.py` checks a whole closed loop).

Where: ``$CMD_DRAKE_CACHE``, else ``~/.cache/cmd_drake``; ``CMD_DRAKE_CACHE=off``
turns the cache off (every result computed).  Files are written atomically
(a reader never sees half a file); one that cannot be read or unpickled is
computed again; a folder that cannot be written only costs the saving.  The
files are pickles: the cache folder is trusted as the user's own files are
(numba's cache, which the kernels use, is the same).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
from pathlib import Path

__all__ = ["cache_dir", "source_digest", "memoize"]

_DIGESTS: dict = {}


def cache_dir():
    """The cache folder (a `Path`), or None when ``CMD_DRAKE_CACHE=off``."""
    where = os.environ.get("CMD_DRAKE_CACHE", "")
    if where.lower() == "off":
        return None
    return Path(where) if where else Path.home() / ".cache" / "cmd_drake"


def source_digest(*names: str) -> str:
    """A hash of the source files of the modules and packages ``names``
    (``"cmd_drake.planning"`` stands for every ``.py`` file under it), computed
    once per process."""
    key = tuple(names)
    if key not in _DIGESTS:
        root = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for name in names:
            parts = name.split(".")[1:]
            path = root.joinpath(*parts)
            files = sorted(path.rglob("*.py")) if path.is_dir() else [path.with_suffix(".py")]
            for f in files:
                h.update(str(f.relative_to(root)).encode())
                h.update(f.read_bytes())
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def _hash(kind: str, key, code: str) -> str:
    import numpy as np
    h = hashlib.sha256(repr((kind, code, np.__version__,
                             os.environ.get("OPENBLAS_CORETYPE", ""))).encode())
    h.update(pickle.dumps(key, protocol=4))
    return h.hexdigest()[:32]


def memoize(kind: str, key, compute, code: str = ""):
    """``(value, stored)``: ``value`` is ``compute()``, or the result an earlier
    call with the same ``kind``, ``key`` (picklable, e.g. a tuple of strings
    and arrays) and ``code`` (a `source_digest` of what computes it) stored,
    and then ``stored`` is True."""
    folder = cache_dir()
    if folder is None:
        return compute(), False
    path = folder / f"{kind}_{_hash(kind, key, code)}.pickle"
    try:
        with open(path, "rb") as f:
            return pickle.load(f), True
    except Exception:   # not there yet, unreadable or from other code: compute it
        pass
    value = compute()
    tmp = folder / f"{path.stem}.{os.getpid()}.tmp"
    try:
        data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        folder.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except Exception:   # a result that does not pickle, or a folder not writable: not kept
        with contextlib.suppress(OSError):
            tmp.unlink()
    return value, False
