"""``cmd-drake export``: the designed controller as C99, compiled with the system C
compiler and compared with the Python controller on the states of real closed-loop
runs (`cmd_drake.export`)."""

import contextlib
import io
import math
import os
import re
import shutil
import subprocess
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.export import c_source, export_controller, export_files

REPO = Path(__file__).resolve().parents[1]
DIAGRAMS = REPO / "diagrams"
GCC = shutil.which("gcc")
TOLERANCE = 1e-12

#: A probe of cmd_controller_reference: one time per stdin line, prints x_ref and tau_ff.
REFERENCE_PROBE = r"""#include <stdio.h>
#include "cmd_controller.h"
int main(void)
{
    double t, x_ref[CMD_N_X], tau_ff[CMD_N_W];
    int i;
    while (scanf("%lf", &t) == 1) {
        if (!cmd_controller_reference(t, x_ref, tau_ff)) {
            return 3;
        }
        for (i = 0; i < CMD_N_X; ++i) {
            printf("%.17g,", x_ref[i]);
        }
        for (i = 0; i < CMD_N_W; ++i) {
            printf("%.17g%s", tau_ff[i], i + 1 < CMD_N_W ? "," : "\n");
        }
    }
    return 0;
}
"""


#: A probe of the MPC's QP steps.  Rows: mode, t, x (8), x_ref (8)[, z (n_z)]: mode 0
#: the update alone, 1 then cmd_mpc_first_input(z), 2 then cmd_mpc_solve_failed, 3 the
#: update with the previewed poses given (nr x 3 after x_ref); prints
#: the status, tau, then the state's parameter p and QP data f, bupper, bupper_hard,
#: blower, inside.
MPC_PROBE = r"""#include <stdio.h>
#include "cmd_controller.h"
int main(void)
{
    static cmd_controller_state s;
    double t, x[CMD_N_X], r[CMD_N_X], ff[CMD_N_W] = {0.0}, tau[CMD_N_W], z[CMD_MPC_NZ];
    int i, mode;
    cmd_controller_init(&s);
    while (scanf("%d", &mode) == 1 && scanf("%lf", &t) == 1) {
        int status;
        for (i = 0; i < CMD_N_X; ++i) if (scanf("%lf", &x[i]) != 1) return 2;
        for (i = 0; i < CMD_N_X; ++i) if (scanf("%lf", &r[i]) != 1) return 2;
        if (mode == 1) for (i = 0; i < CMD_MPC_NZ; ++i) if (scanf("%lf", &z[i]) != 1) return 2;
        if (mode == 3) {
            for (i = 0; i < 3 * CMD_MPC_NR; ++i) if (scanf("%lf", &s.preview[i / 3][i % 3]) != 1) return 2;
            s.preview_given = 1;
        }
        status = cmd_controller_update(&s, t, x, r, ff, tau);
        if (status == 1 && mode == 1) cmd_mpc_first_input(&s, z, tau);
        if (status == 1 && mode == 2) status = cmd_mpc_solve_failed(&s, tau);
        printf("%d", status);
        for (i = 0; i < CMD_N_W; ++i) printf(",%.17g", tau[i]);
        for (i = 0; i < CMD_MPC_NP; ++i) printf(",%.17g", s.p[i]);
        for (i = 0; i < CMD_MPC_NZ; ++i) printf(",%.17g", s.f[i]);
        for (i = 0; i < CMD_MPC_NB; ++i) printf(",%.17g", s.bupper[i]);
        for (i = 0; i < CMD_MPC_NB; ++i) printf(",%.17g", s.bupper_hard[i]);
        for (i = 0; i < CMD_MPC_NB; ++i) printf(",%.17g", s.blower[i]);
        printf(",%d", s.inside);
        printf("\n");
    }
    return 0;
}
"""


