"""``cmd-drake compare SPEC.yaml --out DIR [--runs N] [--workers K] [--scheduler ADDRESS]
[--recycle-every N]``: the measured controller comparison (`cmd_drake.campaign.compare`).

Runs every cell's missing runs (so the same command resumes, and a larger
``--runs`` extends every cell), then writes each cell's ``report.md`` and
``DIR/comparison.md`` / ``DIR/comparison.csv`` (`compare_report`).  Bad input
(the spec, a flag, an ``--out`` that cannot be written, a cell folder
holding another campaign) is one line with exit status 2, before any run.
"""

import sys

from cmd_drake.validation import positive_int_argument


def add_parser(subparsers):
    """Add the ``compare`` subcommand to the CLI's subparsers."""
    p = subparsers.add_parser(
        "compare", help="the measured controller comparison (Table 8.1): a set of campaigns",
        description="Run the comparison SPEC.yaml (diagrams/campaigns/comparison.yaml): every "
                    "controller x task cell a campaign in DIR/<task>/<controller>/, then "
                    "DIR/comparison.md (Table 8.1 measured, next to the thesis' ranks) and "
                    "DIR/comparison.csv. The same command resumes; a larger --runs extends.")
    p.add_argument("spec", metavar="SPEC.yaml", help="the comparison spec")
    p.add_argument("--out", metavar="DIR", required=True, help="the comparison folder")
    p.add_argument("--runs", metavar="N", type=positive_int_argument, default=None,
                   help="runs per cell (default: the spec's 'runs')")
    p.add_argument("--workers", metavar="K", type=positive_int_argument, default=None,
                   help="local worker processes (default: every core; 1: in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on a Dask distributed cluster, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--recycle-every", metavar="N", type=positive_int_argument, default=None,
                   help="replace each worker process after N runs (default 200)")
    return p


def run(args) -> int:
    """Run the comparison (module docstring); 0 when every run was recorded."""
    from cmd_drake.campaign import execute
    from cmd_drake.campaign.command import available_cpus, check_cluster_flags
    from cmd_drake.campaign.compare import load_comparison, run_comparison
    from cmd_drake.campaign.compare_report import write_outputs
    from cmd_drake.fileio import check_output_dir
    check_cluster_flags(args, "comparison")
    comparison = load_comparison(args.spec, runs=args.runs)
    out = check_output_dir(args.out, "--out")
    client = execute.connect(args.scheduler) if args.scheduler is not None else None
    try:
        out.mkdir(parents=True, exist_ok=True)
        results = run_comparison(comparison, out, workers=args.workers or available_cpus(),
                                 client=client,
                                 recycle_every=args.recycle_every or execute.RECYCLE_EVERY)
    finally:
        if client is not None:
            client.close()
    md, csv_path, stats = write_outputs(comparison, results, out)
    for (task, controller), st in sorted(stats.items()):
        print(f"  {task:15s} {controller:13s} success {st['ok']}/{st['runs']}", file=sys.stdout)
    pending = [t for t, task in comparison.tasks.items() if task.pending]
    for t in pending:
        print(f"compare {comparison.name}: task {t} pending: {comparison.tasks[t].pending}")
    print(f"compare {comparison.name}: wrote {md}, {csv_path}")
    return 0
