"""The run's logs: every signal logged at one period through one Drake
``VectorLogSink``.

The wiring layer (`cmd_drake.diagram.build`) logs the plant state, the wheel
angles, the reference and the estimator's outputs at ``log_rate_hz``, the
torques and the controller's logged outputs at every control step.  One
``VectorLogSink`` per signal would cost the Simulator at every step, whether
it samples at that step or not (each leaf with a periodic event is asked for
its next event at every step; benchmarks/BENCHMARKS.md, "Fewer port reads per
tick").  `SignalLogs` instead
stacks all the signals of one period with a ``Multiplexer`` (no event, no
state: evaluated only when its logger samples) into one ``VectorLogSink``,
and hands out a `SignalLog` per signal that reads its rows back, with the
interface of Drake's logger (``FindLog(context)`` -> ``sample_times()``,
``data()``, ``num_samples()``), so the readers (`cmd_drake.results.collect`,
the estimator's ``collect``) do not see the difference.  Each signal is
evaluated at its logger's publish times, as a logger of its own would.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LogBook", "SignalLog", "SignalLogs", "available_memory", "MEMORY_FACTOR"]

#: A run's peak memory for its logs, in multiples of what they hold at the end:
#: Drake's ``VectorLog`` grows by doubling its capacity (old and new storage
#: while it copies) and the samples are copied once more when collected.
MEMORY_FACTOR = 3


def available_memory():
    """The bytes of memory available to a new allocation now (Linux:
    ``MemAvailable`` of ``/proc/meminfo``; else the free physical pages of
    ``os.sysconf``), or None where neither is known."""
    import os
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


class SignalLog:
    """One signal of a `SignalLogs` bundle, read like a Drake ``VectorLogSink``.

    Attributes
    ----------
    name : str
        The signal's name (e.g. ``"state_logger"``).
    rows : slice or ndarray of int
        Its rows in the bundle's log.
    bundle : SignalLogs
    """

    def __init__(self, bundle: "SignalLogs", name: str, rows):
        self.bundle, self.name, self.rows = bundle, name, rows

    def get_name(self) -> str:
        """The signal's name."""
        return self.name

    def FindLog(self, context) -> "SignalLogView":  # noqa: N802 (Drake's name)
        """This signal's samples in the root ``context``'s log (Drake's
        ``VectorLogSink.FindLog``)."""
        return SignalLogView(self.bundle.sink.FindLog(context), self.rows)


class SignalLogView:
    """The rows of one signal in a ``VectorLog`` (``sample_times``, ``data``,
    ``num_samples``, as Drake's ``VectorLog`` has them)."""

    def __init__(self, log, rows):
        self._log, self._rows = log, rows

    def sample_times(self) -> np.ndarray:
        """The times of the samples (s)."""
        return self._log.sample_times()

    def data(self) -> np.ndarray:
        """The samples, one column per sample (Drake's layout)."""
        return self._log.data()[self._rows]

    def num_samples(self) -> int:
        """How many samples were taken."""
        return self._log.num_samples()


