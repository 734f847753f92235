"""What a run shows while it works: the first run's kernel compilation, progress
over simulated time, ``-q``; one BLAS thread; Drake's INFO log only with ``-v``.

`FirstRunTest` runs the main job once in a pseudo-terminal on an empty numba
cache (``NUMBA_CACHE_DIR``: a temporary folder), the cold compile every first
run on a machine pays, and reuses that cache for a piped run.
"""

import fcntl
import io
import logging
import os
import pty
import re
import select
import struct
import subprocess
import sys
import tempfile
import termios
import time
import unittest
from pathlib import Path
from unittest import mock

from cmd_drake.progress import Progress
from tests.test_cli import REPO, run_cli, subprocess_env

GAP = REPO / "diagrams" / "gap_navigation.yaml"
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def run_in_pty(argv, env, timeout=600.0):
    """Run ``argv`` with stdout and stderr on a pseudo-terminal; returns
    ``(exit status, [(seconds since start, chunk of text)])``."""
    master, slave = pty.openpty()
    # a terminal of 40 x 120 characters (a new pty has 0 x 0: tqdm then draws nothing)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave,
                            env=env, cwd=REPO, close_fds=True)
    os.close(slave)
    chunks = []
    try:
        while True:
            if time.monotonic() - t0 > timeout:
                raise AssertionError(f"{argv} took more than {timeout} s")
            ready, _, _ = select.select([master], [], [], 0.5)
            if not ready:
                if proc.poll() is not None:
                    break
                continue
            try:
                data = os.read(master, 65536)
            except OSError:   # the child closed the terminal
                break
            if not data:
                break
            chunks.append((time.monotonic() - t0, data.decode(errors="replace")))
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        os.close(master)
    return proc.returncode, chunks


