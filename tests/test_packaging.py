"""The package as a user installs it: bundled scenarios by name, relative paths
resolved against the scenario file, the version, the licence, nothing read from
the source checkout, every bundled file shipped in the wheel.

Runs from a checkout (the suite) and from a built wheel: ``.ci/run`` installs
the wheel into a clean venv in a temporary folder and runs this module there
against the installed package (the checkout-only tests skip with a reason).
"""

import contextlib
import io
import os
import re
import tempfile
import unittest
from pathlib import Path

import cmd_drake
from cmd_drake.cli import main
from cmd_drake.errors import ScenarioError
from cmd_drake.scenario import load_scenario
from cmd_drake.scenarios_index import (
    diagrams_dir,
    format_scenarios,
    resolve_scenario,
    scenario_description,
    scenario_files,
)

PACKAGE = Path(cmd_drake.__file__).resolve().parent
ROOT = PACKAGE.parent
#: A source checkout (setup.py next to the package), not an installed wheel.
CHECKOUT = (ROOT / "setup.py").is_file() and (ROOT / "diagrams").is_dir()


def run_cli(*argv):
    """``(status, stdout, stderr)`` of ``cmd-drake argv`` in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(list(argv))
        except SystemExit as e:  # --version and --help exit through argparse
            status = e.code
    return status, out.getvalue(), err.getvalue()


@contextlib.contextmanager
def cwd(path):
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def write_trj(path: Path, rows: int = 3):
    """A minimal valid 4-wheel ``.trj`` (12 columns at 1 kHz, at rest)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(",".join(["0"] * 12) + "\n" for _ in range(rows)))
    return path


TRJ_SCENARIO = """name: rel
duration: 0.01
controller: {type: tvlqr}
reference: {type: trajectory, file: data/a.trj}
"""


class BundledScenariosTest(unittest.TestCase):

    def test_found_where_the_package_is(self):
        folder = diagrams_dir()
        files = scenario_files()
        self.assertGreaterEqual(len(files), 15, folder)
        self.assertIn("gap_navigation", files)
        self.assertIn("balance_robustness", scenario_files("campaigns"))
        # inside the installed package, or next to it in a checkout
        self.assertIn(folder, (PACKAGE / "diagrams", ROOT / "diagrams"))
        self.assertEqual(folder == ROOT / "diagrams", CHECKOUT)

    def test_every_bundled_scenario_loads_and_has_a_description(self):
        for name, path in scenario_files().items():
            with self.subTest(scenario=name):
                self.assertEqual(load_scenario(path).name, Path(name).name)
                self.assertTrue(scenario_description(path), f"{path.name}: no description:")

    def test_by_name_and_by_path(self):
        gap = diagrams_dir() / "gap_navigation.yaml"
        self.assertEqual(resolve_scenario("gap_navigation"), gap)
        self.assertEqual(resolve_scenario("gap_navigation.yaml"), gap)  # no such file here
        with tempfile.TemporaryDirectory() as d:
            local = Path(d) / "gap_navigation.yaml"
            local.write_text("name: x\n")
            with cwd(d):  # a file of that name in the current folder wins
                self.assertEqual(resolve_scenario("gap_navigation.yaml"),
                                 Path("gap_navigation.yaml"))
        self.assertEqual(resolve_scenario("sub/nosuch.yaml"), Path("sub/nosuch.yaml"))
        with self.assertRaisesRegex(ScenarioError, r"^nosuch: no such file or bundled "
                                    r"scenario \(bundled: balance, .*gap_navigation"):
            resolve_scenario("nosuch")

    def test_cli_lists_and_finds_them(self):
        status, out, err = run_cli("scenarios")
        self.assertEqual((status, err), (0, ""))
        lines = out.splitlines()
        for name, path in scenario_files().items():
            row = [line for line in lines if line.split()[:1] == [name]]
            self.assertEqual(len(row), 1, name)
            self.assertIn(scenario_description(path), row[0])
        self.assertIn("balance_robustness", out)
        status, out, err = run_cli("run", "nosuch", "--out", "unused")
        self.assertEqual(status, 2)
        self.assertRegex(err, r"^cmd-drake: error: nosuch: no such file or bundled scenario")
        self.assertEqual(len(err.splitlines()), 1)
        self.assertTrue(format_scenarios().startswith("scenarios (cmd-drake run NAME)"))

    def test_run_by_name_from_anywhere(self):
        with tempfile.TemporaryDirectory() as d, cwd(d):
            status, out, err = run_cli("run", "balance", "--duration", "0.05", "--out", "o",
                                       "--no-plots", "--no-replay", "--no-mcap")
            self.assertEqual(status, 0, err)
            self.assertTrue((Path(d) / "o" / "summary.json").is_file())

    def test_navigation_scenarios_ship_their_maps_and_regions(self):
        """Each bundled navigation scenario's map (its YAML and image) and its
        current region cache ship beside it (without the cache a first run
        would compute the regions for minutes)."""
        from cmd_drake.navigation.regions import cache_path
        nav = {n: p for n, p in scenario_files().items() if n.startswith("navigation/")}
        self.assertGreaterEqual(len(nav), 3, sorted(scenario_files()))
        for name, path in nav.items():
            with self.subTest(scenario=name):
                s = load_scenario(path)
                ref = s.reference
                self.assertTrue(Path(ref.map).is_relative_to(diagrams_dir().resolve()), ref.map)
                omap = ref.occupancy_map()   # the YAML and its image are read
                cache = cache_path(omap, s.plant, ref.settings(), ref.regions_dir or None)
                self.assertTrue(cache.is_file(), f"{cache}: not shipped or stale")

    def test_run_navigation_by_name_from_anywhere(self):
        import json
        with tempfile.TemporaryDirectory() as d, cwd(d):
            status, out, err = run_cli("run", "navigation/corridor_door", "--duration", "0.1",
                                       "--out", "o", "--no-plots", "--no-replay", "--no-mcap")
            self.assertEqual(status, 0, err)
            summary = json.loads((Path(d) / "o" / "summary.json").read_text())
            self.assertTrue(summary["regions_cached"])
        # the shipped cache's regions, read rather than computed
        from pydrake.geometry.optimization import LoadIrisRegionsYamlFile

        from cmd_drake.navigation.regions import cache_path
        s = load_scenario(scenario_files()["navigation/corridor_door"])
        cache = cache_path(s.reference.occupancy_map(), s.plant, s.reference.settings(),
                           s.reference.regions_dir or None)
        self.assertEqual(summary["n_regions"], len(LoadIrisRegionsYamlFile(str(cache))))


