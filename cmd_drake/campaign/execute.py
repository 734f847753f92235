"""Running a campaign's runs: one run in a worker, and the two engines.

`execute_run` is what a worker does for run k: draw, build the scenario
(with ``calibrate:``, identify the drawn robot first: `cmd_drake.campaign.calibrate`),
`cmd_drake.diagram.build` + `simulate`, judge; it never raises: an exception
becomes a record with ``status: error`` and its one-line message (plus the
traceback's last lines).  It is a plain function of ``(spec, k)``, so the
same record comes out of a local pool, a Dask worker or ``--only k``.

Engines (`run_campaign`):

* **local** (default): a ``ProcessPoolExecutor`` of K ``spawn``-ed worker
  processes (SIGINT ignored in them: the parent handles Ctrl-C).
* **Dask**: a ``distributed.Client`` on ``--scheduler tcp://host:port``; one
  task per run (``pure=False``).  The workers import this checkout's
  cmd_drake (start them from the repository with the same environment).

Either way only the parent writes the ledger, record by record as runs
finish (`cmd_drake.campaign.store.Ledger`).  Ctrl-C cancels what is queued
and loses the runs in flight only; a worker process that dies (killed, out
of memory) loses its run, which is not recorded and is run again by the
next invocation.  Dask recomputes a task lost with its worker by itself.

Memory: a Python LeafSystem with an input port is never freed in pydrake
1.51.1 (STYLE.md), so every built diagram stays in its worker, whatever the
run's length (the memory per build: benchmarks/BENCHMARKS.md, "Campaigns").
Worker processes are therefore recycled: the local pool is
replaced after ``recycle_every`` runs per worker (a new generation of
processes; the old one exits), and a Dask worker runs each run in a child
process of its own that is replaced after ``recycle_every`` runs
(`cmd_drake.campaign.child`; closing and restarting the Dask worker instead
lost results it still held).
"""

import os
import sys
import time
import traceback
from collections import deque

from cmd_drake.campaign.draws import draw_run, judge, metrics_from_summary, scenario_for_run, settled_metrics
from cmd_drake.campaign.spec import CampaignError, CampaignSpec
from cmd_drake.campaign.store import RECORD_FORMAT
from cmd_drake.metrics import split_timing

#: Default runs per worker process before it is replaced (see module docstring:
#: 200 EKF builds are ~280 MB).
RECYCLE_EVERY = 200

_BASE_CACHE = {}


def _base(spec: CampaignSpec):
    """The base scenario, loaded once per process per campaign."""
    key = spec.identity()
    if key not in _BASE_CACHE:
        _BASE_CACHE.clear()
        _BASE_CACHE[key] = spec.base_scenario()
    return _BASE_CACHE[key]


