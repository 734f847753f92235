"""Compiled (numba) kernels of the sensors' sample and the EKF's step.

What the sensors measure is documented in
`cmd_drake.estimation.sensor_kinematics` and
`cmd_drake.systems.sensor_suite.SensorModels.sample`, the filter in
`cmd_drake.estimation.ekf`.  The LeafSystems (`SensorSuite`, `CmdEkf`) call
one kernel per event; `EkfCore.step` calls the same kernel.  The filter's step
`ekf_step` is a sequence of named parts, each its own compiled function
(`predict_covariance`, `encoder_rows`, `accelerometer_rows`,
`detect_bias_step`, `gate_encoder_rows`, `cholesky`, `kalman_update`,
`dead_reckoning`).  Compiled once with ``@njit(cache=True)`` (machine code
cached in ``__pycache__``, docs/api/guide/simulation.md).

The small matrix products and the Cholesky solve of the filter's update are
summed left to right; the tests' Python oracle (tests/ekf_oracle.py) uses
numpy/BLAS and LAPACK ``dposv`` there, so the two agree to a few ulp
(tests/test_kernels.py).  The per-step costs are in benchmarks/BENCHMARKS.md
("Estimation loops").
"""

import math

import numpy as np
from numba import njit

from cmd_drake.estimation.sensor_kinematics import specific_force_scalars
from cmd_drake.model.kernels import N_CONSTANTS, NO_PUSH, dv_scalar, forward_rhs

# -- the filter's constants (`ekf_constants`), indices into one float array --
K_PERIOD, K_G, K_KA, K_RACC, K_RENC, K_RPSEUDO, K_GATE2, K_GATEFLOOR, K_ALPHA, K_K2, \
    K_THR_TH, K_THR_Q, K_RESET_VAR, K_ARMED_VAR = range(14)
K_Q = 14            # 5 entries: the per-step Q at the nominal period
K_INERTIAL, K_COMPENSATE, K_DETECT, K_REJECT = 19, 20, 21, 22
K_MOUNT = 23        # 3 entries: the accelerometer's mounting point
K_ACC_GATE, K_HOLDOFF, K_PERSIST = 26, 27, 28
K_NIS_GATE, K_NIS_ALPHA, K_COMP_STD, K_COMP_CAP, K_RESET_PITCH = 29, 30, 31, 32, 33
N_EKF_CONSTANTS = 34
N_X = 5
#: Entries of the state's bookkeeping and calibration blocks (`ekf_offsets`).
N_BOOK, N_CAL = 15, 23

# -- the sensors' constants (`sensor_constants`) --
S_STEP, S_ENC_STD, S_GYRO_WALK, S_GYRO_STD, S_ACC_STD, S_G = range(6)
S_MOUNT = 6         # 3 entries
N_SENSOR_CONSTANTS = 9


def ekf_offsets(n):
    """Offsets of the fields of `EkfCore.layout` for ``n`` wheels (the kernel
    computes the same; a test checks them against the layout):
    ``(theta, tau, book, calibration, P, size)`` (``next``, 8, is the last 8
    entries: `ekf_update_held`)."""
    theta = 14
    tau = theta + n
    book = tau + n
    cal = book + N_BOOK
    P = cal + N_CAL
    return theta, tau, book, cal, P, P + N_X * N_X + 8


@njit(cache=True)
def specific_force(pack, tau, th, vx, vy, w, dth, rx, ry, rz, g):
    """``(fx, fy, fz)``: the specific force at ``r = (rx, ry, rz)`` (pendulum
    frame) for the state (``theta_p``, ``v``) under the torques ``tau``
    (`cmd_drake.estimation.sensor_kinematics.specific_force` after the forward
    dynamics from ``pack``, the model's `CmdModel.kernel_pack`):
    `specific_force_pushed` without a push."""
    return specific_force_pushed(pack, tau, NO_PUSH, th, vx, vy, w, dth, rx, ry, rz, g)


@njit(cache=True)
def specific_force_pushed(pack, tau, d, th, vx, vy, w, dth, rx, ry, rz, g):
    """`specific_force` with the push ``d = (f_x, f_y, h, tau_z)`` on the body
    (`cmd_drake.model.disturbance`): the forward dynamics' right-hand side
    ``F v + B tau + Q(theta_p, d)``, as the plant's
    (`cmd_drake.model.kernels.plant_derivative_pushed`); a zero ``d`` adds
    nothing, so the result is bit for bit the unpushed one."""
    k = pack[:N_CONSTANTS]
    r = forward_rhs(pack, tau, d, th, vx, vy, w, dth)
    s, c = math.sin(th), math.cos(th)
    dvx, dvy, ddphi, ddth = dv_scalar(k, s, c, vx, vy, w, dth, r[0], r[1], r[2], r[3])
    return specific_force_scalars(th, vx, vy, w, dth, dvx, dvy, ddphi, ddth, rx, ry, rz, g)