class RelativePathsTest(unittest.TestCase):
    """A relative path written in a scenario file is relative to that file."""

    def test_trj_file_relative_to_the_scenario(self):
        with tempfile.TemporaryDirectory() as d:
            d = Path(d).resolve()
            trj = write_trj(d / "sub" / "data" / "a.trj")
            (d / "sub" / "s.yaml").write_text(TRJ_SCENARIO)
            (d / "elsewhere").mkdir()
            with cwd(d / "elsewhere"):
                s = load_scenario(Path("..") / "sub" / "s.yaml")
                self.assertEqual(s.reference.path(), trj)
                self.assertEqual(s.reference.trajectory(s.plant).n_w, 4)
                # text has no file: relative to the current folder, as are overrides
                s = load_scenario(text=TRJ_SCENARIO)
                self.assertEqual(s.reference.file, "data/a.trj")
                s = load_scenario(d / "sub" / "s.yaml", overrides=["reference.file=b.trj"])
                self.assertEqual(s.reference.file, "b.trj")
                s = load_scenario(text=TRJ_SCENARIO, base_dir=d / "sub")
                self.assertEqual(s.reference.path(), trj)

    def test_absolute_and_home_paths_are_kept(self):
        text = TRJ_SCENARIO.replace("data/a.trj", "/abs/a.trj")
        self.assertEqual(load_scenario(text=text, base_dir="/x").reference.file, "/abs/a.trj")
        text = TRJ_SCENARIO.replace("data/a.trj", "~/a.trj")
        self.assertEqual(load_scenario(text=text, base_dir="/x").reference.file, "~/a.trj")

    def test_calibration_files_relative_to_the_scenario(self):
        text = ("name: c\nduration: 0.01\ncontroller: {type: lqr}\n"
                "estimator: {type: ekf, accelerometer_calibration: cal/acc.yaml}\n")
        s = load_scenario(text=text, base_dir="/base/dir")
        self.assertEqual(s.estimator.accelerometer_calibration, str(Path("/base/dir/cal/acc.yaml")))

    def test_campaign_base_and_its_paths_relative_to_the_files(self):
        from cmd_drake.campaign.spec import load_campaign
        with tempfile.TemporaryDirectory() as d:
            d = Path(d).resolve()
            trj = write_trj(d / "scen" / "data" / "a.trj")
            (d / "scen" / "s.yaml").write_text(TRJ_SCENARIO)
            (d / "camp").mkdir()
            (d / "camp" / "c.yaml").write_text("name: c\nbase: ../scen/s.yaml\nruns: 2\n")
            (d / "elsewhere").mkdir()
            with cwd(d / "elsewhere"):
                spec = load_campaign(Path("..") / "camp" / "c.yaml")
                self.assertEqual(Path(spec.base), d / "scen" / "s.yaml")
                self.assertEqual(spec.base_scenario().reference.path(), trj)

    @unittest.skipUnless(CHECKOUT, "the checkout's diagrams/track_trj.yaml")
    def test_track_trj_names_shared_relative_to_itself(self):
        s = load_scenario(ROOT / "diagrams" / "track_trj.yaml")
        self.assertEqual(s.reference.path(),
                         (ROOT.parent / "shared" / "data" / "trajectories" / "gap1.trj").resolve())