#: The exported MPC closed with DAQP's C library (`daqp_quadprog`, hard_first as
#: documented in cmd_controller.h): rows t, x (8), x_ref (8); prints t, tau, status.
DAQP_LOOP = r"""/* the exported MPC closed with DAQP's C library: rows t, x (8), x_ref (8) on stdin,
   t, tau, status on stdout */
#include <stdio.h>
#include <string.h>
#include "api.h"
#include "cmd_controller.h"

int main(void)
{
    static cmd_controller_state s;
    static double H[CMD_MPC_NZ * CMD_MPC_NZ], H_priced[CMD_MPC_NZ * CMD_MPC_NZ];
    static double A[CMD_MPC_M * CMD_MPC_NZ], z[CMD_MPC_NZ], lam[CMD_MPC_NB];
    static int sense[CMD_MPC_NB];
    double t, x[CMD_N_X], r[CMD_N_X], ff[CMD_N_W] = {0.0}, tau[CMD_N_W];
    DAQPSettings settings;
    int i;
    cmd_mpc_matrices(H, A);
    cmd_mpc_priced_hessian(H_priced);
    daqp_default_settings(&settings);
    settings.primal_tol = 1e-12;
    cmd_controller_init(&s);
    while (scanf("%lf", &t) == 1) {
        int status;
        for (i = 0; i < CMD_N_X; ++i) if (scanf("%lf", &x[i]) != 1) return 2;
        for (i = 0; i < CMD_N_X; ++i) if (scanf("%lf", &r[i]) != 1) return 2;
        status = cmd_controller_update(&s, t, x, r, ff, tau);
        if (status == 1) {
            int pass, solved = 0;
            for (pass = CMD_MPC_HARD_FIRST ? 0 : 1; pass < 2 && !solved; ++pass) {
                DAQPProblem qp;
                DAQPResult res;
                memset(&qp, 0, sizeof qp);
                memset(&res, 0, sizeof res);
                memset(sense, 0, sizeof sense);
                qp.n = CMD_MPC_NZ;
                qp.m = CMD_MPC_NB;
                qp.ms = CMD_MPC_NZ;
                qp.H = (pass == 1 && s.inside) ? H_priced : H;
                qp.f = s.f;
                qp.A = A;
                qp.bupper = pass == 0 ? s.bupper_hard : s.bupper;
                qp.blower = s.blower;
                qp.sense = sense;
                res.x = z;
                res.lam = lam;
                daqp_quadprog(&res, &qp, &settings);
                solved = res.exitflag >= 1;
            }
            status = solved ? cmd_mpc_first_input(&s, z, tau) : cmd_mpc_solve_failed(&s, tau);
        }
        printf("%.17g", t);
        for (i = 0; i < CMD_N_W; ++i) printf(",%.17g", tau[i]);
        printf(",%d\n", status);
    }
    return 0;
}
"""

#: A DAQP source tree (its include/ and src/) for `DaqpLibraryTest`.
DAQP_SOURCE = os.environ.get("CMD_DRAKE_DAQP_SOURCE")


def c_table_values(source: str, name: str) -> np.ndarray:
    """The numbers of the exported table ``name``, read back from the C text."""
    m = re.search(r"static const double %s((?:\[\d+\])+) =\s*(\{.*?\});" % name, source, re.S)
    dims = [int(v) for v in re.findall(r"\d+", m.group(1))]
    body = m.group(2).replace("{", " ").replace("}", " ").replace("(-HUGE_VAL)", "-inf")
    return np.array([float(v) for v in body.replace("HUGE_VAL", "inf").split(",")]).reshape(dims)


def _rows(*columns) -> str:
    table = np.column_stack(columns)
    return "\n".join(",".join("%.17g" % v for v in row) for row in table) + "\n"


def compile_export(directory: Path, *sources, program="controller") -> Path:
    """Compile ``sources`` (default the harness) with ``cmd_controller.c`` by
    ``gcc -std=c99 -Wall -Wextra -Werror -O2``; returns the program."""
    sources = sources or (c_source.HARNESS,)
    cmd = [GCC, *c_source.CFLAGS, *sources, c_source.SOURCE, "-lm", "-o", program]
    done = subprocess.run(cmd, cwd=directory, capture_output=True, text=True)
    if done.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed:\n{done.stderr[:4000]}")
    return directory / program


def run_program(program: Path, text: str) -> np.ndarray:
    done = subprocess.run([str(program)], input=text, capture_output=True, text=True,
                          cwd=program.parent)
    if done.returncode != 0:
        raise AssertionError(f"{program.name} exited {done.returncode}: {done.stderr}")
    return np.loadtxt(io.StringIO(done.stdout), delimiter=",", ndmin=2)


