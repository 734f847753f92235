"""Meshcat visualizer, HTML replay, headless-chromium rendering and plots.

One Meshcat instance serves the whole module (STYLE.md: one per process).
Set ``CMD_DRAKE_RENDERING_PNG=docs/rendering.png`` to keep the chromium
screenshot of the replay (the README picture is made that way).
"""

import base64
import math
import os
import re
import shutil
import struct
import subprocess
import tempfile
import unittest
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import LinearQuadraticRegulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from cmd_drake.errors import ScenarioError
from cmd_drake.model import geometry
from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.params import CmdParameters
from cmd_drake.systems.plant import CmdPlant
from cmd_drake.visualization import meshcat_viz as mv, plots

_MESHCAT = None


def meshcat() -> Meshcat:
    global _MESHCAT
    if _MESHCAT is None:
        _MESHCAT = Meshcat(MeshcatParams(host="localhost", port=0))
    return _MESHCAT


# -- a minimal msgpack reader (to inspect what Meshcat holds and what the HTML embeds)
def unpack(b: bytes):
    def read(i):
        c = b[i]
        i += 1
        if c <= 0x7F:
            return c, i
        if c >= 0xE0:
            return c - 0x100, i
        if 0x80 <= c <= 0x8F:
            return read_map(i, c & 0x0F)
        if 0x90 <= c <= 0x9F:
            return read_array(i, c & 0x0F)
        if 0xA0 <= c <= 0xBF:
            n = c & 0x1F
            return b[i:i + n].decode(), i + n
        if c in (0xC0, 0xC2, 0xC3):
            return {0xC0: None, 0xC2: False, 0xC3: True}[c], i
        fixed = {0xCA: ">f", 0xCB: ">d", 0xCC: ">B", 0xCD: ">H", 0xCE: ">I", 0xCF: ">Q",
                 0xD0: ">b", 0xD1: ">h", 0xD2: ">i", 0xD3: ">q"}
        if c in fixed:
            n = struct.calcsize(fixed[c])
            return struct.unpack(fixed[c], b[i:i + n])[0], i + n
        lengths = {0xC4: 1, 0xC5: 2, 0xC6: 4, 0xD9: 1, 0xDA: 2, 0xDB: 4,
                   0xDC: 2, 0xDD: 4, 0xDE: 2, 0xDF: 4, 0xC7: 1, 0xC8: 2, 0xC9: 4}
        if c in lengths:
            k = lengths[c]
            n = int.from_bytes(b[i:i + k], "big")
            i += k
            if c in (0xC4, 0xC5, 0xC6):
                return bytes(b[i:i + n]), i + n
            if c in (0xD9, 0xDA, 0xDB):
                return b[i:i + n].decode(), i + n
            if c in (0xDC, 0xDD):
                return read_array(i, n)
            if c in (0xDE, 0xDF):
                return read_map(i, n)
            return ("ext", b[i], bytes(b[i + 1:i + 1 + n])), i + 1 + n
        if 0xD4 <= c <= 0xD8:
            n = 1 << (c - 0xD4)
            return ("ext", b[i], bytes(b[i + 1:i + 1 + n])), i + 1 + n
        raise ValueError(f"msgpack byte 0x{c:02x} not handled")

    def read_array(i, n):
        out = []
        for _ in range(n):
            v, i = read(i)
            out.append(v)
        return out, i

    def read_map(i, n):
        out = {}
        for _ in range(n):
            k, i = read(i)
            v, i = read(i)
            out[k] = v
        return out, i

    value, _ = read(0)
    return value


def html_commands(html: str):
    """The Meshcat commands a StaticHtml file embeds (base64 msgpack)."""
    payloads = re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', html)
    return [unpack(base64.b64decode(p)) for p in payloads]


def meshcat_transform(mc: Meshcat, path: str) -> np.ndarray:
    return np.array(unpack(mc._GetPackedTransform(path))["matrix"]).reshape(4, 4).T


