"""The dual-mode MPC (`cmd_drake.systems.mpc.MpcController`) as C: its condensed
QP laid out for DAQP's C interface, for both designs.

Each update forms the QP's parameter ``p``: the regulation error ``e`` (8,
`cmd_drake.control.regulation`) of the ``pseudo_reference`` design of
`cmd_drake.control.mpc`, or ``theta = [x_body; r_1..r_nr]`` of the thesis'
``c_inf`` design of `cmd_drake.control.mpc_preview` (the state with the robot
at the origin of its own frame and the previewed poses rotated into it, their
yaw unwrapped as ``numpy.unwrap`` does and shifted by whole turns rounded half
to even).  When the design knows the QP's answer (``dual_mode``: the error in
the terminal set, margin ``max_k (G e - h)_k / h_k <= 1e-9``; the
unconstrained optimum ``c = K_free theta`` within every constraint to 1e-9)
that answer's torques are applied, status 0.  Otherwise the update fills, in
the controller's state, the QP for DAQP, writes the underlying law's
saturated torques as a stand-in and returns status 1: the caller solves ``min
0.5 z'Hz + f'z, blower <= [z; A z] <= bupper`` (``f = g0 + G_p p``; the
``n_z`` simple bounds of the variables first, then the ``m`` rows of ``A``,
every infinite bound as +-1e20, as `cmd_drake.control.qp_solvers.DaqpQp` gives
them) with DAQP and calls ``cmd_mpc_first_input`` with the solution, or
``cmd_mpc_solve_failed`` when DAQP reports none (the shifted previous plan,
else the saturated underlying law), as the Python controller does.  With
``hard_first`` (the ``c_inf`` presets) the QP is first solved with the
slacks held at zero (``bupper_hard``) and only if that is infeasible with the
slacks free, its Hessian ``CMD_MPC_H_PRICED`` when ``inside`` (the state
within the true output limits) and ``CMD_MPC_H`` otherwise
(`cmd_drake.control.qp_solvers.HardFirstQp`).  DAQP's C sources are not
needed to build the export: the matrices are const tables and
``cmd_mpc_matrices`` copies them into the caller's arrays for DAQP's
non-const ``DAQPProblem`` fields.

The previewed poses of the ``c_inf`` design are the caller's
(``cmd_controller_state.preview``, flagged by ``preview_given``); otherwise
a ``setpoint`` reference's step is previewed as the Python controller does,
and any other reference holds ``x_ref``'s pose over the preview.
"""

from __future__ import annotations

import numpy as np

from cmd_drake.export import c_source as c

#: DAQP's stand-in for an infinite bound (as `cmd_drake.control.qp_solvers`).
DAQP_BIG = 1e20
#: The margin (terminal set, or constraint violation) at or below which the
#: design's own answer is the QP's.
DUAL_MODE_TOL = 1e-9



def qp_layout(design) -> dict:
    """The QP's tables as exported: ``H``, ``A`` (m x n_z, row-major), ``g0``,
    ``G_p`` (on the parameter), the box ``z_lower``/``z_upper`` (clipped at
    +-1e20), ``lb0``, ``ub0``, ``L_p``, ``U_p`` (bounds ``lb0 + L_p p``,
    ``ub0 + U_p p`` clipped at +-1e20) and the gain ``K``."""
    qp = design.qp
    return {"H": qp.H, "A": qp.A, "g0": qp.g0, "G_p": qp.G_e,
            "z_lower": np.clip(qp.z_lb, -DAQP_BIG, DAQP_BIG),
            "z_upper": np.clip(qp.z_ub, -DAQP_BIG, DAQP_BIG),
            "lb0": qp.lb0, "ub0": qp.ub0, "L_p": qp.L_e, "U_p": qp.U_e, "K": design.K}