def closed_loop(name: str, duration: float, *overrides):
    """A real run of the bundled scenario ``name`` logged at every control update
    (``log_rate_hz`` = the controller's rate, the true state fed back) and its
    rows per update (`RunResult.per_update`)."""
    from cmd_drake.diagram import build, simulate
    from cmd_drake.scenario import load_scenario
    scenario = load_scenario(DIAGRAMS / f"{name}.yaml", overrides=["estimator=none", *overrides])
    period = scenario.controller.period
    # a whole number of control periods, so that every update has its logged state
    scenario = scenario.replace(duration=period * round(duration / period),
                                log_rate_hz=1.0 / period)
    built = build(scenario)
    result = simulate(built)
    return scenario, built, result, result.per_update()


@unittest.skipIf(GCC is None, "gcc is not on PATH: the exported C is compiled with the system "
                              "compiler gcc (install it, e.g. apt-get install -y gcc)")
class CompiledAgainstPythonTest(unittest.TestCase):
    """The compiled update against the Python controller on a run's logged states."""

    #: max |C - Python| per controller, measured by the tests below
    measured = {}

    def setUp(self):
        self.tmp = Path(tempfile.mkdtemp(prefix="cmd_export_test_"))
        self.addCleanup(shutil.rmtree, self.tmp, True)

    def export_and_compile(self, scenario):
        out = self.tmp / scenario.name
        export_controller(scenario, out)
        return out, compile_export(out)

    def check_against_run(self, name, duration, *overrides, saturates=True):
        scenario, built, result, rows = closed_loop(name, duration, *overrides)
        out, program = self.export_and_compile(scenario)
        # the scenario's reference, from the export itself
        c = run_program(program, _rows(rows["t"], rows["x"]))
        self.assertEqual(c.shape, (len(rows["t"]), 2 + scenario.plant.n_w))
        np.testing.assert_array_equal(c[:, 0], rows["t"])
        np.testing.assert_array_equal(c[:, -1], 0)
        error = float(np.max(np.abs(c[:, 1:-1] - rows["tau"])))
        self.assertLessEqual(error, TOLERANCE, f"{name}: max |C - Python| = {error:.3g}")
        limit = scenario.controller.torque_limit
        tau = rows["tau"]
        if saturates:   # the data reach the saturation, and also stay below it
            self.assertTrue(np.any(np.abs(tau) == limit), "no saturated step in the run")
        self.assertTrue(np.any(np.abs(tau) < 0.5 * limit), "no unsaturated step in the run")
        self.assertGreater(float(np.max(np.abs(tau))), 1e-3)
        self.measured[name] = error
        return scenario, built, rows, out, program, error

    def test_lqr_on_the_balance_run(self):
        scenario, built, rows, out, program, _ = self.check_against_run("balance", 2.0)
        # the logged reference given on each row gives the same torques
        c = run_program(program, _rows(rows["t"], rows["x"], rows["reference"]))
        self.assertLessEqual(float(np.max(np.abs(c[:, 1:-1] - rows["tau"]))), TOLERANCE)
        # and the Python controller called on the same states
        python = np.array([built.controller.control(x, r)
                           for x, r in zip(rows["x"], rows["reference"])])
        self.assertLessEqual(float(np.max(np.abs(c[:, 1:-1] - python))), TOLERANCE)
        # any yaw, also many turns away from the reference's (the wrapped error)
        x = rows["x"].copy()
        x[:, 2] = np.random.default_rng(2).uniform(-40.0, 40.0, len(x))
        c = run_program(program, _rows(rows["t"], x, rows["reference"]))
        python = np.array([built.controller.control(xk, r) for xk, r in zip(x, rows["reference"])])
        self.assertLessEqual(float(np.max(np.abs(c[:, 1:-1] - python))), TOLERANCE)
        self.assertGreater(float(np.ptp(c[:, 1:-1])), 0.05)
        # a different reference changes them (the rows' reference is used)
        moved = rows["reference"].copy()
        moved[:, 1] += 0.5
        c = run_program(program, _rows(rows["t"], rows["x"], moved))
        self.assertGreater(float(np.max(np.abs(c[:, 1:-1] - rows["tau"]))), 1e-3)

    def test_references_that_are_and_are_not_exported(self):
        from cmd_drake.scenario import load_scenario
        balance = load_scenario(DIAGRAMS / "balance.yaml")
        cases = (("none", balance.replace(reference=None), np.zeros(8)),
                 ("setpoint", balance, None),
                 ("ramp", load_scenario(DIAGRAMS / "mpc_ramp.yaml"), None))
        times = np.array([-1.0, 0.0, 0.3, 5.0])
        for label, scenario, origin in cases:
            with self.subTest(reference=label):
                out = self.tmp / label
                export_controller(scenario, out)
                (out / "probe.c").write_text(REFERENCE_PROBE)
                probe = compile_export(out, "probe.c", program="probe")
                done = subprocess.run([str(probe)], input=_rows(times), capture_output=True,
                                      text=True)
                if label == "ramp":   # not exported: the caller gives it
                    self.assertEqual(done.returncode, 3)
                    continue
                c = np.loadtxt(io.StringIO(done.stdout), delimiter=",", ndmin=2)
                want = [origin if origin is not None else scenario.reference.state(t)
                        for t in times]
                np.testing.assert_array_equal(c[:, :8], np.array(want))
                np.testing.assert_array_equal(c[:, 8:], 0.0)

    def test_lqr_with_three_wheels(self):
        self.check_against_run("balance_n3", 1.0)

    def test_velocity_lqr_with_its_integral_state(self):
        scenario, built, rows, out, program, _ = self.check_against_run("velocity_lqr", 2.0)
        # the integral matters: the same rows without it (each row a fresh start)
        fresh = [run_program(program, _rows(rows["t"][k:k + 1], rows["x"][k:k + 1]))[0, 1:-1]
                 for k in range(len(rows["t"]) - 50, len(rows["t"]))]
        self.assertGreater(float(np.max(np.abs(np.array(fresh) - rows["tau"][-50:]))), 1e-6)

    def test_tvlqr_with_its_plan_past_the_end(self):
        # a tighter limit than the motor controllers' so that some steps saturate
        scenario, built, rows, out, program, _ = self.check_against_run(
            "gap_navigation", 3.2, "controller.torque_limit=0.1")
        design = built.controller.design
        self.assertGreater(rows["t"][-1], design.times[-1], "the run outlives the plan")
        # off the control grid, with a given reference and feed-forward: the gain
        # looked up as the Python update does (kernels.tvlqr_update)
        from cmd_drake.control import kernels
        rng = np.random.default_rng(3)
        t = np.sort(rng.uniform(-0.1, design.times[-1] + 0.3, 600))
        t[:5] = design.times[0] + design.period * (np.arange(5) + 0.5)   # ties: half to even
        pick = rng.integers(0, len(rows["x"]), len(t))
        x, x_r = rows["x"][pick], rows["reference"][pick]
        ff = rng.uniform(-0.05, 0.05, (len(t), scenario.plant.n_w))
        c = run_program(program, _rows(t, x, x_r, ff))
        K = np.ascontiguousarray(design.K)
        integral, python = np.zeros(3), []
        for k in range(len(t)):
            tau = np.empty(scenario.plant.n_w)
            kernels.tvlqr_update(x[k], x_r[k], ff[k], integral, K, t[k], design.times[0],
                                 design.period, scenario.controller.torque_limit, tau, integral)
            python.append(tau)
        self.assertLessEqual(float(np.max(np.abs(c[:, 1:-1] - np.array(python)))), TOLERANCE)
        # the exported plan is the reference the loop read, and the first-order
        # hold of the plan between and beyond its samples
        probe_dir = out
        (probe_dir / "probe.c").write_text(REFERENCE_PROBE)
        probe = compile_export(probe_dir, "probe.c", program="probe")
        c = run_program(probe, _rows(rows["t"]))
        self.assertLessEqual(float(np.max(np.abs(c[:, :8] - rows["reference"]))), TOLERANCE)
        traj = built.reference_source.trajectory
        times = np.concatenate([[-1.0, traj.times[0]],
                                np.random.default_rng(0).uniform(-0.1, traj.times[-1] + 0.5,
                                                                 400),
                                traj.times[::97], [traj.times[-1], 100.0]])
        c = run_program(probe, _rows(times))
        want_x = np.array([traj.state_trajectory.value(t).ravel() for t in times])
        want_tau = np.array([traj.tau_trajectory.value(t).ravel() for t in times])
        self.assertLessEqual(float(np.max(np.abs(c[:, :8] - want_x))), TOLERANCE)
        self.assertLessEqual(float(np.max(np.abs(c[:, 8:] - want_tau))), TOLERANCE)


    def check_mpc(self, name, duration):
        """The MPC of scenario ``name``: the design's own answer exactly, the QP's data
        for DAQP as the design's update gives it, DAQP's solution of the exported
        numbers against the same solver on Python's and against the loop."""
        import daqp

        from cmd_drake.export.mpc import DAQP_BIG
        # the Python MPC solving with DAQP (hot-started), on the true state
        scenario, built, result, rows = closed_loop(name, duration, "controller.solver=daqp")
        out, program = self.export_and_compile(scenario)
        (out / "probe.c").write_text(MPC_PROBE)
        probe = compile_export(out, "probe.c", program="probe")
        ctrl = built.controller
        d = ctrl.design
        n, nz, m = d.n_w, d.n_z, d.qp.A.shape[0]
        n_p = d.qp.G_e.shape[1]
        limit = d.settings.torque_limit
        base = np.column_stack([rows["t"], rows["x"], rows["reference"]])

        def run(modes, extra=None):
            table = np.column_stack([modes, base] + ([] if extra is None else [extra]))
            lines = [" ".join(["%d" % row[0]] + ["%.17g" % v for v in
                                                 row[1:(18 + nz if row[0] == 1 else 18)]])
                     for row in table]
            c = run_program(probe, "\n".join(lines) + "\n")
            cols = np.cumsum([1, n, n_p, nz, nz + m, nz + m, nz + m, 1])
            return dict(zip(("status", "tau", "p", "f", "bupper", "bupper_hard", "blower",
                             "inside"), np.split(c, cols[:-1], axis=1)))

        got = run(np.zeros(len(base)))
        status = got["status"][:, 0].astype(int)
        own = status == 0
        self.assertTrue(own.any() and (~own).any(), np.bincount(status))
        # the steps the design answers itself: the run's torques
        own_error = float(np.max(np.abs(got["tau"][own] - rows["tau"][own])))
        self.assertLessEqual(own_error, TOLERANCE)
        # the exported matrices are the design's, and the per-step data its update's
        src = (out / c_source.SOURCE).read_text()
        np.testing.assert_array_equal(c_table_values(src, "CMD_MPC_H"), d.qp.H)
        np.testing.assert_array_equal(c_table_values(src, "CMD_MPC_A"), d.qp.A)
        H, A = d.qp.H, d.qp.A
        priced = H if d.qp.priced_H is None else d.qp.priced_H
        hard = np.zeros(nz, bool) if d.qp.hard_first is None else np.asarray(d.qp.hard_first)
        box_u = np.clip(d.qp.z_ub, -DAQP_BIG, DAQP_BIG)
        box_l = np.clip(d.qp.z_lb, -DAQP_BIG, DAQP_BIG)

        def solve(g, upper, upper_hard, lower, inside):
            # hard_first: the slacks held at zero first, then the softened QP
            for hessian, bound in (([(H, upper_hard)] if hard.any() else [])
                                   + [(priced if inside else H, upper)]):
                model = daqp.Model()
                model.setup(hessian, g, A, bound, lower)
                settings = model.settings
                settings["primal_tol"] = 1e-12   # as the loop's back end
                model.settings = settings
                z, _, flag, _ = model.solve()
                if flag >= 1:
                    return z
            self.fail("DAQP found no solution")

        zs, python_tau, data_error = np.zeros((len(base), nz)), [], 0.0
        steps = np.nonzero(~own)[0]
        for k in steps:
            theta = ctrl.parameter(rows["x"][k], rows["reference"][k], rows["t"][k])
            g, lb, ub, _ = d.qp.update(theta)
            want_u = np.concatenate([box_u, np.clip(ub, -DAQP_BIG, DAQP_BIG)])
            want_uh = want_u.copy()
            want_uh[:nz][hard] = 0.0
            want_l = np.concatenate([box_l, np.clip(lb, -DAQP_BIG, DAQP_BIG)])
            for key, want in (("p", theta), ("f", g), ("bupper", want_u),
                              ("bupper_hard", want_uh), ("blower", want_l)):
                data_error = max(data_error, float(np.max(np.abs(got[key][k] - want)
                                                          / np.maximum(1.0, np.abs(want)))))
            inside = bool(got["inside"][k, 0])
            zs[k] = solve(got["f"][k], got["bupper"][k], got["bupper_hard"][k],
                          got["blower"][k], inside)   # DAQP on the C's numbers
            python_tau.append(np.clip(d.first_input(solve(g, want_u, want_uh, want_l, inside),
                                                    theta), -limit, limit))
        self.assertLessEqual(data_error, TOLERANCE)
        got = run(np.where(own, 0, 1), zs)
        np.testing.assert_array_equal(got["status"][:, 0], np.where(own, 0, 1))
        tau = got["tau"]
        qp_error = float(np.max(np.abs(tau[steps] - np.array(python_tau))))
        self.assertLessEqual(qp_error, TOLERANCE, "the same solver on the C's and Python's data")
        # against the loop's command: the solver's tolerance (hot start against cold)
        loop_error = float(np.max(np.abs(tau - rows["tau"])))
        self.assertLessEqual(loop_error, 1e-8)
        self.measured[f"{name} (no QP)"] = own_error
        self.measured[f"{name} (QP steps, same solver)"] = qp_error
        self.measured[f"{name} (QP steps, against the loop)"] = loop_error
        # a failed solve: the shifted previous plan, else the saturated underlying law
        k = steps[np.nonzero(np.diff(steps) == 1)[0][0]]
        modes = np.zeros(len(base))
        modes[k], modes[k + 1] = 1, 2
        got = run(modes, zs)
        self.assertEqual(list(got["status"][[k, k + 1], 0]), [1, 2])
        theta = ctrl.parameter(rows["x"][k + 1], rows["reference"][k + 1], rows["t"][k + 1])
        want = np.clip(d.first_input(d.shifted(zs[k]), theta), -limit, limit)
        self.assertLessEqual(float(np.max(np.abs(got["tau"][k + 1] - want))), TOLERANCE)
        first = steps[0]
        modes = np.zeros(len(base))
        modes[first] = 2
        got = run(modes)
        # no plan only before the first update (the design's own answers are plans)
        self.assertEqual(got["status"][first, 0], 3 if first == 0 else 2)
        if first == 0:
            theta = ctrl.parameter(rows["x"][0], rows["reference"][0], rows["t"][0])
            want = np.clip(d.lqr_input(theta), -limit, limit)
            self.assertLessEqual(float(np.max(np.abs(got["tau"][0] - want))), TOLERANCE)
        return out, ctrl

    def test_mpc_pseudo_reference(self):
        self.check_mpc("mpc_balance", 3.0)

    def test_mpc_thesis_c_inf_with_preview(self):
        out, ctrl = self.check_mpc("mpc_y_step", 3.5)   # the step at 2 s
        # previewed poses given by the caller, their yaw across the +-pi cut and many
        # turns away from the robot's: the parameter as the Python design forms it
        rng = np.random.default_rng(4)
        nr = ctrl.design.nr
        lines, want = [], []
        for _ in range(200):
            x = rng.normal(size=8)
            x[2] = rng.uniform(-30.0, 30.0)
            poses = rng.normal(size=(nr, 3))
            poses[:, 2] = np.cumsum(rng.uniform(-4.0, 4.0, nr)) + rng.uniform(-20.0, 20.0)
            lines.append(" ".join(["3", "0.0"] + ["%.17g" % v for v in
                                                  np.concatenate([x, np.zeros(8),
                                                                  poses.ravel()])]))
            want.append(ctrl.design.parameter(x, None, poses))
        c = run_program(out / "probe", "\n".join(lines) + "\n")
        n_p = ctrl.design.qp.G_e.shape[1]
        got = c[:, 1 + ctrl.n_w:1 + ctrl.n_w + n_p]
        self.assertLessEqual(float(np.max(np.abs(got - np.array(want)))), TOLERANCE)


