"""Campaigns that run: the local pool, a real Dask scheduler and worker on
127.0.0.1, a run that raises, ``--only k``, and an interrupted campaign
resumed without loss or duplication.  Small and short: the balance LQR
without the EKF, under a second of simulated time per run."""

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import unittest
from pathlib import Path
from unittest import mock

from cmd_drake.campaign.command import VOLATILE
from cmd_drake.campaign.draws import draw_run
from cmd_drake.campaign.execute import execute_run
from cmd_drake.campaign.spec import load_campaign
from tests.test_campaign_spec import run_cli

REPO = Path(__file__).resolve().parents[1]
BALANCE = REPO / "diagrams" / "balance.yaml"
RUNS = 6


def subprocess_env() -> dict:
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)
    return dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=path)


def comparable(record: dict) -> dict:
    return {k: v for k, v in record.items() if k not in VOLATILE}


def ledger(out: Path) -> list:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def tiny_spec(folder: Path, seed: int, duration=0.4, runs=RUNS, name="tiny") -> Path:
    path = Path(folder) / f"{name}.yaml"
    path.write_text(f"""
name: {name}
base: {BALANCE}
overrides: ["duration={duration}"]
runs: {runs}
seed: {seed}
initial_state: {{theta_p: [-0.3, 0.3], vy: [-0.5, 0.5]}}
mismatch: {{apply_to: plant, relative: {{m_p: 0.2, h_p: 0.2, r_w: 0.2}}}}
vary: {{controller.R: [-1.5, 10.0]}}    # R <= 0 is refused: that run raises
success: {{max: {{final_abs_theta_p_rad: 0.3}}}}
report: {{plane: [theta_p, vy], worst: 4}}
""")
    return path


def seed_with_one_bad_run(folder: Path) -> int:
    """A campaign seed whose runs 0..RUNS-1 draw exactly one R <= 0."""
    probe = load_campaign(tiny_spec(folder, 0))
    for seed in range(1000):
        probe.seed = seed
        if sum(draw_run(probe, k).vary["controller.R"] <= 0 for k in range(RUNS)) == 1:
            return seed
    raise AssertionError("no seed found")