def lqr_loop(mc, params, x0, T, record=True, **viz_kwargs):
    """A CmdPlant balanced by a continuous LQR (designed here, not the project's
    controller), visualized; returns (simulator, plant, plant context, viz)."""
    design = CmdPlant(params, wheel_angles=False)
    ctx = design.CreateDefaultContext()
    design.get_input_port(0).FixValue(ctx, np.zeros(params.n_w))
    Q = np.diag([0.5, 0.5, 0.5, 1.0, 0.1, 0.1, 0.1, 0.1])
    lqr = LinearQuadraticRegulator(design, ctx, Q, 5.0 * np.eye(params.n_w))
    builder = DiagramBuilder()
    plant = builder.AddSystem(CmdPlant(params))
    ctrl = builder.AddSystem(lqr)
    builder.Connect(plant.GetOutputPort("state"), ctrl.get_input_port())
    builder.Connect(ctrl.get_output_port(), plant.get_input_port(0))
    viz = mv.add_cmd_visualizer(builder, plant, mc, **viz_kwargs)
    diagram = builder.Build()
    sim = Simulator(diagram)
    pctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.SetState(pctx, x0)
    if record:
        mv.start_recording(mc, fps=30)
    sim.AdvanceTo(T)
    if record:
        mv.finish_recording(mc)
    return sim, plant, pctx, viz


class TestGeometry(unittest.TestCase):
    """The drawn robot follows the model's conventions."""

    def setUp(self):
        self.p = CmdParameters.prototype()
        self.rng = np.random.default_rng(7)

    def test_body_dimensions_from_cuboid_inertias(self):
        p = self.p
        d = geometry.body_dimensions(p)
        w_c, d_c, h_c = d["cuboid"]
        # The cuboid (4.4.8) reproduces the three inertias.
        self.assertAlmostEqual(p.m_p * (w_c**2 + h_c**2) / 12, p.I_pby, places=12)
        self.assertAlmostEqual(p.m_p * (w_c**2 + d_c**2) / 12, p.I_pbz, places=12)
        self.assertAlmostEqual(p.m_p * (d_c**2 + h_c**2) / 12, p.I_pbx, places=12)
        self.assertGreaterEqual(d["height"], 2 * p.h_p)
        self.assertGreaterEqual(d["width"], max(p.l) - min(p.l))
        self.assertTrue(2 * p.r_w <= d["depth"] <= 3.4 * p.r_w + 1e-12)
        self.assertGreater(d["bottom"], p.r_w)  # the box clears the wheels
        # Prototype: 0.36 m tall, 0.24 m wide, 0.10 m deep.
        self.assertAlmostEqual(d["height"], 0.362, delta=0.001)

    def test_lean_moves_com_toward_minus_body_y(self):
        p = self.p
        for _ in range(20):
            x = np.zeros(8)
            x[:4] = self.rng.uniform([-2, -2, -np.pi, -1.2], [2, 2, np.pi, 1.2])
            X_WB, X_BP, _ = mv.robot_poses(p, x)
            com = (X_WB @ X_BP).multiply(np.array([0.0, 0.0, p.h_p]))
            th = x[3]
            body = np.array([0.0, -p.h_p * math.sin(th), p.r_w + p.h_p * math.cos(th)])
            c, s = math.cos(x[2]), math.sin(x[2])
            expect = np.array([x[0] + c * body[0] - s * body[1], x[1] + s * body[0] + c * body[1],
                               body[2]])
            np.testing.assert_allclose(com, expect, atol=1e-12)
        _, X_BP, _ = mv.robot_poses(p, [0, 0, 0, 0.2, 0, 0, 0, 0])
        self.assertLess(X_BP.multiply(np.array([0, 0, p.h_p]))[1], 0.0)

    def test_wheels_on_axis_and_spin_direction(self):
        p = self.p
        th = self.rng.uniform(-3, 3, p.n_w)
        x = np.array([0.3, -0.2, 0.7, 0.4, 0, 0, 0, 0])
        X_WB, _, X_BW = mv.robot_poses(p, x, th)
        for i, X in enumerate(X_BW):
            np.testing.assert_allclose(X.translation(), [p.l[i], 0.0, p.r_w], atol=1e-15)
            np.testing.assert_allclose(X.rotation().col(0), [1, 0, 0], atol=1e-15)
            # Positive wheel rate moves the wheel's lowest material point toward
            # +y at r_w dtheta: the kinematics' contact velocity (3.1.5).
            h = 1e-6
            Xp = mv.robot_poses(p, x, th + h)[2][i]
            q_wheel = X.inverse().multiply(np.array([p.l[i], 0.0, 0.0]))
            dq = (Xp.multiply(q_wheel) - X.multiply(q_wheel)) / h
            np.testing.assert_allclose(dq, [0, p.r_w, 0], atol=1e-6)
        # Wheels follow yaw, not lean.
        _, _, X0 = mv.robot_poses(p, np.r_[x[:3], -0.4, x[4:]], th)
        np.testing.assert_allclose(X0[1].GetAsMatrix4(), X_BW[1].GetAsMatrix4())

    def test_rollers_show_the_no_slip_direction(self):
        """The drawn roller at the contact point lies along alpha_i, and
        the kinematics' wheel rates give no contact velocity along it."""
        for alpha in ([math.pi / 4, -math.pi / 4, math.pi / 4, -math.pi / 4],
                      [0.5, 0.9, -0.7]):
            n = len(alpha)
            p = CmdParameters.prototype().replace(alpha=alpha, l=list(np.linspace(-0.1, 0.1, n)))
            kin = CmdKinematics(p)
            v = self.rng.normal(size=3)
            dtheta = kin.wheel_rates(v)
            for i in range(n):
                rollers = geometry.roller_poses(p, i)
                low = min(rollers, key=lambda X: X.translation()[2])
                axis = low.rotation().col(2)
                np.testing.assert_allclose(low.translation(), [0, 0, -(p.r_w - p.r_r)], atol=1e-12)
                np.testing.assert_allclose(abs(axis @ geometry.roller_axes(p)[i]), 1.0, atol=1e-12)
                v_contact = np.array([v[0], v[1] + p.l[i] * v[2] + p.r_w * dtheta[i], 0.0])
                self.assertAlmostEqual(float(axis @ v_contact), 0.0, places=10)
                self.assertGreater(axis[0] * axis[1] * alpha[i], 0.0)  # handedness


