"""The scenario's reference as C: the body of ``cmd_controller_reference``.

* ``setpoint`` and ``velocity`` references: the step they make (the upright
  origin, or rest, until ``time_s``; the target state from then on);
* planned references (``waypoints``, ``trajectory``, ``map_plan``: a
  `cmd_drake.planning.trajectory.ReferenceTrajectory`): the first-order holds
  the loop reads (Drake's ``PiecewisePolynomial.FirstOrderHold`` through the
  samples) as tables of break times and per-segment coefficients, evaluated as
  Drake evaluates them: ``t`` clamped to the first and last break, the segment
  ``i`` with ``breaks[i] <= t < breaks[i + 1]`` (the last one at the end),
  ``c0[i] + c1[i] (t - breaks[i])`` with ``c1 = (y[i+1] - y[i]) /
  (breaks[i+1] - breaks[i])``;
* no reference: the upright origin, as the loop has it;
* any other reference is not exported: ``cmd_controller_reference`` returns 0
  and the caller passes ``x_ref`` (and ``tau_ff``) itself.
"""

from __future__ import annotations

import numpy as np

from cmd_drake.export.c_source import NO_REFERENCE, c_int, c_table, step_reference


def reference_code(config, params):
    """``(tables, body, description)`` for the reference ``config``: the C
    tables it needs, the body of ``cmd_controller_reference`` and one line
    saying what it is."""
    kind = getattr(config, "type", None)
    if config is None:   # the loop's reference is then the upright origin
        return "", step_reference(np.zeros(8), np.zeros(8), 0.0), "none: the upright origin"
    if kind == "setpoint" or (kind == "velocity" and hasattr(config, "state")):
        return "", step_reference(np.zeros(8), config.state(), float(config.time_s)), \
            f"{kind} step at t = {float(config.time_s):g} s to " \
            f"[{', '.join(f'{v:g}' for v in config.state())}]"
    planned = config.planned(params)
    if planned is not None:
        return (*first_order_hold_code(planned),
                f"planned {kind} reference, {len(planned.times)} samples from "
                f"t = {planned.times[0]:g} to {planned.times[-1]:g} s (first-order hold)")
    return "", NO_REFERENCE, f"{kind or 'no'} reference: not exported (the caller gives x_ref)"


def first_order_hold_code(trajectory):
    """``(tables, body)``: the first-order holds of ``trajectory``'s states and
    feed-forward torques (module docstring)."""
    t = np.asarray(trajectory.times, dtype=float)
    n = t.size
    width = np.diff(t)
    tables = [f"#define CMD_REF_SAMPLES {c_int(n)}\n",
              c_table("CMD_REF_BREAKS", t, "break times of the reference's first-order holds (s)")]
    for name, values, what in (("STATE", trajectory.states, "states"),
                               ("TAU", trajectory.tau, "feed-forward torques (N m)")):
        y = np.asarray(values, dtype=float)
        c1 = (y[1:] - y[:-1]) / width[:, None]
        tables.append(c_table(f"CMD_REF_{name}_C0", y[:-1], f"reference {what}: value at "
                                                               f"each segment's start"))
        tables.append(c_table(f"CMD_REF_{name}_C1", c1, f"reference {what}: slope per "
                                                           f"segment"))
    tables.append("""/* the segment of t (clamped to the breaks) and t's offset into it */
static int cmd_ref_segment(double t, double *offset)
{
    int lo = 0, hi = CMD_REF_SAMPLES;   /* the first break > t is in [lo, hi] */
    int i;
    if (t < CMD_REF_BREAKS[0]) {
        t = CMD_REF_BREAKS[0];
    }
    if (t > CMD_REF_BREAKS[CMD_REF_SAMPLES - 1]) {
        t = CMD_REF_BREAKS[CMD_REF_SAMPLES - 1];
    }
    while (lo < hi) {
        const int mid = lo + (hi - lo) / 2;
        if (CMD_REF_BREAKS[mid] > t) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    i = lo - 1;
    if (i < 0) {
        i = 0;
    }
    if (i > CMD_REF_SAMPLES - 2) {
        i = CMD_REF_SAMPLES - 2;
    }
    *offset = t - CMD_REF_BREAKS[i];
    return i;
}
""")
    body = """    double dt;
    const int k = cmd_ref_segment(t, &dt);
    int i;
    for (i = 0; i < CMD_N_X; ++i) {
        x_ref[i] = CMD_REF_STATE_C0[k][i] + CMD_REF_STATE_C1[k][i] * dt;
    }
    for (i = 0; i < CMD_N_W; ++i) {
        tau_ff[i] = CMD_REF_TAU_C0[k][i] + CMD_REF_TAU_C1[k][i] * dt;
    }
    return 1;
"""
    return "\n".join(tables), body
