"""Runs in a child process, recycled every N runs (for Dask workers).

A Dask worker keeps its process for its whole life, and every diagram built
in it stays there (pydrake 1.51.1 never frees a Python LeafSystem with an
input port; the memory per build is in benchmarks/BENCHMARKS.md,
"Campaigns").  Closing a worker to recycle it loses results it still holds
(Dask reschedules them and some are lost), so instead each worker thread
runs its runs in a child process
of its own (`ChildRunner`: ``python -m cmd_drake.campaign.child``, pickled
``(spec, k)`` in on stdin, the pickled record out on stdout), replaced
after ``recycle_every`` runs.  The worker itself never builds a diagram.

A child that dies mid-run (killed, out of memory) raises `ChildDied` in the
task: the run is not recorded, and runs again on the next invocation.
"""

import os
import pickle
import signal
import subprocess
import sys
import threading
from pathlib import Path

_HEADER = 8


class ChildDied(RuntimeError):
    """The child process running a run exited before answering."""


def _send(stream, obj):
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(len(data).to_bytes(_HEADER, "little") + data)
    stream.flush()


def _receive(stream):
    header = stream.read(_HEADER)
    if len(header) < _HEADER:
        return None
    n = int.from_bytes(header, "little")
    data = stream.read(n)
    if len(data) < n:
        return None
    return pickle.loads(data)


def _child_env(**extra):
    """The environment of a child: this one's, one BLAS thread unless set
    (`cmd_drake.runtime`), and ``extra``."""
    from cmd_drake.runtime import THREAD_VARIABLES
    return {**{name: "1" for name in THREAD_VARIABLES}, **os.environ, **extra}


class ChildRunner:
    """One child process for one worker thread; `run` sends it a run."""

    def __init__(self, recycle_every: int):
        self.recycle_every = recycle_every
        self.proc = None
        self.runs = 0

    def _start(self):
        import cmd_drake
        root = str(Path(cmd_drake.__file__).resolve().parents[1])
        path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
        self.proc = subprocess.Popen([sys.executable, "-m", "cmd_drake.campaign.child"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     env=_child_env(PYTHONPATH=path, MPLBACKEND="Agg"))
        self.runs = 0

    def stop(self):
        if self.proc is not None:
            try:
                self.proc.stdin.close()
                self.proc.wait(timeout=10)
            except Exception:
                self.proc.kill()
            self.proc = None

    def run(self, spec, k: int) -> dict:
        if self.proc is not None and self.recycle_every and self.runs >= self.recycle_every:
            self.stop()
        if self.proc is None:
            self._start()
        try:
            _send(self.proc.stdin, (spec, k))
            record = _receive(self.proc.stdout)
        except (BrokenPipeError, OSError):
            record = None
        if record is None:
            code = self.proc.poll()
            self.proc.kill()
            self.proc = None
            raise ChildDied(f"run {k}: its process died (exit code {code})")
        self.runs += 1
        return record


_LOCAL = threading.local()
_RUNNERS = []


def run_in_child(spec, k: int, recycle_every: int) -> dict:
    """Run k in this thread's child process (started or replaced as needed)."""
    runner = getattr(_LOCAL, "runner", None)
    if runner is None:
        runner = _LOCAL.runner = ChildRunner(recycle_every)
        _RUNNERS.append(runner)
        if len(_RUNNERS) == 1:
            import atexit
            atexit.register(lambda: [r.stop() for r in _RUNNERS])
    runner.recycle_every = recycle_every
    return runner.run(spec, k)


def main():
    """The child's loop: (spec, k) in, record out, until stdin closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    protocol = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())   # prints go to stderr, not the pipe
    from cmd_drake.campaign.execute import execute_run
    stdin = sys.stdin.buffer
    while True:
        job = _receive(stdin)
        if job is None:
            return
        spec, k = job
        _send(protocol, execute_run(spec, k))


if __name__ == "__main__":
    main()