class TestVisualizer(unittest.TestCase):

    def setUp(self):
        self.mc = meshcat()
        self.mc.Delete()
        self.p = CmdParameters.prototype()

    def test_ports_and_wiring(self):
        for wheel_angles in (True, False):
            builder = DiagramBuilder()
            plant = builder.AddSystem(CmdPlant(self.p, wheel_angles=wheel_angles))
            viz = mv.add_cmd_visualizer(builder, plant, self.mc, prefix="wiring")
            self.assertIsInstance(viz, mv.CmdMeshcatVisualizer)
            self.assertEqual(viz.get_state_input_port().size(), 8)
            self.assertEqual(viz.get_wheel_angles_input_port().size(), self.p.n_w)
            src = builder.AddSystem(ConstantVectorSource(np.zeros(self.p.n_w)))
            builder.Connect(src.get_output_port(), plant.get_input_port(0))
            diagram = builder.Build()
            ctx = diagram.CreateDefaultContext()
            x = np.array([0.5, -0.25, 0.3, 0.2, 0, 0, 0, 0])
            th = np.arange(1.0, self.p.n_w + 1)
            plant.SetState(plant.GetMyMutableContextFromRoot(ctx), x, th if wheel_angles else None)
            diagram.ForcedPublish(ctx)
            X_WB, X_BP, X_BW = mv.robot_poses(self.p, x, th if wheel_angles else None)
            np.testing.assert_allclose(meshcat_transform(self.mc, "wiring/yaw"),
                                       X_WB.GetAsMatrix4(), atol=1e-12)
            np.testing.assert_allclose(meshcat_transform(self.mc, "wiring/yaw/body"),
                                       X_BP.GetAsMatrix4(), atol=1e-12)
            np.testing.assert_allclose(meshcat_transform(self.mc, "wiring/yaw/wheel_2"),
                                       X_BW[2].GetAsMatrix4(), atol=1e-12)
            for path in ("wiring/yaw/body/box", "wiring/yaw/wheel_0/roller_0", "wiring/yaw/wheel_3/bar"):
                self.assertTrue(self.mc.HasPath(path), path)
            self.mc.Delete("wiring")

    def test_bad_arguments(self):
        with self.assertRaisesRegex(ScenarioError, "publish_period"):
            mv.CmdMeshcatVisualizer(self.mc, self.p, publish_period=0.0)
        with self.assertRaisesRegex(ScenarioError, "waypoints"):
            mv.draw_waypoints(self.mc, [[1, 2, 3, 4]])
        with self.assertRaisesRegex(ScenarioError, "walls\\[0\\]"):
            mv.draw_walls(self.mc, [((0, 0, 0), (1, -1, 1))])

    def test_recorded_replay_html(self):
        x0 = np.array([0.0, -0.4, 0.2, 0.15, 0, 0, 0, 0])
        T = 2.0
        _, plant, pctx, _ = lqr_loop(self.mc, self.p, x0, T, prefix="rec")
        x_end = plant.get_output_port(0).Eval(pctx)
        self.assertLess(abs(x_end[3]), 0.15)  # balanced, moving toward the origin
        # The trail: consecutive chunks starting at the initial position.
        self.assertTrue(self.mc.HasPath("rec/trail/seg_00000"))
        self.assertTrue(self.mc.HasPath("rec/trail/seg_00003"))
        with tempfile.TemporaryDirectory() as d:
            out = mv.save_replay_html(self.mc, Path(d) / "sub" / "replay.html")
            self.assertEqual(out, Path(d) / "sub" / "replay.html")
            self.assertEqual(os.listdir(out.parent), ["replay.html"])  # no temp file left
            html = out.read_text()
        self.assertGreater(len(html), 100_000)
        cmds = html_commands(html)
        anims = [c for c in cmds if isinstance(c, dict) and c.get("type") == "set_animation"]
        self.assertEqual(len(anims), 1)
        tracks = {a["path"]: a["clip"]["tracks"] for a in anims[0]["animations"]}
        fps = anims[0]["animations"][0]["clip"]["fps"]
        self.assertEqual(fps, 30)
        pos = next(t for t in tracks["/drake/rec/yaw"] if t["name"] == ".position")
        times = [k["time"] for k in pos["keys"]]
        self.assertEqual(times[0], 0)
        self.assertGreaterEqual(len(times), int(T * fps))
        np.testing.assert_allclose(pos["keys"][0]["value"], [x0[0], x0[1], 0.0], atol=1e-12)
        np.testing.assert_allclose(pos["keys"][-1]["value"], [x_end[0], x_end[1], 0.0], atol=2e-3)
        self.assertIn("/drake/rec/yaw/body", tracks)
        self.assertIn("/drake/rec/yaw/wheel_3", tracks)
        # A trail chunk is hidden at frame 0 and shown later (so it grows in the replay).
        vis = next(t for t in tracks["/drake/rec/trail/seg_00002"] if t["name"] == ".visible")
        keys = sorted((k["time"], k["value"]) for k in vis["keys"])
        self.assertEqual(keys[0], (0, False))
        self.assertEqual(keys[-1][1], True)
        self.assertGreater(keys[-1][0], 0)
        # The trail geometry itself is in the scene.
        objects = [c["path"] for c in cmds if isinstance(c, dict) and c.get("type") == "set_object"]
        self.assertIn("/drake/rec/trail/seg_00000", objects)
        self.assertIn("/drake/rec/yaw/body/box", objects)

    def test_trail_is_capped_and_reset(self):
        mc = self.mc
        x0 = np.array([0.0, -0.6, 0.0, 0.0, 0, 0, 0, 0])
        sim, plant, pctx, viz = lqr_loop(mc, self.p, x0, 2.0, record=False, prefix="cap",
                                         path_points=20)
        packed = mc._GetPackedProperty("cap/trail/seg_00000", "visible")
        self.assertEqual(unpack(packed)["value"], False)
        last = max(k for k in range(200) if mc.HasPath(f"cap/trail/seg_{k:05d}"))
        self.assertGreater(last, 4)
        self.assertFalse(mc._GetPackedProperty(f"cap/trail/seg_{last:05d}", "visible"))
        # A new simulation of the same diagram starts a fresh trail.
        sim.get_mutable_context().SetTime(0.0)
        plant.SetState(pctx, x0)
        sim.Initialize()
        self.assertFalse(mc.HasPath("cap/trail/seg_00000"))  # one point: no line yet
        sim.AdvanceTo(0.3)
        self.assertTrue(mc.HasPath("cap/trail/seg_00000"))
        self.assertFalse(mc._GetPackedProperty("cap/trail/seg_00000", "visible"))
        self.assertFalse(mc.HasPath(f"cap/trail/seg_{last:05d}"))

    def test_static_extras(self):
        mc = self.mc
        mv.draw_waypoints(mc, [[0, 0], [1, 1], [2, 0]])
        mv.draw_waypoints(mc, np.array([[0, 0, 0.1]]), prefix="cmd/wp3")
        mv.draw_planned_path(mc, [[0, 0], [0.5, 0.2], [1, 1]])
        mv.draw_walls(mc, [((1.0, 0.0, 0.25), (0.1, 0.5, 0.5)), ((1.0, 1.0, 0.25), (0.1, 0.5, 0.5))])
        for path in ("cmd/waypoints/wp_0002", "cmd/wp3/wp_0000", "cmd/plan", "cmd/walls/wall_001"):
            self.assertTrue(mc.HasPath(path), path)
        self.assertFalse(mc.HasPath("cmd/waypoints/wp_0003"))
        np.testing.assert_allclose(meshcat_transform(mc, "cmd/waypoints/wp_0001")[:3, 3], [1, 1, 0.02])
        mv.draw_waypoints(mc, [[5, 5]])  # replaces the earlier set
        self.assertFalse(mc.HasPath("cmd/waypoints/wp_0001"))