class SignalLogs:
    """All signals logged at one ``period`` (module docstring).

    Use: `add` each output port (returns its `SignalLog`), then `add_to` a
    builder once before ``Build()``.

    Parameters
    ----------
    period : float
        The sample period (s).
    name : str
        The name of the bundle's ``VectorLogSink`` (the multiplexer is
        ``name + "_mux"``).
    """

    def __init__(self, period: float, name: str):
        self.period, self.name = float(period), name
        self._ports, self._starts, self.logs, self.sink = [], {}, [], None

    def add(self, port, name: str, rows=None) -> SignalLog:
        """Log the output ``port`` under ``name``; returns its `SignalLog`.
        ``rows`` (indices into the port's vector) logs those entries only: the
        port is then logged once for every signal that selects from it (e.g.
        the bias estimates, covariance and diagnostics of the EKF's state)."""
        if self.sink is not None:
            raise RuntimeError(f"{self.name}: signals must be added before add_to")
        key = (id(port.get_system()), port.get_index())
        if rows is None or key not in self._starts:
            start = sum(p.size() for p in self._ports)
            self._ports.append(port)
            if rows is not None:
                self._starts[key] = start
        else:
            start = self._starts[key]
        if rows is None:
            log = SignalLog(self, name, slice(start, start + port.size()))
        else:
            log = SignalLog(self, name, start + np.asarray(rows, dtype=int))
        self.logs.append(log)
        return log

    @property
    def width(self) -> int:
        """Numbers per sample: the signals' entries and the time."""
        return sum(p.size() for p in self._ports) + 1

    def samples(self, duration: float) -> float:
        """How many samples the bundle takes over ``duration`` s (a float: it
        may exceed any integer size): one every ``period`` from 0, plus the
        initialisation sample."""
        return math.floor(duration / self.period) + 2 if self._ports else 0

    def add_to(self, builder) -> None:
        """Add the multiplexer and the logger to ``builder`` and connect them
        (nothing without signals)."""
        from pydrake.systems.primitives import Multiplexer, VectorLogSink
        if not self._ports:
            return
        sizes = [p.size() for p in self._ports]
        sink = VectorLogSink(sum(sizes), self.period)
        self.sink = builder.AddNamedSystem(self.name, sink)
        if len(sizes) == 1:
            builder.Connect(self._ports[0], sink.get_input_port())
            return
        mux = builder.AddNamedSystem(self.name + "_mux", Multiplexer(sizes))
        for i, port in enumerate(self._ports):
            builder.Connect(port, mux.get_input_port(i))
        builder.Connect(mux.get_output_port(0), sink.get_input_port())


class LogBook:
    """The run's logs as the wiring layer keeps them: one `SignalLogs` bundle
    per sample period (``logs`` at the log period, ``logs_<rate>hz`` at
    others, e.g. the control period), one ``VectorLogSink`` each.

    Parameters
    ----------
    log_period : float
        The scenario's log period (s): its bundle is named ``logs``.
    """

    def __init__(self, log_period: float):
        self._log_period, self.bundles = float(log_period), {}

    def __call__(self, port, period: float, name: str, rows=None) -> SignalLog:
        """Log the output ``port`` (its entries ``rows``, `SignalLogs.add`)
        every ``period`` s as ``name``; returns its `SignalLog`."""
        period = float(period)
        if period not in self.bundles:
            self.bundles[period] = SignalLogs(
                period, "logs" if period == self._log_period else f"logs_{1.0 / period:g}hz")
        return self.bundles[period].add(port, name, rows)

    def nbytes(self, duration: float) -> float:
        """The bytes the logs hold after ``duration`` s (8 per number)."""
        return sum(8.0 * b.samples(duration) * b.width for b in self.bundles.values())

    def check_memory(self, duration: float, available=None) -> None:
        """Refuse (`ScenarioError` naming ``duration``) a run whose logs cannot
        fit: `MEMORY_FACTOR` times `nbytes` more than ``available`` (default:
        `available_memory`; no check where that is unknown)."""
        available = available_memory() if available is None else available
        need = MEMORY_FACTOR * self.nbytes(duration)
        if available is None or need <= available:
            return
        from cmd_drake.errors import ScenarioError
        parts = ", ".join(f"{b.samples(duration):.3g} samples of {b.width} numbers at "
                          f"{1.0 / b.period:g} Hz" for b in self.bundles.values() if b._ports)
        raise ScenarioError(
            f"duration: {duration:g} s needs {need / 2**30:.3g} GiB for its logs ({parts}; "
            f"{MEMORY_FACTOR} x 8 bytes a number while they grow and are collected), more "
            f"than the {available / 2**30:.3g} GiB of memory available: shorten the run or "
            f"lower log_rate_hz")

    def add_to(self, builder) -> None:
        """Add every bundle to ``builder`` (once, before ``Build()``)."""
        for bundle in self.bundles.values():
            bundle.add_to(builder)
