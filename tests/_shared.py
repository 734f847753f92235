"""Locate ../shared (the thesis' reference values and data) for tests.

A user's clone has no ../shared; tests that need it skip with a clear message.
The location can be overridden with the CMD_DRAKE_SHARED environment variable.
"""

import json
import os
import unittest
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CMD_DRAKE_SHARED", REPO.parent / "shared"))
ORACLE = SHARED / "reference" / "oracle"
DATA = SHARED / "data"


def require(path: Path) -> Path:
    """Return ``path`` or skip the calling test when the shared file is absent."""
    if not path.exists():
        raise unittest.SkipTest(
            f"reference file {path} is absent (it ships in ../shared, not in the repository)")
    return path


def load_oracle(name: str) -> dict:
    """Load ``../shared/reference/oracle/<name>`` or skip."""
    with open(require(ORACLE / name)) as f:
        return json.load(f)


def rel_err(a, b) -> float:
    """max |a - b| / max |b| (the oracle README's tolerance measure)."""
    import numpy as np
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(float(np.max(np.abs(b))), 1e-300)
    return float(np.max(np.abs(a - b))) / scale
