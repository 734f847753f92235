"""The EKF step in Python and numpy, statement by statement: the oracle the
compiled step (`cmd_drake.estimation.kernels.ekf_step`, what `EkfCore.step`
and the `cmd_drake.systems.ekf.CmdEkf` system run) is checked against
(tests/test_kernels.py, tests/test_ekf_system.py, tests/test_push_robust_ekf.py).

`ReferenceEkf(core).step` takes the arguments of `EkfCore.step` and updates
``s`` in place.  It is written independently of the kernel: numpy/BLAS
products and LAPACK's ``dposv`` for the update, the specific force as
`cmd_drake.estimation.sensor_kinematics.specific_force` after
`CmdModel.forward_dynamics`, so the two agree to rounding, not bit for bit.
"""

import math

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from cmd_drake.estimation.ekf_parameters import N_X
from cmd_drake.estimation.sensor_kinematics import specific_force
from cmd_drake.model.dynamics import CmdModel

__all__ = ["ReferenceEkf"]


class ReferenceEkf:
    """The filter of ``core`` (an `EkfCore`: its constants) with its own work
    arrays: `step` is `EkfCore.step` in Python."""

    def __init__(self, core):
        self.core = core
        ekf, n = core.ekf, core.n_w
        self._H = np.zeros((n + 3, N_X))
        self._y = np.zeros(n + 3)
        R = np.zeros(n + 3)
        R[:n] = ekf.r_encoder
        R[n + 2] = ekf.r_pseudo
        self._r_acc = float(ekf.r_accelerometer)
        self._F = np.eye(N_X)
        self._FT = self._F.T                     # a view: follows F
        self._ye = self._y[:n]                   # views into the work arrays
        self._H0 = self._H[:n, 0]
        self._H4 = self._H[:n, 4]
        self._Hn = self._H[:n]
        self._Rm = np.diag(R)                    # R as a matrix: S = H P H^T + R_m
        self._Qm = np.zeros((N_X, N_X))
        self._dt = None
        self._set_step(core.period)
        self._x8 = [0.0] * 8
        if core.compensate:
            r, models = list(core._r_mount), {}

            def body_force(x8, tau, k_w):
                # the robot with the fitted wheel radius r_w / k_w, at the filter's velocity
                if k_w not in models:
                    models[k_w] = CmdModel(core.params.replace(r_w=core.params.r_w / k_w))
                x = np.asarray(x8, dtype=float)
                return specific_force(x, models[k_w].forward_dynamics(x[:4], x[4:], tau), r, 0.0)
            self._body_force = body_force

    def __getattr__(self, name):
        return getattr(self.core, name)          # the filter's constants

    def _set_step(self, dt, k_w=1.0):
        """Cache the parts of F, Q and H that depend on dt (and the wheel-rate
        scale ``k_w``) only."""
        n, W = self.core.n_w, self.core.W
        self._dt, self._k_w = dt, k_w
        self._F[0, 3] = -dt
        self._Qm[np.diag_indices(N_X)] = self.core.Q * (dt / self.core.period)
        dt_w = dt * k_w
        self._W_dt_rows = [tuple(row) for row in (dt_w * W).tolist()]
        self._Wphi_dt = dt_w * W[:, 2]
        H = self._H
        H[:n, 1] = dt_w * W[:, 0]
        H[:n, 2] = dt_w * W[:, 1]
        H[:n, 3] = dt
        self._HT = H.T                           # a view: follows H

    def _detect_bias_fault(self, P, m_th, m_q, v_th, resets, e_th, weight, e_q, held,
                           persist, dt):
        """`cmd_drake.estimation.kernels.detect_bias_step` (its docstring) with
        ``e_th`` None for no pitch residual."""
        c = self.core
        a = c._alpha
        if e_th is not None and not held:
            d = weight * (e_th - m_th)
            m_th += a * d
            v_th += a * (d * (e_th - m_th) - v_th)
        m_q += a * (e_q - m_q)
        if not held and abs(m_th) > c._thr_th and m_th * m_th > c._k2 * v_th \
                and P[3, 3] < c._armed_var:
            persist += dt
            if persist >= c._persistence:
                P[3, 3] += c._reset_var
                P[0, 0] += c._reset_pitch * m_th * m_th
                resets += 1
                m_th = 0.0
                persist = 0.0
        elif held or abs(m_th) < 0.5 * c._thr_th:
            persist = 0.0                   # hysteresis: a flicker is no break
        if abs(m_q) > c._thr_q and P[4, 4] < c._armed_var:
            P[4, 4] += c._reset_var
            resets += 1
            m_q = 0.0
        return m_th, m_q, v_th, resets, persist

    def step(self, s, t, theta_e, gyro, accel, tau=None, t_encoder=None,
             innovation=None) -> int:
        """`EkfCore.step` (its docstring: parameters and return value)."""
        return reference_step(self, s, t, theta_e, gyro, accel, tau, t_encoder, innovation)