_COMMON_FUNCTIONS = """static double cmd_clip_big(double v)
{
    return v > CMD_MPC_BIG ? CMD_MPC_BIG : (v < -CMD_MPC_BIG ? -CMD_MPC_BIG : v);
}

void cmd_controller_init(cmd_controller_state *s)
{
    int i;
    for (i = 0; i < CMD_MPC_NP; ++i) {
        s->p[i] = 0.0;
    }
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        s->f[i] = 0.0;
        s->plan[i] = 0.0;
    }
    for (i = 0; i < CMD_MPC_NB; ++i) {
        s->bupper[i] = 0.0;
        s->bupper_hard[i] = 0.0;
        s->blower[i] = 0.0;
    }
    s->have_plan = 0;
    s->inside = 0;
    s->preview_given = 0;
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

void cmd_mpc_priced_hessian(double H[CMD_MPC_NZ * CMD_MPC_NZ])
{
    int i, j;
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        for (j = 0; j < CMD_MPC_NZ; ++j) {
            H[i * CMD_MPC_NZ + j] = CMD_MPC_H_PRICED[i][j];
        }
    }
}

/* the QP's data for the parameter s->p: f, bupper, bupper_hard, blower */
static void cmd_mpc_fill_qp(cmd_controller_state *s)
{
    int i, j;
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        double acc = 0.0;
        for (j = 0; j < CMD_MPC_NP; ++j) {
            acc += CMD_MPC_GP[i][j] * s->p[j];
        }
        s->f[i] = CMD_MPC_G0[i] + acc;
        s->blower[i] = CMD_MPC_Z_LOWER[i];
        s->bupper[i] = CMD_MPC_Z_UPPER[i];
        s->bupper_hard[i] = CMD_MPC_HARD[i] ? 0.0 : CMD_MPC_Z_UPPER[i];
    }
    for (i = 0; i < CMD_MPC_M; ++i) {
        double lo = 0.0, hi = 0.0;
        for (j = 0; j < CMD_MPC_NP; ++j) {
            lo += CMD_MPC_LP[i][j] * s->p[j];
            hi += CMD_MPC_UP[i][j] * s->p[j];
        }
        s->blower[CMD_MPC_NZ + i] = cmd_clip_big(CMD_MPC_LB0[i] + lo);
        s->bupper[CMD_MPC_NZ + i] = cmd_clip_big(CMD_MPC_UB0[i] + hi);
        s->bupper_hard[CMD_MPC_NZ + i] = s->bupper[CMD_MPC_NZ + i];
    }
}

int cmd_mpc_first_input(cmd_controller_state *s, const double z[CMD_MPC_NZ],
                        double tau[CMD_N_W])
{
    int i;
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        s->plan[i] = z[i];
    }
    s->have_plan = 1;
    cmd_mpc_input(s->p, z, tau);
    return 1;
}

int cmd_mpc_solve_failed(cmd_controller_state *s, double tau[CMD_N_W])
{
    static const double zero_plan[CMD_MPC_NZ] = {0.0};
    int i;
    if (!s->have_plan) {
        cmd_mpc_input(s->p, zero_plan, tau);
        return 3;
    }
    /* the shifted plan (c_1, ..., c_{nc-1}, tail), the rest kept */
    for (i = CMD_MPC_C0; i < CMD_MPC_C0 + (CMD_MPC_NC - 1) * CMD_N_W; ++i) {
        s->plan[i] = s->plan[i + CMD_N_W];
    }
    for (i = 0; i < CMD_N_W; ++i) {
        s->plan[CMD_MPC_C0 + (CMD_MPC_NC - 1) * CMD_N_W + i] =
            CMD_MPC_TAIL < 0 ? 0.0 : s->plan[CMD_MPC_TAIL + i];
    }
    cmd_mpc_input(s->p, s->plan, tau);
    return 2;
}
"""