def _one_line(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def run_record(spec: CampaignSpec, k: int, *, out_dir=None):
    """``(record, RunResult or None)`` of run k; with ``out_dir`` the run's
    logs, plots and summary are written there too (`cmd_drake.runner.run_scenario`
    without the replay, whose visualiser would add integration steps at its
    frames: see `write_replay`)."""
    t0 = time.perf_counter()
    record = {"run": int(k), "format": RECORD_FORMAT}
    result = None
    try:
        draw = draw_run(spec, k)
        record["seed"] = draw.random_seed
        record["params"] = draw.to_json()
        scenario = scenario_for_run(spec, draw, _base(spec))
        if spec.calibrate is not None:
            from cmd_drake.campaign.calibrate import calibrate_scenario
            scenario, record["calibration"] = calibrate_scenario(spec, scenario,
                                                                 draw.random_seed)
        if out_dir is None:
            from cmd_drake.diagram import build, simulate
            result = simulate(build(scenario))
        else:
            from cmd_drake.runner import run_scenario
            result = run_scenario(scenario, out_dir=out_dir, replay=False, mcap=False)
        metrics = metrics_from_summary(result.summary)
        metrics.update(settled_metrics(result, spec.success.settle_s))
        if "calibration" in record:   # 1: the robot could not identify itself (nominal model)
            metrics["calibration_fallback"] = int(record["calibration"]["status"] != "identified")
        timing = dict(result.timing, **split_timing(metrics))   # wall times: volatile
        status, violations = judge(spec, metrics)
        record.update(status=status, violations=violations, message=None, metrics=metrics,
                      timing=timing)
    except Exception as e:
        tb = traceback.format_exception(type(e), e, e.__traceback__)
        record.update(status="error", violations=[], metrics={}, timing={},
                      message=f"{type(e).__name__}: {_one_line(e)}",
                      traceback="".join(tb[-6:]))
        record.setdefault("seed", None)
        record.setdefault("params", None)
    record["wall_s"] = time.perf_counter() - t0
    record["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    return record, result


def write_replay(scenario, out_dir) -> str:
    """``out_dir/replay.html`` of ``scenario``, from a second run with the
    meshcat visualiser.  Its 30 fps frames split the fixed 2 ms steps, so
    this run differs from the recorded one by rounding: the logs, plots and
    record come from the exact run, the replay from this one."""
    import shutil
    import tempfile
    from pathlib import Path

    from cmd_drake.runner import run_scenario
    out_dir = Path(out_dir)
    tmp = Path(tempfile.mkdtemp(prefix=".replay-", dir=out_dir.parent))
    try:
        files = run_scenario(scenario, out_dir=tmp / "run", plots=False, mcap=False).files
        os.replace(files["replay"], out_dir / "replay.html")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return str(out_dir / "replay.html")


def execute_run(spec: CampaignSpec, k: int) -> dict:
    """Run k's record (never raises; module docstring)."""
    return run_record(spec, k)[0]


def execute_run_in_child(spec: CampaignSpec, k: int, recycle_every: int) -> dict:
    """The Dask task: `execute_run` in this worker thread's child process,
    which is replaced after ``recycle_every`` runs (`cmd_drake.campaign.child`)."""
    from cmd_drake.campaign.child import run_in_child
    return run_in_child(spec, k, recycle_every)


def ignore_sigint():
    """Ignore SIGINT in this process (a worker: the parent handles Ctrl-C)."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class Progress:
    """A tqdm bar with runs done, failures by kind and the ETA on a terminal;
    elsewhere (a log, CI) one plain line per tenth of the runs."""

    def __init__(self, total: int, name: str, enabled=None):
        from tqdm import tqdm
        self.counts = {"fell": 0, "limit_violated": 0, "error": 0}
        self.total, self.done, self.name = total, 0, name
        self.t0 = time.monotonic()
        self.tty = sys.stderr.isatty() if enabled is None else bool(enabled)
        self.bar = tqdm(total=total, desc=name, unit="run", dynamic_ncols=True,
                        disable=not self.tty, file=sys.stderr, smoothing=0.1)

    def _failed(self) -> str:
        c = self.counts
        return (f"failed {sum(c.values())} (fell {c['fell']}, limit {c['limit_violated']}, "
                f"error {c['error']})")

    def update(self, record):
        if record["status"] in self.counts:
            self.counts[record["status"]] += 1
        self.done += 1
        self.bar.set_postfix_str(self._failed(), refresh=False)
        self.bar.update(1)
        step = max(1, self.total // 10)
        if not self.tty and (self.done % step == 0 or self.done == self.total):
            elapsed = time.monotonic() - self.t0
            eta = elapsed / self.done * (self.total - self.done)
            print(f"{self.name}: {self.done}/{self.total} runs, {self._failed()}, "
                  f"{elapsed:.0f} s, ETA {eta:.0f} s", file=sys.stderr, flush=True)

    def close(self):
        self.bar.close()


def run_campaign(spec: CampaignSpec, todo, sink, *, workers: int = 1, client=None,
                 recycle_every: int = RECYCLE_EVERY, progress=None) -> dict:
    """Run the indices ``todo`` on the local pool of ``workers`` processes, or
    on the Dask cluster of ``client`` (`connect`), and pass each record to
    ``sink`` as it arrives.  Returns ``{"recorded": n, "lost": [indices not
    recorded]}``.  KeyboardInterrupt propagates after the queued runs are
    cancelled."""
    todo = list(todo)
    bar = Progress(len(todo), spec.name, progress)
    try:
        if client is not None:
            return _run_dask(spec, todo, sink, bar, client, recycle_every)
        return _run_local(spec, todo, sink, bar, workers, recycle_every)
    finally:
        bar.close()


def _emit(sink, bar, record):
    sink(record)
    bar.update(record)


# ----------------------------------------------------------------------------
# Local process pool
# ----------------------------------------------------------------------------
def _new_pool(workers):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=ignore_sigint)


def _stop_pool(pool, kill: bool):
    pool.shutdown(wait=not kill, cancel_futures=True)
    if kill:
        for p in list((getattr(pool, "_processes", None) or {}).values()):
            try:
                p.terminate()
            except Exception:
                pass


def _run_local(spec, todo, sink, bar, workers, recycle_every):
    """Generations of K processes, each taking at most K * recycle_every runs;
    at most 2 K runs in flight (Ctrl-C loses only those)."""
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool
    queue = deque(todo)
    recorded, breaks, lost = 0, 0, []
    per_generation = workers * recycle_every if recycle_every else float("inf")
    pool, submitted, in_flight = _new_pool(workers), 0, {}
    try:
        while queue or in_flight:
            while queue and len(in_flight) < 2 * workers and submitted < per_generation:
                k = queue.popleft()
                in_flight[pool.submit(execute_run, spec, k)] = k
                submitted += 1
            if not in_flight:             # this generation has done its share
                _stop_pool(pool, kill=False)
                pool, submitted = _new_pool(workers), 0
                continue
            done, _ = wait(list(in_flight), timeout=1.0, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                k = in_flight.pop(fut)
                try:
                    record = fut.result()
                except BrokenProcessPool:
                    broken = True
                    queue.appendleft(k)
                    continue
                _emit(sink, bar, record)
                recorded += 1
            if broken:
                # A worker died: every run in flight is lost with the pool.
                breaks += 1
                for k in in_flight.values():
                    queue.appendleft(k)
                in_flight.clear()
                _stop_pool(pool, kill=True)
                if breaks >= 3:
                    lost = sorted(queue)
                    raise CampaignError(f"worker processes died {breaks} times (out of "
                                        f"memory?); {recorded} runs recorded this time; rerun "
                                        f"the same command to resume")
                pool, submitted = _new_pool(workers), 0
    except BaseException:
        _stop_pool(pool, kill=True)
        raise
    _stop_pool(pool, kill=False)
    return {"recorded": recorded, "lost": lost, "reasons": []}


# ----------------------------------------------------------------------------
# Dask distributed
# ----------------------------------------------------------------------------
def _probe_tcp(scheduler: str, timeout_s: float):
    """Fail fast (one line) when nothing listens at a tcp:// address
    (distributed itself retries until its timeout)."""
    import socket
    from urllib.parse import urlsplit
    parts = urlsplit(scheduler)
    if parts.scheme != "tcp":
        return
    try:
        host, port = parts.hostname, parts.port or 8786
    except ValueError as e:
        raise CampaignError(f"--scheduler {scheduler}: {_one_line(e)}") from None
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as e:
        raise CampaignError(f"--scheduler {scheduler}: cannot connect "
                            f"({e.strerror or _one_line(e)})") from None


def connect(scheduler: str, timeout_s: float = 10.0, workers_timeout_s: float = 60.0):
    """A ``distributed.Client`` on ``scheduler`` once at least one worker has
    joined (`CampaignError`, one line, if the scheduler cannot be reached
    within ``timeout_s`` or no worker joins within ``workers_timeout_s``)."""
    import logging
    try:
        from distributed import Client
    except ImportError:
        raise CampaignError("--scheduler: needs Dask's distributed (pip install "
                            "'dask[distributed]')") from None
    logging.getLogger("distributed").setLevel(logging.ERROR)
    _probe_tcp(scheduler, timeout_s)
    try:
        client = Client(scheduler, timeout=timeout_s)
    except Exception as e:
        raise CampaignError(f"--scheduler {scheduler}: cannot connect ({_one_line(e)})") \
            from None
    try:
        client.wait_for_workers(1, timeout=workers_timeout_s)
    except Exception:
        client.close()
        raise CampaignError(f"--scheduler {scheduler}: no worker joined within "
                            f"{workers_timeout_s:g} s (start one: dask worker {scheduler})") \
            from None
    return client


def _run_dask(spec, todo, sink, bar, client, recycle_every):
    import uuid

    from distributed import as_completed
    token = uuid.uuid4().hex[:8]
    recorded, lost, reasons = 0, [], {}
    futures = {}
    try:
        for k in todo:
            fut = client.submit(execute_run_in_child, spec, k, recycle_every, pure=False,
                                key=f"cmd_drake-{spec.name}-run-{k}-{token}")
            futures[fut.key] = (fut, k)
        for fut in as_completed([f for f, _ in futures.values()]):
            _, k = futures.pop(fut.key)
            try:
                record = fut.result()
            except Exception as e:          # lost with its worker (KilledWorker, ChildDied), or
                lost.append(k)              # the cluster cannot unpickle the task: not recorded
                reasons.setdefault(f"{type(e).__name__}: {_one_line(e)}"[:300], k)
                continue
            finally:
                fut.release()
            _emit(sink, bar, record)
            recorded += 1
    except BaseException:
        client.cancel([f for f, _ in futures.values()], force=True)
        raise
    return {"recorded": recorded, "lost": sorted(lost), "reasons": list(reasons)}
