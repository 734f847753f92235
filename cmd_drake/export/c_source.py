"""Writing C99 text: number literals that round-trip, const tables, the shared
per-step arithmetic and the test harness.

Every double is printed with ``%.17g`` (with ``.0`` added where the text
would otherwise read as an integer), which a C compiler parses back to the
same double; infinities become ``HUGE_VAL`` (``<math.h>``) and a NaN is
refused (no controller table holds one).  The code written here allocates
nothing and keeps no state outside what the caller passes in: the only
file-scope objects are ``static const`` tables.
"""

from __future__ import annotations

import math

import numpy as np

from cmd_drake.errors import ParameterError

#: The header and source every export writes (and the harness).
HEADER, SOURCE, HARNESS = "cmd_controller.h", "cmd_controller.c", "main.c"

#: The compiler command the generated files are checked with (tests/test_export.py).
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2")


def c_double(value) -> str:
    """``value`` as a C double literal that parses back to the same double."""
    v = float(value)
    if math.isnan(v):
        raise ParameterError("export: a NaN cannot be written as a C constant")
    if math.isinf(v):
        return "HUGE_VAL" if v > 0 else "(-HUGE_VAL)"
    text = "%.17g" % v
    if not any(ch in text for ch in ".en"):
        text += ".0"
    return text


def c_int(value) -> str:
    """An integer literal."""
    return str(int(value))


def _nested(array, indent: str, per_line: int) -> str:
    if array.ndim == 1:
        items = [c_double(v) for v in array]
        lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
        return "{" + (",\n" + indent + " ").join(lines) + "}"
    inner = indent + " "
    return "{" + (",\n" + inner).join(_nested(a, inner, per_line) for a in array) + "}"


def c_table(name: str, array, comment: str = "", per_line: int = 4) -> str:
    """``static const double name[d0][d1]... = {...};`` of ``array`` (any number
    of dimensions, none of size zero), preceded by ``comment``."""
    a = np.asarray(array, dtype=float)
    if a.ndim == 0 or 0 in a.shape:
        raise ParameterError(f"export: table {name} is empty")
    dims = "".join(f"[{d}]" for d in a.shape)
    head = f"/* {comment} */\n" if comment else ""
    return f"{head}static const double {name}{dims} =\n    {_nested(a, '    ', per_line)};\n"


def c_int_table(name: str, values, comment: str = "") -> str:
    """``static const int name[n] = {...};``."""
    items = [c_int(v) for v in values]
    head = f"/* {comment} */\n" if comment else ""
    lines = [", ".join(items[i:i + 16]) for i in range(0, len(items), 16)]
    joined = ",\n     ".join(lines)
    return f"{head}static const int {name}[{len(items)}] =\n    {{{joined}}};\n"


#: ``a`` wrapped into [-pi, pi) exactly as Python's float ``%`` does it
#: (``(a + pi) % (2 pi) - pi``, `cmd_drake.control.kernels.wrap`).
WRAP = f"""/* a wrapped into [-pi, pi): (a + pi) mod 2 pi - pi with Python's float modulo
   (the result takes the sign of the divisor), as the Python controller does it */
static double cmd_wrap(double a)
{{
    const double two_pi = {c_double(2.0 * math.pi)};
    double m = fmod(a + {c_double(math.pi)}, two_pi);
    if (m != 0.0) {{
        if (m < 0.0) {{
            m += two_pi;
        }}
    }} else {{
        m = 0.0;
    }}
    return m - {c_double(math.pi)};
}}
"""

#: The per-wheel clip to [-limit, limit] (NaN passes through, as ``np.clip``).
SATURATE = """/* clip t to [-limit, limit]; a NaN passes through */
static double cmd_saturate(double t, double limit)
{
    if (t > limit) {
        return limit;
    }
    if (t < -limit) {
        return -limit;
    }
    return t;
}
"""

