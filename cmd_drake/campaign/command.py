"""``cmd-drake campaign SPEC.yaml --out DIR [--runs N] [--workers K]
[--scheduler ADDRESS] [--only k] [--recycle-every N]``.

Runs the spec's runs that ``DIR/results.jsonl`` does not hold yet (so the
same command resumes an interrupted campaign and a larger ``--runs``
extends it), then writes ``DIR/results.parquet``, ``DIR/report.md`` and
``DIR/plots/``.  ``--only k`` reruns run k alone in this process and writes
its full outputs and replay into ``DIR/runs/<k>/``, comparing its record
with the ledger's.

Bad input (the spec, a flag, an ``--out`` that cannot be written, a
scheduler that cannot be reached) is one line ``cmd-drake: error: ...`` with
exit status 2, before anything is written.
"""

import json
import os
import re
import sys
from pathlib import Path

from cmd_drake.campaign.spec import CampaignError

#: Record fields that depend on where and when a run ran, not on what it is
#: (``timing``: the controller's and solver's wall times, `metrics.split_timing`).
VOLATILE = ("wall_s", "worker", "traceback", "timing")


def add_arguments(parser, positive_int):
    """The ``cmd-drake campaign`` options on ``parser`` (``positive_int``: the CLI's
    argparse type for counts)."""
    parser.add_argument("spec", metavar="SPEC.yaml", help="the campaign spec "
                        "(diagrams/campaigns/*.yaml)")
    parser.add_argument("--out", metavar="DIR", required=True,
                        help="the campaign folder: results.jsonl, results.parquet, "
                             "report.md, plots/, runs/<k>/")
    parser.add_argument("--runs", metavar="N", type=positive_int, default=None,
                        help="number of runs (default: the spec's 'runs'); a larger N "
                             "extends an earlier campaign in DIR")
    parser.add_argument("--workers", metavar="K", type=positive_int, default=None,
                        help="local worker processes (default: every core)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run on a Dask distributed cluster, e.g. tcp://127.0.0.1:8786 "
                             "(dask scheduler; dask worker ADDRESS --nthreads 1)")
    parser.add_argument("--only", metavar="k", type=_index, default=None,
                        help="rerun run k alone and write its full outputs and replay "
                             "into DIR/runs/<k>/")
    parser.add_argument("--recycle-every", metavar="N", type=positive_int, default=None,
                        help="replace each worker process after N runs (default 200: a "
                             "built diagram is never freed in pydrake 1.51)")


def _index(text):
    import argparse
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a run index (an integer >= 0), "
                                         f"got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a run index (an integer >= 0), got {value}")
    return value


_ADDRESS = re.compile(r"^(tcp|tls)://[^\s/:]+(:\d{1,5})?$|^(tcp|tls)://\[[0-9a-fA-F:]+\](:\d{1,5})?$")


def check_cluster_flags(args, what: str = "campaign") -> None:
    """``--scheduler`` a ``tcp://host:port`` address and not given with
    ``--workers`` (one-line `CampaignError`; ``what`` names what the cluster runs)."""
    if args.scheduler is not None:
        if not _ADDRESS.match(args.scheduler):
            raise CampaignError(f"--scheduler: must be tcp://host:port (e.g. "
                                f"tcp://127.0.0.1:8786), got {args.scheduler!r}")
        if args.workers is not None:
            raise CampaignError(f"--workers: the cluster's workers run the {what}; give "
                                f"--workers or --scheduler, not both")


def _check_flags(args):
    check_cluster_flags(args)
    if args.only is not None:
        for flag, value in (("--scheduler", args.scheduler), ("--workers", args.workers),
                            ("--runs", args.runs)):
            if value is not None:
                raise CampaignError(f"{flag}: --only k reruns one run in this process; "
                                    f"drop {flag}")