class DaskCluster:
    """``dask scheduler`` and ``dask worker`` as processes on 127.0.0.1."""

    def __init__(self, folder: Path):
        dask = Path(sys.executable).parent / "dask"
        self.cli = [str(dask)] if dask.exists() else [sys.executable, "-m", "dask"]
        self.folder = Path(folder)
        self.procs = []
        file = self.folder / "scheduler.json"
        self._start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(file)], "scheduler.log")
        deadline = time.monotonic() + 60
        while not file.exists() or not file.read_text().strip():
            if time.monotonic() > deadline or self.procs[0].poll() is not None:
                self.stop()
                raise AssertionError("dask scheduler did not start: "
                                     + (self.folder / "scheduler.log").read_text()[-2000:])
            time.sleep(0.2)
        time.sleep(0.2)
        self.address = json.loads(file.read_text())["address"]
        self._start(["worker", self.address, "--nthreads", "1", "--nworkers", "1",
                     "--host", "127.0.0.1", "--no-dashboard"], "worker.log")

    def _start(self, args, log):
        with open(self.folder / log, "wb") as f:
            self.procs.append(subprocess.Popen(self.cli + args, stdout=f, stderr=subprocess.STDOUT,
                                               cwd=REPO, env=subprocess_env(),
                                               start_new_session=True))

    def stop(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(self.procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


class LocalAndDaskTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.dir = Path(cls.tmp.name)
        cls.seed = seed_with_one_bad_run(cls.dir)
        cls.spec_path = tiny_spec(cls.dir, cls.seed)
        cls.spec = load_campaign(cls.spec_path)
        cls.bad = [k for k in range(RUNS) if draw_run(cls.spec, k).vary["controller.R"] <= 0][0]
        cls.local = cls.dir / "local"
        code, cls.stdout, cls.stderr = run_cli("campaign", cls.spec_path, "--out", cls.local,
                                               "--workers", "2")
        cls.code = code

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_the_local_pool_records_every_run_once(self):
        self.assertEqual(self.code, 0, self.stderr)
        records = ledger(self.local)
        self.assertEqual(sorted(r["run"] for r in records), list(range(RUNS)))
        # The records are those of the runs executed one by one in this process.
        for r in records:
            if r["run"] in (0, self.bad):
                self.assertEqual(comparable(r), comparable(execute_run(self.spec, r["run"])))
        self.assertIn(f"campaign tiny: {RUNS} runs, 0 recorded", self.stdout)

    def test_a_run_that_raises_is_recorded_and_the_rest_complete(self):
        records = {r["run"]: r for r in ledger(self.local)}
        bad = records[self.bad]
        self.assertEqual(bad["status"], "error")
        self.assertRegex(bad["message"],
                         rf"^ScenarioError: run {self.bad}: controller.R: must be positive")
        self.assertIn("Traceback", bad["traceback"])
        self.assertEqual(bad["metrics"], {})
        self.assertLessEqual(bad["params"]["vary"]["controller.R"], 0)
        for k, r in records.items():
            if k != self.bad:
                self.assertIn(r["status"], ("ok", "limit_violated", "fell"))
                self.assertIn("max_abs_theta_p_rad", r["metrics"])
                self.assertEqual(r["seed"], draw_run(self.spec, k).random_seed)
        report = (self.local / "report.md").read_text()
        self.assertIn("## Errors", report)
        self.assertIn(f"| {self.bad} | error |", report)

    def test_report_plots_and_parquet(self):
        import pyarrow.parquet as pq
        report = (self.local / "report.md").read_text()
        n_ok = sum(r["status"] == "ok" for r in ledger(self.local))
        self.assertIn(f"**{n_ok} of {RUNS} runs succeeded", report)
        self.assertIn("Wilson 95% interval", report)
        self.assertIn(f"--only {self.bad}`", report)
        for png in ("metrics.png", "plane.png"):
            data = (self.local / "plots" / png).read_bytes()
            self.assertEqual(data[:8], b"\x89PNG\r\n\x1a\n")
        table = pq.read_table(self.local / "results.parquet")
        self.assertEqual(table.num_rows, RUNS)
        self.assertEqual(sorted(table.column("run").to_pylist()), list(range(RUNS)))
        self.assertIn("params.initial_state.theta_p", table.column_names)

    def test_a_dask_cluster_gives_the_same_records(self):
        cluster = DaskCluster(self.dir)
        try:
            out = self.dir / "dask"
            code, stdout, err = run_cli("campaign", self.spec_path, "--out", out,
                                        "--scheduler", cluster.address, "--recycle-every", "2")
        finally:
            cluster.stop()
        self.assertEqual(code, 0, err + (self.dir / "worker.log").read_text()[-3000:])
        self.assertIn(f"on the Dask cluster at {cluster.address}", stdout)
        dask = {r["run"]: r for r in ledger(out)}
        local = {r["run"]: r for r in ledger(self.local)}
        self.assertEqual(sorted(dask), list(range(RUNS)))
        for k in range(RUNS):
            self.assertEqual(comparable(dask[k]), comparable(local[k]), f"run {k}")
        # Recycled: a fresh child process every 2 runs on the one worker.
        self.assertGreaterEqual(len({r["worker"] for r in dask.values()}), 3)

    def test_only_k_replays_one_run_with_its_outputs(self):
        ok = next(r["run"] for r in ledger(self.local) if r["status"] != "error")
        code, stdout, err = run_cli("campaign", self.spec_path, "--out", self.local,
                                    "--only", ok)
        self.assertEqual(code, 0, err)
        self.assertIn(f"run {ok}: the same record as in", stdout)
        run_dir = self.local / "runs" / str(ok)
        for name in ("log.npz", "log.csv", "states.png", "summary.json", "replay.html",
                     "record.json"):
            self.assertTrue((run_dir / name).is_file(), name)
        self.assertEqual(json.loads((run_dir / "record.json").read_text())["run"], ok)
        code, _, err = run_cli("campaign", self.spec_path, "--out", self.local,
                               "--only", self.bad)
        self.assertEqual(code, 1)
        self.assertIn(f"run {self.bad} raised: ScenarioError", err)
        self.assertFalse((self.local / "runs" / str(self.bad)).exists())
        self.assertEqual(len(ledger(self.local)), RUNS)       # --only never appends

    def test_a_finished_campaign_leaves_no_lock_file(self):
        self.assertEqual(self.code, 0, self.stderr)
        self.assertFalse((self.local / ".lock").exists())
        self.assertEqual(sorted(p.name for p in self.local.iterdir() if p.name.startswith(".")),
                         [])


class FolderLockTest(unittest.TestCase):
    """``DIR/.lock``: held while a campaign writes, gone when it is done."""

    def test_a_held_lock_refuses_a_second_writer_and_is_removed_on_release(self):
        from cmd_drake.campaign.spec import CampaignError
        from cmd_drake.campaign.store import LOCK_FILE, FolderLock
        with tempfile.TemporaryDirectory() as d:
            lock = FolderLock(Path(d))
            self.assertTrue((Path(d) / LOCK_FILE).is_file())
            with self.assertRaisesRegex(CampaignError, "another campaign is writing there"):
                FolderLock(Path(d))
            lock.release()
            self.assertFalse((Path(d) / LOCK_FILE).exists())
            lock.release()                                     # a second release: nothing
            # A file left by a killed campaign (not locked) is taken over, then removed.
            (Path(d) / LOCK_FILE).write_text("")
            again = FolderLock(Path(d))
            again.release()
            self.assertEqual(list(Path(d).iterdir()), [])

    def test_a_lock_file_removed_between_open_and_flock_is_not_trusted(self):
        import fcntl

        from cmd_drake.campaign.store import LOCK_FILE, FolderLock
        real_flock, calls = fcntl.flock, []

        def flock(fd, op):
            calls.append(fd)
            if len(calls) == 1:   # its holder releases it just after this process opened it
                os.unlink(Path(d) / LOCK_FILE)
            return real_flock(fd, op)

        with tempfile.TemporaryDirectory() as d:
            (Path(d) / LOCK_FILE).write_text("")
            with mock.patch("fcntl.flock", flock):
                lock = FolderLock(Path(d))
            self.assertEqual(len(calls), 2)                    # retried with a new file
            held = os.fstat(lock._fd)
            here = os.stat(Path(d) / LOCK_FILE)
            self.assertEqual((held.st_dev, held.st_ino), (here.st_dev, here.st_ino))
            lock.release()


def _children(pid) -> list:
    """The pids of the live processes whose parent is ``pid`` (Linux ``/proc``)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


class ResumeTest(unittest.TestCase):

    def test_an_interrupted_campaign_resumes_without_loss_or_duplication(self):
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            spec = tiny_spec(d, seed=1, duration=4.0, runs=8, name="resume")
            spec_text = spec.read_text().replace("vary: {controller.R: [-1.5, 10.0]}",
                                                 "vary: {controller.R: [2.0, 10.0]}")
            spec.write_text(spec_text)
            out = d / "out"
            proc = subprocess.Popen([sys.executable, "-m", "cmd_drake", "campaign", str(spec),
                                     "--out", str(out), "--workers", "1"], cwd=REPO,
                                    env=subprocess_env(), stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE)
            path = out / "results.jsonl"
            deadline = time.monotonic() + 120
            while not (path.exists() and len(path.read_text().splitlines()) >= 2):
                self.assertIsNone(proc.poll(), proc.stderr.read().decode()[-2000:] if
                                  proc.poll() is not None else "")
                self.assertLess(time.monotonic(), deadline)
                time.sleep(0.05)
            workers = _children(proc.pid)          # the worker process(es)
            self.assertTrue(workers)
            # SIGTERM (a scheduler ending the job) ends it as Ctrl-C does (tests/test_cli.py
            # sends SIGINT): the records kept, the workers ended
            proc.send_signal(signal.SIGTERM)
            stdout, stderr = proc.communicate(timeout=60)
            self.assertEqual(proc.returncode, 143, stderr.decode())
            deadline = time.monotonic() + 10
            while any(Path(f"/proc/{p}").exists() for p in workers) and time.monotonic() < deadline:
                time.sleep(0.05)
            self.assertFalse([p for p in workers if Path(f"/proc/{p}").exists()],
                             "worker processes outlived the campaign")
            self.assertIn("rerun the same command to resume", stderr.decode())
            self.assertTrue(stderr.decode().rstrip().endswith("cmd-drake: interrupted"))
            before = path.read_bytes()
            first = [json.loads(x)["run"] for x in before.decode().splitlines()]
            self.assertTrue(2 <= len(first) < 8, first)
            self.assertEqual(len(set(first)), len(first))
            # A kill in the middle of a write leaves a torn line: dropped on resume.
            with open(path, "ab") as f:
                f.write(b'{"run": 7, "status": "ok", "metr')
            code, stdout, err = run_cli("campaign", spec, "--out", out, "--workers", "2")
            self.assertEqual(code, 0, err)
            self.assertIn(f"{len(first)} recorded", stdout)
            after = path.read_bytes()
            self.assertTrue(after.startswith(before))       # nothing rewritten
            runs = [json.loads(x)["run"] for x in after.decode().splitlines()]
            self.assertEqual(sorted(runs), list(range(8)))
            # Extending: --runs 9 runs run 8 only.
            code, stdout, err = run_cli("campaign", spec, "--out", out, "--workers", "1",
                                        "--runs", "9")
            self.assertEqual(code, 0, err)
            self.assertRegex(stdout, r"9 runs, 8 recorded in \S+, 1 to run")
            runs = [json.loads(x)["run"] for x in path.read_text().splitlines()]
            self.assertEqual(sorted(runs), list(range(9)))
            # The resumed records are the runs' own.
            loaded = load_campaign(spec)
            by_run = {r["run"]: r for r in ledger(out)}
            for k in (first[0], runs[-1]):
                self.assertEqual(comparable(by_run[k]), comparable(execute_run(loaded, k)))
            # Another spec is refused in this folder, in one line, before anything runs.
            spec.write_text(spec_text.replace("seed: 1", "seed: 2"))
            code, _, err = run_cli("campaign", spec, "--out", out)
            self.assertEqual(code, 2)
            self.assertIn("holds runs of another campaign", err)
            self.assertIn("changed: seed", err)


if __name__ == "__main__":
    unittest.main()
