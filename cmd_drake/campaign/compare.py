"""The measured controller comparison (thesis ch. 8, Table 8.1): a set of campaigns.

A comparison spec (``diagrams/campaigns/comparison.yaml``) names controllers
(the columns), tasks and the rows of Table 8.1.  Each task gives its base
scenario per controller (``scenario: comparison/{controller}_task.yaml``)
and the campaign sections of a campaign spec (`cmd_drake.campaign.spec`:
``random_seed``, ``initial_state``, ``mismatch``, ``vary``, ``faults``,
``pushes``, ``success``, ``overrides``); a controller that cannot do a task
in this codebase is listed under ``not_applicable`` with the reason, and a
task whose machinery is missing is ``pending`` with the reason.  Every
other (task, controller) pair is a *cell*: one campaign, seeded with the
comparison's ``seed`` (so every controller meets the same draws on a task),
with ``runs`` runs.

`load_comparison` checks the whole spec, generating and loading every
cell's campaign spec (`load_campaign`: a bad section fails before anything
is written, one line naming ``tasks.<task>``).  `run_comparison` writes each
cell's spec to ``DIR/<task>/<controller>/spec.yaml`` and runs it into that
folder through the campaign layer (`store`: identity, ledger, lock;
`execute`: a record per run), so a cell resumes, extends with ``--runs`` and
replays run k with ``cmd-drake campaign DIR/<task>/<controller>/spec.yaml
--out DIR/<task>/<controller> --only k``.  Engines: one local process pool
shared by every cell (runs submitted cell by cell, so a worker rarely
changes base scenario and keeps its cached plans and designs; processes
replaced after ``recycle_every`` runs), the calling process itself for
``workers == 1`` and at most ``recycle_every`` runs (more: one recycled
worker process, since a built diagram is never freed), or a Dask cluster
(`execute.run_campaign` per cell).  The tables come from the ledgers (`cmd_drake.campaign.compare_report`).
"""

import dataclasses
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

from cmd_drake.campaign.spec import CampaignError, check_integer, check_keys, check_mapping, read_spec_yaml

#: Campaign sections a task may give (those of `cmd_drake.campaign.spec`).
CAMPAIGN_SECTIONS = ("overrides", "random_seed", "initial_state", "mismatch", "vary", "faults",
                     "pushes", "success")

_TOP = ("name", "description", "runs", "seed", "controllers", "tasks", "table")
_TASK = ("label", "scenario", "campaign", "not_applicable", "pending")
_ROW = ("criterion", "metric", "task", "better", "thesis", "note")


@dataclass
class Task:
    """One task: its base scenario template, campaign sections, the
    controllers it does not apply to (name -> reason) or why it is pending."""

    name: str
    label: str
    scenario: Optional[str] = None
    campaign: dict = field(default_factory=dict)
    not_applicable: Dict[str, str] = field(default_factory=dict)
    pending: Optional[str] = None


@dataclass
class TableRow:
    """A row of Table 8.1: ``criterion`` ranked by ``metric`` on ``tasks``
    (``success_rate`` pools its tasks), ``better`` lower or higher;
    ``thesis``: controller -> the thesis' rank; ``note``: printed under it."""

    criterion: str
    metric: str
    tasks: List[str]
    better: str
    thesis: Dict[str, int] = field(default_factory=dict)
    note: str = ""


@dataclass
class Cell:
    """A (task, controller) pair: ``status`` ``run`` (with its loaded
    ``spec`` and the absolute path of its ``base`` scenario), ``n/a`` or
    ``pending`` (``reason``)."""

    task: str
    controller: str
    status: str
    reason: str = ""
    spec: object = None
    base: str = ""

    def folder(self, out: Path) -> Path:
        """The cell's campaign folder under the comparison's ``out``."""
        return Path(out) / self.task / self.controller


@dataclass
class Comparison:
    """A loaded, checked comparison spec (module docstring)."""

    name: str
    source: str
    description: str
    runs: int
    seed: int
    controllers: Dict[str, dict]
    tasks: Dict[str, Task]
    table: List[TableRow]
    cells: List[Cell] = field(default_factory=list)

    def cell(self, task: str, controller: str) -> Cell:
        """The `Cell` of ``(task, controller)``."""
        for c in self.cells:
            if c.task == task and c.controller == controller:
                return c
        raise KeyError((task, controller))


def _text(value, where, empty_ok=False) -> str:
    if value is None and empty_ok:
        return ""
    if not isinstance(value, str) or not value.strip():
        raise CampaignError(f"{where}: must be text, got {value!r}")
    return " ".join(value.split())


