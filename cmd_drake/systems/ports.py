"""Reading an optional input port every tick without asking each time whether it
is connected.

An optional port (a plant's or the sensors' ``disturbance``, the sensors'
``noise``, a controller's ``reference``, the EKF's ``torque_command``) is read
by an update that runs at every tick.  ``port.HasValue(context)`` from Python
costs as much as the rest of a small update (benchmarks/BENCHMARKS.md, "Fewer
port reads per tick").  Whether a port has a
value is a property of the diagram (its connections, fixed once it is built) or
of a value fixed in the context before the simulation starts, so
`OptionalInput` asks once, on the first read, and from then on reads the port
(``Eval``) or returns the default, as `DiscreteTorqueController` already did
for its timed inputs.

A consequence: a system read once with its port unconnected keeps returning
the default when the port is given a value later (``FixValue`` after the first
update).  Fix a port's value before the simulation starts, or build a new system.
"""

from __future__ import annotations

__all__ = ["OptionalInput"]


class OptionalInput:
    """The reader of one optional input port (module docstring).

    Parameters
    ----------
    port : InputPort
        The LeafSystem's input port.
    default : object
        What `read` returns while the port has no value (e.g. a zero array,
        shared: callers must not write into it, or None).

    Attributes
    ----------
    read : callable
        ``read(context)``: the port's value (``port.Eval``) when it had one on
        the first read, else ``default``.  Look it up on the instance at each
        call (``reader.read(context)``): the first call replaces it.
    """

    __slots__ = ("port", "default", "read")

    def __init__(self, port, default=None):
        self.port = port
        self.default = default
        self.read = self._first_read

    def _first_read(self, context):
        if self.port.HasValue(context):
            self.read = self.port.Eval
        else:
            default = self.default

            def read_default(context):
                return default
            self.read = read_default
        return self.read(context)
