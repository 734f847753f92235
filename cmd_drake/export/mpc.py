"""The dual-mode MPC (`cmd_drake.systems.mpc.MpcController`, the ``pseudo_reference``
design of `cmd_drake.control.mpc`) as C: its condensed QP laid out for DAQP's C
interface.

Each update forms the regulation error ``e`` (`cmd_drake.control.regulation`)
and the terminal set's margin ``max_k (G e - h)_k / h_k``.  Inside the set
(margin <= 1e-9, with ``dual_mode``) the QP's answer is the LQR: ``tau =
sat(-K e)``, status 0.  Otherwise the update fills, in the controller's state,
the linear cost and the bounds of the QP for DAQP (``f = g0 + G_e e``;
``bupper``/``blower``: first the ``n_z`` simple bounds of the variables, then
the ``m`` rows of ``A``, every infinite bound as +-1e20, as
`cmd_drake.control.qp_solvers.DaqpQp` gives them), writes the saturated LQR
torques as a stand-in and returns status 1: the caller solves ``min 0.5 z'Hz +
f'z, blower <= [z; A z] <= bupper`` with DAQP (``daqp_quadprog``, or a
``DAQPWorkspace`` updated each step) and calls ``cmd_mpc_first_input`` with
the solution (``u_0 = -K (e - E delta) + c_0``, saturated), or
``cmd_mpc_solve_failed`` when DAQP reports no solution (the shifted previous
plan, else the saturated LQR), as the Python controller does.  DAQP's C
sources are not needed to build the export: ``CMD_MPC_H`` and ``CMD_MPC_A``
are const tables and ``cmd_mpc_matrices`` copies them into the caller's
arrays for DAQP's non-const ``DAQPProblem`` fields.

The ``c_inf`` formulation (the thesis' reference preview) is not exported
(`check_exportable` names ``controller.formulation``).
"""

from __future__ import annotations

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.export import c_source as c

#: DAQP's stand-in for an infinite bound (as `cmd_drake.control.qp_solvers`).
DAQP_BIG = 1e20
#: The terminal-set margin at or below which the LQR is the QP's answer.
DUAL_MODE_TOL = 1e-9


def check_exportable(config, params) -> None:
    """Raise `ScenarioError` naming ``controller.formulation`` unless the MPC is
    the ``pseudo_reference`` design."""
    formulation = config.resolved()["formulation"]
    if formulation != "pseudo_reference":
        raise ScenarioError(f"controller.formulation: the {formulation} MPC (reference "
                            f"preview) cannot be exported as C; the pseudo_reference one can")


def qp_layout(design) -> dict:
    """The QP's tables as exported: ``H``, ``A`` (m x n_z, row-major), ``g0``,
    ``G_e``, the box ``z_lower``/``z_upper`` (clipped at +-1e20), ``lb0``,
    ``ub0``, ``L_e``, ``U_e`` (bounds ``lb0 + L_e e``, ``ub0 + U_e e`` clipped
    at +-1e20), the terminal set ``G``, ``h`` and the gain ``K``."""
    qp = design.qp
    return {"H": qp.H, "A": qp.A, "g0": qp.g0, "G_e": qp.G_e,
            "z_lower": np.clip(qp.z_lb, -DAQP_BIG, DAQP_BIG),
            "z_upper": np.clip(qp.z_ub, -DAQP_BIG, DAQP_BIG),
            "lb0": qp.lb0, "ub0": qp.ub0, "L_e": qp.L_e, "U_e": qp.U_e,
            "G": design.terminal_set.G, "h": design.terminal_set.h, "K": design.K}