def available_cpus() -> int:
    """The CPUs this process may run on (its affinity mask; at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def main(args) -> int:
    """Run ``cmd-drake campaign`` with the parsed ``args``; returns the exit status."""
    from cmd_drake.campaign.spec import load_campaign
    from cmd_drake.fileio import check_output_dir
    _check_flags(args)
    spec = load_campaign(args.spec, runs=args.runs)
    if args.only is not None and args.only >= spec.runs:
        raise CampaignError(f"--only: run {args.only} is beyond the spec's {spec.runs} runs "
                            f"(indices 0 to {spec.runs - 1})")
    out = check_output_dir(args.out, "--out")
    if args.only is not None:
        return _only(spec, out, args.only)
    return _campaign(spec, out, args)


def _campaign(spec, out: Path, args) -> int:
    from cmd_drake.campaign import execute, store
    from cmd_drake.campaign.report import wilson_interval, write_report
    if (out / store.IDENTITY_FILE).is_file():
        store.check_identity(out, spec, write=False)    # before connecting or building
    client = execute.connect(args.scheduler) if args.scheduler is not None else None
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = store.FolderLock(out)
        try:
            store.check_identity(out, spec, write=True)
            ledger = store.Ledger(out)
            if ledger.duplicates:
                print(f"cmd-drake: warning: {ledger.path} holds {ledger.duplicates} duplicate "
                      f"record(s); the first of each run is kept", file=sys.stderr)
            todo = [k for k in range(spec.runs) if k not in ledger.records]
            workers = max(1, min(args.workers or available_cpus(), len(todo)))
            where = (f"the Dask cluster at {args.scheduler}" if client is not None else
                     f"{workers} local worker process{'es' if workers > 1 else ''}")
            held = sum(1 for k in ledger.records if k < spec.runs)
            print(f"campaign {spec.name}: {spec.runs} runs, {held} recorded in {out}, "
                  f"{len(todo)} to run on {where}", flush=True)
            info = {"recorded": 0, "lost": [], "reasons": []}
            if todo:
                ledger.open()
                try:
                    info = execute.run_campaign(
                        spec, todo, ledger.append, workers=workers, client=client,
                        recycle_every=args.recycle_every or execute.RECYCLE_EVERY)
                except KeyboardInterrupt:
                    have = sum(1 for k in ledger.records if k < spec.runs)
                    print(f"campaign {spec.name}: {have} of {spec.runs} runs recorded in "
                          f"{ledger.path}; rerun the same command to resume", file=sys.stderr)
                    raise
                finally:
                    ledger.close()
            records = [r for k, r in ledger.records.items() if k < spec.runs]
            store.export_parquet(list(ledger.records.values()), out / store.PARQUET_FILE)
            extra = []
            if info["lost"]:
                extra.append(f"- {len(info['lost'])} run(s) lost with their workers this time "
                             f"(not recorded; rerun to complete): {info['lost'][:20]}")
            report = write_report(spec, records, out, requested=spec.runs, extra_lines=extra)
        finally:
            lock.release()
    finally:
        if client is not None:
            client.close()
    n = len(records)
    ok = sum(r["status"] == "ok" for r in records)
    lo, hi = wilson_interval(ok, n)
    rate = f"{ok}/{n} = {ok / n:.1%} (Wilson 95%: {lo:.1%} - {hi:.1%})" if n else "no runs"
    print(f"campaign {spec.name}: success {rate}; wrote {report}, {out / store.PARQUET_FILE}")
    if info["lost"]:
        why = "; ".join(info.get("reasons") or [])
        print(f"campaign {spec.name}: {len(info['lost'])} run(s) not recorded (lost with their "
              f"workers, or the cluster failed them: {why or 'no reason given'}); rerun the "
              f"same command to complete (after a code change, restart the dask scheduler and "
              f"workers)", file=sys.stderr)
        return 1
    return 0


def _comparable(record):
    return {k: v for k, v in record.items() if k not in VOLATILE}


def _only(spec, out: Path, k: int) -> int:
    """``--only k``: run k's outputs, record and replay are written into a
    temporary folder beside ``DIR/runs/<k>`` and moved in once all are
    written, so a failure leaves no part of them (nor a folder it created)."""
    import shutil
    import tempfile

    from cmd_drake.campaign import store
    from cmd_drake.campaign.execute import run_record, write_replay
    from cmd_drake.fileio import check_output_dir, write_atomically
    if (out / store.IDENTITY_FILE).is_file():
        store.check_identity(out, spec, write=False)
    run_dir = check_output_dir(out / "runs" / str(k), "--out")
    created = [p for p in (out, out / "runs") if not p.exists()]
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".run-{k}-", dir=run_dir.parent))
    done = False
    try:
        record, result = run_record(spec, k, out_dir=tmp)
        record = json.loads(store.dumps_record(record))     # as the ledger holds it
        if record["status"] == "error":
            print(f"cmd-drake: run {k} raised: {record['message']}", file=sys.stderr)
            print(record.get("traceback", ""), file=sys.stderr, end="")
            return 1
        write_atomically(tmp / "record.json", json.dumps(record, indent=2, sort_keys=True))
        write_replay(result.scenario, tmp)
        run_dir.mkdir(exist_ok=True)
        for f in sorted(tmp.iterdir()):
            os.replace(f, run_dir / f.name)
        done = True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if not done:
            for p in reversed(created):
                try:
                    p.rmdir()
                except OSError:
                    pass
    from cmd_drake.cli_common import format_summary
    print(f"run {k} of {spec.name}: {record['status']}"
          + (f" ({'; '.join(record['violations'])})" if record["violations"] else ""))
    print(f"  drawn: {json.dumps(record['params'], sort_keys=True)}")
    print(format_summary(result.summary))
    ledger_path = out / store.LEDGER_FILE
    if ledger_path.is_file():
        held = store.Ledger(out).records.get(k)
        if held is None:
            print(f"run {k} is not in {ledger_path} yet")
        elif _comparable(held) == _comparable(record):
            print(f"run {k}: the same record as in {ledger_path}")
        else:
            a, b = _comparable(held), _comparable(record)
            diff = sorted(x for x in set(a) | set(b) if a.get(x) != b.get(x))
            print(f"cmd-drake: warning: run {k} differs from its record in {ledger_path} "
                  f"({', '.join(diff)})", file=sys.stderr)
    print(f"wrote {run_dir}/: {', '.join(sorted(p.name for p in run_dir.iterdir()))}")
    return 0