# ----------------------------------------------------------------------------
# sensors
# ----------------------------------------------------------------------------
@njit(cache=True)
def sensor_sample(t, x, theta, tau, book, off, first, bias_step, kc, pack, meas):
    """`sensor_sample_pushed` without a push (the same bits as with a zero one)."""
    sensor_sample_pushed(t, x, theta, tau, NO_PUSH, book, off, first, bias_step, kc, pack, meas)


@njit(cache=True)
def sensor_sample_pushed(t, x, theta, tau, d, book, off, first, bias_step, kc, pack, meas):
    """One sample of the three sensors (`SensorModels.sample` without the
    faults' reading changes, which the caller applies after), written into
    ``meas`` (`measurement_layout`: readings, ``t`` as every time stamp) and
    the truth at the head of ``book`` (`SensorSuite`'s `book_layout`: the
    true bias, the sampled state, the walk, then the latched `ERRORS_LAYOUT`
    at 14).

    ``book[off:]``: this sample's standard normals (`noise_layout`: gyro 0-2,
    walk 3-5, accelerometer 6-8, vibration 9-11, encoders 12-); of the
    errors the initial bias (12-14), the accelerometer bias (27-29) and the
    two distortions (30-38, 39-47) are used; the gyro's bias continues the
    random walk held in the book (unless ``first``: the initial bias);
    ``bias_step`` (3) is the faults' bias step (zeros: none).  The
    accelerometer's specific force is that of the plant's acceleration under
    the torques ``tau`` and the push ``d`` (4, `cmd_drake.model.disturbance`;
    zeros: none), `specific_force_pushed`.
    """
    noise = book
    errors = book[14:14 + 49]
    truth = book
    n = theta.shape[0]
    th, dphi = x[3], x[6]
    step = kc[S_STEP]
    se = kc[S_ENC_STD]
    for i in range(n):
        if se > 0:
            v = (theta[i] - th) + se * noise[off + 12 + i]
        else:
            v = theta[i] - th
        meas[i] = step * np.floor(v / step + 0.5)
    if first:
        w0, w1, w2 = errors[12], errors[13], errors[14]
    else:
        gw = kc[S_GYRO_WALK]
        w0 = truth[11] + gw * noise[off + 3]
        w1 = truth[12] + gw * noise[off + 4]
        w2 = truth[13] + gw * noise[off + 5]
    b0, b1, b2 = w0, w1, w2
    if bias_step[0] != 0.0 or bias_step[1] != 0.0 or bias_step[2] != 0.0:
        b0, b1, b2 = w0 + bias_step[0], w1 + bias_step[1], w2 + bias_step[2]
    o0, o1, o2 = x[7], math.sin(th) * dphi, math.cos(th) * dphi
    sg = kc[S_GYRO_STD]
    G = errors[30:39]
    meas[n] = G[0] * o0 + G[1] * o1 + G[2] * o2 + b0 + sg * noise[off]
    meas[n + 1] = G[3] * o0 + G[4] * o1 + G[5] * o2 + b1 + sg * noise[off + 1]
    meas[n + 2] = G[6] * o0 + G[7] * o1 + G[8] * o2 + b2 + sg * noise[off + 2]
    f0, f1, f2 = specific_force_pushed(pack, tau, d, th, x[4], x[5], dphi, x[7], kc[S_MOUNT],
                                       kc[S_MOUNT + 1], kc[S_MOUNT + 2], kc[S_G])
    A = errors[39:48]
    sa = kc[S_ACC_STD]
    meas[n + 3] = A[0] * f0 + A[1] * f1 + A[2] * f2 + errors[27] + sa * noise[off + 6]
    meas[n + 4] = A[3] * f0 + A[4] * f1 + A[5] * f2 + errors[28] + sa * noise[off + 7]
    meas[n + 5] = A[6] * f0 + A[7] * f1 + A[8] * f2 + errors[29] + sa * noise[off + 8]
    meas[n + 6] = t
    meas[n + 7] = t
    meas[n + 8] = t
    meas[n + 9] = t
    truth[0], truth[1], truth[2] = b0, b1, b2
    for i in range(8):
        truth[3 + i] = x[i]
    truth[11], truth[12], truth[13] = w0, w1, w2


# ----------------------------------------------------------------------------
# the filter
# ----------------------------------------------------------------------------
@njit(cache=True)
def _all_finite(a, i0, i1):
    for i in range(i0, i1):
        if not math.isfinite(a[i]):
            return False
    return True