def _name(value, where) -> str:
    if not isinstance(value, str) or not value or not all(c.isalnum() or c == "_" for c in value):
        raise CampaignError(f"{where}: must be a name of letters, digits and _, got {value!r}")
    return value


def load_comparison(path, *, runs: Optional[int] = None) -> Comparison:
    """Load and check a comparison spec and every cell's campaign (module
    docstring).  Raises `CampaignError` (one line ``<spec>: <field>: ...``)."""
    source = str(path)
    raw = read_spec_yaml(path)
    try:
        if not isinstance(raw, dict):
            raise CampaignError("the document must be a mapping (name, controllers, tasks, "
                                "table)")
        comparison = _from_dict(raw, source)
        if runs is not None:
            comparison.runs = check_integer(runs, "--runs", lo=1)
        comparison.cells = _cells(comparison, Path(path).resolve().parent)
    except CampaignError as e:
        message = str(e)
        raise CampaignError(message if message.startswith(("--", source)) else
                            f"{source}: {message}") from None
    return comparison


def _from_dict(raw: dict, source: str) -> Comparison:
    check_keys(raw, _TOP, "")
    for key in ("name", "controllers", "tasks"):
        if raw.get(key) is None:
            raise CampaignError(f"{key}: missing required field")
    name = _name(raw["name"], "name")
    controllers = {}
    for c, entry in check_mapping(raw["controllers"], "controllers", empty_ok=False).items():
        _name(c, f"controllers.{c}")
        entry = check_mapping(entry, f"controllers.{c}")
        check_keys(entry, ("label", "thesis"), f"controllers.{c}")
        controllers[c] = {"label": _text(entry.get("label", c), f"controllers.{c}.label"),
                          "thesis": _text(entry.get("thesis"), f"controllers.{c}.thesis",
                                          empty_ok=True)}
    if not controllers:
        raise CampaignError("controllers: name at least one controller")
    tasks = {}
    for t, entry in check_mapping(raw["tasks"], "tasks", empty_ok=False).items():
        tasks[t] = _task(_name(t, f"tasks.{t}"), check_mapping(entry, f"tasks.{t}"), controllers)
    if not tasks:
        raise CampaignError("tasks: name at least one task")
    rows = raw.get("table") or []
    if not isinstance(rows, list):
        raise CampaignError(f"table: must be a list of rows, got {rows!r}")
    table = [_row(check_mapping(r, f"table[{i}]", empty_ok=False), f"table[{i}]", controllers, tasks)
             for i, r in enumerate(rows)]
    comparison = Comparison(name=name, source=source,
                            description=_text(raw.get("description"), "description",
                                              empty_ok=True),
                            runs=20, seed=0, controllers=controllers, tasks=tasks, table=table)
    if "runs" in raw:
        comparison.runs = check_integer(raw["runs"], "runs", lo=1)
    if "seed" in raw:
        comparison.seed = check_integer(raw["seed"], "seed", lo=0, hi=2 ** 63)
    return comparison


def _task(name, raw, controllers) -> Task:
    where = f"tasks.{name}"
    check_keys(raw, _TASK, where)
    task = Task(name=name, label=_text(raw.get("label", name), f"{where}.label"))
    if raw.get("pending") is not None:
        task.pending = _text(raw["pending"], f"{where}.pending")
        return task
    if raw.get("scenario") is None:
        raise CampaignError(f"{where}.scenario: missing (or give pending: <reason>)")
    task.scenario = _text(raw["scenario"], f"{where}.scenario")
    task.campaign = dict(check_mapping(raw.get("campaign"), f"{where}.campaign"))
    check_keys(task.campaign, CAMPAIGN_SECTIONS, f"{where}.campaign")
    na = check_mapping(raw.get("not_applicable"), f"{where}.not_applicable")
    for c, reason in na.items():
        if c not in controllers:
            raise CampaignError(f"{where}.not_applicable.{c}: not one of the controllers "
                                f"({', '.join(controllers)})")
        task.not_applicable[c] = _text(reason, f"{where}.not_applicable.{c}")
    return task


