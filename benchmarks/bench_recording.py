"""What writing ``run.mcap`` costs the main job (gap navigation on the EKF).

Two measurements, each way alternately (``--repeat`` times):

* in process: the main job simulated once, then the runner's writing of its
  outputs (logs, figures, summary; no meshcat replay) timed with and without
  the MCAP recording (`cmd_drake.runner._write_outputs`), and the recording
  alone written here (`cmd_drake.rosbridge.from_run.write_run_mcap`);
* end to end (``--end-to-end``): ``cmd-drake run diagrams/gap_navigation.yaml
  --out DIR -q`` with and without ``--no-mcap``, wall time of the process.

Prints the medians and minima (s); run it under ``nice`` on a quiet machine.
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def in_process(repeat: int) -> None:
    from cmd_drake.rosbridge.from_run import write_run_mcap
    from cmd_drake.runner import DIAGRAMS, _write_outputs, run_scenario
    from cmd_drake.scenario import load_scenario
    result = run_scenario(load_scenario(DIAGRAMS / "gap_navigation.yaml"))
    times = {"outputs without run.mcap": [], "outputs with run.mcap": [], "run.mcap alone": []}
    with tempfile.TemporaryDirectory() as tmp:
        write_run_mcap(result, Path(tmp) / "warm.mcap")     # imports, type store
        for _ in range(repeat):
            for mcap in (False, True):
                t0 = time.perf_counter()
                _write_outputs(result, Path(tmp) / "out", None, True, None, mcap)
                times[f"outputs {'with' if mcap else 'without'} run.mcap"].append(
                    time.perf_counter() - t0)
            t0 = time.perf_counter()
            write_run_mcap(result, Path(tmp) / "alone.mcap")
            times["run.mcap alone"].append(time.perf_counter() - t0)
    for name, t in times.items():
        print(f"{name:28s} median {statistics.median(t):.3f} s  min {min(t):.3f} s  (n={len(t)})")


def end_to_end(repeat: int) -> None:
    times = {"--no-mcap": [], "default (run.mcap)": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
            for name, extra in (("--no-mcap", ["--no-mcap"]), ("default (run.mcap)", [])):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "cmd_drake", "run",
                                "diagrams/gap_navigation.yaml", "--out", f"{tmp}/out", "-q",
                                *extra], cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
                times[name].append(time.perf_counter() - t0)
    for name, t in times.items():
        print(f"cmd-drake run {name:20s} median {statistics.median(t):.3f} s  "
              f"min {min(t):.3f} s  (n={len(t)})")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--end-to-end", action="store_true")
    args = parser.parse_args()
    in_process(args.repeat)
    if args.end_to_end:
        end_to_end(args.repeat)


if __name__ == "__main__":
    main()