@unittest.skipIf(GCC is None or not DAQP_SOURCE,
                 "the exported MPC is closed with DAQP's C library only when "
                 "CMD_DRAKE_DAQP_SOURCE names a DAQP source tree (github.com/darnstrom/daqp: its "
                 "include/ and src/) and gcc is on PATH; CompiledAgainstPythonTest solves the "
                 "exported QPs with the daqp Python package instead")
class DaqpLibraryTest(unittest.TestCase):
    """The exported MPC and DAQP's C library together replay the loop's commands."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = Path(tempfile.mkdtemp(prefix="cmd_export_daqp_"))
        source = Path(DAQP_SOURCE)
        sources = sorted(str(p) for p in (source / "src").glob("*.c"))
        done = subprocess.run([GCC, "-std=c99", "-O2", "-w", "-I", str(source / "include"), "-c",
                               *sources], cwd=cls.tmp, capture_output=True, text=True)
        if done.returncode != 0:
            raise AssertionError(f"DAQP did not compile:\n{done.stderr[:3000]}")
        cls.objects = sorted(str(p) for p in cls.tmp.glob("*.o"))
        cls.include = str(source / "include")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, True)

    def check(self, name, duration):
        scenario, built, result, rows = closed_loop(name, duration, "controller.solver=daqp")
        out = self.tmp / name
        export_controller(scenario, out)
        (out / "daqp_loop.c").write_text(DAQP_LOOP)
        cmd = [GCC, *c_source.CFLAGS, "-I", self.include, "daqp_loop.c", c_source.SOURCE,
               *self.objects, "-lm", "-o", "daqp_loop"]
        done = subprocess.run(cmd, cwd=out, capture_output=True, text=True)
        self.assertEqual(done.returncode, 0, done.stderr[:3000])
        c = run_program(out / "daqp_loop",
                        _rows(rows["t"], rows["x"], rows["reference"]).replace(",", " "))
        status = c[:, -1].astype(int)
        self.assertTrue(np.any(status == 1), "no QP step")
        error = float(np.max(np.abs(c[:, 1:-1] - rows["tau"])))
        # the loop's back ends agree to 1e-6 (cmd_drake.control.qp_solvers.LOOP_SOLVERS)
        self.assertLessEqual(error, 1e-6, f"{name}: max |C + DAQP - Python| = {error:.3g}")
        return error

    def test_pseudo_reference(self):
        self.check("mpc_balance", 3.0)

    def test_thesis_c_inf_y_step(self):
        self.assertLessEqual(self.check("mpc_y_step", 3.5), 1e-9)

    def test_thesis_c_inf_x_step(self):
        self.assertLessEqual(self.check("mpc_x_step", 3.5), 1e-9)

    def test_thesis_c_inf_recovering_from_a_disturbance(self):
        self.check("mpc_vy_disturbance", 2.0)


class NumbersTest(unittest.TestCase):

    def test_doubles_round_trip(self):
        rng = np.random.default_rng(1)
        values = np.concatenate([rng.normal(size=200) * 10.0 ** rng.integers(-300, 300, 200),
                                 [0.0, -0.0, 1.0, -2.0, 5e-324, 1.7976931348623157e308, 0.1,
                                  1e16, 123456789012345678.0]])
        for v in values:
            text = c_source.c_double(v)
            self.assertRegex(text, r"^-?[0-9.]+(e[-+][0-9]+)?$")
            self.assertRegex(text, r"[.e]", "reads as a double, not an integer")
            self.assertEqual(float(text), v)
            self.assertEqual(math.copysign(1.0, float(text)), math.copysign(1.0, v))
        self.assertEqual(c_source.c_double(math.inf), "HUGE_VAL")
        self.assertEqual(c_source.c_double(-math.inf), "(-HUGE_VAL)")
        from cmd_drake.errors import ParameterError
        with self.assertRaises(ParameterError):
            c_source.c_double(math.nan)

    def test_tables_have_their_shape(self):
        text = c_source.c_table("T", np.arange(24.0).reshape(2, 3, 4))
        self.assertIn("static const double T[2][3][4] =", text)
        self.assertEqual(len(re.findall(r"-?\d+\.0", text)), 24)


class SourceRulesTest(unittest.TestCase):
    """What every export promises: C99 text with only const tables at file scope,
    no allocation, no include beyond <math.h> in the controller."""

    def test_every_exportable_controller(self):
        from cmd_drake.scenario import load_scenario
        for name in ("balance", "velocity_lqr", "gap_navigation", "mpc_balance", "mpc_y_step"):
            with self.subTest(scenario=name):
                files = export_files(load_scenario(DIAGRAMS / f"{name}.yaml"))
                self.assertEqual(sorted(files), sorted([c_source.HEADER, c_source.SOURCE,
                                                        c_source.HARNESS]))
                src = files[c_source.SOURCE]
                self.assertNotRegex(src, r"\b(malloc|calloc|realloc|free)\s*\(")
                self.assertEqual(re.findall(r"#include <([^>]+)>", src), ["math.h"])
                for line in src.splitlines():   # file scope: const tables or functions
                    if re.match(r"^(static\s+)?(double|int|float|char|long)\b", line):
                        self.assertTrue("(" in line or line.startswith("static const"),
                                        line)
                self.assertNotIn("np.float64", files[c_source.HEADER])


class CommandTest(unittest.TestCase):
    """``cmd-drake export``: what it writes and its one-line errors."""

    def setUp(self):
        self.tmp = Path(tempfile.mkdtemp(prefix="cmd_export_cli_"))
        self.addCleanup(shutil.rmtree, self.tmp, True)

    def cli(self, *argv):
        from cmd_drake.cli import main
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(argv))
        return code, out.getvalue(), err.getvalue()

    def test_writes_the_three_files_and_nothing_else(self):
        out = self.tmp / "a" / "balance_c"
        code, stdout, err = self.cli("export", "balance", "--out", str(out),
                                     "--set", "controller.R=10")
        self.assertEqual(code, 0, err)
        self.assertEqual(sorted(p.name for p in out.iterdir()),
                         ["cmd_controller.c", "cmd_controller.h", "main.c"])
        self.assertEqual(sorted(p.name for p in out.parent.iterdir()), ["balance_c"])
        self.assertIn("lqr controller of balance", stdout)
        # --set reaches the design: another R, another gain
        code, _, err = self.cli("export", "balance", "--out", str(self.tmp / "b"))
        self.assertEqual(code, 0, err)
        self.assertNotEqual((out / "cmd_controller.c").read_text(),
                            (self.tmp / "b" / "cmd_controller.c").read_text())
        # again into the existing folder: replaced, other files kept, no temporary left
        (out / "notes.txt").write_text("mine")
        code, _, err = self.cli("export", "balance", "--out", str(out))
        self.assertEqual(code, 0, err)
        self.assertEqual((out / "cmd_controller.c").read_text(),
                         (self.tmp / "b" / "cmd_controller.c").read_text())
        self.assertEqual(sorted(p.name for p in out.parent.iterdir()), ["balance_c"])
        self.assertEqual((out / "notes.txt").read_text(), "mine")

    def assert_one_line_error(self, argv, *fragments):
        code, stdout, err = self.cli(*argv)
        self.assertEqual(code, 2)
        self.assertEqual(len(err.strip().splitlines()), 1, err)
        self.assertTrue(err.startswith("cmd-drake: error: "), err)
        self.assertNotIn("Traceback", err)
        for fragment in fragments:
            self.assertIn(fragment, err)
        return err

    def test_a_controller_that_cannot_be_exported(self):
        for name, field, kind in (("body_velocity", "controller.type", "body_velocity"),
                                  ("pfl_square_wave", "controller.type", "pfl")):
            with self.subTest(scenario=name):
                out = self.tmp / name
                self.assert_one_line_error(["export", name, "--out", str(out)],
                                           f"cmd-drake: error: {field}: ", kind,
                                           "cannot be exported")
                self.assertFalse(out.exists())
        self.assertEqual(list(self.tmp.iterdir()), [])

    def test_an_output_that_cannot_be_written(self):
        blocker = self.tmp / "file"
        blocker.write_text("x")
        self.assert_one_line_error(["export", "balance", "--out", str(blocker)], "--out",
                                   "not a directory")
        self.assert_one_line_error(["export", "balance", "--out", str(blocker / "sub")],
                                   "--out")
        if os.geteuid() != 0:   # root writes anywhere
            ro = self.tmp / "ro"
            ro.mkdir()
            ro.chmod(0o500)
            self.addCleanup(ro.chmod, 0o700)
            self.assert_one_line_error(["export", "balance", "--out", str(ro / "c")], "--out")
        self.assertEqual(sorted(p.name for p in self.tmp.iterdir() if p.name != "ro"), ["file"])

    def test_a_bad_scenario_value(self):
        out = self.tmp / "c"
        self.assert_one_line_error(["export", "balance", "--out", str(out),
                                    "--set", "controller.R=-1"], "controller.R")
        self.assertFalse(out.exists())

    def test_a_failed_write_leaves_the_folder_as_it_was(self):
        from cmd_drake.export import write_directory
        out = self.tmp / "d"
        out.mkdir()
        (out / "cmd_controller.h").write_text("old")

        class Boom(dict):
            def items(self):
                yield "cmd_controller.h", "new"
                raise OSError("disk full")
        with self.assertRaises(OSError):
            write_directory(Boom(), out)
        self.assertEqual((out / "cmd_controller.h").read_text(), "old")
        self.assertEqual(sorted(p.name for p in self.tmp.iterdir()), ["d"])


if __name__ == "__main__":
    unittest.main()
