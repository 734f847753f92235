"""Named blocks of a flat vector: the map of a discrete state vector.

A Drake discrete state is one flat vector; the systems here keep several
quantities in it (an estimate, its covariance, held readings, counters).
`VectorLayout` names each block once, so code reads ``s[L.theta]`` and
``s[L.t]`` instead of offsets computed by hand::

    L = VectorLayout(("x", 5), ("t", None), ("P", 25))
    L.x      # slice(0, 5)
    L.t      # 5: a scalar field is an index
    L.P      # slice(6, 31)
    L.size   # 31
    L.span("x", "t")   # slice(0, 6): consecutive fields read in one go
    L.group("head", "x", "t")   # the same span, named: L.head

A layout is plain slices and ints (no wrapper around the array), so the
hot paths index the numpy array directly at its usual cost.
"""


_RESERVED = ("size", "fields")


class VectorLayout:
    """Consecutive named fields of a flat vector.

    Parameters
    ----------
    *fields : (str, int or None)
        Name and size of each field, in order; size ``None`` is a scalar
        (its attribute is an index), an int a block (a slice, also for 1).
    """

    def __init__(self, *fields):
        self.fields = []
        self._start = {}
        self._stop = {}
        self._groups = []
        i = 0
        for name, size in fields:
            self._check_name(name)
            n = 1 if size is None else int(size)
            if n < 0:
                raise ValueError(f"layout: field {name!r} has a negative size {size!r}")
            setattr(self, name, i if size is None else slice(i, i + n))
            self._start[name], self._stop[name] = i, i + n
            self.fields.append(name)
            i += n
        self.size = i

    def _check_name(self, name):
        if name in self._start or name in _RESERVED or name.startswith("_") \
                or hasattr(type(self), name):
            raise ValueError(f"layout: field {name!r} given twice or reserved")

    def span(self, first: str, last: str) -> slice:
        """The slice from field ``first`` through field ``last`` (inclusive)."""
        return slice(self._start[first], self._stop[last])

    def group(self, name: str, first: str, last: str) -> slice:
        """Name the span of fields ``first`` through ``last`` (an attribute
        like a block's; kept by `offset`)."""
        self._check_name(name)
        sl = self.span(first, last)
        setattr(self, name, sl)
        self._start[name], self._stop[name] = sl.start, sl.stop
        self._groups.append(name)
        return sl

    def offset(self, start: int) -> "VectorLayout":
        """The same fields starting at ``start`` (a layout embedded in a
        larger vector)."""
        shifted = VectorLayout()
        for name in self.fields:
            a, b = self._start[name] + start, self._stop[name] + start
            value = getattr(self, name)
            setattr(shifted, name, a if isinstance(value, int) else slice(a, b))
            shifted._start[name], shifted._stop[name] = a, b
            shifted.fields.append(name)
        for name in self._groups:
            a, b = self._start[name] + start, self._stop[name] + start
            setattr(shifted, name, slice(a, b))
            shifted._start[name], shifted._stop[name] = a, b
            shifted._groups.append(name)
        shifted.size = self.size
        return shifted

    def __repr__(self):
        parts = ", ".join(f"{n}={getattr(self, n)!r}" for n in self.fields)
        return f"VectorLayout({parts})"
