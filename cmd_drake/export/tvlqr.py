"""The TVLQR (`cmd_drake.systems.tvlqr.TvlqrController`) and its plan as C.

``tau = sat(tau_ff(t) + K_k e)`` with the error state ``e`` (11) of (7.2.1)
(`cmd_drake.control.tvlqr.tracking_error`, term for term) and the gain
``K_k`` of the control grid ``t_0 + k T``, ``k = round((t - t_0) / T)``
(half to even, C99's ``nearbyint`` in the default rounding mode, as Python's
``round``) clamped to the table: a zero-order hold on the nearest grid
point, the last gain after the end.  The three world-frame integrals (the
controller's state, ``cmd_controller_state.integral``) take a forward Euler
step after the torque is computed.  Tables: ``CMD_TVLQR_K`` (N x n_w x 11);
the plan (reference state and feed-forward) as the first-order holds of
`cmd_drake.export.reference`.
"""

from __future__ import annotations

from cmd_drake.export import c_source as c


def export_tvlqr(controller, scenario_name: str, reference) -> dict:
    """``{file name: text}`` of the header and source of ``controller`` (a
    `TvlqrController`); ``reference`` is `reference_code`'s triple (the plan)."""
    tables, ref_body, ref_text = reference
    d = controller.design
    n = controller.n_w
    steps = d.K.shape[0]
    notes = (f"   tau = sat(tau_ff(t) + K_k e) every {controller.period:g} s: e the error state\n"
             f"   (11) of thesis (7.2.1), K_k the gain of grid point\n"
             f"   k = round((t - t0) / T) clamped to [0, {steps - 1}] (CMD_TVLQR_K,\n"
             f"   {steps} x {n} x 11, design '{d.method}'), then the integrals in\n"
             f"   cmd_controller_state take an Euler step.  x_ref and tau_ff are the\n"
             f"   plan at t (cmd_controller_reference).  Reference: {ref_text}.")
    extra = (f"/* gain grid: t0 (s) and the number of gains */\n"
             f"#define CMD_TVLQR_T0 {c.c_double(d.times[0])}\n"
             f"#define CMD_TVLQR_STEPS {steps}\n")
    header = c.header("tvlqr", scenario_name, n, controller.period, controller.torque_limit,
                      "    double integral[3];   /* world-frame integrals of (x_r - x, y_r - y, "
                      "wrap(phi_r - phi)) (m s, m s, rad s) */", notes, extra)
    body = "\n".join([
        c.c_table("CMD_TVLQR_K", d.K, "the gains K_k (steps x n_w x 11): tau = sat(tau_ff + K_k e)"),
        tables, c.WRAP, c.SATURATE,
        """/* the error state e (11) of (7.2.1) (cmd_drake.control.tvlqr.tracking_error) */
static void cmd_tracking_error(const double x[8], const double x_r[8], const double integral[3],
                               double e[11])
{
    const double c = cos(x[2]), s = sin(x[2]);
    const double dx = x_r[0] - x[0], dy = x_r[1] - x[1];
    int i;
    e[0] = c * integral[0] + s * integral[1];
    e[1] = -s * integral[0] + c * integral[1];
    e[2] = integral[2];
    e[3] = c * dx + s * dy;
    e[4] = -s * dx + c * dy;
    e[5] = cmd_wrap(x_r[2] - x[2]);
    for (i = 0; i < 5; ++i) {
        e[6 + i] = x_r[3 + i] - x[3 + i];
    }
}

/* the gain's index at time t: round((t - t0) / T), half to even, clamped */
static int cmd_gain_index(double t)
{
    const double k = nearbyint((t - CMD_TVLQR_T0) / CMD_PERIOD_S);
    if (!(k > 0.0)) {
        return 0;
    }
    if (k > (double)(CMD_TVLQR_STEPS - 1)) {
        return CMD_TVLQR_STEPS - 1;
    }
    return (int)k;
}

void cmd_controller_init(cmd_controller_state *s)
{
    s->integral[0] = 0.0;
    s->integral[1] = 0.0;
    s->integral[2] = 0.0;
}

int cmd_controller_reference(double t, double x_ref[CMD_N_X], double tau_ff[CMD_N_W])
{
""" + ref_body + """}

int cmd_controller_update(cmd_controller_state *s, double t, const double x[CMD_N_X],
                          const double x_ref[CMD_N_X], const double tau_ff[CMD_N_W],
                          double tau[CMD_N_W])
{
    double e[11], i0, i1, i2;
    const int k = cmd_gain_index(t);
    int i, j;
    cmd_tracking_error(x, x_ref, s->integral, e);
    for (i = 0; i < CMD_N_W; ++i) {
        double acc = 0.0;
        for (j = 0; j < 11; ++j) {
            acc += CMD_TVLQR_K[k][i][j] * e[j];
        }
        tau[i] = cmd_saturate(tau_ff[i] + acc, CMD_TORQUE_LIMIT);
    }
    i0 = s->integral[0] + CMD_PERIOD_S * (x_ref[0] - x[0]);
    i1 = s->integral[1] + CMD_PERIOD_S * (x_ref[1] - x[1]);
    i2 = s->integral[2] + CMD_PERIOD_S * cmd_wrap(x_ref[2] - x[2]);
    s->integral[0] = i0;
    s->integral[1] = i1;
    s->integral[2] = i2;
    return 0;
}
"""])
    return {c.HEADER: header, c.SOURCE: c.source("tvlqr", scenario_name, body)}
