"""pytest's view of the unittest suite (the README's test command).

The tests are plain `unittest.TestCase` s; pytest runs them unchanged, and
pytest-xdist (``-n auto``) spreads them over the cores.  A class whose
``setUpClass`` builds an expensive shared fixture (a run, a campaign, a map's
regions) is kept on one worker (``--dist loadgroup``): spread over two, each
worker would build the fixture again.  Every other test is distributed on its
own.

On an empty numba cache (a fresh clone), the controller compiles the
kernels of `cmd_drake.kernel_cache.KERNELS` before the workers start, two at
a time, so that the workers load them instead of each compiling them.

Each worker (and every process a test starts) runs BLAS on one thread: two
workers on two cores already use them all, and OpenBLAS's idle threads spin
(``OPENBLAS_NUM_THREADS`` is read when numpy loads, after this file).

The plans, designs and admissible sets the tests compute are kept in the
checkout's own ``out/test-cache`` (`cmd_drake.disk_cache`; ``out/`` is ignored
by git), never in the user's ``~/.cache/cmd_drake``: a fresh clone starts
with it empty, as CI does, so what the suite finds there is what it made
(``CMD_DRAKE_CACHE`` set in the environment is respected).

Ctrl-C reaches every worker and the processes the tests start: a test run
started in the background of a non-interactive shell inherits SIGINT ignored
(POSIX), which the command line respects, so the interrupt tests would see
no interrupt; Python's own handler is installed instead (a child process then
starts with the default action).
"""

import os
import signal
import unittest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("CMD_DRAKE_CACHE", os.path.join(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__))), "out", "test-cache"))
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

import pytest


def _shares_a_fixture(cls) -> bool:
    own = getattr(cls, "setUpClass", None)
    return own is not None and getattr(own, "__func__", None) is not unittest.TestCase.setUpClass.__func__


#: Modules whose tests take longest (the suite's slowest tests, measured:
#: docs/api/guide/testing.md): scheduled first, so that the workers do not end
#: waiting for one of them.
SLOW_FIRST = ("test_progress", "test_navigation_certified", "test_campaign_runs",
              "test_navigation", "test_navigation_peer", "test_examples", "test_visualization",
              "test_analysis", "test_design_margin", "test_discrete_plant", "test_cli")


def pytest_collection_modifyitems(config, items):
    rank = {name: k for k, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.module.__name__.rpartition(".")[2],
                                         len(SLOW_FIRST)))   # stable: the rest in order
    for item in items:
        cls = getattr(item, "cls", None)
        if cls is not None and isinstance(cls, type) and issubclass(cls, unittest.TestCase) \
                and _shares_a_fixture(cls):
            item.add_marker(pytest.mark.xdist_group(f"{cls.__module__}.{cls.__qualname__}"))


def pytest_configure(config):
    if hasattr(config, "workerinput"):          # an xdist worker: the controller did it
        return
    from cmd_drake import kernel_cache
    if kernel_cache.any_missing():
        names = list(kernel_cache.KERNELS)
        print(f"conftest: {kernel_cache.COMPILING}: {', '.join(names)}", flush=True)
        kernel_cache.compile_kernels(names)
