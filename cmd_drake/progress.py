"""Progress of long work on stderr: a tqdm bar on a terminal, plain lines elsewhere.

`Progress` reports a value that grows to a total (kernels compiled, simulated
seconds, motors optimised).  On a terminal it is a tqdm bar that disappears
when the work is done; when stderr is a pipe or a file (a log, CI) it prints
one line ``cmd-drake: DESC: VALUE/TOTAL UNIT (NOTE), ELAPSED s elapsed`` each
time the value passes another tenth of the total, but not within ``delay``
seconds of the start or of the line before (work that ends sooner prints
nothing).  ``quiet`` silences both.

`add_output_options` adds the commands' ``-q/--quiet`` (no progress) and
``-v/--verbose`` (Drake's INFO log too) options.
"""

import sys
import time

PROG = "cmd-drake"


def add_output_options(parser):
    """Add ``-q/--quiet`` and ``-v/--verbose`` to a subcommand's parser."""
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="no progress on stderr (the results are printed all the same)")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="also show Drake's INFO log (e.g. the GCS solver's)")


def _format(value, total, fmt):
    return f"{value:{fmt}}/{total:{fmt}}"


class Progress:
    """Progress of one piece of work towards ``total`` (see the module docstring).

    Parameters
    ----------
    desc : str
        What is being done (the bar's label, the lines' subject).
    total : float
        The value at the end of the work (> 0).
    unit : str
        The value's unit, shown after it.
    quiet : bool
        Show nothing.
    delay : float
        Seconds from the start (and between plain lines) before a plain line
        (a bar shows at once).
    tty : bool, optional
        Whether ``file`` is a terminal (default: ``file.isatty()``).
    file : text stream, optional
        Where to write (default: ``sys.stderr`` at construction).
    fmt : str
        Format of value and total in the plain lines (e.g. ``".0f"``, ``".1f"``).
    bar_desc : str, optional
        A shorter label for the bar (default ``desc``).
    """

    def __init__(self, desc: str, total: float, unit: str = "", *, quiet: bool = False,
                 delay: float = 0.0, tty=None, file=None, fmt: str = ".0f",
                 bar_desc: str | None = None):
        self.file = sys.stderr if file is None else file
        self.desc, self.total, self.unit, self.fmt = desc, float(total), unit, fmt
        self.delay = float(delay)
        self.quiet = bool(quiet)
        if tty is None:
            isatty = getattr(self.file, "isatty", None)
            tty = bool(isatty()) if callable(isatty) else False
        self.tty = tty and not self.quiet
        self.value = 0.0
        self.t0 = self._last = time.monotonic()
        self.lines = 0
        self._next_tenth = 1
        self.bar = None
        if self.tty:
            from tqdm import tqdm
            unit_text = f" {unit}" if unit else ""
            self.bar = tqdm(total=self.total, desc=bar_desc or desc, file=self.file, leave=False,
                            dynamic_ncols=True, mininterval=0.2,
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| "
                                       "{n:" + fmt + "}/{total:" + fmt + "}" + unit_text +
                                       " [{elapsed}<{remaining}]{postfix}")

    def update_to(self, value: float, note: str | None = None):
        """The work has reached ``value`` (``note``: shown after it, e.g. a name)."""
        self.value = min(float(value), self.total)
        if self.quiet:
            return
        if self.bar is not None:
            if note is not None:
                self.bar.set_postfix_str(note, refresh=False)
            self.bar.update(self.value - self.bar.n)
            if self.value >= self.total:
                self.bar.refresh()   # the end is shown even within tqdm's mininterval
            return
        tenth = int(10.0 * self.value / self.total + 1e-9) if self.total > 0 else 10
        if tenth < self._next_tenth or time.monotonic() - self._last < self.delay:
            return
        self._next_tenth = tenth + 1
        self.line(note)

    def line(self, note: str | None = None):
        """Print the plain line for the current value (not with a bar or ``quiet``)."""
        if self.quiet or self.bar is not None:
            return
        unit = f" {self.unit}" if self.unit else ""
        print(f"{PROG}: {self.desc}: {_format(self.value, self.total, self.fmt)}{unit}"
              f"{f' ({note})' if note else ''}, {time.monotonic() - self.t0:.1f} s elapsed",
              file=self.file, flush=True)
        self.lines += 1
        self._last = time.monotonic()

    def close(self):
        """End the report: the bar is removed; a plain report that printed a line
        but not the last one prints where the work ended."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        elif self.lines and self._next_tenth <= 10 and not self.quiet:
            self.line(None if self.value >= self.total else "stopped")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