_PSEUDO = """/* tau = sat(-K (e - E delta) + c_0) of the plan z at the error e = p */
static void cmd_mpc_input(const double p[CMD_MPC_NP], const double z[CMD_MPC_NZ],
                          double tau[CMD_N_W])
{
    double e0[CMD_N_X];
    int i, j;
    for (j = 0; j < CMD_N_X; ++j) {
        e0[j] = p[j];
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
""" + _COMMON_FUNCTIONS + """
int cmd_controller_update(cmd_controller_state *s, double t, const double x[CMD_N_X],
                          const double x_ref[CMD_N_X], const double tau_ff[CMD_N_W],
                          double tau[CMD_N_W])
{
    static const double zero_plan[CMD_MPC_NZ] = {0.0};
    double margin = -HUGE_VAL;
    int i, j;
    (void)t;
    (void)tau_ff;
    s->preview_given = 0;
    cmd_regulation_error(x, x_ref, s->p);
    for (i = 0; i < CMD_MPC_NT; ++i) {
        double acc = 0.0, r;
        for (j = 0; j < CMD_N_X; ++j) {
            acc += CMD_MPC_TG[i][j] * s->p[j];
        }
        r = (acc - CMD_MPC_TH[i]) / CMD_MPC_TH[i];
        if (r > margin || r != r) {
            margin = r;
        }
    }
    cmd_mpc_input(s->p, zero_plan, tau);   /* the LQR, -K e, saturated */
    if (CMD_MPC_DUAL_MODE && margin <= CMD_MPC_DUAL_TOL) {
        for (i = 0; i < CMD_MPC_NZ; ++i) {
            s->plan[i] = 0.0;
        }
        s->have_plan = 1;
        return 0;
    }
    cmd_mpc_fill_qp(s);
    s->inside = 0;
    return 1;
}
"""

_CINF = """/* tau = sat(-K x + (K M_x + M_u) r_1 + c_0) of the plan z at theta = p */
static void cmd_mpc_input(const double p[CMD_MPC_NP], const double z[CMD_MPC_NZ],
                          double tau[CMD_N_W])
{
    int i, j;
    for (i = 0; i < CMD_N_W; ++i) {
        double a = 0.0, b = 0.0;
        for (j = 0; j < CMD_N_X; ++j) {
            a += CMD_MPC_K[i][j] * p[j];
        }
        for (j = 0; j < 3; ++j) {
            b += CMD_MPC_KR[i][j] * p[CMD_N_X + j];
        }
        tau[i] = cmd_saturate((-a + b) + z[CMD_MPC_C0 + i], CMD_TORQUE_LIMIT);
    }
}

/* theta = [x with x, y, phi = 0; r_1..r_nr in the body frame], the previewed yaw
   unwrapped as numpy.unwrap does, then shifted by whole turns (rounded half to
   even) so that the first lies within half a turn of the robot's yaw */
static void cmd_mpc_parameter(const double x[CMD_N_X], const double preview[CMD_MPC_NR][3],
                              double p[CMD_MPC_NP])
{
    const double pi = 3.1415926535897931, two_pi = 6.2831853071795862;
    const double c = cos(x[2]), s = sin(x[2]);
    double correction = 0.0, turns = 0.0;
    int j;
    for (j = 0; j < CMD_N_X; ++j) {
        p[j] = (j < 3) ? 0.0 : x[j];
    }
    for (j = 0; j < CMD_MPC_NR; ++j) {
        double yaw = preview[j][2];
        const double dx = preview[j][0] - x[0], dy = preview[j][1] - x[1];
        if (j > 0) {
            const double dd = preview[j][2] - preview[j - 1][2];
            double m = fmod(dd + pi, two_pi), ph;
            if (m != 0.0) {
                if (m < 0.0) {
                    m += two_pi;
                }
            } else {
                m = 0.0;
            }
            m = m + -pi;
            if (m == -pi && dd > 0.0) {
                m = pi;
            }
            ph = (fabs(dd) < pi) ? 0.0 : m - dd;
            correction += ph;
            yaw = preview[j][2] + correction;
        }
        p[CMD_N_X + 3 * j] = c * dx + s * dy;
        p[CMD_N_X + 3 * j + 1] = -s * dx + c * dy;
        p[CMD_N_X + 3 * j + 2] = yaw - x[2];
        if (j == 0) {
            turns = two_pi * nearbyint(p[CMD_N_X + 2] / two_pi);
        }
        p[CMD_N_X + 3 * j + 2] -= turns;
    }
}
""" + _COMMON_FUNCTIONS + """
int cmd_controller_update(cmd_controller_state *s, double t, const double x[CMD_N_X],
                          const double x_ref[CMD_N_X], const double tau_ff[CMD_N_W],
                          double tau[CMD_N_W])
{
    double z[CMD_MPC_NZ], az, worst = 0.0;
    int i, j;
    (void)tau_ff;
    if (!s->preview_given && !cmd_mpc_preview(t, s->preview)) {
        for (i = 0; i < CMD_MPC_NR; ++i) {
            for (j = 0; j < 3; ++j) {
                s->preview[i][j] = x_ref[j];
            }
        }
    }
    s->preview_given = 0;
    cmd_mpc_parameter(x, (const double (*)[3])s->preview, s->p);
    /* the unconstrained optimum c = K_free theta (c_inf = 0, s = 0) and its violation */
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        z[i] = 0.0;
    }
    for (i = 0; i < CMD_MPC_NC * CMD_N_W; ++i) {
        double acc = 0.0;
        for (j = 0; j < CMD_MPC_NP; ++j) {
            acc += CMD_MPC_KFREE[i][j] * s->p[j];
        }
        z[CMD_MPC_C0 + i] = acc;
    }
    for (i = 0; i < CMD_MPC_M; ++i) {
        double lo = 0.0, hi = 0.0;
        az = 0.0;
        for (j = 0; j < CMD_MPC_NZ; ++j) {
            az += CMD_MPC_A[i][j] * z[j];
        }
        for (j = 0; j < CMD_MPC_NP; ++j) {
            lo += CMD_MPC_LP[i][j] * s->p[j];
            hi += CMD_MPC_UP[i][j] * s->p[j];
        }
        if ((CMD_MPC_LB0[i] + lo) - az > worst) {
            worst = (CMD_MPC_LB0[i] + lo) - az;
        }
        if (az - (CMD_MPC_UB0[i] + hi) > worst) {
            worst = az - (CMD_MPC_UB0[i] + hi);
        }
    }
    if (CMD_MPC_DUAL_MODE && worst <= CMD_MPC_DUAL_TOL) {
        cmd_mpc_input(s->p, z, tau);
        for (i = 0; i < CMD_MPC_NZ; ++i) {
            s->plan[i] = z[i];
        }
        s->have_plan = 1;
        return 0;
    }
    for (i = 0; i < CMD_MPC_NZ; ++i) {
        z[i] = 0.0;
    }
    cmd_mpc_input(s->p, z, tau);   /* the underlying law, saturated */
    cmd_mpc_fill_qp(s);
    s->inside = 1;
    for (i = 0; i < CMD_MPC_NY; ++i) {
        double acc = 0.0;
        for (j = 0; j < CMD_N_X; ++j) {
            acc += CMD_MPC_GY[i][j] * x[j];
        }
        if (!(acc <= 1.0 + 1e-12)) {
            s->inside = 0;
        }
    }
    return 1;
}
"""