def _all_finite(values) -> bool:
    """True when every float of the list ``values`` is finite (a sum first:
    one call in the common case)."""
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


def reference_step(core, s, t, theta_e, gyro, accel, tau=None, t_encoder=None,
                   innovation=None) -> int:
    """One filter step on ``s`` in place (``core``: a `ReferenceEkf`);
    ``innovation`` (a dict) gets ``y``, ``S`` and ``active`` as `EkfCore.step`
    gives them."""
    n = core.n_w
    L = core.layout
    # the calibration in use (set_calibration): u = T_g m_g, in scalars
    (g00, g01, g02, g10, g11, g12, g20, g21, g22, t00, t01, t02, t10, t11, t12, t20, t21,
     t22, ba0, ba1, ba2, b_r, k_w) = s[L.calibration].tolist()
    m0, m1, m2 = gyro.tolist() if isinstance(gyro, np.ndarray) else gyro
    p_ = g00 * m0 + g01 * m1 + g02 * m2
    q_ = g10 * m0 + g11 * m1 + g12 * m2
    r_ = g20 * m0 + g21 * m1 + g22 * m2
    isfinite = math.isfinite
    if not (isfinite(t) and (isfinite(p_ + q_ + r_) or _all_finite([p_, q_, r_]))):
        s[L.rejected] += 1
        return -1
    te = theta_e if isinstance(theta_e, list) else theta_e.tolist()
    enc_ok = isfinite(sum(te)) or _all_finite(te)
    t_enc = t if t_encoder is None else float(t_encoder)
    (th, vx, vy, b_p, b_q, xp, yp, phi, _, _, t_prev, init, steps,
     rejected) = s[L.head].tolist()
    if init == 0:
        if enc_ok:
            s[L.theta] = te
            s[L.t_enc] = t_enc
        else:
            s[L.rejected] += 1
        s[L.t] = t
        s[L.init] = 1
        return 0
    dt = t - t_prev
    if not dt > 0:
        return 0
    # the bookkeeping scalars after the angles and torques (group "book")
    (t_enc_prev, skip_enc, skip_acc, m_th, m_q, v_th, resets, ap0, ap1, ap2,
     gated, acc_gated, hold, persist, nis_lp) = s[L.book].tolist()
    # which measurement groups this step uses
    use_enc = False
    if not enc_ok:
        rejected += 1
        skip_enc += 1
    elif t_enc > t_enc_prev:                # new encoder data
        if t_enc_prev == t_prev:
            use_enc = True
        else:                               # after a gap: re-synchronise
            s[L.theta] = te
            t_enc_prev = t_enc
            skip_enc += 1
    else:                                   # no new data (a dropout)
        skip_enc += 1
    a_x, a_y, a_z = accel.tolist() if isinstance(accel, np.ndarray) else accel
    use_acc = isfinite(a_x + a_y + a_z) or _all_finite([a_x, a_y, a_z])
    if not use_acc:
        rejected += 1
    else:                                   # a = T_a (m_a - b_a)
        c0, c1, c2 = a_x - ba0, a_y - ba1, a_z - ba2
        a_x = t00 * c0 + t01 * c1 + t02 * c2
        a_y = t10 * c0 + t11 * c1 + t12 * c2
        a_z = t20 * c0 + t21 * c1 + t22 * c2
        if core.reject_repeated:
            if ap0 == a_x and ap1 == a_y and ap2 == a_z:
                use_acc = False             # a stuck sensor: no new data
            else:
                ap0, ap1, ap2 = a_x, a_y, a_z
    if abs(dt - core._dt) > 1e-9 * core._dt or k_w != core._k_w:   # a gap (or a new rate)
        core._set_step(dt, k_w)
    comp_t = 0.0                            # the compensation's apparent tilt
    if use_acc and tau is not None and core.compensate:
        # subtract the specific force of the body's own motion (3.2.36)
        tp = th + dt * (p_ - b_p)
        sn, cs = math.sin(tp), math.cos(tp)
        x8 = core._x8
        x8[3], x8[4], x8[5] = tp, vx, vy
        x8[6] = sn * (q_ - b_q) + cs * (r_ - b_r)
        x8[7] = p_ - b_p
        fx, fy, fz = core._body_force(x8, tau, k_w)
        a_x, a_y, a_z = a_x - fx, a_y - fy, a_z - fz
        comp_t = (fy * cs - fz * sn) / core.g
    P = s[L.P].reshape(N_X, N_X)           # P, row-major (a view)

    # -- predict: x- = f(x, u), P- = F P F^T + Q
    if core.inertial_velocity:
        # (vx, vy) rotated by -delta, delta = dt dphi (module docstring)
        sn, cs = math.sin(th), math.cos(th)
        qq, rr = q_ - b_q, r_ - b_r
        d = dt * (sn * qq + cs * rr)
        sd, cd = math.sin(d), math.cos(d)
        dvx_dd = -sd * vx + cd * vy
        dvy_dd = -cd * vx - sd * vy
        vx, vy = cd * vx + sd * vy, -sd * vx + cd * vy
        F = core._F
        F[1, 1] = F[2, 2] = cd
        F[1, 2], F[2, 1] = sd, -sd
        dd_dth, dd_dbq = dt * (cs * qq - sn * rr), -dt * sn
        F[1, 0], F[1, 4] = dvx_dd * dd_dth, dvx_dd * dd_dbq
        F[2, 0], F[2, 4] = dvy_dd * dd_dth, dvy_dd * dd_dbq
        np.add(F @ P @ core._FT, core._Qm, out=P)
    else:   # the author's f: F = I with F[0, 3] = -dt
        P[0, :] -= dt * P[3, :]
        P[:, 0] -= dt * P[:, 3]
        P += core._Qm
    th += dt * (p_ - b_p)

    # -- measurement model at x- (cmd_drake.estimation.ekf_model.h, H)
    sn, cs = math.sin(th), math.cos(th)
    qq, rr = q_ - b_q, r_ - b_r
    dphi = sn * qq + cs * rr
    omega_by = cs * qq - sn * rr
    dthp = p_ - b_p
    y = core._y
    H = core._H
    if use_enc:
        # h_i = theta_prev_i + dt (W_i (vx, vy, dphi) - dtheta_p), in scalars
        c0 = dt * dthp
        ye = [(e_ - p0) - (w0 * vx + w1 * vy + w2 * dphi) + c0 for e_, p0, (w0, w1, w2)
              in zip(te, s[L.theta].tolist(), core._W_dt_rows)]
        y[:n] = ye
        np.multiply(core._Wphi_dt, omega_by, out=core._H0)
        np.multiply(core._Wphi_dt, -sn, out=core._H4)
    else:   # no encoder rows this step: zero rows leave P and x untouched
        core._ye[:] = 0.0
        core._Hn[:] = 0.0
    ayz = math.hypot(a_y, a_z) if use_acc else 0.0
    if ayz > 0:
        y[n] = a_y / ayz - sn
        y[n + 1] = a_z / ayz - cs
        dev = abs(math.sqrt(a_x * a_x + ayz * ayz) - core.g)
        trust = 1.0 + math.exp(min(core.K_a * dev, 700.0))
        if core.compensate and core._comp_tilt > 0:
            # the model's compensation is less certain the larger it is
            trust *= min(1.0 + (comp_t / core._comp_tilt) ** 2, core._comp_cap)
        r_acc = core._r_acc * trust
        H[n, 0] = cs
        H[n + 1, 0] = -sn
        if core._acc_gate > 0 or core._nis_gate > 0:
            # chi-square gates of the two rows: S_a = P00 h h^T + r_acc I with
            # h = (cs, -sn), |h| = 1, so y^T S_a^-1 y = (|y|^2 - P00 (h.y)^2
            # / (r_acc + P00)) / r_acc; the second on its low pass
            y0, y1 = y[n], y[n + 1]
            hy = cs * y0 - sn * y1
            p00 = P[0, 0]
            nis = (y0 * y0 + y1 * y1 - p00 * hy * hy / (r_acc + p00)) / r_acc
            if core._nis_gate > 0:
                nis_lp += core._nis_alpha * (nis - nis_lp)
            if (core._acc_gate > 0 and nis > core._acc_gate) or \
                    (core._nis_gate > 0 and nis_lp > core._nis_gate):
                # an outlier: skip the rows, hold the detector
                y[n] = y[n + 1] = 0.0
                H[n, 0] = H[n + 1, 0] = 0.0
                r_acc = core._r_acc
                acc_gated += 1
                hold = t + core._holdoff
                m_th = 0.0
    else:   # no (usable) pitch information in this reading: drop the rows
        y[n] = y[n + 1] = 0.0
        H[n, 0] = H[n + 1, 0] = 0.0
        r_acc = core._r_acc
        skip_acc += 1
    if core.detect:
        m_th, m_q, v_th, resets, persist = core._detect_bias_fault(
            P, m_th, m_q, v_th, resets, (a_y * cs - a_z * sn) / ayz if ayz > 0 else None,
            2.0 / trust if ayz > 0 else 0.0, -omega_by, t < hold,
            persist, dt)
    Rm = core._Rm
    Rm[n, n] = Rm[n + 1, n + 1] = r_acc
    y[n + 2] = -omega_by
    H[n + 2, 0] = -sn * qq - cs * rr
    H[n + 2, 4] = -cs

    # -- update: S = H P H^T + R, K^T = S^-1 H P, x += K y, P -= K H P
    HP = H @ P                              # nz x 5
    S = HP @ core._HT
    S += Rm
    if use_enc and core.gate2 > 0 and max(map(abs, ye)) ** 2 > core._gate_floor:
        # innovation gate: an encoder row whose residual is more than
        # encoder_gate_sigmas standard deviations off is an outlier (a
        # stuck encoder, or its jump when it comes free): skip that row.
        # (S_ii >= r_encoder, so below gate * sqrt(r_encoder) no row can be.)
        d = S.diagonal().tolist()
        out = [i for i in range(n) if ye[i] * ye[i] > core.gate2 * d[i]]
        for i in out:
            HP[i, :] = 0.0
            S[i, :] = 0.0
            S[:, i] = 0.0
            S[i, i] = Rm[i, i]
            y[i] = 0.0
        gated += len(out)
    if innovation is not None:
        innovation["y"], innovation["S"] = y.copy(), S.copy()
        innovation["active"] = np.any(HP != 0.0, axis=1)
    _, Kt, info = _dposv(S, HP)
    if not use_enc:                         # restore the cached encoder columns
        core._set_step(dt, k_w)
    s[L.book] = (t_enc_prev, skip_enc, skip_acc, m_th, m_q, v_th, resets, ap0, ap1, ap2,
                 gated, acc_gated, hold, persist, nis_lp)
    if info != 0:                           # not positive definite: skip the update
        s[L.rejected] = rejected + 1
        return -1
    dx0, dx1, dx2, dx3, dx4 = (y @ Kt).tolist()
    P -= HP.T @ Kt
    P += P.T
    P *= 0.5
    th += dx0
    vx += dx1
    vy += dx2
    b_p += dx3
    b_q += dx4

    # -- dead reckoning of the pose with the posterior (4.6)
    sn, cs = math.sin(th), math.cos(th)
    dphi = sn * (q_ - b_q) + cs * rr
    d = dphi * dt
    if abs(d) > 1e-4:
        sd, cd = math.sin(d) / d, (1.0 - math.cos(d)) / d
    else:
        d2 = d * d
        sd, cd = 1.0 - d2 / 6.0, d * (0.5 - d2 / 24.0)
    bx = dt * (sd * vx - cd * vy)
    by = dt * (cd * vx + sd * vy)
    cp, sp = math.cos(phi), math.sin(phi)
    s[L.head] = (th, vx, vy, b_p, b_q, xp + (cp * bx - sp * by), yp + (sp * bx + cp * by),
               phi + d, p_ - b_p, dphi, t, 1.0, steps + 1, rejected)
    if use_enc:
        s[L.theta] = te
        s[L.t_enc] = t_enc
    return 1
