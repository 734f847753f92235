"""Process settings of the simulating commands: one BLAS thread, Drake's log.

`single_blas_thread` limits every BLAS library loaded in the process (numpy's
OpenBLAS, and scipy's if it is loaded) to one thread with threadpoolctl, and sets
``OPENBLAS_NUM_THREADS`` (and the like) for the libraries loaded later and the
child processes the command starts, unless the user set them.  The runs' matrices are small (8 to 12
states): a second BLAS thread gains nothing, and OpenBLAS's idle worker keeps
spinning after each controller design and takes the second core from the
simulation (benchmarks/BENCHMARKS.md, "First run and main job").

`drake_log_level` keeps Drake's log (the ``drake`` Python logger, which pydrake
feeds from the C++ ``spdlog`` and whose level it passes back to it) at
WARNING unless ``verbose``, so INFO lines such as the GCS solver's reach the
terminal only when asked for (``-v``).
"""

import contextlib
import logging
import os

#: The thread-count variables of the BLAS/OpenMP libraries a child process may load.
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


def limit_blas_threads():
    """Limit the BLAS libraries loaded now (numpy's and scipy's) to one thread, for
    the rest of the process, and default the children's to one.  Returns the
    threadpoolctl limiter (``restore_original_limits()`` undoes it), or None
    when threadpoolctl finds nothing to limit."""
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    import numpy  # noqa: F401  (its OpenBLAS)

    # scipy's own OpenBLAS, if the run loads it later, reads the variable set
    # above when it loads (importing it here only for the limit costs ~0.25 s)
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=1, user_api="blas")


@contextlib.contextmanager
def single_blas_thread():
    """`limit_blas_threads` for the duration of the ``with`` block (the limits
    and the environment restored afterwards)."""
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    limiter = limit_blas_threads()
    try:
        yield limiter
    finally:
        if limiter is not None:
            limiter.restore_original_limits()
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@contextlib.contextmanager
def drake_log_level(verbose: bool = False):
    """Drake's log at WARNING (INFO too with ``verbose``) for the ``with`` block."""
    import pydrake.common  # noqa: F401  (its import sets the logger's level: set it after)
    logger = logging.getLogger("drake")
    previous = logger.level
    logger.setLevel(logging.INFO if verbose else logging.WARNING)
    root = logging.getLogger()
    added = []
    if verbose and not logger.hasHandlers():   # Python's last resort shows WARNING only
        before = list(root.handlers)
        logging.basicConfig()                   # ``INFO:drake:...`` on stderr
        added = [h for h in root.handlers if h not in before]
    try:
        yield logger
    finally:
        logger.setLevel(previous)
        for handler in added:
            root.removeHandler(handler)
