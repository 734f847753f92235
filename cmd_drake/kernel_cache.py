"""The compiled kernels a run calls, compiled before it starts, two at a time.

The per-step arithmetic is compiled by numba on first use and cached
(``@njit(cache=True)``, in the package's ``__pycache__`` or ``NUMBA_CACHE_DIR``).
Left to itself numba compiles each kernel when the simulation first calls it,
one after the other, silently.  Here the kernels of a built diagram's systems
(`SYSTEM_KERNELS`: which kernel each system calls, with the argument types it
passes, `KERNELS`) are looked up in numba's cache first (`is_cached`); those
missing are compiled before the simulation (`compile_kernels`), with a report
per kernel, and on a machine with two or more cores the heaviest one in a
helper process (``python -m cmd_drake.kernel_cache NAME``) while this one
compiles the others: numba compiles in Python, on one core.  A kernel compiled
by the helper is then loaded from the cache.  What a kernel compiles to is the
same whoever compiles it: numba's cache key is the function's code and its
argument types.

A kernel missing from the tables (or called with other argument types than
they list) is compiled on first call as before; `report_other_compiles` names
it while it compiles, and tests/test_progress.py checks on an empty cache that
the main job compiles none.
"""

import os
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

#: What the plain progress lines say (the bar: ``compiling kernels``).
COMPILING = "compiling the simulation's kernels (once per machine)"


@dataclass(frozen=True)
class Kernel:
    """A compiled kernel with the argument types its callers pass.

    Attributes
    ----------
    module, function : str
        Where the ``@njit`` dispatcher is.
    types : str
        The argument types, one code each: ``A1``, ``A2``, ``A3`` a C-contiguous
        float64 array of 1-3 dimensions, ``f8`` float64, ``i8`` int64, ``b1`` bool.
    weight : float
        Its relative compile time (measured), to share the work.
    after : str
        A kernel it calls whose compiled code it loads from the cache (compiled
        first), or "".
    """

    module: str
    function: str
    types: str
    weight: float = 1.0
    after: str = ""

    def dispatcher(self):
        """The numba dispatcher (imports its module)."""
        import importlib
        return getattr(importlib.import_module(self.module), self.function)

    def signature(self) -> tuple:
        """The argument types as numba types (the key of numba's cache)."""
        from numba import types
        codes = {"f8": types.float64, "i8": types.int64, "b1": types.boolean}
        for n in (1, 2, 3):
            codes[f"A{n}"] = types.Array(types.float64, n, "C")
        return tuple(codes[c] for c in self.types.split())


#: The kernels the systems of `SYSTEM_KERNELS` call (the types each call passes).
KERNELS = {
    "plant_step": Kernel("cmd_drake.model.kernels", "plant_step",
                         "A1 f8 A1 A1 A1 A1 f8 i8 A1 A1 A1", weight=4.0),
    "sensor_sample_pushed": Kernel("cmd_drake.estimation.kernels", "sensor_sample_pushed",
                                   "f8 A1 A1 A1 A1 A1 i8 b1 A1 A1 A1 A1", weight=1.3),
    "tvlqr_update": Kernel("cmd_drake.control.kernels", "tvlqr_update",
                           "A1 A1 A1 A1 A3 f8 f8 f8 f8 A1 A1", weight=1.5),
    # the filter's step: the largest kernel; `ekf_update_held` calls it
    "ekf_step": Kernel("cmd_drake.estimation.kernels", "ekf_step",
                       "A1 f8 A1 f8 A1 b1 A1 A2 A1", weight=8.0),
    "ekf_update_held": Kernel("cmd_drake.estimation.kernels", "ekf_update_held",
                              "A1 A1 A1 b1 f8 f8 A1 A2 A1", weight=1.5, after="ekf_step"),
}

#: The kernels each system class (``module.Class``) calls while simulating.
SYSTEM_KERNELS = {
    "cmd_drake.systems.discrete_plant.DiscretePlantStepper": ("plant_step",),
    "cmd_drake.systems.sensor_suite.SensorSuite": ("sensor_sample_pushed",),
    "cmd_drake.systems.tvlqr.TvlqrController": ("tvlqr_update",),
    "cmd_drake.systems.ekf.CmdEkf": ("ekf_step", "ekf_update_held"),
}


def _systems(diagram):
    from pydrake.systems.framework import Diagram
    for system in diagram.GetSystems():
        yield system
        if isinstance(system, Diagram):
            yield from _systems(system)


def kernels_of(diagram) -> list:
    """Names (`KERNELS`) of the kernels the systems of ``diagram`` (nested
    diagrams included) call, in `KERNELS` order."""
    wanted = set()
    for system in _systems(diagram):
        cls = type(system)
        for klass in cls.__mro__:
            wanted.update(SYSTEM_KERNELS.get(f"{klass.__module__}.{klass.__qualname__}", ()))
    return [name for name in KERNELS if name in wanted]