class VersionAndMetadataTest(unittest.TestCase):

    def test_version(self):
        self.assertRegex(cmd_drake.__version__, r"^\d+\.\d+\.\d+")
        status, out, _ = run_cli("--version")
        self.assertEqual((status, out.strip()), (0, f"cmd-drake {cmd_drake.__version__}"))

    def test_installed_metadata_matches(self):
        from importlib import metadata
        try:
            dist = metadata.distribution("cmd_drake")
        except metadata.PackageNotFoundError:
            self.skipTest("cmd_drake is not installed (PYTHONPATH only)")
        installed_here = any(Path(dist.locate_file(f)).resolve() == PACKAGE / "__init__.py"
                             for f in dist.files or [])
        if not installed_here and not CHECKOUT:
            self.fail(f"the installed cmd_drake is not {PACKAGE}")
        if installed_here:  # a wheel: its metadata is this package's
            self.assertEqual(dist.version, cmd_drake.__version__)
            self.assertEqual(dist.metadata["License-Expression"], "BSD-3-Clause")
            self.assertTrue(any(str(f).endswith("LICENSE") for f in dist.files))

    @unittest.skipUnless(CHECKOUT, "the checkout's pyproject.toml, LICENSE and CITATION.cff")
    def test_licence_citation_changelog(self):
        import tomllib
        project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
        self.assertEqual(project["license"], "BSD-3-Clause")
        self.assertEqual(project["dynamic"], ["version"])
        licence = (ROOT / "LICENSE").read_text()
        self.assertIn("BSD 3-Clause License", licence)
        self.assertIn("the cmd_drake authors", licence)
        import yaml
        cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
        self.assertEqual(cff["version"], cmd_drake.__version__)
        self.assertEqual(cff["license"], project["license"])
        thesis = [r for r in cff["references"] if r["type"] == "thesis"]
        self.assertEqual(len(thesis), 1)
        self.assertEqual(thesis[0]["year"], 2019)
        changelog = (ROOT / "CHANGELOG.md").read_text()
        self.assertRegex(changelog, rf"## \[?{re.escape(cmd_drake.__version__)}\]?")


class NothingReadsTheCheckoutTest(unittest.TestCase):
    """Paths built from ``__file__`` stay inside the package, except the two
    places that look next to it on purpose."""

    #: module -> why it may leave the package folder
    ALLOWED = {
        "scenarios_index.py": "diagrams_dir: the checkout's diagrams/ when not installed",
        "campaign/child.py": "the child's PYTHONPATH: the folder holding cmd_drake",
        "kernel_cache.py": "the compiling helper's PYTHONPATH: the folder holding cmd_drake",
    }

    def test_no_paths_out_of_the_package(self):
        bad = []
        for path in sorted(PACKAGE.rglob("*.py")):
            rel = path.relative_to(PACKAGE).as_posix()
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if "__file__" not in line or rel in self.ALLOWED:
                    continue
                # folders between the file and the package (0: cmd_drake/x.py)
                depth = 0 if "cmd_drake.__file__" in line else rel.count("/")
                up = [int(k) for k in re.findall(r"parents\[(\d+)\]", line)]
                up += [len(m) // 7 - 1 for m in re.findall(r"(?:\.parent)+", line)]
                if any(k > depth for k in up):
                    bad.append(f"cmd_drake/{rel}:{i}: {line.strip()}")
        self.assertEqual(bad, [], "a path out of the installed package (resolve it from the "
                                  "scenario file or diagrams_dir instead)")


@unittest.skipUnless(CHECKOUT, "the checkout's setup.py and diagrams/")
class WheelContentsTest(unittest.TestCase):
    """Every file in diagrams/ matches setup.py's package_data, so it ships in the
    wheel (a new kind of file needs a pattern there)."""

    def test_every_bundled_file_is_package_data(self):
        import ast
        import fnmatch
        tree = ast.parse((ROOT / "setup.py").read_text())
        patterns = None
        for node in ast.walk(tree):
            if isinstance(node, ast.keyword) and node.arg == "package_data":
                patterns = ast.literal_eval(node.value)["cmd_drake.diagrams"]
        self.assertTrue(patterns)

        def shipped(rel):
            top = [p for p in patterns if "/" not in p]
            deep = [p.split("/", 1)[1] for p in patterns if p.startswith("**/")]
            if "/" not in rel:
                return any(fnmatch.fnmatch(rel, p) for p in top)
            return any(fnmatch.fnmatch(rel.rsplit("/", 1)[1], p) for p in deep)
        files = [p.relative_to(ROOT / "diagrams").as_posix()
                 for p in (ROOT / "diagrams").rglob("*") if p.is_file()
                 and "__pycache__" not in p.parts and not p.name.startswith(".")]
        self.assertGreater(len(files), 30)
        self.assertEqual([f for f in files if not shipped(f)], [],
                         "diagrams/ files that the wheel would leave out: add their pattern "
                         "to setup.py's package_data")


if __name__ == "__main__":
    unittest.main()
