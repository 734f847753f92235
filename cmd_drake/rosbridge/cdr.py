"""ROS 2 messages as CDR bytes, many at a time: `message`, `encode`, `MessageBatch`.

The messages are the standard ROS 2 types of `rosbags`' type store
(`TYPESTORE`, ROS 2 Humble's definitions); `encode` serialises one message
with its serialiser (little-endian CDR with the 4-byte encapsulation header,
what ``ros2 bag`` records), and `schema_text` gives the ``ros2msg`` schema an
MCAP file carries for the type (the definition followed by those of the
types it uses).

`MessageBatch` serialises many messages of one type that differ only in
numbers (time stamps, poses, readings: every string and sequence length as in
the template), as a run's recording does at a few thousand messages a second.
It serialises the template once with `encode`, locates each varying field's
bytes by serialising the template again with that field set to a marker
whose every byte is non-zero (so the layout is the serialiser's, never
computed here), and then writes the values of every message into copies of
the template with one numpy assignment per field.  A field whose bytes cannot
be located (a string, or a sequence's length) is refused with a
``ValueError`` naming it.
"""

from __future__ import annotations

import copy
import re
import struct
from functools import lru_cache

import numpy as np

__all__ = ["TYPESTORE", "MessageBatch", "encode", "message", "schema_text"]


@lru_cache(maxsize=1)
def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_HUMBLE)


class _Store:
    """The type store, created on first use (importing rosbags costs ~0.1 s)."""

    def __getattr__(self, name):
        return getattr(_typestore(), name)


#: The ROS 2 Humble type store of `rosbags` (its standard message types).
TYPESTORE = _Store()

_NUMPY = {"float64": np.float64, "float32": np.float32, "int8": np.int8, "uint8": np.uint8,
          "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
          "int64": np.int64, "uint64": np.uint64, "bool": np.bool_, "byte": np.uint8,
          "char": np.uint8, "octet": np.uint8}
#: Per numpy type, a marker value whose bytes are all non-zero (`MessageBatch`).
_MARKERS = {np.dtype(np.float64): float.fromhex("0x1.23456789abcdep+3"),
            np.dtype(np.int32): 0x01020304, np.dtype(np.uint32): 0x01020304,
            np.dtype(np.float32): float.fromhex("0x1.2468acp+3"),
            np.dtype(np.int64): 0x0102030405060708, np.dtype(np.uint64): 0x0102030405060708}


def _zero(typename: str):
    """A message of ``typename`` with every number 0, strings empty, sequences empty."""
    ts = _typestore()
    _, fields = ts.fielddefs[typename]
    kwargs = {name: _zero_field(nodetype, desc) for name, (nodetype, desc) in fields}
    return ts.types[typename](**kwargs)


def _zero_field(nodetype, desc):
    from rosbags.interfaces import Nodetype
    if nodetype == Nodetype.BASE:
        base = desc[0]
        return "" if base == "string" else (False if base == "bool" else
                                            0.0 if base.startswith("float") else 0)
    if nodetype == Nodetype.NAME:
        return _zero(desc)
    (subtype, subdesc), length = desc
    if subtype == Nodetype.BASE and subdesc[0] in _NUMPY:
        return np.zeros(length if nodetype == Nodetype.ARRAY else 0, dtype=_NUMPY[subdesc[0]])
    if nodetype == Nodetype.ARRAY:
        return [_zero_field(subtype, subdesc) for _ in range(length)]
    return []


def message(typename: str, values: dict | None = None):
    """A message of ``typename`` (e.g. ``"nav_msgs/msg/Odometry"``): zeros, empty
    strings and sequences, then ``values`` set by path (``"header.frame_id"``,
    ``"pose.pose.orientation.w"``, ``"position"``: a whole sequence,
    ``"transforms[1].child_frame_id"``: an element of a list)."""
    msg = _zero(typename)
    for path, value in (values or {}).items():
        _set(msg, path, value)
    return msg


_TOKEN = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]")


def _steps(path: str):
    steps = []
    for m in _TOKEN.finditer(path.replace(".", " ")):
        steps.append(m.group(1) if m.group(1) else int(m.group(2)))
    return steps


