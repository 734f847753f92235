"""The discrete LQR (`cmd_drake.systems.lqr.LqrBalanceController`) as C.

``tau = sat(tau_ff - K e(x, x_ref))``: the regulation error of
`cmd_drake.control.regulation` term for term, the gain product summed left to
right (as the compiled kernel the Python update calls), each torque clipped to
``[-torque_limit, torque_limit]``.  Tables: ``CMD_LQR_K`` (n_w x 8) and the
constant feed-forward ``CMD_LQR_TAU_FF`` (n_w); the law has no state.
"""

from __future__ import annotations

from cmd_drake.export import c_source as c


def export_lqr(controller, scenario_name: str, reference) -> dict:
    """``{file name: text}`` of the header and source of ``controller`` (an
    `LqrBalanceController`); ``reference`` is `reference_code`'s triple."""
    tables, ref_body, ref_text = reference
    n = controller.n_w
    notes = (f"   tau = sat(tau_ff - K e(x, x_ref)) at {controller.rate_hz:g} Hz: K the discrete\n"
             f"   LQR gain (CMD_LQR_K, {n} x 8), e the regulation error (body-frame\n"
             f"   position error, wrapped yaw).  The tau_ff argument of the update is\n"
             f"   not used: the law's constant feed-forward is CMD_LQR_TAU_FF.  t is\n"
             f"   not used.  Reference: {ref_text}.")
    header = c.header("lqr", scenario_name, n, controller.period, controller.torque_limit,
                      "    int unused;   /* the LQR keeps no state */", notes)
    body = "\n".join([
        c.c_table("CMD_LQR_K", controller.K, "the gain K (n_w x 8): tau = sat(tau_ff - K e)"),
        c.c_table("CMD_LQR_TAU_FF", controller.tau_ff, "constant feed-forward (N m)"),
        tables, c.WRAP, c.SATURATE, c.REGULATION_ERROR,
        """void cmd_controller_init(cmd_controller_state *s)
{
    s->unused = 0;
}

int cmd_controller_reference(double t, double x_ref[CMD_N_X], double tau_ff[CMD_N_W])
{
""" + ref_body + """}

int cmd_controller_update(cmd_controller_state *s, double t, const double x[CMD_N_X],
                          const double x_ref[CMD_N_X], const double tau_ff[CMD_N_W],
                          double tau[CMD_N_W])
{
    double e[CMD_N_X];
    int i, j;
    (void)s;
    (void)t;
    (void)tau_ff;
    cmd_regulation_error(x, x_ref, e);
    for (i = 0; i < CMD_N_W; ++i) {
        double acc = 0.0;
        for (j = 0; j < CMD_N_X; ++j) {
            acc += CMD_LQR_K[i][j] * e[j];
        }
        tau[i] = cmd_saturate(CMD_LQR_TAU_FF[i] - acc, CMD_TORQUE_LIMIT);
    }
    return 0;
}
"""])
    return {c.HEADER: header, c.SOURCE: c.source("lqr", scenario_name, body)}