def _row(raw, where, controllers, tasks) -> TableRow:
    from cmd_drake.campaign.compare_report import RANKABLE
    check_keys(raw, _ROW, where)
    for key in ("criterion", "metric", "task"):
        if raw.get(key) is None:
            raise CampaignError(f"{where}.{key}: missing required field")
    metric = raw["metric"]
    if metric not in RANKABLE:
        raise CampaignError(f"{where}.metric: must be one of {', '.join(RANKABLE)}, "
                            f"got {metric!r}")
    row_tasks = raw["task"] if isinstance(raw["task"], list) else [raw["task"]]
    for t in row_tasks:
        if t not in tasks:
            raise CampaignError(f"{where}.task: {t!r} is not one of the tasks "
                                f"({', '.join(tasks)})")
    if len(row_tasks) != 1 and metric != "success_rate":
        raise CampaignError(f"{where}.task: only success_rate pools several tasks; give one "
                            f"task for {metric}")
    better = raw.get("better", "lower")
    if better not in ("lower", "higher"):
        raise CampaignError(f"{where}.better: must be lower or higher, got {better!r}")
    thesis = check_mapping(raw.get("thesis"), f"{where}.thesis")
    for c, r in thesis.items():
        if c not in controllers:
            raise CampaignError(f"{where}.thesis.{c}: not one of the controllers")
        check_integer(r, f"{where}.thesis.{c}", lo=1)
    return TableRow(criterion=_text(raw["criterion"], f"{where}.criterion"), metric=metric,
                    tasks=list(row_tasks), better=better, thesis=dict(thesis),
                    note=_text(raw.get("note"), f"{where}.note", empty_ok=True))


def campaign_text(comparison: Comparison, task: Task, controller: str, base: str) -> str:
    """The YAML of a cell's campaign spec, ``base`` the path of its base
    scenario as the spec file should name it (comments say where it came from)."""
    import yaml
    doc = {"name": f"{comparison.name}-{task.name}-{controller}",
           "description": f"{comparison.name}: {comparison.controllers[controller]['label']} on "
                          f"{task.label}",
           "base": base, "runs": comparison.runs, "seed": comparison.seed}
    doc.update(task.campaign)
    return (f"# Generated by cmd-drake compare from {comparison.source} (task {task.name}, "
            f"controller {controller}); edit that file, not this one.\n"
            + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100))


def _cells(comparison: Comparison, folder: Path) -> List[Cell]:
    """Every cell, each runnable one's campaign generated and loaded (checked)."""
    from cmd_drake.campaign.spec import load_campaign
    from cmd_drake.fileio import write_atomically
    cells = []
    with tempfile.TemporaryDirectory(prefix="cmd-drake-compare-") as tmp:
        for t, task in comparison.tasks.items():
            for c in comparison.controllers:
                if task.pending is not None:
                    cells.append(Cell(t, c, "pending", task.pending))
                    continue
                if c in task.not_applicable:
                    cells.append(Cell(t, c, "n/a", task.not_applicable[c]))
                    continue
                base = str((folder / task.scenario.replace("{controller}", c)).resolve())
                text = campaign_text(comparison, task, c, base)
                path = write_atomically(Path(tmp) / f"{t}-{c}.yaml", text)
                try:
                    spec = load_campaign(path, runs=comparison.runs)
                except CampaignError as e:
                    message = str(e)
                    if message.startswith(str(path)):
                        message = message[len(str(path)):].lstrip(": ")
                    raise CampaignError(f"tasks.{t} (controller {c}): {message}") from None
                cells.append(Cell(t, c, "run", spec=spec, base=base))
    return cells


# ----------------------------------------------------------------------------
# Running
# ----------------------------------------------------------------------------
class _Open:
    """A cell being written: its folder's lock and ledger."""

    def __init__(self, comparison: Comparison, cell: Cell, out: Path):
        import os

        from cmd_drake.campaign import store
        from cmd_drake.fileio import write_atomically
        folder = cell.folder(out)
        folder.mkdir(parents=True, exist_ok=True)
        self.lock = store.FolderLock(folder)
        try:
            spec_path = folder / "spec.yaml"
            base = os.path.relpath(cell.base, folder.resolve())   # a folder that can move
            write_atomically(spec_path, campaign_text(comparison, comparison.tasks[cell.task],
                                                      cell.controller, base))
            cell.spec = dataclasses.replace(cell.spec, source=str(spec_path))
            store.check_identity(folder, cell.spec, write=True)
            self.ledger = store.Ledger(folder)
        except BaseException:
            self.lock.release()
            raise
        self.cell, self.folder = cell, folder
        self.todo = [k for k in range(cell.spec.runs) if k not in self.ledger.records]

    def records(self):
        return [r for k, r in sorted(self.ledger.records.items()) if k < self.cell.spec.runs]

    def close(self):
        self.ledger.close()
        self.lock.release()