class FirstRunTest(unittest.TestCase):
    """The main job on a cold numba cache, in a terminal: it says what it does at
    once, then a bar per kernel compiled and one over the simulated time."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.dir = Path(cls.tmp.name)
        cls.env = dict(subprocess_env(), NUMBA_CACHE_DIR=str(cls.dir / "numba"))
        cls.code, cls.chunks = run_in_pty(
            [sys.executable, "-m", "cmd_drake", "run", str(GAP), "--out",
             str(cls.dir / "out"), "--set", "duration=2"], cls.env)
        cls.text = "".join(c for _, c in cls.chunks)
        cls.plain = ANSI.sub("", cls.text)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_run_succeeded_and_compiled_into_the_given_cache(self):
        self.assertEqual(self.code, 0, self.plain[-3000:])
        self.assertTrue((self.dir / "out" / "summary.json").is_file())
        self.assertTrue(list((self.dir / "numba").rglob("*.nbi")), "nothing cached")

    def test_first_line_within_seconds(self):
        first_time, first = self.chunks[0]
        self.assertLess(first_time, 6.0, first)
        self.assertIn("first run on this machine", first)

    def test_a_bar_over_the_kernels(self):
        from cmd_drake.diagram import build
        from cmd_drake.kernel_cache import kernels_of
        from cmd_drake.scenario import load_scenario
        n = len(kernels_of(build(load_scenario(GAP)).diagram))
        self.assertGreaterEqual(n, 4)   # plant, sensors, controller, filter
        self.assertRegex(self.plain, r"compiling kernels: +\d+%\|")
        counts = {int(k) for k in re.findall(rf"\| (\d+)/{n} \[", self.plain)}
        self.assertLessEqual({0, n}, counts, self.plain[-3000:])
        self.assertGreaterEqual(len(counts), 3, self.plain[-3000:])

    def test_no_kernel_compiled_outside_the_tables(self):
        # a kernel the tables miss (or list with other argument types) would be
        # compiled while simulating, and named
        self.assertNotRegex(self.plain, r"cmd-drake: compiling cmd_drake\.")

    def test_simulation_bar(self):
        self.assertRegex(self.plain, r"simulating gap_navigation: +\d+%\|")
        self.assertRegex(self.plain, r"\d\.\d/2\.0 s simulated")

    def test_piped_run_prints_plain_lines(self):
        # the cache is warm now: 60 s simulated take 2.4 s of wall time in a quick
        # spell of this machine (30 s took 1.3 s, and under the 1 s a plain line
        # waits for on a quicker one: no line at all)
        proc = subprocess.run(
            [sys.executable, "-m", "cmd_drake", "run", str(GAP), "--out",
             str(self.dir / "piped"), "--set", "duration=60",
             "--no-plots", "--no-replay", "--no-mcap"], env=self.env, cwd=REPO,   # the lines count
            stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=600)
        self.assertEqual(proc.returncode, 0, proc.stderr)
        lines = proc.stderr.splitlines()
        progress = [line for line in lines if line.startswith(
            "cmd-drake: simulating gap_navigation: ")]
        self.assertTrue(progress, proc.stderr)
        for line in progress:
            self.assertRegex(line, r": \d+\.\d/60\.0 s simulated, \d+\.\d s elapsed$")
        self.assertNotIn("\r", proc.stderr)          # no bar
        self.assertNotIn("compiling", proc.stderr)   # nothing left to compile
        self.assertIn("wrote", proc.stdout)


class ProgressTest(unittest.TestCase):
    """`Progress` without a terminal: a line per tenth, not within ``delay``
    seconds of the last one; nothing with ``quiet``; tqdm on a terminal."""

    def test_a_line_per_tenth(self):
        out = io.StringIO()
        p = Progress("work", 4, "items", file=out)
        for k in range(1, 5):
            p.update_to(k, f"item {k}")
        p.close()
        lines = out.getvalue().splitlines()
        self.assertEqual(len(lines), 4, lines)
        self.assertRegex(lines[0], r"^cmd-drake: work: 1/4 items \(item 1\), \d+\.\d s elapsed$")
        self.assertTrue(lines[-1].startswith("cmd-drake: work: 4/4 items"))

    def test_no_lines_within_the_delay(self):
        out = io.StringIO()
        with Progress("simulating", 10.0, "s", file=out, delay=60.0, fmt=".1f") as p:
            for k in range(101):
                p.update_to(0.1 * k)
        self.assertEqual(out.getvalue(), "")

    def test_lines_after_the_delay(self):
        out = io.StringIO()
        clock = iter(range(0, 1000, 2))   # 2 s between calls of time.monotonic
        with mock.patch("cmd_drake.progress.time.monotonic", lambda: next(clock)):
            with Progress("simulating", 10.0, "s", file=out, delay=3.0, fmt=".1f") as p:
                for k in range(1, 11):
                    p.update_to(float(k))
        lines = out.getvalue().splitlines()
        self.assertTrue(2 <= len(lines) <= 6, lines)   # fewer than one per tenth
        self.assertRegex(lines[-1], r": 10\.0/10\.0 s")

    def test_quiet(self):
        out = io.StringIO()
        with Progress("work", 2, file=out, quiet=True, tty=True) as p:
            p.line()
            p.update_to(1)
            p.update_to(2)
        self.assertEqual(out.getvalue(), "")

    def test_a_terminal_gets_a_tqdm_bar(self):
        out = io.StringIO()
        with Progress("work", 2, "items", file=out, tty=True) as p:
            self.assertIsNotNone(p.bar)
            p.update_to(2)
        self.assertIn("work: 100%|", out.getvalue())


class ProcessSettingsTest(unittest.TestCase):
    """Every simulating command runs with one BLAS thread and Drake's log at
    WARNING (INFO with ``-v``)."""

    def _inside_a_run(self, *options):
        """Run ``cmd-drake run`` with the simulation replaced by a probe; returns
        what the probe saw: BLAS threads, the environment, the drake logger's level."""
        seen = {}

        def probe(scenario, **kwargs):
            from threadpoolctl import threadpool_info
            seen["blas"] = [i["num_threads"] for i in threadpool_info()
                            if i["user_api"] == "blas"]
            import scipy.linalg  # noqa: F401  (loaded during a run: one thread too)
            seen["blas_later"] = [i["num_threads"] for i in threadpool_info()
                                  if i["user_api"] == "blas"]
            seen["env"] = os.environ.get("OPENBLAS_NUM_THREADS")
            seen["level"] = logging.getLogger("drake").getEffectiveLevel()
            raise KeyboardInterrupt   # nothing more to do: exits 130, writes nothing
        with tempfile.TemporaryDirectory() as d, \
                mock.patch("cmd_drake.runner.run_scenario", probe):
            code, _, err = run_cli("run", str(GAP), "--out", str(Path(d) / "out"), *options)
        self.assertEqual(code, 130, err)
        return seen

    def test_one_blas_thread_while_running(self):
        from threadpoolctl import threadpool_info
        seen = self._inside_a_run()
        self.assertTrue(seen["blas"], "no BLAS library found")
        self.assertEqual(set(seen["blas"]), {1})
        self.assertEqual(set(seen["blas_later"]), {1})
        self.assertEqual(seen["env"], "1")                     # for the children too
        if (os.cpu_count() or 1) > 1 and "OPENBLAS_NUM_THREADS" not in os.environ:
            # restored afterwards
            self.assertGreater(max(i["num_threads"] for i in threadpool_info()
                                   if i["user_api"] == "blas"), 1)

    def test_drake_log_at_warning_unless_verbose(self):
        self.assertEqual(self._inside_a_run()["level"], logging.WARNING)
        self.assertEqual(self._inside_a_run("-v")["level"], logging.INFO)

    def test_no_drake_info_line_without_verbose(self):
        # Meshcat logs "Meshcat listening for connections" at INFO, as the GCS
        # solver of cmd-drake navigate logs its steps
        from tests.test_cli import BALANCE
        runs = {}
        with tempfile.TemporaryDirectory() as d:
            for options in ((), ("-v",)):
                runs[options] = subprocess.run(
                    [sys.executable, "-m", "cmd_drake", "run", str(BALANCE), "--meshcat",
                     "--duration", "0.05", "--out", str(Path(d) / "out"), "--no-plots",
                     "--no-replay", "--no-mcap", *options],
                    env=subprocess_env(), stdin=subprocess.DEVNULL, capture_output=True,
                    text=True, timeout=300)
        for proc in runs.values():
            self.assertEqual(proc.returncode, 0, proc.stderr)
            self.assertIn("Meshcat: http://localhost:", proc.stdout)
        self.assertIn("Meshcat listening", runs[("-v",)].stderr)   # the probe logs INFO
        quiet = runs[()]
        self.assertNotIn("Meshcat listening", quiet.stderr + quiet.stdout)
        self.assertNotRegex(quiet.stderr, r"\[(console|drake)\] \[info\]|INFO")

if __name__ == "__main__":
    unittest.main()
