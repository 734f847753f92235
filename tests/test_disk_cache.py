"""The disk cache (`cmd_drake.disk_cache`): what it keeps, when it computes
again, and that a run which reads its plan and TVLQR design from it is the
run that computed them, to the bit."""

import os
import pickle
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path
from unittest import mock

import numpy as np

from cmd_drake import disk_cache
from cmd_drake.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


class MemoizeTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.addCleanup(self.dir.cleanup)
        patcher = mock.patch.dict(os.environ, {"CMD_DRAKE_CACHE": self.dir.name})
        patcher.start()
        self.addCleanup(patcher.stop)
        self.calls = 0

    def compute(self, value=1.5):
        self.calls += 1
        return {"x": np.arange(3.0) * value}

    def test_computed_once_then_read(self):
        a, stored_a = disk_cache.memoize("t", ("k", 1), self.compute, code="c")
        b, stored_b = disk_cache.memoize("t", ("k", 1), self.compute, code="c")
        self.assertEqual((self.calls, stored_a, stored_b), (1, False, True))
        np.testing.assert_array_equal(a["x"], b["x"])
        self.assertEqual(len(list(Path(self.dir.name).glob("t_*.pickle"))), 1)

    def test_other_key_code_or_blas_kernel_computes_again(self):
        disk_cache.memoize("t", ("k", 1), self.compute, code="c")
        disk_cache.memoize("t", ("k", 2), self.compute, code="c")
        disk_cache.memoize("t", ("k", 1), self.compute, code="d")
        with mock.patch.dict(os.environ, {"OPENBLAS_CORETYPE": "Prescott"}):
            disk_cache.memoize("t", ("k", 1), self.compute, code="c")
        self.assertEqual(self.calls, 4)
        # arrays in the key: their values, not their identity
        disk_cache.memoize("t", (np.arange(4.0),), self.compute)
        disk_cache.memoize("t", (np.arange(4.0),), self.compute)
        disk_cache.memoize("t", (np.arange(4.0) + 1e-12,), self.compute)
        self.assertEqual(self.calls, 6)

    def test_off_never_writes(self):
        with mock.patch.dict(os.environ, {"CMD_DRAKE_CACHE": "off"}):
            self.assertIsNone(disk_cache.cache_dir())
            for _ in range(2):
                self.assertFalse(disk_cache.memoize("t", "k", self.compute)[1])
        self.assertEqual(self.calls, 2)
        self.assertEqual(os.listdir(self.dir.name), [])

    def test_unreadable_file_is_computed_again(self):
        disk_cache.memoize("t", "k", self.compute)
        (path,) = Path(self.dir.name).glob("t_*.pickle")
        path.write_bytes(b"not a pickle")
        value, stored = disk_cache.memoize("t", "k", self.compute)
        self.assertEqual((self.calls, stored), (2, False))
        self.assertEqual(pickle.loads(path.read_bytes())["x"].tolist(), [0.0, 1.5, 3.0])

    def test_unpicklable_result_is_returned_not_kept(self):
        value, stored = disk_cache.memoize("t", "k", lambda: (lambda: 0))
        self.assertTrue(callable(value))
        self.assertFalse(stored)
        self.assertEqual(os.listdir(self.dir.name), [])   # no file, no temporary left

    def test_unwritable_folder_only_costs_the_saving(self):
        blocker = Path(self.dir.name) / "file"
        blocker.write_text("")
        with mock.patch.dict(os.environ, {"CMD_DRAKE_CACHE": str(blocker / "sub")}):
            self.assertEqual(disk_cache.memoize("t", "k", self.compute)[0]["x"][1], 1.5)

    def test_source_digest_follows_the_code(self):
        a = disk_cache.source_digest("cmd_drake.planning")
        self.assertEqual(a, disk_cache.source_digest("cmd_drake.planning"))
        self.assertNotEqual(a, disk_cache.source_digest("cmd_drake.planning", "cmd_drake.params"))


class ReferencePickleTest(unittest.TestCase):
    def test_round_trip_keeps_the_flat_outputs_exactly(self):
        s = load_scenario(ROOT / "diagrams" / "gap_navigation.yaml")
        ref = s.reference._plan_now(s.model_params)
        self.assertIsNotNone(ref.state_trajectory)   # a built hold: not pickled, built again
        back = pickle.loads(pickle.dumps(ref))
        for name in ("times", "states", "dv", "tau"):
            np.testing.assert_array_equal(getattr(back, name), getattr(ref, name))
        t = np.linspace(ref.flat.start_time(), ref.flat.end_time(), 97)
        for d in range(5):
            np.testing.assert_array_equal(
                np.hstack([back.flat.EvalDerivative(ti, d) for ti in t]),
                np.hstack([ref.flat.EvalDerivative(ti, d) for ti in t]))
        np.testing.assert_array_equal(back.state_trajectory.value(1.234),
                                      ref.state_trajectory.value(1.234))
        self.assertEqual(back.waypoints, ref.waypoints)
        np.testing.assert_array_equal(back.planning["durations"], ref.planning["durations"])


_RUN = """
import json, sys
import numpy as np
from cmd_drake.scenario import load_scenario
from cmd_drake.diagram import build, simulate
s = load_scenario(sys.argv[1]).replace(duration=2.0)
built = build(s)
r = simulate(built)
np.savez(sys.argv[2], states=r.states, torques=r.torques)
print(json.dumps(r.summary["controller_info"]["design_cached"]))
"""


class CachedRunTest(unittest.TestCase):
    """Gap navigation (waypoints, optimised timing, TVLQR on the EKF) run in
    two processes on one empty cache folder: the second reads the plan and the
    design the first computed and simulates the same run, to the bit."""

    def test_second_process_reads_the_plan_and_runs_the_same(self):
        with tempfile.TemporaryDirectory() as d:
            env = dict(os.environ, CMD_DRAKE_CACHE=str(Path(d) / "cache"))
            cached = []
            for k in range(2):
                out = subprocess.run(
                    [sys.executable, "-c", _RUN, str(ROOT / "diagrams" / "gap_navigation.yaml"),
                     str(Path(d) / f"run{k}.npz")],
                    env=env, capture_output=True, text=True, timeout=300)
                self.assertEqual(out.returncode, 0, out.stderr[-2000:])
                cached.append(out.stdout.strip().splitlines()[-1])
            self.assertEqual(cached, ["false", "true"])
            self.assertEqual(sorted(p.name.split("_")[0] for p in (Path(d) / "cache").iterdir()),
                             ["plan", "tvlqr"])
            a, b = (np.load(Path(d) / f"run{k}.npz") for k in range(2))
            np.testing.assert_array_equal(a["states"], b["states"])
            np.testing.assert_array_equal(a["torques"], b["torques"])


if __name__ == "__main__":
    unittest.main()
