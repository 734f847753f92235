"""The velocity-reference LQR (`cmd_drake.systems.velocity_lqr.VelocityLqrController`) as C.

``tau = sat(N v_r - K z - K_q q)`` with ``z = x[3..7]``, ``v_r =
x_ref[4..6]`` and the integral ``q`` of ``v - v_r`` (the controller's state,
``cmd_controller_state.q``), advanced by ``period (x[4..6] - v_r)`` only
when no torque saturated (anti-windup), as the Python update does.  Tables:
``CMD_VLQR_N`` (n_w x 3), ``CMD_VLQR_K`` (n_w x 5), ``CMD_VLQR_KQ`` (n_w x 3).
"""

from __future__ import annotations

from cmd_drake.export import c_source as c


def export_velocity_lqr(controller, scenario_name: str, reference) -> dict:
    """``{file name: text}`` of the header and source of ``controller`` (a
    `VelocityLqrController`); ``reference`` is `reference_code`'s triple."""
    tables, ref_body, ref_text = reference
    d = controller.design
    n = controller.n_w
    notes = (f"   tau = sat(N v_r - K z - K_q q) every {controller.period:g} s: z = x[3..7],\n"
             f"   v_r = x_ref[4..6] (body frame), q the integral of v - v_r in\n"
             f"   cmd_controller_state, frozen while a torque saturates.  The tau_ff\n"
             f"   argument and t are not used.  Reference: {ref_text}.")
    header = c.header("velocity_lqr", scenario_name, n, controller.period,
                      controller.torque_limit,
                      "    double q[3];   /* integral of (vx, vy, dphi) - v_r (m, m, rad) */",
                      notes)
    body = "\n".join([
        c.c_table("CMD_VLQR_N", d.N, "feed-forward of the commanded velocity (n_w x 3)"),
        c.c_table("CMD_VLQR_K", d.K, "gain on z = (theta_p, vx, vy, dphi, dtheta_p) (n_w x 5)"),
        c.c_table("CMD_VLQR_KQ", d.K_q, "gain on the integrals q (n_w x 3)"),
        tables, c.SATURATE,
        """void cmd_controller_init(cmd_controller_state *s)
{
    s->q[0] = 0.0;
    s->q[1] = 0.0;
    s->q[2] = 0.0;
}

int cmd_controller_reference(double t, double x_ref[CMD_N_X], double tau_ff[CMD_N_W])
{
""" + ref_body + """}

int cmd_controller_update(cmd_controller_state *s, double t, const double x[CMD_N_X],
                          const double x_ref[CMD_N_X], const double tau_ff[CMD_N_W],
                          double tau[CMD_N_W])
{
    int i, j, saturated = 0;
    (void)t;
    (void)tau_ff;
    for (i = 0; i < CMD_N_W; ++i) {
        double a = 0.0, b = 0.0, q = 0.0, u;
        for (j = 0; j < 3; ++j) {
            a += CMD_VLQR_N[i][j] * x_ref[4 + j];
        }
        for (j = 0; j < 5; ++j) {
            b += CMD_VLQR_K[i][j] * x[3 + j];
        }
        for (j = 0; j < 3; ++j) {
            q += CMD_VLQR_KQ[i][j] * s->q[j];
        }
        u = (a - b) - q;
        tau[i] = cmd_saturate(u, CMD_TORQUE_LIMIT);
        if (!(tau[i] == u)) {
            saturated = 1;
        }
    }
    if (!saturated) {
        for (j = 0; j < 3; ++j) {
            s->q[j] = s->q[j] + CMD_PERIOD_S * (x[4 + j] - x_ref[4 + j]);
        }
    }
    return 0;
}
"""])
    return {c.HEADER: header, c.SOURCE: c.source("velocity_lqr", scenario_name, body)}