@njit(cache=True)
def _corrected_gyro(s, o_cal, m0, m1, m2):
    """The filter's input ``u = T_g m_g`` (the calibration in ``s[o_cal:]``)."""
    g00, g01, g02 = s[o_cal], s[o_cal + 1], s[o_cal + 2]
    g10, g11, g12 = s[o_cal + 3], s[o_cal + 4], s[o_cal + 5]
    g20, g21, g22 = s[o_cal + 6], s[o_cal + 7], s[o_cal + 8]
    p_ = g00 * m0 + g01 * m1 + g02 * m2
    q_ = g10 * m0 + g11 * m1 + g12 * m2
    r_ = g20 * m0 + g21 * m1 + g22 * m2
    return p_, q_, r_


@njit(cache=True)
def _encoder_use(s, meas, o_th, n, enc_ok, t_enc, t_enc_prev, t_prev):
    """Whether this step uses the encoders' rows: finite angles newer than
    the previous ones (``t_enc > t_enc_prev``) that follow the previous step
    without a gap; the first new angles after a gap only re-synchronise the
    previous angles (in ``s``).  Returns ``(use, t_enc_prev, skipped)``."""
    if not enc_ok:
        return False, t_enc_prev, 1.0
    if t_enc > t_enc_prev:                   # new encoder data
        if t_enc_prev == t_prev:
            return True, t_enc_prev, 0.0
        for i in range(n):                   # after a gap: re-synchronise
            s[o_th + i] = meas[i]
        return False, t_enc, 1.0
    return False, t_enc_prev, 1.0            # no new data (a dropout)


@njit(cache=True)
def _corrected_accel(s, o_cal, a_x, a_y, a_z):
    """The accelerometer's reading corrected, ``a = T_a (m_a - b_a)``."""
    c0 = a_x - s[o_cal + 18]
    c1 = a_y - s[o_cal + 19]
    c2 = a_z - s[o_cal + 20]
    a_x = s[o_cal + 9] * c0 + s[o_cal + 10] * c1 + s[o_cal + 11] * c2
    a_y = s[o_cal + 12] * c0 + s[o_cal + 13] * c1 + s[o_cal + 14] * c2
    a_z = s[o_cal + 15] * c0 + s[o_cal + 16] * c1 + s[o_cal + 17] * c2
    return a_x, a_y, a_z


@njit(cache=True)
def _product(A, B, transpose_b, out):
    """``out = A B`` (``A B^T`` when ``transpose_b``), each entry summed left to right."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[i, k] * (B[j, k] if transpose_b else B[k, j])
            out[i, j] = acc


@njit(cache=True)
def body_specific_force(pack, tau, kc, dt, th, vx, vy, pp, qq, rr):
    """The specific force the accelerometer senses besides gravity, predicted
    by the model ``pack`` (3.2.36; the filter's with the fitted wheel radius,
    `cmd_drake.estimation.ekf.EkfCore.pack_for`) under the torques ``tau`` at
    the estimate: ``theta_p`` propagated by ``dt`` with the bias-corrected
    gyro rates ``(pp, qq, rr)``, the velocity ``(vx, vy)``, at the mounting
    point ``kc[K_MOUNT:]``."""
    tp = th + dt * pp
    sn, cs = math.sin(tp), math.cos(tp)
    return specific_force(pack, tau, tp, vx, vy, sn * qq + cs * rr, pp,
                          kc[K_MOUNT], kc[K_MOUNT + 1], kc[K_MOUNT + 2], 0.0)


@njit(cache=True)
def predict_covariance(P, kc, dt, dt_c, th, vx, vy, qq, rr):
    """The prediction of the velocity and the covariance (4.6), ``P`` in
    place: ``P- = F P F^T + Q dt_c / T`` and, with the inertial velocity
    model (``kc[K_INERTIAL]``), ``(vx, vy)`` rotated by ``-dt dphi``; ``qq, rr``
    are the bias-corrected gyro rates about p_y and p_z, ``dt_c`` the step of
    F and Q.  Returns the predicted ``(vx, vy)``."""
    q_scale = dt_c / kc[K_PERIOD]
    if kc[K_INERTIAL] != 0:
        sn, cs = math.sin(th), math.cos(th)
        d = dt * (sn * qq + cs * rr)
        sd, cd = math.sin(d), math.cos(d)
        dvx_dd = -sd * vx + cd * vy
        dvy_dd = -cd * vx - sd * vy
        vx, vy = cd * vx + sd * vy, -sd * vx + cd * vy
        F = np.eye(5)
        F[0, 3] = -dt_c
        F[1, 1] = cd
        F[2, 2] = cd
        F[1, 2] = sd
        F[2, 1] = -sd
        dd_dth, dd_dbq = dt * (cs * qq - sn * rr), -dt * sn
        F[1, 0], F[1, 4] = dvx_dd * dd_dth, dvx_dd * dd_dbq
        F[2, 0], F[2, 4] = dvy_dd * dd_dth, dvy_dd * dd_dbq
        FP = np.zeros((5, 5))
        _product(F, P, False, FP)
        _product(FP, F, True, P)
    else:   # the author's f: F = I with F[0, 3] = -dt
        for j in range(5):
            P[0, j] -= dt * P[3, j]
        for i in range(5):
            P[i, 0] -= dt * P[i, 3]
    for i in range(5):
        P[i, i] += kc[K_Q + i] * q_scale
    return vx, vy


@njit(cache=True)
def encoder_rows(y, H, meas, s, o_th, W, dt, dt_w, dt_c, dthp, vx, vy, dphi, omega_by, sn):
    """The encoders' rows of the residual ``y`` and of ``H`` at the
    prediction (`cmd_drake.estimation.ekf_model`: ``h_i = theta_prev_i + dt
    (W_i (vx, vy, dphi) - dtheta_p)`` with ``dt_w W``, ``dt_w = dt_c k_w``).
    Returns the largest residual's magnitude."""
    c0 = dt * dthp
    ye_max = 0.0
    for i in range(W.shape[0]):
        w0, w1, w2 = dt_w * W[i, 0], dt_w * W[i, 1], dt_w * W[i, 2]
        ye = (meas[i] - s[o_th + i]) - (w0 * vx + w1 * vy + w2 * dphi) + c0
        y[i] = ye
        if abs(ye) > ye_max:
            ye_max = abs(ye)
        H[i, 0] = w2 * omega_by
        H[i, 1] = w0
        H[i, 2] = w1
        H[i, 3] = dt_c
        H[i, 4] = w2 * -sn
    return ye_max