def _preview_code(reference_config, nr: int, period: float) -> str:
    """``cmd_mpc_preview``: the poses previewed at ``t + j T``, j = 1..nr."""
    head = ("/* the reference poses previewed at t + j T, j = 1..CMD_MPC_NR; returns 1, or 0\n"
            "   when the reference is not exported */\n"
            "static int cmd_mpc_preview(double t, double preview[CMD_MPC_NR][3])\n{\n")
    if getattr(reference_config, "type", None) == "setpoint":
        target = ", ".join(c.c_double(v) for v in reference_config.target)
        return head + f"""    static const double target[3] = {{{target}}};
    int j, k;
    for (j = 0; j < CMD_MPC_NR; ++j) {{
        const int on = (t + CMD_PERIOD_S * (double)(j + 1)) >= {c.c_double(float(reference_config.time_s))};
        for (k = 0; k < 3; ++k) {{
            preview[j][k] = on ? target[k] : 0.0;
        }}
    }}
    return 1;
}}
"""
    return head + "    (void)t;\n    (void)preview;\n    return 0;\n}\n"


def export_mpc(controller, scenario_name: str, reference, reference_config=None) -> dict:
    """``{file name: text}`` of the header and source of ``controller`` (an
    `MpcController`); ``reference`` is `reference_code`'s triple and
    ``reference_config`` the scenario's reference (its preview)."""
    tables, ref_body, ref_text = reference
    d = controller.design
    cinf = d.formulation == "c_inf"
    n, nz, m = d.n_w, d.n_z, d.qp.A.shape[0]
    n_p = d.qp.G_e.shape[1]
    lay = qp_layout(d)
    hard = np.zeros(nz, int) if d.qp.hard_first is None else np.asarray(d.qp.hard_first, int)
    priced = d.qp.H if d.qp.priced_H is None else d.qp.priced_H
    law = ("sat(-K x + (K M_x + M_u) r_1 + c_0), theta = [x_body; r_1..r_nr]" if cinf
           else "sat(-K (e - E delta) + c_0), e the regulation error")
    notes = (f"   The dual-mode MPC ({d.formulation}) at {1.0 / controller.period:.6g} Hz, n_c = "
             f"{d.nc}:\n   tau = {law}.\n"
             f"   Status 0: the design's own answer (no QP).  Status 1: solve the QP in\n"
             f"   the state with DAQP and hand z to cmd_mpc_first_input (tau holds the\n"
             f"   underlying law saturated as a stand-in); none found: cmd_mpc_solve_failed.\n"
             f"   DAQP's DAQPProblem: n = CMD_MPC_NZ, m = CMD_MPC_NB, ms = CMD_MPC_NZ,\n"
             f"   H = a copy of CMD_MPC_H (cmd_mpc_matrices), f = s.f, A = a copy of\n"
             f"   CMD_MPC_A (row-major, CMD_MPC_M x CMD_MPC_NZ), bupper = s.bupper,\n"
             f"   blower = s.blower, sense = CMD_MPC_NB zeros (zeroed before each solve:\n"
             f"   DAQP writes into it), every other field 0.\n"
             f"   CMD_MPC_HARD_FIRST: first bupper = s.bupper_hard (the slacks held at\n"
             f"   zero); only if that is infeasible s.bupper, with H = CMD_MPC_H_PRICED\n"
             f"   when s.inside.  tau_ff is not used.  Reference: {ref_text}.")
    extra = (f"/* the QP: variables, rows of A, bounds (simple bounds first), parameter */\n"
             f"#define CMD_MPC_NZ {nz}\n#define CMD_MPC_M {m}\n#define CMD_MPC_NB {nz + m}\n"
             f"#define CMD_MPC_NP {n_p}\n#define CMD_MPC_NR {d.nr if cinf else 1}\n"
             f"#define CMD_MPC_DUAL_MODE {1 if controller.dual_mode else 0}\n"
             f"#define CMD_MPC_HARD_FIRST {1 if hard.any() else 0}\n")
    state = ("    double p[CMD_MPC_NP];       /* the QP's parameter of the last update */\n"
             "    double f[CMD_MPC_NZ];       /* DAQP's linear cost */\n"
             "    double bupper[CMD_MPC_NB];  /* DAQP's upper bounds (box, then rows) */\n"
             "    double bupper_hard[CMD_MPC_NB];  /* the same, the slacks held at zero */\n"
             "    double blower[CMD_MPC_NB];  /* DAQP's lower bounds */\n"
             "    double plan[CMD_MPC_NZ];    /* the last plan */\n"
             "    double preview[CMD_MPC_NR][3];  /* c_inf: the world poses at t + j T */\n"
             "    int preview_given;          /* set to 1 after writing preview (each update) */\n"
             "    int have_plan;\n"
             "    int inside;                 /* the state within the true output limits */")
    header = c.header("mpc", scenario_name, n, controller.period, controller.torque_limit,
                      state, notes, extra)
    header = header.replace("#endif\n", """/* copy CMD_MPC_H (CMD_MPC_NZ^2) and CMD_MPC_A
   (CMD_MPC_M x CMD_MPC_NZ, row-major) into the caller's arrays, for DAQP's
   non-const DAQPProblem fields */
void cmd_mpc_matrices(double H[CMD_MPC_NZ * CMD_MPC_NZ], double A[CMD_MPC_M * CMD_MPC_NZ]);

/* copy the Hessian of the softened QP solved when s.inside (CMD_MPC_HARD_FIRST;
   else CMD_MPC_H) */
void cmd_mpc_priced_hessian(double H[CMD_MPC_NZ * CMD_MPC_NZ]);

/* after status 1: the torques of DAQP's solution z, saturated; z becomes the plan;
   returns 1 */
int cmd_mpc_first_input(cmd_controller_state *s, const double z[CMD_MPC_NZ],
                        double tau[CMD_N_W]);

/* after status 1 when DAQP found no solution: the shifted previous plan (returns 2),
   else the saturated underlying law (returns 3) */
int cmd_mpc_solve_failed(cmd_controller_state *s, double tau[CMD_N_W]);

#endif
""")
    tail = d.slices["c_inf"].start if cinf else -1
    parts = [
        f"#define CMD_MPC_NC {d.nc}\n#define CMD_MPC_C0 {d.slices['c'].start}\n"
        f"#define CMD_MPC_TAIL {tail}\n#define CMD_MPC_BIG {c.c_double(DAQP_BIG)}\n"
        f"#define CMD_MPC_DUAL_TOL {c.c_double(DUAL_MODE_TOL)}\n",
        c.c_table("CMD_MPC_K", lay["K"], "the LQR gain K (n_w x 8)"),
        c.c_table("CMD_MPC_H", lay["H"], "the QP's Hessian H (n_z x n_z): min 0.5 z'Hz + f'z"),
        c.c_table("CMD_MPC_H_PRICED", priced, "hard_first: the softened QP's Hessian when "
                                              "inside the true output limits"),
        c.c_table("CMD_MPC_A", lay["A"], "the QP's rows A (m x n_z, row-major)"),
        c.c_table("CMD_MPC_G0", lay["g0"], "f = g0 + G_p p: g0"),
        c.c_table("CMD_MPC_GP", lay["G_p"], "f = g0 + G_p p: G_p (n_z x n_p)"),
        c.c_table("CMD_MPC_Z_LOWER", lay["z_lower"], "simple bounds of z: lower"),
        c.c_table("CMD_MPC_Z_UPPER", lay["z_upper"], "simple bounds of z: upper"),
        c.c_int_table("CMD_MPC_HARD", hard, "hard_first: the slacks held at zero first"),
        c.c_table("CMD_MPC_LB0", lay["lb0"], "rows: lower bound lb0 + L_p p: lb0"),
        c.c_table("CMD_MPC_UB0", lay["ub0"], "rows: upper bound ub0 + U_p p: ub0"),
        c.c_table("CMD_MPC_LP", lay["L_p"], "rows: L_p (m x n_p)"),
        c.c_table("CMD_MPC_UP", lay["U_p"], "rows: U_p (m x n_p)"),
        tables, c.SATURATE]
    if cinf:
        from cmd_drake.control.mpc_constraints import output_rows
        Gy, _ = output_rows(*d.settings.output_limits, facets=d.settings.facets)
        if Gy.shape[0] == 0:
            Gy = np.zeros((1, 8))
        parts += [f"#define CMD_MPC_NY {Gy.shape[0]}\n",
                  c.c_table("CMD_MPC_KR", d.K @ d.Mx + d.Mu, "K M_x + M_u (n_w x 3)"),
                  c.c_table("CMD_MPC_KFREE", d.K_free, "the unconstrained optimum c = K_free "
                                                       "theta (n_c n_w x n_p)"),
                  c.c_table("CMD_MPC_GY", Gy, "the true output limits G_y x <= 1"),
                  _preview_code(reference_config, d.nr, controller.period)]
        body_law = _CINF
    else:
        parts += [f"#define CMD_MPC_NT {d.terminal_set.G.shape[0]}\n",
                  c.c_table("CMD_MPC_TG", d.terminal_set.G, "the terminal set G e <= h: G"),
                  c.c_table("CMD_MPC_TH", d.terminal_set.h, "the terminal set: h"),
                  f"#define CMD_MPC_DELTA {d.slices['delta'].start}\n", c.WRAP,
                  c.REGULATION_ERROR]
        body_law = _PSEUDO
    parts.append(body_law + """
int cmd_controller_reference(double t, double x_ref[CMD_N_X], double tau_ff[CMD_N_W])
{
""" + ref_body + "}\n")
    return {c.HEADER: header, c.SOURCE: c.source("mpc", scenario_name, "\n".join(parts))}
