"""A campaign's output folder: identity, the ledger of runs, the lock.

``DIR/campaign.json``
    Which campaign the folder holds: its name, its identity (sha256 of what
    decides the records, `CampaignSpec.identity`) and the spec's fields.
    Written once, atomically, before the first run; a later invocation with
    a spec of another identity is refused (one line) instead of mixing runs.
``DIR/results.jsonl``
    The ledger: one JSON object per finished run, appended by the one
    process that collects the results and flushed (and fsync'ed) as each run
    finishes.  Why JSON lines rather than Parquet: a line is complete or
    not, so a campaign killed at any instant leaves every finished run
    readable and at most a torn last line, which `Ledger` drops on the next
    start (truncating the file back to its last newline); a Parquet file is
    valid only once its footer is written, so appending run by run would
    mean one file per run or losing the open file on a kill.  The Parquet
    table ``results.parquet`` (pyarrow) is derived from the ledger after
    each invocation, for analysis (`export_parquet`).
``DIR/.lock``
    Exists, ``flock``-ed, only while a campaign writes: a second invocation
    on the same folder is refused; removed when the campaign is done (a
    process killed meanwhile leaves it unlocked, and the next invocation takes
    it over).
"""

import json
import math
import os
from pathlib import Path

from cmd_drake.campaign.spec import CampaignError, CampaignSpec

IDENTITY_FILE = "campaign.json"
LEDGER_FILE = "results.jsonl"
PARQUET_FILE = "results.parquet"
LOCK_FILE = ".lock"
#: Version of the record layout (in each record as ``format``).
RECORD_FORMAT = 1


def _json_safe(obj):
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps_record(record: dict) -> str:
    """One ledger line (strict JSON, sorted keys, no newline inside)."""
    return json.dumps(_json_safe(record), sort_keys=True, allow_nan=False)


class FolderLock:
    """An exclusive ``flock`` on ``DIR/.lock``, which exists only while it is
    held: `release` removes the file, then lets the lock go (the OS lets it go
    at exit too, leaving the file for the next holder to take over).

    A holder may remove the file between another process's ``open`` and its
    ``flock``; that process then holds a lock on a file no longer at
    ``DIR/.lock``, which it detects (the path's inode is not the one it
    locked) and retries with a new file, so two holders never overlap.
    """

    def __init__(self, directory: Path):
        import fcntl
        self.path = Path(directory) / LOCK_FILE
        self._fd = None
        while self._fd is None:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise CampaignError(f"--out {directory}: another campaign is writing there "
                                    f"(its lock {self.path} is held)") from None
            try:
                here, mine = os.stat(self.path), os.fstat(fd)
                current = (here.st_dev, here.st_ino) == (mine.st_dev, mine.st_ino)
            except FileNotFoundError:
                current = False
            if current:
                self._fd = fd
            else:   # removed by its last holder after we opened it: lock the new one
                os.close(fd)

    def release(self):
        """Remove ``DIR/.lock`` and let the lock go (once; later calls do nothing)."""
        if self._fd is not None:
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass
            os.close(self._fd)
            self._fd = None


def identity_record(spec: CampaignSpec) -> dict:
    """The campaign folder's identity record: name, `CampaignSpec.identity`, files and
    the fields that decide every run's record."""
    from cmd_drake.fileio import shown_path
    return {"name": spec.name, "identity": spec.identity(), "spec": shown_path(spec.source),
            "base": shown_path(spec.base), "fields": _json_safe(spec.results_fields())}


def check_identity(directory: Path, spec: CampaignSpec, write: bool) -> None:
    """Refuse a folder that holds another campaign; write ``campaign.json``
    when the folder has none and ``write``."""
    from cmd_drake.fileio import write_atomically
    path = Path(directory) / IDENTITY_FILE
    if path.is_file():
        try:
            held = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise CampaignError(f"--out {directory}: {IDENTITY_FILE} is unreadable ({e})") \
                from None
        if held.get("identity") != spec.identity():
            old = held.get("fields") or {}
            new = _json_safe(spec.results_fields())
            changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            raise CampaignError(
                f"--out {directory}: holds runs of another campaign ({held.get('name')!r}; "
                f"changed: {', '.join(changed) or 'the format'}); give a new --out or remove "
                f"the folder")
    elif write:
        write_atomically(path, json.dumps(identity_record(spec), indent=2, sort_keys=True)
                         + "\n")


class Ledger:
    """The records of ``DIR/results.jsonl`` and appending to it.

    Reading keeps the first record of each run index (a duplicate, which this
    code never writes, is counted in ``duplicates``), drops a torn last line
    (``torn``) and refuses a corrupt line elsewhere (`CampaignError` naming
    the line)."""

    def __init__(self, directory: Path):
        self.path = Path(directory) / LEDGER_FILE
        self.records = {}
        self.duplicates = 0
        self.torn = False
        self._good_bytes = 0
        self._file = None
        if self.path.is_file():
            self._read()

    def _read(self):
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1          # complete lines only
        self.torn = end < len(data)
        self._good_bytes = end
        for i, line in enumerate(data[:end].splitlines(), 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                k = rec["run"]
            except (ValueError, KeyError, TypeError):
                raise CampaignError(f"{self.path} line {i}: not a run record; the ledger is "
                                    f"damaged (move it away to start over)") from None
            if k in self.records:
                self.duplicates += 1
                continue
            self.records[k] = rec

    def done(self) -> set:
        return set(self.records)

    def open(self):
        """Open for appending (a torn last line is cut off first)."""
        if self._file is None:
            if self.torn:
                with open(self.path, "r+b") as f:
                    f.truncate(self._good_bytes)
                self.torn = False
            self._file = open(self.path, "a", encoding="utf-8")
        return self

    def append(self, record: dict) -> None:
        """Write one record and make it durable before returning."""
        k = record["run"]
        if k in self.records:          # never twice (e.g. a recomputed Dask task)
            return
        self._file.write(dumps_record(record) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())
        self.records[k] = record

    def close(self):
        if self._file is not None:
            self._file.close()
            self._file = None


#: Record lists kept as Parquet lists of numbers; every other list is JSON text.
NUMBER_LISTS = ("metrics.final_state",)


def flatten(record: dict, prefix: str = "") -> dict:
    """``{"params": {"initial_state": {"theta_p": 0.1}}}`` ->
    ``{"params.initial_state.theta_p": 0.1}``; the lists of `NUMBER_LISTS`
    stay lists of floats, other lists (faults, violations) become JSON text,
    so that every column has one type."""
    out = {}
    for k, v in record.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, name + "."))
        elif isinstance(v, list):
            out[name] = [None if x is None else float(x) for x in v] \
                if name in NUMBER_LISTS else json.dumps(v, sort_keys=True)
        elif isinstance(v, int) and not isinstance(v, bool) and not name.endswith(
                ("run", "seed", "format", "steps", "_updates_skipped", "_gated",
                 "_rejected_readings", "_resets")):
            out[name] = float(v)           # a metric that is sometimes an int
        else:
            out[name] = v
    return out


def export_parquet(records, path: Path) -> Path:
    """The records as one flat Parquet table (one row per run, sorted by
    ``run``), written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from cmd_drake.fileio import atomic_open
    rows = [flatten(r) for r in sorted(records, key=lambda r: r["run"])]
    columns = sorted({k for r in rows for k in r})
    for r in rows:
        for c in columns:
            r.setdefault(c, None)
    table = pa.Table.from_pylist(rows) if rows else pa.table({"run": pa.array([], pa.int64())})
    with atomic_open(path, "wb") as f:
        pq.write_table(table, f)
    return Path(path)