#: The LQR / MPC regulation error (`cmd_drake.control.kernels.regulation_error`),
#: term for term.
REGULATION_ERROR = """/* the error e (8) of x against x_ref: the position error in the body frame,
   the yaw error wrapped, the reference's body velocity seen from the robot's
   body frame (cmd_drake.control.regulation.regulation_error, term for term) */
static void cmd_regulation_error(const double x[8], const double x_ref[8], double e[8])
{
    const double dx = x[0] - x_ref[0], dy = x[1] - x_ref[1], d = x[2] - x_ref[2];
    const double cd = cos(d), sd = sin(d);
    const double vxr = x_ref[4], vyr = x_ref[5];
    const double c = cos(x[2]), s = sin(x[2]);
    e[0] = c * dx + s * dy;
    e[1] = -s * dx + c * dy;
    e[2] = cmd_wrap(d);
    e[3] = x[3] - x_ref[3];
    e[4] = x[4] - (cd * vxr + sd * vyr);
    e[5] = x[5] - (-sd * vxr + cd * vyr);
    e[6] = x[6] - x_ref[6];
    e[7] = x[7] - x_ref[7];
}
"""


def step_reference(before, after, time_s: float) -> str:
    """The body of ``cmd_controller_reference`` for a reference that holds
    ``before`` until ``time_s`` and ``after`` from then on (a set point, a
    commanded velocity; ``t >= time_s`` is ``after``, as Drake's zero-order
    hold at its break)."""
    b = ", ".join(c_double(v) for v in before)
    a = ", ".join(c_double(v) for v in after)
    return f"""    static const double before[CMD_N_X] = {{{b}}};
    static const double after[CMD_N_X] = {{{a}}};
    const double *r = (t >= {c_double(time_s)}) ? after : before;
    int i;
    for (i = 0; i < CMD_N_X; ++i) {{
        x_ref[i] = r[i];
    }}
    for (i = 0; i < CMD_N_W; ++i) {{
        tau_ff[i] = 0.0;
    }}
    return 1;
"""


NO_REFERENCE = """    (void)t;
    (void)x_ref;
    (void)tau_ff;
    return 0;
"""


def header(kind: str, scenario_name: str, n_w: int, period: float, torque_limit: float,
           state_fields: str, notes: str, extra: str = "") -> str:
    """``cmd_controller.h``: the sizes, the state struct and the three functions
    every export defines (`SOURCE`)."""
    return f"""/* cmd_controller.h: the {kind} controller of scenario '{scenario_name}',
   written by `cmd-drake export` (cmd_drake).  C99, no allocation, no state
   outside cmd_controller_state; the tables in cmd_controller.c are const.

{notes}
   Units: SI (m, rad, s, N m).  State x = [x, y, phi, theta_p, vx, vy, dphi,
   dtheta_p] (vx, vy in the body frame), as in the Python package. */
#ifndef CMD_CONTROLLER_H
#define CMD_CONTROLLER_H

#define CMD_CONTROLLER_KIND "{kind}"
#define CMD_N_X 8
#define CMD_N_W {n_w}
/* update period (s): call cmd_controller_update once every period, from t = 0 */
#define CMD_PERIOD_S {c_double(period)}
/* per-wheel torque saturation (N m) */
#define CMD_TORQUE_LIMIT {c_double(torque_limit)}
{extra}
/* the controller's own state between updates */
typedef struct {{
{state_fields}
}} cmd_controller_state;

/* the state before the first update (t = 0) */
void cmd_controller_init(cmd_controller_state *s);

/* the scenario's reference state x_ref (8) and feed-forward torques tau_ff
   (CMD_N_W) at time t (s); returns 1, or 0 (and writes nothing) when the
   scenario's reference is not part of the export: then the caller gives them */
int cmd_controller_reference(double t, double x_ref[CMD_N_X], double tau_ff[CMD_N_W]);

/* one control update at time t (s) from the state x: writes the wheel torques
   tau (CMD_N_W, N m, saturated at CMD_TORQUE_LIMIT) to hold until the next
   update and advances *s; returns 0 (see the notes above for other values) */
int cmd_controller_update(cmd_controller_state *s, double t, const double x[CMD_N_X],
                          const double x_ref[CMD_N_X], const double tau_ff[CMD_N_W],
                          double tau[CMD_N_W]);

#endif
"""