@njit(cache=True)
def accelerometer_rows(y, H, P, kc, n, a_x, a_y, a_z, ayz, sn, cs, nis_lp, comp_t):
    """The accelerometer's two gravity-direction rows of ``y`` and ``H``
    (rows ``n``, ``n + 1``; ``ayz = |(a_y, a_z)| > 0``), its noise scaled by
    the trust ``1 + exp(K_a | ||a|| - g |)``, times ``1 + (comp_t /
    kc[K_COMP_STD])^2`` (at most ``kc[K_COMP_CAP]``) when ``kc[K_COMP_STD] > 0`` (``comp_t`` the apparent
    tilt of the model's compensation, its specific force across gravity over
    g: the nominal model's error grows with it), and the two chi-square gates of
    the two rows.  Their normalised innovation is ``y^T S_a^-1 y`` with ``S_a
    = P00 h h^T + r_acc I``, ``h = (cs, -sn)``, ``|h| = 1``, so ``(|y|^2 -
    P00 (h.y)^2 / (r_acc + P00)) / r_acc``.  The reading is an outlier (its
    rows zeroed) when this exceeds ``kc[K_ACC_GATE]`` (> 0), or when its low
    pass ``nis_lp`` (gain ``kc[K_NIS_ALPHA]`` per step, fed the ungated
    value) exceeds ``kc[K_NIS_GATE]`` (> 0): the rows' noise ``r_acc`` is
    sized for a model error that changes from step to step, so a specific
    force the model does not explain that persists over many steps (a push,
    whose 0.3 rad of apparent tilt the per-step gate passes) is no noise of
    that size.  Returns ``(r_acc, trust, gated, nis_lp)``."""
    y[n] = a_y / ayz - sn
    y[n + 1] = a_z / ayz - cs
    dev = abs(math.sqrt(a_x * a_x + ayz * ayz) - kc[K_G])
    trust = 1.0 + math.exp(min(kc[K_KA] * dev, 700.0))
    if kc[K_COMP_STD] > 0:
        u = comp_t / kc[K_COMP_STD]
        trust *= min(1.0 + u * u, kc[K_COMP_CAP])
    r_acc = kc[K_RACC] * trust
    H[n, 0] = cs
    H[n + 1, 0] = -sn
    gated = False
    if kc[K_ACC_GATE] > 0 or kc[K_NIS_GATE] > 0:
        y0, y1 = y[n], y[n + 1]
        hy = cs * y0 - sn * y1
        p00 = P[0, 0]
        nis = (y0 * y0 + y1 * y1 - p00 * hy * hy / (r_acc + p00)) / r_acc
        if kc[K_NIS_GATE] > 0:
            nis_lp += kc[K_NIS_ALPHA] * (nis - nis_lp)
        if (kc[K_ACC_GATE] > 0 and nis > kc[K_ACC_GATE]) or \
                (kc[K_NIS_GATE] > 0 and nis_lp > kc[K_NIS_GATE]):
            y[n] = 0.0
            y[n + 1] = 0.0
            H[n, 0] = 0.0
            H[n + 1, 0] = 0.0
            r_acc = kc[K_RACC]
            gated = True
    return r_acc, trust, gated, nis_lp