def export_mpc(controller, scenario_name: str, reference) -> dict:
    """``{file name: text}`` of the header and source of ``controller`` (an
    `MpcController` of the pseudo-reference design); ``reference`` is
    `reference_code`'s triple."""
    tables, ref_body, ref_text = reference
    d = controller.design
    n, nz, m = d.n_w, d.n_z, d.qp.A.shape[0]
    nt = d.terminal_set.G.shape[0]
    lay = qp_layout(d)
    c_slice, delta = d.slices["c"], d.slices["delta"]
    notes = (f"   The dual-mode MPC at {1.0 / controller.period:g} Hz (n_c = {d.nc}): status 0, tau =\n"
             f"   sat(-K e) inside the terminal set; status 1, the QP in the state\n"
             f"   (f, bupper, blower) is to be solved with DAQP and handed to\n"
             f"   cmd_mpc_first_input (tau then holds sat(-K e) as a stand-in).\n"
             f"   DAQP's DAQPProblem: n = CMD_MPC_NZ, m = CMD_MPC_NB, ms = CMD_MPC_NZ,\n"
             f"   H = a copy of CMD_MPC_H (cmd_mpc_matrices), f = s.f, A = a copy of\n"
             f"   CMD_MPC_A (row-major, CMD_MPC_M x CMD_MPC_NZ), bupper = s.bupper,\n"
             f"   blower = s.blower, sense = CMD_MPC_NB zeros, bin_ids = NULL, nb = 0.\n"
             f"   t and tau_ff are not used.  Reference: {ref_text}.")
    extra = (f"/* the QP: variables, rows of A, bounds (simple bounds first) */\n"
             f"#define CMD_MPC_NZ {nz}\n#define CMD_MPC_M {m}\n#define CMD_MPC_NB {nz + m}\n"
             f"#define CMD_MPC_DUAL_MODE {1 if controller.dual_mode else 0}\n")
    state = ("    double e[CMD_N_X];          /* the error of the last update */\n"
             "    double f[CMD_MPC_NZ];       /* DAQP's linear cost */\n"
             "    double bupper[CMD_MPC_NB];  /* DAQP's upper bounds (box, then rows) */\n"
             "    double blower[CMD_MPC_NB];  /* DAQP's lower bounds */\n"
             "    double plan[CMD_MPC_NZ];    /* the last solution (the LQR's: zeros) */\n"
             "    int have_plan;")
    header = c.header("mpc", scenario_name, n, controller.period, controller.torque_limit,
                      state, notes, extra)
    header = header.replace("#endif\n", """/* copy CMD_MPC_H (CMD_MPC_NZ^2) and CMD_MPC_A
   (CMD_MPC_M x CMD_MPC_NZ, row-major) into the caller's arrays, for DAQP's non-const DAQPProblem fields */
void cmd_mpc_matrices(double H[CMD_MPC_NZ * CMD_MPC_NZ], double A[CMD_MPC_M * CMD_MPC_NZ]);

/* after status 1: the torques of DAQP's solution z (u_0 = -K (e - E delta) + c_0,
   saturated), kept as the plan; returns 1 */
int cmd_mpc_first_input(cmd_controller_state *s, const double z[CMD_MPC_NZ],
                        double tau[CMD_N_W]);

/* after status 1 when DAQP found no solution: the shifted previous plan (returns 2),
   else the saturated LQR (returns 3) */
int cmd_mpc_solve_failed(cmd_controller_state *s, double tau[CMD_N_W]);

#endif
""")
    body = "\n".join([
        f"#define CMD_MPC_NT {nt}\n#define CMD_MPC_NC {d.nc}\n"
        f"#define CMD_MPC_C0 {c_slice.start}\n#define CMD_MPC_DELTA {delta.start}\n"
        f"#define CMD_MPC_BIG {c.c_double(DAQP_BIG)}\n",
        c.c_table("CMD_MPC_K", lay["K"], "the LQR gain K (n_w x 8): u = -K e"),
        c.c_table("CMD_MPC_TG", lay["G"], "the terminal set G e <= h: G"),
        c.c_table("CMD_MPC_TH", lay["h"], "the terminal set: h"),
        c.c_table("CMD_MPC_H", lay["H"], "the QP's Hessian H (n_z x n_z): min 0.5 z'Hz + f'z"),
        c.c_table("CMD_MPC_A", lay["A"], "the QP's rows A (m x n_z, row-major)"),
        c.c_table("CMD_MPC_G0", lay["g0"], "f = g0 + G_e e: g0"),
        c.c_table("CMD_MPC_GE", lay["G_e"], "f = g0 + G_e e: G_e (n_z x 8)"),
        c.c_table("CMD_MPC_Z_LOWER", lay["z_lower"], "simple bounds of z: lower"),
        c.c_table("CMD_MPC_Z_UPPER", lay["z_upper"], "simple bounds of z: upper"),
        c.c_table("CMD_MPC_LB0", lay["lb0"], "rows: lower bound lb0 + L_e e: lb0"),
        c.c_table("CMD_MPC_UB0", lay["ub0"], "rows: upper bound ub0 + U_e e: ub0"),
        c.c_table("CMD_MPC_LE", lay["L_e"], "rows: L_e (m x 8)"),
        c.c_table("CMD_MPC_UE", lay["U_e"], "rows: U_e (m x 8)"),
        tables, c.WRAP, c.SATURATE, c.REGULATION_ERROR,
        """static double cmd_clip_big(double v)
{
    return v > CMD_MPC_BIG ? CMD_MPC_BIG : (v < -CMD_MPC_BIG ? -CMD_MPC_BIG : v);
}

/* tau = sat(-K (e - E delta) + c_0) of the plan z */
static void cmd_mpc_input(const double e[CMD_N_X], const double z[CMD_MPC_NZ], double tau[CMD_N_W])
{
    double e0[CMD_N_X];
    int i, j;
    for (j = 0; j < CMD_N_X; ++j) {
        e0[j] = e[j];
    }
    for (j = 0; j < 3; ++j) {
        e0[j] -= z[CMD_MPC_DELTA + j];
    }
    for (i = 0; i < CMD_N_W; ++i) {
        double acc = 0.0;
        for (j = 0; j < CMD_N_X; ++j) {
            acc += CMD_MPC_K[i][j] * e0[j];
        }
        tau[i] = cmd_saturate(-acc + z[CMD_MPC_C0 + i], CMD_TORQUE_LIMIT);
    }
}

void cmd_controller_init(cmd_controller_state *s)
{
    int i;
    for (i = 0; i < CMD_N_X; ++i) {
        s->e[i] = 0.0;
    }
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        s->f[i] = 0.0;
        s->plan[i] = 0.0;
    }
    for (i = 0; i < CMD_MPC_NB; ++i) {
        s->bupper[i] = 0.0;
        s->blower[i] = 0.0;
    }
    s->have_plan = 0;
}

void cmd_mpc_matrices(double H[CMD_MPC_NZ * CMD_MPC_NZ], double A[CMD_MPC_M * CMD_MPC_NZ])
{
    int i, j;
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        for (j = 0; j < CMD_MPC_NZ; ++j) {
            H[i * CMD_MPC_NZ + j] = CMD_MPC_H[i][j];
        }
    }
    for (i = 0; i < CMD_MPC_M; ++i) {
        for (j = 0; j < CMD_MPC_NZ; ++j) {
            A[i * CMD_MPC_NZ + j] = CMD_MPC_A[i][j];
        }
    }
}

int cmd_controller_reference(double t, double x_ref[CMD_N_X], double tau_ff[CMD_N_W])
{
""" + ref_body + """}

int cmd_controller_update(cmd_controller_state *s, double t, const double x[CMD_N_X],
                          const double x_ref[CMD_N_X], const double tau_ff[CMD_N_W],
                          double tau[CMD_N_W])
{
    static const double zero_plan[CMD_MPC_NZ] = {0.0};
    double margin = -HUGE_VAL;
    int i, j;
    (void)t;
    (void)tau_ff;
    cmd_regulation_error(x, x_ref, s->e);
    for (i = 0; i < CMD_MPC_NT; ++i) {
        double acc = 0.0, r;
        for (j = 0; j < CMD_N_X; ++j) {
            acc += CMD_MPC_TG[i][j] * s->e[j];
        }
        r = (acc - CMD_MPC_TH[i]) / CMD_MPC_TH[i];
        if (r > margin || r != r) {
            margin = r;
        }
    }
    cmd_mpc_input(s->e, zero_plan, tau);   /* the LQR, -K e, saturated */
    if (CMD_MPC_DUAL_MODE && margin <= """ + c.c_double(DUAL_MODE_TOL) + """) {
        for (i = 0; i < CMD_MPC_NZ; ++i) {
            s->plan[i] = 0.0;
        }
        s->have_plan = 1;
        return 0;
    }
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        double acc = 0.0;
        for (j = 0; j < CMD_N_X; ++j) {
            acc += CMD_MPC_GE[i][j] * s->e[j];
        }
        s->f[i] = CMD_MPC_G0[i] + acc;
        s->blower[i] = CMD_MPC_Z_LOWER[i];
        s->bupper[i] = CMD_MPC_Z_UPPER[i];
    }
    for (i = 0; i < CMD_MPC_M; ++i) {
        double lo = 0.0, hi = 0.0;
        for (j = 0; j < CMD_N_X; ++j) {
            lo += CMD_MPC_LE[i][j] * s->e[j];
            hi += CMD_MPC_UE[i][j] * s->e[j];
        }
        s->blower[CMD_MPC_NZ + i] = cmd_clip_big(CMD_MPC_LB0[i] + lo);
        s->bupper[CMD_MPC_NZ + i] = cmd_clip_big(CMD_MPC_UB0[i] + hi);
    }
    return 1;
}

int cmd_mpc_first_input(cmd_controller_state *s, const double z[CMD_MPC_NZ],
                        double tau[CMD_N_W])
{
    int i;
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        s->plan[i] = z[i];
    }
    s->have_plan = 1;
    cmd_mpc_input(s->e, z, tau);
    return 1;
}

int cmd_mpc_solve_failed(cmd_controller_state *s, double tau[CMD_N_W])
{
    static const double zero_plan[CMD_MPC_NZ] = {0.0};
    int i;
    if (!s->have_plan) {
        cmd_mpc_input(s->e, zero_plan, tau);
        return 3;
    }
    /* the shifted plan (c_1, ..., c_{nc-1}, 0), delta and slacks kept */
    for (i = CMD_MPC_C0; i < CMD_MPC_C0 + (CMD_MPC_NC - 1) * CMD_N_W; ++i) {
        s->plan[i] = s->plan[i + CMD_N_W];
    }
    for (i = CMD_MPC_C0 + (CMD_MPC_NC - 1) * CMD_N_W; i < CMD_MPC_C0 + CMD_MPC_NC * CMD_N_W; ++i) {
        s->plan[i] = 0.0;
    }
    cmd_mpc_input(s->e, s->plan, tau);
    return 2;
}
"""])
    return {c.HEADER: header, c.SOURCE: c.source("mpc", scenario_name, body)}