def _chromium():
    return shutil.which("chromium") or (
        "/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)


def screenshot(html: Path, png: Path, budget_ms: int, chromium: str, attempts: int = 5,
               timeout_s: float = 45.0) -> np.ndarray:
    """A headless-chromium screenshot of ``html`` after ``budget_ms`` of
    virtual time.  Chromium occasionally stalls in headless screenshot mode
    (measured: 1 attempt in 12 never exits; the others take 3-14 s); each
    attempt runs in its own process group, which is killed whole on a
    time-out (its helper processes would otherwise hold the pipes open), and
    a fresh attempt starts with a fresh profile.  Five attempts of at most
    45 s: a stall costs 45 s, not 90, and five in a row are unlikely."""
    import signal

    import matplotlib.image as mpimg
    log = ""
    for _ in range(attempts):
        if png.exists():
            png.unlink()
        with tempfile.TemporaryDirectory() as profile, tempfile.TemporaryFile("w+") as err:
            cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                   "--no-first-run", "--disable-background-networking",
                   "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader",
                   f"--user-data-dir={profile}", "--window-size=800,600",
                   f"--virtual-time-budget={budget_ms}", f"--screenshot={png}", html.as_uri()]
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err,
                                    start_new_session=True)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            else:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)  # stray helper processes
                except ProcessLookupError:
                    pass
            err.seek(0)
            log = err.read()[-2000:]
        if png.exists() and png.stat().st_size > 0:
            return mpimg.imread(png)[..., :3]
    raise AssertionError(f"chromium wrote no screenshot in {attempts} attempts: {log}")