@njit(cache=True)
def detect_bias_step(P, kc, held, e_th, has_e_th, weight, e_q, m_th, m_q, v_th, resets,
                     persist, dt):
    """Bias-step detection and covariance reset (an addition to the thesis),
    ``P`` in place; returns ``(m_th, m_q, v_th, resets, persist)``.

    With the default Q the bias estimates are nearly frozen (``Q_b`` is the
    gyro's slow random walk) and the pitch follows the gyro (the
    accelerometer's gain is ~1e-4 per step), so a gyro bias *step* would be
    learnt over tens of seconds while the pitch estimate drifts with it.  A
    step shows as a persistent residual: the pitch residual ``e_th`` of the
    (compensated) accelerometer ``sin(theta_a - theta_p-)`` (when
    ``has_e_th``) and the zero-rate pseudo-measurement's ``e_q = -omega_by``,
    each low-passed with ``residual_time_constant_s`` (``m_th``, ``m_q``; the
    accelerometer's weighted by ``weight``, its trust ``2 / (1 + exp(K | ||a||
    - g |))``, so vibration and hard accelerations count less).  The pitch
    residual must also stand out of its own noise: its low-passed mean must
    exceed `cmd_drake.estimation.ekf.DETECTION_SIGMAS` standard deviations of
    such a mean, estimated from the residual's running variance ``v_th``
    (vibration raises the variance, a bias step only the mean).  When one
    passes its threshold while its bias is "known" (variance below 1 % of
    ``bias_reset_std^2``: not during the initial convergence from P_0, nor
    right after a reset), the filter re-opens ``P`` for that bias
    (``bias_reset_std^2``) and, for b_p, the pitch (``kc[K_RESET_PITCH]``
    times the residual squared): the bias is re-learnt as from an unknown start.  The pitch test
    must have held for ``bias_step_persistence_s`` first (``persist``, the
    time it has held, restarted only when ``|m_th|`` falls below half the
    threshold: a push's residual passes, a step's stays), and is suspended
    while ``held`` (a gated accelerometer reading within the last
    ``accelerometer_gate_holdoff_s``: the low-pass takes no input and
    ``persist`` restarts).  Nominal runs never reach the thresholds (the tests
    check that no reset happens there).
    """
    a = kc[K_ALPHA]
    if has_e_th and not held:
        d = weight * (e_th - m_th)
        m_th += a * d
        v_th += a * (d * (e_th - m_th) - v_th)
    m_q += a * (e_q - m_q)
    if not held and abs(m_th) > kc[K_THR_TH] and m_th * m_th > kc[K_K2] * v_th \
            and P[3, 3] < kc[K_ARMED_VAR]:
        persist += dt
        if persist >= kc[K_PERSIST]:
            P[3, 3] += kc[K_RESET_VAR]
            P[0, 0] += kc[K_RESET_PITCH] * m_th * m_th
            resets += 1
            m_th = 0.0
            persist = 0.0
    elif held or abs(m_th) < 0.5 * kc[K_THR_TH]:
        persist = 0.0                        # hysteresis: a flicker is no break
    if abs(m_q) > kc[K_THR_Q] and P[4, 4] < kc[K_ARMED_VAR]:
        P[4, 4] += kc[K_RESET_VAR]
        resets += 1
        m_q = 0.0
    return m_th, m_q, v_th, resets, persist


@njit(cache=True)
def gate_encoder_rows(HP, S, R, y, n, gate2):
    """The innovation gate: an encoder row whose residual is more than
    ``sqrt(gate2)`` standard deviations of its innovation off is an outlier
    (a stuck encoder, or its jump when it comes free): its rows of ``HP`` and
    ``y`` and its row and column of ``S`` are cleared (``S_ii = R_i``).
    Returns how many rows were gated."""
    nz = S.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        out[i] = y[i] * y[i] > gate2 * S[i, i]
    gated = 0
    for i in range(n):
        if out[i]:
            for j in range(5):
                HP[i, j] = 0.0
            for j in range(nz):
                S[i, j] = 0.0
                S[j, i] = 0.0
            S[i, i] = R[i]
            y[i] = 0.0
            gated += 1
    return gated