def is_cached(name: str):
    """Whether kernel ``name`` is compiled in this process or in numba's cache
    for its argument types (None: numba's cache could not be read)."""
    kernel = KERNELS[name]
    try:
        d = kernel.dispatcher()
        sig = kernel.signature()
        if sig in d.overloads:
            return True
        cache = d._cache   # numba's FunctionCache: the index of what is on disk
        key = cache._index_key(sig, d.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:   # another numba's internals: compile_kernels just compiles
        return None


def compile_kernel(name: str):
    """Compile (or load from the cache) kernel ``name`` for its argument types."""
    kernel = KERNELS[name]
    kernel.dispatcher().compile(kernel.signature())


def any_missing(names=None) -> bool:
    """Whether any of ``names`` (default: every kernel of `KERNELS`) is known not
    to be cached (`is_cached` False)."""
    return any(is_cached(n) is False for n in (KERNELS if names is None else names))


class _Helper:
    """``python -m cmd_drake.kernel_cache NAMES...`` in a new session (no Ctrl-C
    from the terminal: this process ends it); `wait` returns the names it
    reported compiled."""

    def __init__(self, names, on_done):
        root = str(Path(__file__).resolve().parents[1])   # the folder holding cmd_drake/
        path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
        self.names = list(names)
        self.done = []
        self.proc = subprocess.Popen([sys.executable, "-m", "cmd_drake.kernel_cache", *names],
                                     stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True,
                                     env=dict(os.environ, PYTHONPATH=path),
                                     start_new_session=True)
        self._on_done = on_done
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            name = line.strip()
            if name in KERNELS:
                self.done.append(name)
                self._on_done(name)

    def wait(self) -> list:
        self.proc.wait()
        self._reader.join()
        self.proc.stdout.close()
        return list(self.done)

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.wait()


def compile_kernels(names, progress=None, workers=None) -> list:
    """Compile the kernels ``names`` that are not cached, before they are called.

    Parameters
    ----------
    names : list of str
        Kernels of `KERNELS` (e.g. `kernels_of` a built diagram).
    progress : callable, optional
        ``progress(missing)`` is called with the names to compile, before
        compiling, when there are any; it returns a callable that is called
        with each name once it is compiled (e.g. to advance a bar).
    workers : int, optional
        Processes compiling at once (default: 2 when the machine has 2 or more
        cores): the heaviest missing kernel (`Kernel.weight`) is compiled
        by a helper process, and a kernel that calls it (`Kernel.after`)
        after it.

    Returns
    -------
    list of str
        The kernels that were missing (compiled now).
    """
    cached = {n: is_cached(n) for n in names}
    # a kernel that only a cached kernel calls is not needed (the caller's code has it);
    # one whose cache cannot be read (None) is left to numba, as without this module
    missing = [n for n in names if cached[n] is False and not any(
        KERNELS[m].after == n and cached[m] for m in names)]
    if not missing:
        return []
    step = progress(list(missing)) if progress is not None else None
    lock = threading.Lock()

    def done(name):
        if step is not None:
            with lock:
                step(name)

    workers = (2 if (os.cpu_count() or 1) >= 2 else 1) if workers is None else workers
    helper = None
    if workers >= 2 and len(missing) >= 2:
        first = max(missing, key=lambda n: KERNELS[n].weight)
        try:
            helper = _Helper([first], done)
        except OSError:   # no second process: all here
            helper = None
    _WARMING[0] += 1
    try:
        for name in missing:
            if helper is not None and name in helper.names:
                continue
            after = KERNELS[name].after
            if helper is not None and after in helper.names:
                helper.wait()
            compile_kernel(name)
            done(name)
        if helper is not None:
            reported = helper.wait()
            for name in helper.names:
                compile_kernel(name)           # from the cache (or here if the helper failed)
                if name not in reported:
                    done(name)
            helper = None
    finally:
        _WARMING[0] -= 1
        if helper is not None:
            helper.kill()
    return missing


_WARMING = [0]   # > 0 while compile_kernels compiles (report_other_compiles is silent)


class report_other_compiles:
    """A context in which numba's compilation of a kernel outside `KERNELS`
    (called for the first time, not cached) prints one line naming it to
    ``file`` (default stderr); ``quiet`` prints nothing."""

    def __init__(self, file=None, quiet: bool = False):
        self.file, self.quiet = file, quiet
        self.names = []

    def __enter__(self):
        from numba.core import event

        outer = self
        self._depth = 0

        class _Listener(event.Listener):
            def on_start(self, ev):
                outer._depth += 1
                if outer._depth == 1 and not _WARMING[0]:
                    py = ev.data["dispatcher"].py_func
                    outer.names.append(py.__name__)
                    if not outer.quiet:
                        print(f"cmd-drake: compiling {py.__module__}.{py.__name__} (first run "
                              f"on this machine, cached afterwards)",
                              file=outer.file or sys.stderr, flush=True)

            def on_end(self, ev):
                outer._depth -= 1

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc):
        from numba.core import event
        event.unregister("numba:compile", self._listener)
        return False


def main(argv=None):
    """``python -m cmd_drake.kernel_cache NAME...``: compile the kernels and
    print each name once it is in the cache."""
    names = sys.argv[1:] if argv is None else argv
    for name in names:
        compile_kernel(name)
        print(name, flush=True)


if __name__ == "__main__":
    main()