def source(kind: str, scenario_name: str, body: str) -> str:
    """``cmd_controller.c``: the includes, then ``body`` (tables and functions)."""
    return f"""/* cmd_controller.c: the {kind} controller of scenario '{scenario_name}',
   written by `cmd-drake export` (cmd_drake); see cmd_controller.h. */
#include <math.h>

#include "cmd_controller.h"

{body}"""


#: The harness: CSV rows of t, x (8)[, x_ref (8)[, tau_ff (n_w)]] on stdin, one
#: row of t and the torques per input row on stdout, every number %.17g.
HARNESS_TEXT = r"""/* main.c: a test harness of cmd_controller.c, written by `cmd-drake export`.

   Reads CSV rows from stdin, one per control update in time order:
       t, x1..x8                      the scenario's reference (cmd_controller_reference)
       t, x1..x8, r1..r8              a given reference, zero feed-forward
       t, x1..x8, r1..r8, f1..fN      a given reference and feed-forward (N = CMD_N_W)
   (blank lines and lines starting with '#' or a letter, e.g. a header, are
   skipped) and prints one row per update: t, tau_1..tau_N, status, each number
   with %.17g.  Build: cc -std=c99 -O2 main.c cmd_controller.c -lm -o controller */
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>

#include "cmd_controller.h"

#define MAX_COLUMNS (1 + 2 * CMD_N_X + CMD_N_W)

static int parse_row(const char *line, double *values)
{
    int n = 0;
    const char *p = line;
    for (;;) {
        char *end;
        double v;
        while (*p == ' ' || *p == '\t') {
            ++p;
        }
        if (*p == '\0' || *p == '\n' || *p == '\r') {
            break;
        }
        v = strtod(p, &end);
        if (end == p || n == MAX_COLUMNS) {
            return -1;
        }
        values[n++] = v;
        p = end;
        while (*p == ' ' || *p == '\t') {
            ++p;
        }
        if (*p == ',') {
            ++p;
        }
    }
    return n;
}

int main(void)
{
    static char line[65536];
    double values[MAX_COLUMNS];
    double x_ref[CMD_N_X], tau_ff[CMD_N_W], tau[CMD_N_W];
    cmd_controller_state s;
    long row = 0;
    cmd_controller_init(&s);
    while (fgets(line, sizeof line, stdin) != NULL) {
        int n, i, status;
        ++row;
        if (line[0] == '#' || line[0] == '\n' || line[0] == '\r' || line[0] == '\0'
                || isalpha((unsigned char)line[0])) {
            continue;
        }
        n = parse_row(line, values);
        if (n == 1 + CMD_N_X) {
            if (!cmd_controller_reference(values[0], x_ref, tau_ff)) {
                fprintf(stderr, "row %ld: this export has no reference: give x_ref\n", row);
                return 2;
            }
        } else if (n == 1 + 2 * CMD_N_X || n == MAX_COLUMNS) {
            for (i = 0; i < CMD_N_X; ++i) {
                x_ref[i] = values[1 + CMD_N_X + i];
            }
            for (i = 0; i < CMD_N_W; ++i) {
                tau_ff[i] = (n == MAX_COLUMNS) ? values[1 + 2 * CMD_N_X + i] : 0.0;
            }
        } else {
            fprintf(stderr, "row %ld: expected %d, %d or %d numbers\n", row, 1 + CMD_N_X,
                    1 + 2 * CMD_N_X, MAX_COLUMNS);
            return 2;
        }
        status = cmd_controller_update(&s, values[0], values + 1, x_ref, tau_ff, tau);
        printf("%.17g", values[0]);
        for (i = 0; i < CMD_N_W; ++i) {
            printf(",%.17g", tau[i]);
        }
        printf(",%d\n", status);
    }
    return 0;
}
"""