def blue_body_pixels(img: np.ndarray) -> int:
    """Pixels of the (saturated blue) body: the background and grid are grey."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.count_nonzero((b > 0.45) & (b - r > 0.3) & (b - g > 0.2)))


class TestChromiumRendering(unittest.TestCase):
    """The standalone replay renders the robot in headless chromium."""

    @classmethod
    def setUpClass(cls):
        cls.chromium = _chromium()
        if cls.chromium is None:
            raise unittest.SkipTest("chromium is not installed (apt-get install chromium); "
                                    "the CI installs it")

    def test_replay_renders_and_animates(self):
        mc = meshcat()
        mc.Delete()
        p = CmdParameters.prototype()
        x0 = np.array([0.0, -0.5, 0.4, 0.2, 0, 0, 0, 0])
        lqr_loop(mc, p, x0, 3.0, prefix="cmd")
        mv.draw_waypoints(mc, [[0.0, -0.5], [0.0, 0.0]])
        mv.look_at(mc, (0.0, -0.2, 0.12), (0.62, -0.5, 0.22))
        with tempfile.TemporaryDirectory() as d:
            html = mv.save_replay_html(mc, Path(d) / "replay.html")
            early = screenshot(html, Path(d) / "early.png", 200, self.chromium)
            late = screenshot(html, Path(d) / "late.png", 5000, self.chromium)
            keep = os.environ.get("CMD_DRAKE_RENDERING_PNG")
            if keep:
                shutil.copyfile(Path(d) / "late.png", keep)
        self.assertEqual(late.shape[:2], (600, 800))
        colours = np.unique((late * 255).astype(np.uint8).reshape(-1, 3), axis=0).shape[0]
        self.assertGreater(colours, 200)
        self.assertGreater(float(late.std()), 0.03)
        # The robot's body is on screen, and it has moved between the frames.
        self.assertGreater(blue_body_pixels(late), 2000)
        self.assertGreater(blue_body_pixels(early), 2000)
        self.assertGreater(float(np.abs(late - early).mean()), 2e-3)


class TestPlots(unittest.TestCase):

    def test_pngs_written(self):
        import matplotlib.image as mpimg
        t = np.linspace(0, 2, 101)
        x = np.column_stack([np.sin(k * t + k) for k in range(8)])
        ref = np.full_like(x, np.nan)
        ref[:, 1] = 1.0
        tau = 0.1 * np.column_stack([np.cos(t * (i + 1)) for i in range(4)])
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            outs = [plots.plot_states(t, x, d / "states.png", reference=ref, title="test"),
                    plots.plot_states(t, x.T, d / "states_T.png"),
                    plots.plot_torques(t, tau, d / "plots" / "torques.png", limit=0.1),
                    plots.plot_path(x[:, 0], x[:, 1], d / "path.png",
                                    reference_xy=np.column_stack([t, t]), waypoints=[[0, 1], [1, 1]]),
                    plots.plot_path(x[:, 0], x[:, 1], d / "target.png", reference_xy=[0.0, 1.0])]
            for out in outs:
                self.assertTrue(out.exists())
                img = mpimg.imread(out)
                self.assertGreater(img.shape[0], 300)
                self.assertGreater(float(img[..., :3].std()), 0.05)  # not blank
            self.assertEqual(sorted(os.listdir(d)),
                             ["path.png", "plots", "states.png", "states_T.png", "target.png"])
        with self.assertRaisesRegex(ScenarioError, "x:"):
            plots.plot_states(t, x[:, :7], "/tmp/never.png")
        with self.assertRaisesRegex(ScenarioError, "limit"):
            plots.plot_torques(t, tau, "/tmp/never.png", limit=-1)
        self.assertFalse(os.path.exists("/tmp/never.png"))


class TestQuietCorner(unittest.TestCase):
    """The legend goes where the lines leave room (the stand-in for ``loc="best"``)."""

    def _axes(self):
        from matplotlib.figure import Figure
        return Figure().subplots()

    def test_each_corner_by_counts(self):
        rng = np.random.default_rng(4)
        for corner in plots.CORNERS:
            ax = self._axes()
            u, v = rng.uniform(0, 1, 400), rng.uniform(0, 1, 400)
            keep = ~((u >= 0.7 if "right" in corner else u <= 0.3)
                     & (v >= 0.7 if "upper" in corner else v <= 0.3))
            ax.plot(u[keep], v[keep], "."), ax.plot([0, 1], [0, 1], lw=0)
            ax.set_xlim(0, 1), ax.set_ylim(0, 1)
            self.assertEqual(plots.quiet_corner(ax), corner)

    def test_degenerate_axes(self):
        ax = self._axes()
        self.assertEqual(plots.quiet_corner(ax), plots.CORNERS[0])   # no lines
        ax.plot([0.0, 1.0], [np.nan, np.nan])
        self.assertIn(plots.quiet_corner(ax), plots.CORNERS)


class TestPathWalls(unittest.TestCase):
    """path.png draws a scenario's walls (inspected on the matplotlib axes)."""

    WALLS = [([-0.35, 1.0], [0.5, 0.1]), ([0.35, 1.0], [0.5, 0.1])]  # gap_navigation.yaml

    @staticmethod
    def _saved_figures(call):
        """Run ``call(folder)`` and return ``{file name: Figure}`` of every plot saved."""
        from unittest import mock
        figures = {}
        real = plots.save_figure

        def capture(fig, path):
            figures[Path(path).name] = fig
            return real(fig, path)

        # drawn in this process (not in forked children: cmd_drake.runner._Figures)
        with mock.patch.object(plots, "save_figure", capture), tempfile.TemporaryDirectory() as d, \
                mock.patch("cmd_drake.runner._parallel", return_value=False):
            call(Path(d))
        return figures

    @staticmethod
    def _rectangles(ax):
        from matplotlib.patches import Rectangle
        return [p for p in ax.patches if isinstance(p, Rectangle)]

    def assertWalls(self, ax, walls):
        rects = self._rectangles(ax)
        self.assertEqual(len(rects), len(walls))
        for r, (c, size) in zip(rects, walls):
            np.testing.assert_allclose(r.get_xy(), [c[0] - size[0] / 2, c[1] - size[1] / 2])
            self.assertAlmostEqual(r.get_width(), size[0])
            self.assertAlmostEqual(r.get_height(), size[1])
        self.assertIn("walls", ax.get_legend_handles_labels()[1])
        lo, hi = ax.get_xlim()
        self.assertLessEqual(lo, -0.6)   # the walls are inside the view
        self.assertGreaterEqual(hi, 0.6)

    def test_plot_path_draws_walls_as_rectangles(self):
        t = np.linspace(0.0, 1.0, 50)
        figs = self._saved_figures(lambda d: plots.plot_path(
            0.01 * np.sin(t), 2 * t, d / "path.png", reference_xy=np.column_stack([0 * t, 2 * t]),
            walls=self.WALLS))
        self.assertWalls(figs["path.png"].axes[0], self.WALLS)

    def test_plot_path_without_walls_draws_no_rectangle(self):
        figs = self._saved_figures(lambda d: plots.plot_path([0, 1], [0, 1], d / "path.png"))
        self.assertEqual(self._rectangles(figs["path.png"].axes[0]), [])

    def test_bad_walls(self):
        for walls in ([([0, 0], [0.0, 1.0])], [([0, 0],)], [([0, "a"], [1, 1])]):
            with self.subTest(walls=walls), self.assertRaisesRegex(ScenarioError, r"walls\[0\]"):
                plots.plot_path([0, 1], [0, 1], "/tmp/never.png", walls=walls)
        self.assertFalse(os.path.exists("/tmp/never.png"))

    def test_gap_navigation_path_png_has_its_walls(self):
        from cmd_drake.runner import run_scenario
        from cmd_drake.scenario import load_scenario
        scenario = load_scenario(Path(__file__).resolve().parents[1] / "diagrams" /
                                 "gap_navigation.yaml").replace(estimator=None)
        self.assertEqual(scenario.reference.wall_boxes(), self.WALLS)
        figs = self._saved_figures(lambda d: run_scenario(scenario, out_dir=d / "out",
                                                          duration=0.05, replay=False))
        self.assertWalls(figs["path.png"].axes[0], self.WALLS)


if __name__ == "__main__":
    unittest.main()