def run_comparison(comparison: Comparison, out, *, workers: int = 1, client=None,
                   recycle_every: int = 200, progress=None) -> dict:
    """Run every cell's missing runs into ``out`` and write each cell's
    ``results.parquet`` and ``report.md``.  Returns ``{(task, controller):
    [records]}`` of the runnable cells.  KeyboardInterrupt propagates (the
    finished runs are in the ledgers)."""
    from cmd_drake.campaign import store
    from cmd_drake.campaign.report import write_report
    out = Path(out)
    runnable = [c for c in comparison.cells if c.status == "run"]
    for cell in runnable:             # refuse a folder of another campaign before any run
        if (cell.folder(out) / store.IDENTITY_FILE).is_file():
            spec = dataclasses.replace(cell.spec, source=str(cell.folder(out) / "spec.yaml"))
            store.check_identity(cell.folder(out), spec, write=False)
    opened = []
    try:
        for cell in runnable:
            opened.append(_Open(comparison, cell, out))
        total = sum(len(o.todo) for o in opened)
        where = ("the Dask cluster" if client is not None else
                 "this process" if _here(workers, total, recycle_every)
                 else f"{workers} local worker process" + ("es" if workers > 1 else ""))
        print(f"compare {comparison.name}: {len(opened)} campaigns x {comparison.runs} runs, "
              f"{total} to run on {where}", flush=True)
        lost = []
        if total:
            for o in opened:
                o.ledger.open()
            try:
                lost = _execute(opened, total, comparison.name, workers, client, recycle_every,
                                progress)
            except KeyboardInterrupt:
                have = sum(len(o.records()) for o in opened)
                print(f"compare {comparison.name}: {have} of {len(opened) * comparison.runs} "
                      f"runs recorded under {out}; rerun the same command to resume",
                      file=sys.stderr)
                raise
        results = {}
        for o in opened:
            o.ledger.close()
            store.export_parquet(list(o.ledger.records.values()), o.folder / store.PARQUET_FILE)
            records = o.records()
            extra = [f"- a cell of the comparison `{comparison.source}` (task "
                     f"`{o.cell.task}`, controller `{o.cell.controller}`)"]
            write_report(o.cell.spec, records, o.folder, requested=o.cell.spec.runs,
                         extra_lines=extra)
            results[(o.cell.task, o.cell.controller)] = records
        if lost:
            raise CampaignError(f"{len(lost)} run(s) were lost with their workers (not "
                                f"recorded); rerun the same command to complete")
        return results
    finally:
        for o in opened:
            o.close()


def _here(workers, total, recycle_every) -> bool:
    """Whether the runs go to this process: one worker and no more runs than
    ``recycle_every`` (more go to one recycled process: a built diagram is never freed)."""
    return workers == 1 and (not recycle_every or total <= recycle_every)


def _execute(opened, total, name, workers, client, recycle_every, progress):
    """Run every opened cell's todo; returns the runs lost (``(task, controller, k)``)."""
    from cmd_drake.campaign import execute
    lost = []
    if client is not None:
        for o in opened:
            if o.todo:
                info = execute.run_campaign(o.cell.spec, o.todo, o.ledger.append, client=client,
                                            recycle_every=recycle_every, progress=progress)
                lost += [(o.cell.task, o.cell.controller, k) for k in info["lost"]]
        return lost
    bar = execute.Progress(total, name, progress)
    try:
        if _here(workers, total, recycle_every):
            for o in opened:
                for k in o.todo:
                    record = execute.execute_run(o.cell.spec, k)
                    o.ledger.append(record)
                    bar.update(record)
        else:
            _run_pool(opened, workers, recycle_every, bar)
    finally:
        bar.close()
    return lost


def _run_pool(opened, workers, recycle_every, bar):
    """One spawn-ed process pool for every cell, at most ``2 workers`` runs in
    flight, submitted cell by cell; each process replaced after
    ``recycle_every`` runs."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from cmd_drake.campaign.execute import execute_run, ignore_sigint
    queue = [(o, k) for o in opened for k in o.todo]
    queue.reverse()
    pool = ProcessPoolExecutor(max_workers=workers, initializer=ignore_sigint,
                               mp_context=multiprocessing.get_context("spawn"),
                               max_tasks_per_child=recycle_every or None)
    in_flight = {}
    try:
        while queue or in_flight:
            while queue and len(in_flight) < 2 * workers:
                o, k = queue.pop()
                in_flight[pool.submit(execute_run, o.cell.spec, k)] = o
            done, _ = wait(list(in_flight), timeout=1.0, return_when=FIRST_COMPLETED)
            for fut in done:
                o = in_flight.pop(fut)
                try:
                    record = fut.result()
                except BrokenProcessPool:
                    raise CampaignError("a worker process died (out of memory?); the finished "
                                        "runs are recorded: rerun the same command to "
                                        "resume") from None
                o.ledger.append(record)
                bar.update(record)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        for p in list((getattr(pool, "_processes", None) or {}).values()):
            try:
                p.terminate()
            except Exception:
                pass
        raise
    pool.shutdown(wait=True)