@njit(cache=True)
def cholesky(S, L):
    """``S = L L^T`` into ``L`` (lower); False when ``S`` is not positive definite."""
    nz = S.shape[0]
    for j in range(nz):
        acc = S[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0:
            return False
        ljj = math.sqrt(acc)
        L[j, j] = ljj
        for i in range(j + 1, nz):
            acc = S[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / ljj
    return True


@njit(cache=True)
def kalman_update(P, HP, L, y):
    """The update with ``S = L L^T``: ``K^T = S^-1 H P`` (two triangular
    solves), ``P -= K H P`` in place, then symmetrised; returns ``dx = K y``."""
    nz = HP.shape[0]
    Kt = HP.copy()                           # solved in place, column by column
    for c in range(5):
        for i in range(nz):
            acc = Kt[i, c]
            for k in range(i):
                acc -= L[i, k] * Kt[k, c]
            Kt[i, c] = acc / L[i, i]
        for i in range(nz - 1, -1, -1):
            acc = Kt[i, c]
            for k in range(i + 1, nz):
                acc -= L[k, i] * Kt[k, c]
            Kt[i, c] = acc / L[i, i]
    dx = np.zeros(5)
    for c in range(5):
        acc = 0.0
        for i in range(nz):
            acc += y[i] * Kt[i, c]
        dx[c] = acc
    for i in range(5):
        for j in range(5):
            acc = 0.0
            for k in range(nz):
                acc += HP[k, i] * Kt[k, j]
            P[i, j] -= acc
    for i in range(5):
        for j in range(i, 5):
            v = (P[i, j] + P[j, i]) * 0.5
            P[i, j] = v
            P[j, i] = v
    return dx


@njit(cache=True)
def dead_reckoning(xp, yp, phi, vx, vy, dphi, dt):
    """The pose by dead reckoning (4.6, `cmd_drake.estimation.ekf`): ``(x,
    y, phi)`` after ``dt`` at the body velocity ``(vx, vy)`` held, ``phi``
    moving by ``dphi dt``."""
    d = dphi * dt
    if abs(d) > 1e-4:
        sd, cd = math.sin(d) / d, (1.0 - math.cos(d)) / d
    else:
        d2 = d * d
        sd, cd = 1.0 - d2 / 6.0, d * (0.5 - d2 / 24.0)
    bx = dt * (sd * vx - cd * vy)
    by = dt * (cd * vx + sd * vy)
    cp, sp = math.cos(phi), math.sin(phi)
    return xp + (cp * bx - sp * by), yp + (sp * bx + cp * by), phi + d


@njit(cache=True)
def ekf_step(s, t, meas, t_encoder, tau, has_tau, kc, W, pack):
    """One filter step on the state ``s`` (`EkfCore.layout`, updated in
    place) for the readings ``meas`` (encoders n, gyro 3, accelerometer 3, as
    in `measurement_layout`) taken at ``t``, the encoders' time stamp
    ``t_encoder`` and the torques ``tau`` in effect when they were taken
    (``has_tau`` False: no acceleration compensation this step).  Returns 1,
    0 or -1 as `EkfCore.step`, whose docstring gives the rules.
    ``kc``: `EkfCore.kernel_constants`; ``W`` the wheel matrix (n x 3);
    ``pack``: the model (`CmdModel.kernel_pack`)."""
    none = np.empty(0)
    return ekf_step_innovation(s, t, meas, t_encoder, tau, has_tau, kc, W, pack, none,
                               np.empty((0, 0)), none)


@njit(cache=True)
def _copy_innovation(y, S, HP, y_out, S_out, active_out):
    """``y`` and ``S`` into ``y_out`` and ``S_out``, and which rows of ``HP``
    the update uses into ``active_out`` (1.0 / 0.0), when the outputs have
    the innovation's size (`ekf_step_innovation`)."""
    nz = y.shape[0]
    if not (y_out.shape[0] == nz and S_out.shape[0] == nz and active_out.shape[0] == nz):
        return
    for i in range(nz):
        y_out[i] = y[i]
        used = 0.0
        for j in range(HP.shape[1]):
            if HP[i, j] != 0.0:
                used = 1.0
        active_out[i] = used
        for j in range(nz):
            S_out[i, j] = S[i, j]


@njit(cache=True)
def ekf_step_innovation(s, t, meas, t_encoder, tau, has_tau, kc, W, pack, y_out, S_out,
                        active_out):
    """`ekf_step`, also writing the update's innovation when the step reaches
    it: ``y_out`` (n + 3) ``z - h(x-)`` (zero in rows not used), ``S_out``
    ((n + 3) x (n + 3)) its covariance and ``active_out`` (n + 3) 1.0 for
    the rows the update uses, 0.0 for the gated and absent ones.  Arrays of
    another size (e.g. empty) are left alone; ``pack``: `EkfCore.pack_for`."""
    n = W.shape[0]
    o_th = 14
    o_bk = o_th + 2 * n
    o_cal = o_bk + N_BOOK
    o_P = o_cal + N_CAL
    p_, q_, r_ = _corrected_gyro(s, o_cal, meas[n], meas[n + 1], meas[n + 2])
    if not (math.isfinite(t) and math.isfinite(p_) and math.isfinite(q_)
            and math.isfinite(r_)):
        s[13] += 1
        return -1
    enc_ok = _all_finite(meas, 0, n)
    t_enc = t_encoder
    th, vx, vy, b_p, b_q = s[0], s[1], s[2], s[3], s[4]
    t_prev, init, steps, rejected = s[10], s[11], s[12], s[13]
    if init == 0:
        if enc_ok:
            for i in range(n):
                s[o_th + i] = meas[i]
            s[o_bk] = t_enc
        else:
            s[13] += 1
        s[10] = t
        s[11] = 1.0
        return 0
    dt = t - t_prev
    if not dt > 0:
        return 0
    t_enc_prev, skip_enc, skip_acc = s[o_bk], s[o_bk + 1], s[o_bk + 2]
    m_th, m_q, v_th, resets = s[o_bk + 3], s[o_bk + 4], s[o_bk + 5], s[o_bk + 6]
    ap0, ap1, ap2, gated = s[o_bk + 7], s[o_bk + 8], s[o_bk + 9], s[o_bk + 10]
    acc_gated, hold, persist, nis_lp = s[o_bk + 11], s[o_bk + 12], s[o_bk + 13], s[o_bk + 14]
    # -- which measurement groups this step uses
    if not enc_ok:
        rejected += 1
    use_enc, t_enc_prev, skipped = _encoder_use(s, meas, o_th, n, enc_ok, t_enc, t_enc_prev,
                                                t_prev)
    skip_enc += skipped
    a_x, a_y, a_z = meas[n + 3], meas[n + 4], meas[n + 5]
    use_acc = math.isfinite(a_x) and math.isfinite(a_y) and math.isfinite(a_z)
    if not use_acc:
        rejected += 1
    else:
        a_x, a_y, a_z = _corrected_accel(s, o_cal, a_x, a_y, a_z)
        if kc[K_REJECT] != 0:
            if ap0 == a_x and ap1 == a_y and ap2 == a_z:
                use_acc = False              # a stuck sensor: no new data
            else:
                ap0, ap1, ap2 = a_x, a_y, a_z
    b_r, k_w = s[o_cal + 21], s[o_cal + 22]
    period = kc[K_PERIOD]
    # the step of F, Q and H: the nominal period unless this step is a gap
    dt_c = period if abs(dt - period) <= 1e-9 * period else dt
    comp_t = 0.0
    if use_acc and has_tau and kc[K_COMPENSATE] != 0:
        fx, fy, fz = body_specific_force(pack, tau, kc, dt, th, vx, vy, p_ - b_p, q_ - b_q,
                                         r_ - b_r)
        a_x, a_y, a_z = a_x - fx, a_y - fy, a_z - fz
        tp = th + dt * (p_ - b_p)
        comp_t = (fy * math.cos(tp) - fz * math.sin(tp)) / kc[K_G]
    P = s[o_P:o_P + 25].reshape((5, 5))       # a view: updated in place
    # -- predict: x- = f(x, u), P- = F P F^T + Q
    qq, rr = q_ - b_q, r_ - b_r
    vx, vy = predict_covariance(P, kc, dt, dt_c, th, vx, vy, qq, rr)
    th += dt * (p_ - b_p)

    # -- measurement model at x- (cmd_drake.estimation.ekf_model.h, H)
    nz = n + 3
    sn, cs = math.sin(th), math.cos(th)
    dphi = sn * qq + cs * rr
    omega_by = cs * qq - sn * rr
    y = np.zeros(nz)
    H = np.zeros((nz, 5))
    R = np.empty(nz)
    ye_max = 0.0
    if use_enc:
        ye_max = encoder_rows(y, H, meas, s, o_th, W, dt, dt_c * k_w, dt_c, p_ - b_p,
                              vx, vy, dphi, omega_by, sn)
    for i in range(n):
        R[i] = kc[K_RENC]
    ayz = math.hypot(a_y, a_z) if use_acc else 0.0
    trust = 1.0
    r_acc = kc[K_RACC]
    if ayz > 0:
        r_acc, trust, outlier, nis_lp = accelerometer_rows(y, H, P, kc, n, a_x, a_y, a_z, ayz,
                                                           sn, cs, nis_lp, comp_t)
        if outlier:                          # skip the rows, hold the detector off
            acc_gated += 1
            hold = t + kc[K_HOLDOFF]
            m_th = 0.0
    else:   # no (usable) pitch information in this reading: drop the rows
        skip_acc += 1
    if kc[K_DETECT] != 0:
        has_e_th = ayz > 0
        e_th = (a_y * cs - a_z * sn) / ayz if has_e_th else 0.0
        m_th, m_q, v_th, resets, persist = detect_bias_step(
            P, kc, t < hold, e_th, has_e_th, 2.0 / trust, -omega_by, m_th, m_q, v_th, resets,
            persist, dt)
    R[n] = r_acc
    R[n + 1] = r_acc
    R[n + 2] = kc[K_RPSEUDO]
    y[n + 2] = -omega_by
    H[n + 2, 0] = -sn * qq - cs * rr
    H[n + 2, 4] = -cs

    # -- update: S = H P H^T + R, K^T = S^-1 H P, x += K y, P -= K H P
    HP = np.zeros((nz, 5))
    _product(H, P, False, HP)
    S = np.zeros((nz, nz))
    _product(HP, H, True, S)
    for i in range(nz):
        S[i, i] += R[i]
    gate2 = kc[K_GATE2]
    if use_enc and gate2 > 0 and ye_max * ye_max > kc[K_GATEFLOOR]:
        # (S_ii >= r_encoder, so below gate * sqrt(r_encoder) no row can be gated)
        gated += gate_encoder_rows(HP, S, R, y, n, gate2)
    _copy_innovation(y, S, HP, y_out, S_out, active_out)
    L = np.zeros((nz, nz))
    ok = cholesky(S, L)
    s[o_bk], s[o_bk + 1], s[o_bk + 2] = t_enc_prev, skip_enc, skip_acc
    s[o_bk + 3], s[o_bk + 4], s[o_bk + 5], s[o_bk + 6] = m_th, m_q, v_th, resets
    s[o_bk + 7], s[o_bk + 8], s[o_bk + 9], s[o_bk + 10] = ap0, ap1, ap2, gated
    s[o_bk + 11], s[o_bk + 12], s[o_bk + 13], s[o_bk + 14] = acc_gated, hold, persist, nis_lp
    if not ok:                               # not positive definite: skip the update
        s[13] = rejected + 1
        return -1
    dx = kalman_update(P, HP, L, y)
    th += dx[0]
    vx += dx[1]
    vy += dx[2]
    b_p += dx[3]
    b_q += dx[4]

    # -- dead reckoning of the pose with the posterior (4.6)
    sn, cs = math.sin(th), math.cos(th)
    dphi = sn * (q_ - b_q) + cs * rr
    s[0], s[1], s[2], s[3], s[4] = th, vx, vy, b_p, b_q
    s[5], s[6], s[7] = dead_reckoning(s[5], s[6], s[7], vx, vy, dphi, dt)
    s[8], s[9], s[10], s[11], s[12], s[13] = p_ - b_p, dphi, t, 1.0, steps + 1, rejected
    if use_enc:
        for i in range(n):
            s[o_th + i] = meas[i]
        s[o_bk] = t_enc
    return 1


@njit(cache=True)
def ekf_update(s, meas, tau_command, has_tau, kc, W, pack):
    """`CmdEkf`'s periodic update: the command read now is held for the next
    step (in ``s``), the one held before is the command in effect when the
    sample in ``meas`` (`measurement_layout`) was taken; then `ekf_step`."""
    n = W.shape[0]
    o_tau = 14 + n
    tau = np.empty(n)
    if has_tau:
        for i in range(n):
            tau[i] = s[o_tau + i]
            s[o_tau + i] = tau_command[i]
    return ekf_step(s, meas[n + 6], meas, meas[n + 7], tau, has_tau, kc, W, pack)


@njit(cache=True)
def ekf_estimate(s, t, propagate, out):
    """`EkfCore.estimate` into ``out`` (8): the posterior propagated from the
    sample time to ``t`` when ``propagate``."""
    th, vx, vy = s[0], s[1], s[2]
    x, y, phi = s[5], s[6], s[7]
    dth, dphi = s[8], s[9]
    if propagate and s[11] > 0:
        tau = t - s[10]
        if tau > 0:
            c, sn = math.cos(phi), math.sin(phi)
            x += tau * (c * vx - sn * vy)
            y += tau * (sn * vx + c * vy)
            phi += tau * dphi
            th += tau * dth
    out[0], out[1], out[2], out[3] = x, y, phi, th
    out[4], out[5], out[6], out[7] = vx, vy, dphi, dth


@njit(cache=True)
def ekf_update_held(s, meas, tau_command, has_tau, t, period, kc, W, pack):
    """`ekf_update` at the update time ``t`` of a filter updated every
    ``period`` s from 0, then `ekf_estimate` propagated to the next update
    time ``(k + 1) period`` (``k = round(t / period)``: the time Drake's
    Simulator gives the next periodic event) into the last 8 entries of ``s``
    (``EkfCore.layout.next``).  Returns `ekf_update`'s result."""
    r = ekf_update(s, meas, tau_command, has_tau, kc, W, pack)
    o = s.shape[0] - 8
    ekf_estimate(s, (math.floor(t / period + 0.5) + 1.0) * period, True, s[o:])
    return r