def _set(msg, path: str, value) -> None:
    *head, last = _steps(path)
    obj = msg
    for step in head:
        obj = obj[step] if isinstance(step, int) else getattr(obj, step)
    if isinstance(last, int):
        obj[last] = value
    else:
        current = getattr(obj, last)
        if isinstance(current, np.ndarray):
            value = np.asarray(value, dtype=current.dtype)
        setattr(obj, last, value)


def _get(msg, path: str):
    obj = msg
    for step in _steps(path):
        obj = obj[step] if isinstance(step, int) else getattr(obj, step)
    return obj


def encode(msg) -> bytes:
    """One message as CDR bytes (little endian, encapsulation header included)."""
    return bytes(_typestore().serialize_cdr(msg, msg.__msgtype__))


def schema_text(typename: str) -> str:
    """The ``ros2msg`` schema of ``typename`` for an MCAP file: its definition,
    then ``MSG: pkg/Type`` sections for the types it uses."""
    return _typestore().generate_msgdef(typename, ros_version=2)[0]


class MessageBatch:
    """Many messages of the template's type that differ in the numeric fields
    ``fields`` (paths as in `message`, each naming one number; module
    docstring).

    Parameters
    ----------
    template : message
        Every other field's value (strings, sequence lengths, constants).
    fields : sequence of str
        The varying fields, e.g. ``"header.stamp.sec"``, ``"position[2]"``.
    """

    #: batches made by `cached`, by (type, fields, template bytes)
    _made = {}

    @classmethod
    def cached(cls, template, fields) -> "MessageBatch":
        """The batch of ``template`` and ``fields``, made once per process (the
        same template and fields give the same batch)."""
        key = (template.__msgtype__, tuple(fields), encode(template))
        batch = cls._made.get(key)
        if batch is None:
            if len(cls._made) > 256:
                cls._made.clear()
            batch = cls._made[key] = cls(template, fields)
        return batch

    def __init__(self, template, fields):
        self.typename = template.__msgtype__
        self.fields = list(fields)
        probe = copy.deepcopy(template)
        dtypes = {}
        for path in self.fields:
            value = _get(probe, path)
            dtypes[path] = np.dtype(type(value)) if isinstance(value, np.generic) else \
                np.dtype(np.float64 if isinstance(value, float) else np.int64)
            _set(probe, path, type(value)(0))
        self.template = np.frombuffer(encode(probe), dtype=np.uint8).copy()
        self.offsets = {}
        for path in self.fields:
            self.offsets[path], dtypes[path] = self._locate(probe, path, dtypes[path])
        self.dtypes = dtypes

    def _locate(self, probe, path, guess):
        """The byte offset and numpy type of the field ``path`` in the serialised
        template (the bytes that change when it holds a marker; ``probe`` is the
        template with every varying field 0, and is left so)."""
        original = _get(probe, path)
        kind = type(original)
        try:
            for dtype in (guess, np.dtype(np.int32), np.dtype(np.uint32)):
                marker = _MARKERS.get(dtype)
                if marker is None:
                    continue
                _set(probe, path, kind(marker))
                try:
                    data = np.frombuffer(encode(probe), dtype=np.uint8)
                except (OverflowError, ValueError, TypeError, struct.error):
                    continue        # the marker does not fit the field's type: a smaller one
                if data.size != self.template.size:
                    break
                changed = np.flatnonzero(data != self.template)
                size = dtype.itemsize
                if changed.size == size and changed[-1] - changed[0] == size - 1:
                    return int(changed[0]), dtype
        finally:
            _set(probe, path, original)
        raise ValueError(f"{self.typename}: {path}: not a number at a fixed place in the "
                         f"message (a string or a sequence length cannot vary in a batch)")

    def encode(self, columns: dict) -> list:
        """The messages as CDR bytes, one per row of the columns: ``columns[path]``
        (N values) for every field of the batch."""
        n = len(next(iter(columns.values()))) if columns else 0
        out = np.tile(self.template, (n, 1))
        for path in self.fields:
            dtype = self.dtypes[path]
            values = np.ascontiguousarray(np.asarray(columns[path]), dtype=dtype).reshape(n)
            start = self.offsets[path]
            out[:, start:start + dtype.itemsize] = values.view(np.uint8).reshape(n, dtype.itemsize)
        return [row.tobytes() for row in out]
