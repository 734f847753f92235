"""The thesis' extended Kalman filter (4.6): `EkfCore`.

`EkfCore` runs the filter on a flat state vector ``s`` (its map:
`EkfCore.layout`), the discrete state of the Drake system that wraps it
(`cmd_drake.systems.ekf.CmdEkf`); its parameters are `EkfParameters`
(`cmd_drake.estimation.ekf_parameters`).  `EkfCore.step` and the system run
the filter step below compiled (`cmd_drake.estimation.kernels.ekf_step`, one
call per sample, made of one named function per part of the step); the tests
check it against a statement-by-statement Python oracle (tests/ekf_oracle.py).

Filter
------
State ``x = (theta_p, vx, vy, b_p, b_q)``, input the gyro rates
``u = (p, q, r)``, measurements the ``n_w`` encoder angles, the gravity
direction ``(a_y, a_z) / ||(a_y, a_z)||`` of the accelerometer and the
pseudo-measurement "no rotation about b_y" (4.6.7) -- the process and
measurement models ``f, F, h, H`` of `cmd_drake.estimation.ekf_model` (which
match the author's generated functions), evaluated inline here for speed and
checked against that module by the tests.  One step, at each new sensor
sample (time ``t``, ``dt = t - t_prev``):

1. correct the readings with the calibration the filter is given (held in
   ``s``, `EkfCore.set_calibration`, so that each run may bring its own):
   ``u = T_g m_g`` (gyro, bias left to the filter), ``a = T_a (m_a - b_a)``
   (4.5.2-4.5.3); identity by default; with ``acceleration_compensation =
   "model"`` (default; not in the thesis) subtract from ``a`` the specific
   force of the body's own motion predicted by the dynamics of the filter's
   model with the fitted wheel radius (``r_w / k_w``, ``k_w`` below;
   `EkfCore.pack_for`) at the estimate ``(vx, vy)``, the velocity of the
   robot's true wheels: its torques' forces and its wheels' friction are
   those of the robot with the radius its own motion measured (until
   2026-12-25 the nominal model at ``k_w (vx, vy)``, its own coordinates);
2. predict ``x- = f(x, u)``, ``P- = F P F^T + Q dt / T`` (``Q`` is per step
   at the nominal period ``T = 1 / rate_hz``; a longer gap scales it).  With
   ``velocity_model = "body"`` this is the author's ``f``; the default
   ``"inertial"`` (not in the thesis) also rotates ``(vx, vy)`` by
   ``-dt dphi`` (see `EkfParameters`);
3. update with ``z = (theta_e, a_y / n, a_z / n, 0)`` (the encoders' rows
   with ``k_w W``: ``k_w = r_w / r_w_fitted``, 1 unless the calibration
   fitted the wheel radius, `set_calibration`, so that ``(vx, vy)`` and the
   dead-reckoned pose are those of the robot's true wheels): ``S = H P- H^T + R``,
   ``K = P- H^T S^-1``, ``x = x- + K (z - h(x-))``, ``P = (I - K H) P-``
   (symmetrised), the accelerometer rows of ``R`` scaled by
   ``1 + exp(K_a | ||a|| - g |)`` (4.6: "the accelerometer is trusted less
   when acceleration other than that due to gravity is measured") and, with
   the compensation, by ``1 + (c / compensation_tilt_scale)^2``, ``c`` the
   compensation's apparent tilt (the model's prediction is less certain the
   larger it is: `EkfParameters.compensation_tilt_scale`);
4. the pose by dead reckoning (4.6): ``phi`` integrated from the gyro's yaw
   rate ``dphi = sin(theta_p)(q - b_q) + cos(theta_p)(r - b_r)`` (4.6.7), and
   ``(x, y)`` by the inertial-frame inverse kinematics evaluated at the
   time-varying ``phi``: over the step the body velocity ``(vx, vy)`` (the
   updated estimate) is held and ``phi`` moves linearly by
   ``delta = dphi dt``, which integrates exactly to

       (x, y) += dt R(phi_prev) [[s(delta), -c(delta)], [c(delta), s(delta)]] (vx, vy),
       s(delta) = sin(delta) / delta,  c(delta) = (1 - cos(delta)) / delta.

``b_r`` is unobservable (4.6) and fixed: "set to a constant value measured
while the system is stationary" (`EkfParameters.b_r`).  The encoders alone do
not separate ``vy`` from ``b_p`` (their columns of H are both constant across
the wheels), so ``b_p`` is learnt through the accelerometer's pitch.

Faulty readings (`cmd_drake.systems.faults` injects them; `EkfCore.step`
documents each rule; every rule is counted in the ``diagnostics`` output and
the run's summary, and none fires on the nominal scenarios):

* a non-finite reading is rejected, never used: a non-finite gyro reading
  skips the whole step (it is the filter's input; the next good step spans
  the gap, ``dt`` from the time stamps), a non-finite encoder or
  accelerometer reading only that sensor's rows;
* encoder angles whose time stamp (the sensors' ``reading_times``) is not
  newer than the last ones are no new data (a dropout): the encoder rows are
  skipped instead of reading a zero increment as "the wheels stopped", and
  the first new angles after a gap only re-synchronise;
* an encoder row whose residual is more than ``encoder_gate_sigmas`` (6)
  standard deviations of its innovation off is gated out (a stuck encoder,
  and its jump when it comes free; nominal residuals stay below 2.1 sigma on
  every scenario in diagrams/);
* an accelerometer reading that repeats the previous one bit for bit is
  stale (a stuck sensor: a MEMS reading has noise), its rows skipped
  (``reject_repeated_accelerometer``; switch off for noise-free sensors);
* an accelerometer reading whose normalised innovation exceeds the
  chi-square quantile of ``accelerometer_gate_probability`` (2 degrees of
  freedom) is gated out, counted (``accelerometer_rows_gated``), and holds
  the bias-step detector off for ``accelerometer_gate_holdoff_s``; so is
  one while the low pass of that innovation exceeds
  ``accelerometer_persistent_gate`` (a push's unexplained specific force,
  which persists);
* a gyro bias step is detected from a persistent pitch (or zero-rate)
  residual -- the pitch test held for ``bias_step_persistence_s`` -- and
  the bias covariance re-opened
  (`cmd_drake.estimation.kernels.detect_bias_step`).

A sample with the same time stamp as the previous one is ignored.

Noise (`EkfParameters`; rows of Q and R in the units of the state and of z)
---------------------------------------------------------------------------
The author's values (`AUTHOR_Q`, `AUTHOR_R_*`): ``Q = diag(1e-11, 5,
5, 1e-15, 1e-15)`` per step, ``R = 100`` per encoder, 10 per accelerometer row
and 10 for the pseudo-measurement.  They are not physical variances (an
encoder increment's quantisation variance is ``step^2 / 6 = 1e-7 rad^2``);
only ratios within a group matter and the author tuned them "by trial and
error".  The defaults here (`DEFAULT_Q` etc.) are tuned in simulation
against the sensor models of `cmd_drake.systems.sensors`; how, and what each
choice costs, is in the docstring of `EkfParameters`.
"""

import math

import numpy as np

from cmd_drake.errors import ParameterError
from cmd_drake.estimation.ekf_parameters import N_X, EkfParameters
from cmd_drake.layout import VectorLayout
from cmd_drake.params import CmdParameters
from cmd_drake.validation import finite_array

#: The bias-step detector's margin over the residual mean's noise (`EkfCore`).
DETECTION_SIGMAS = 5.0
#: Entries of `EkfCore.diagnostics` (the ``diagnostics`` output of the filter systems).
DIAGNOSTICS = ("steps", "rejected_readings", "encoder_updates_skipped",
               "accelerometer_updates_skipped", "bias_resets", "encoder_rows_gated",
               "accelerometer_rows_gated")


class EkfCore:
    """One EKF (module docstring) operating on a flat state vector ``s``.

    The state vector ``s`` (`layout`, a `VectorLayout` of ``size`` =
    2 n_w + 84 numbers): ``theta_p, vx, vy, b_p, b_q`` (the filtered state,
    group ``state``); ``px, py, phi`` (the dead-reckoned pose, ``pose``);
    ``dtheta_p, dphi`` (the last bias-corrected rates, ``rates``); ``t``
    (time of the last processed sample), ``init`` (1 once a first sample is
    held), ``steps`` (steps done), ``rejected`` (non-finite readings; the
    fields so far are group ``head``); ``theta`` (n_w, the previous encoder
    angles), ``tau`` (n_w, the wheel torques held when that sample was
    taken); ``t_enc`` (the time stamp of the previous encoder angles),
    ``skip_enc``, ``skip_acc`` (encoder and accelerometer updates skipped:
    no new data, or a non-finite or unusable reading), ``m_th``, ``m_q``,
    ``v_th`` (the bias-fault detector's low-passed residuals and variance),
    ``resets`` (its resets), ``acc_prev`` (3, the previous accelerometer
    reading), ``gated`` (encoder rows gated out), ``acc_gated``
    (accelerometer readings gated out), ``hold`` (the time until which the
    detector is held off), ``persist`` (how long its pitch test has held;
    ``t_enc`` to here is group ``book``); the calibration in use (group
    ``calibration``, `set_calibration`):
    ``Tg`` (3 x 3, row-major) the gyro's correction ``T_g``, ``Ta`` (3 x 3)
    and ``ba`` (3) the accelerometer's ``T_a`` and ``b_a``, ``b_r`` the fixed
    gyro bias about p_z, ``k_w`` the wheel-rate scale (the encoder model
    uses ``k_w W``: ``r_w / r_w_fitted``, 1 unless a calibration fitted the
    wheel radius); ``P`` (5 x 5, row-major); ``next`` (8): the estimate
    (`estimate`) propagated to the next update time, written by the Drake
    system's update (`cmd_drake.estimation.kernels.ekf_update_held`) for
    readers at the update times (`initial_state` and `forget_sample`, with
    no sample held, write the estimate itself: the same at any time).

    Parameters
    ----------
    params : CmdParameters
        Wheel layout (W of (3.1.8)) and ``g``.
    ekf : EkfParameters
    """

    def __init__(self, params: CmdParameters, ekf: EkfParameters):
        from cmd_drake.model.kinematics import CmdKinematics
        ekf.validate()
        self.params, self.ekf = params, ekf
        n = params.n_w
        self.n_w = n
        self.n_z = n + 3
        self.W = np.ascontiguousarray(CmdKinematics(params).wheel_matrix)
        self.layout = L = VectorLayout(
            ("theta_p", None), ("vx", None), ("vy", None), ("b_p", None), ("b_q", None),
            ("px", None), ("py", None), ("phi", None), ("dtheta_p", None), ("dphi", None),
            ("t", None), ("init", None), ("steps", None), ("rejected", None),
            ("theta", n), ("tau", n),
            ("t_enc", None), ("skip_enc", None), ("skip_acc", None),
            ("m_th", None), ("m_q", None), ("v_th", None), ("resets", None),
            ("acc_prev", 3), ("gated", None), ("acc_gated", None), ("hold", None),
            ("persist", None), ("nis_lp", None),
            ("Tg", 9), ("Ta", 9), ("ba", 3), ("b_r", None), ("k_w", None),
            ("P", N_X * N_X), ("next", 8))
        L.group("state", "theta_p", "b_q")
        L.group("pose", "px", "phi")
        L.group("rates", "dtheta_p", "dphi")
        L.group("head", "theta_p", "rejected")     # read and written in one go by `step`
        L.group("book", "t_enc", "nis_lp")
        L.group("calibration", "Tg", "k_w")
        self.size = L.size
        self.period = 1.0 / ekf.rate_hz
        self.Q = np.asarray(ekf.Q, dtype=float)
        self.g = float(ekf.g if ekf.g is not None else params.g)
        self.K_a = float(ekf.accelerometer_gain)
        self._r_acc = float(ekf.r_accelerometer)
        self.inertial_velocity = ekf.velocity_model == "inertial"
        self.compensate = ekf.acceleration_compensation == "model"
        self._r_mount = [float(v) for v in ekf.accelerometer_position]
        self.detect = ekf.bias_fault_detection
        self.reject_repeated = ekf.reject_repeated_accelerometer
        self.gate2 = float(ekf.encoder_gate_sigmas) ** 2
        self._gate_floor = self.gate2 * float(ekf.r_encoder)
        self._alpha = self.period / float(ekf.residual_time_constant_s)
        # variance of a white residual's low-passed mean: var(e) alpha / 2;
        # a reset needs |mean| > DETECTION_SIGMAS of its standard deviation
        self._k2 = DETECTION_SIGMAS ** 2 * 0.5 * self._alpha
        self._thr_th = float(ekf.pitch_residual_threshold)
        self._thr_q = float(ekf.rate_residual_threshold)
        self._reset_var = float(ekf.bias_reset_std) ** 2
        self._armed_var = 1e-2 * self._reset_var
        self._reset_pitch = float(ekf.bias_reset_pitch_factor)
        p_gate = float(ekf.accelerometer_gate_probability)
        # chi-square quantile with 2 degrees of freedom: -2 ln(1 - p) (0: off)
        self._acc_gate = -2.0 * math.log1p(-p_gate) if p_gate > 0 else 0.0
        self._holdoff = float(ekf.accelerometer_gate_holdoff_s)
        self._persistence = float(ekf.bias_step_persistence_s)
        self._nis_gate = float(ekf.accelerometer_persistent_gate)
        self._nis_alpha = min(1.0, self.period / float(ekf.accelerometer_persistent_gate_time_s))
        self._comp_tilt = float(ekf.compensation_tilt_scale)
        self._comp_cap = float(ekf.compensation_trust_cap)
        from cmd_drake.model.dynamics import CmdModel
        # the compiled step's arguments (`step`, `cmd_drake.systems.ekf.CmdEkf`)
        self._pack = CmdModel(params).kernel_pack
        self._fitted_pack = (1.0, self._pack)   # (k_w, its model): `pack_for`
        self._kc = self.kernel_constants()
        self._no_tau = np.zeros(n)

    # -- state ---------------------------------------------------------------
    def initial_state(self, initial_state=None) -> np.ndarray:
        """``s`` for an initial estimate ``[x, y, phi, theta_p, vx, vy, dphi,
        dtheta_p]`` (8; default zeros) and ``P_0``, no sample held yet."""
        x8 = np.zeros(8) if initial_state is None else finite_array(
            "initial_state", initial_state, (8,), error=ParameterError)
        L = self.layout
        s = np.zeros(self.size)
        s[L.theta_p], s[L.vx], s[L.vy] = x8[3:6]
        s[L.b_p], s[L.b_q] = self.ekf.initial_bias
        s[L.pose] = x8[0:3]
        s[L.dtheta_p], s[L.dphi] = x8[7], x8[6]
        s[L.t] = -math.inf
        s[L.t_enc] = -math.inf
        e = self.ekf
        self.set_calibration(s, e.gyro_correction, e.accelerometer_correction,
                             e.accelerometer_bias, e.b_r, 1.0)
        s[L.P] = np.diag(self.ekf.initial_covariance_diagonal()).ravel()   # P_0
        s[L.next] = self.estimate(s)    # no sample held: the same at any time
        return s

    def set_calibration(self, s, gyro_correction=None, accelerometer_correction=None,
                        accelerometer_bias=None, b_r=0.0, wheel_scale=1.0) -> None:
        """Set the calibration the filter corrects the readings with, in ``s``:
        ``u = T_g m_g``, ``a = T_a (m_a - b_a)`` (4.5.2-4.5.3; None: identity,
        zero), the fixed gyro bias ``b_r`` (rad/s) and the wheel-rate scale
        ``k_w`` (the encoders' model ``k_w W``: ``r_w / r_w_fitted`` for a
        fitted wheel radius ``r_w_fitted``, ``r_w`` the filter's model's)."""
        L = self.layout
        s[L.Tg] = np.ravel(np.eye(3) if gyro_correction is None else gyro_correction)
        s[L.Ta] = np.ravel(np.eye(3) if accelerometer_correction is None
                           else accelerometer_correction)
        s[L.ba] = np.zeros(3) if accelerometer_bias is None else accelerometer_bias
        s[L.b_r] = b_r
        if not (math.isfinite(wheel_scale) and wheel_scale > 0):
            raise ParameterError(f"wheel_scale: must be finite and > 0, got {wheel_scale!r}")
        s[L.k_w] = wheel_scale

    def pack_for(self, s):
        """The model the compiled step predicts the accelerometer's compensation
        with for the calibration in ``s``: the filter's robot with the fitted
        wheel radius ``r_w / k_w`` (`set_calibration`'s ``wheel_scale``; the
        model itself for ``k_w = 1``), as `CmdModel.kernel_pack` (the last
        one kept: a run has one robot).  The step's velocity is that of the robot's true wheels, so
        the compensation is that robot's: its torques' forces, its wheels'
        friction (measured on the mismatch campaign's training seed: docs/api/
        guide/campaigns.md, "The compensation on the fitted wheel")."""
        k_w = float(s[self.layout.k_w])
        if k_w != self._fitted_pack[0]:
            from cmd_drake.model.dynamics import CmdModel
            pack = self._pack if k_w == 1.0 else \
                CmdModel(self.params.replace(r_w=self.params.r_w / k_w)).kernel_pack
            self._fitted_pack = (k_w, pack)
        return self._fitted_pack[1]

    def calibration(self, s) -> dict:
        """The calibration in ``s`` (`set_calibration`): ``gyro_correction``,
        ``accelerometer_correction`` (3 x 3), ``accelerometer_bias`` (3),
        ``b_r``, ``wheel_scale``."""
        L = self.layout
        return {"gyro_correction": s[L.Tg].reshape(3, 3).copy(),
                "accelerometer_correction": s[L.Ta].reshape(3, 3).copy(),
                "accelerometer_bias": s[L.ba].copy(), "b_r": float(s[L.b_r]),
                "wheel_scale": float(s[L.k_w])}

    def forget_sample(self, s) -> None:
        """Keep the estimate in ``s`` but forget any held sample (the next
        one is taken as the first)."""
        L = self.layout
        s[L.init] = 0
        s[L.t] = -math.inf
        s[L.t_enc] = -math.inf
        s[L.next] = self.estimate(s)    # no sample held: the same at any time

    def diagnostics(self, s) -> list:
        """The `DIAGNOSTICS` counters of ``s``."""
        L = self.layout
        return [s[L.steps], s[L.rejected], s[L.skip_enc], s[L.skip_acc], s[L.resets],
                s[L.gated], s[L.acc_gated]]

    def estimate(self, s, t=None) -> np.ndarray:
        """The full state estimate ``[p, v]`` (8) from ``s``, propagated from
        the sample time to ``t`` (module docstring) when ``t`` is given."""
        L = self.layout
        th, vx, vy = s[L.theta_p], s[L.vx], s[L.vy]
        x, y, phi = s[L.pose]
        dth, dphi = s[L.rates]
        if t is not None and s[L.init] > 0:
            tau = t - s[L.t]
            if tau > 0:
                c, sn = math.cos(phi), math.sin(phi)
                x += tau * (c * vx - sn * vy)
                y += tau * (sn * vx + c * vy)
                phi += tau * dphi
                th += tau * dth
        return np.array([x, y, phi, th, vx, vy, dphi, dth])

    def covariance(self, s) -> np.ndarray:
        return s[self.layout.P].reshape(N_X, N_X)

    # -- one step --------------------------------------------------------------
    def kernel_constants(self) -> np.ndarray:
        """The filter's constants as `cmd_drake.estimation.kernels.ekf_step`
        takes them (indices ``K_*`` there)."""
        from cmd_drake.estimation import kernels as ek
        k = np.zeros(ek.N_EKF_CONSTANTS)
        k[ek.K_PERIOD], k[ek.K_G], k[ek.K_KA] = self.period, self.g, self.K_a
        k[ek.K_RACC], k[ek.K_RENC] = self._r_acc, float(self.ekf.r_encoder)
        k[ek.K_RPSEUDO] = float(self.ekf.r_pseudo)
        k[ek.K_GATE2], k[ek.K_GATEFLOOR] = self.gate2, self._gate_floor
        k[ek.K_ALPHA], k[ek.K_K2] = self._alpha, self._k2
        k[ek.K_THR_TH], k[ek.K_THR_Q] = self._thr_th, self._thr_q
        k[ek.K_RESET_VAR], k[ek.K_ARMED_VAR] = self._reset_var, self._armed_var
        k[ek.K_Q:ek.K_Q + N_X] = self.Q
        k[ek.K_INERTIAL], k[ek.K_COMPENSATE] = float(self.inertial_velocity), \
            float(self.compensate)
        k[ek.K_DETECT], k[ek.K_REJECT] = float(self.detect), float(self.reject_repeated)
        k[ek.K_MOUNT:ek.K_MOUNT + 3] = self._r_mount
        k[ek.K_ACC_GATE], k[ek.K_HOLDOFF] = self._acc_gate, self._holdoff
        k[ek.K_PERSIST] = self._persistence
        k[ek.K_NIS_GATE], k[ek.K_NIS_ALPHA] = self._nis_gate, self._nis_alpha
        k[ek.K_COMP_STD] = self._comp_tilt if self.compensate else 0.0
        k[ek.K_COMP_CAP] = self._comp_cap
        k[ek.K_RESET_PITCH] = self._reset_pitch
        return k

    def step(self, s, t, theta_e, gyro, accel, tau=None, t_encoder=None,
             innovation=None) -> int:
        """Process one sample taken at time ``t``, updating ``s`` in place:
        the compiled `cmd_drake.estimation.kernels.ekf_step` (one call).

        Parameters
        ----------
        s : ndarray (`size`)
        t : float
            Time the readings were taken.
        theta_e, gyro, accel : ndarray (n_w), (3), (3)
            Encoder angles, gyro rates, specific force.
        tau : ndarray (n_w), optional
            The wheel-torque command in effect when the sample was taken
            (for ``acceleration_compensation = "model"``; None: no
            compensation this step).
        t_encoder : float, optional
            Time stamp of the encoder angles (default ``t``).  Angles no
            newer than the previous ones are not new data (a dropout): the
            encoder rows are skipped, not read as a zero increment; the first
            new angles after a gap only re-synchronise the previous angles.
        innovation : dict, optional
            Filled with the step's innovation ``y``, its covariance ``S`` and
            the rows used (``active``, bool) when the step reaches the update
            (`cmd_drake.estimation.kernels.ekf_step_innovation`).

        Returns
        -------
        int
            1 filtered, 0 ignored (first sample or a repeated time stamp),
            -1 rejected (a non-finite gyro reading or time: the step is
            skipped; the next one spans the gap).  A non-finite encoder or
            accelerometer reading only skips its own rows.  Every non-finite
            reading counts in ``s[layout.rejected]``; skipped encoder and
            accelerometer updates in ``s[layout.skip_enc]`` / ``s[layout.skip_acc]``.
        """
        from cmd_drake.estimation.kernels import ekf_step
        n = self.n_w
        meas = np.empty(n + 6)
        meas[:n] = theta_e
        meas[n:n + 3] = gyro
        meas[n + 3:] = accel
        has_tau = tau is not None
        tau = np.asarray(tau, dtype=float) if has_tau else self._no_tau
        t_enc = float(t if t_encoder is None else t_encoder)
        if innovation is None:
            return int(ekf_step(s, float(t), meas, t_enc, tau, has_tau, self._kc, self.W,
                                self.pack_for(s)))
        from cmd_drake.estimation.kernels import ekf_step_innovation
        nz = n + 3
        y, S, active = np.full(nz, np.nan), np.full((nz, nz), np.nan), np.zeros(nz)
        status = int(ekf_step_innovation(s, float(t), meas, t_enc, tau, has_tau, self._kc,
                                         self.W, self.pack_for(s), y, S, active))
        if np.all(np.isfinite(y)):   # the step reached the update
            innovation.update(y=y, S=S, active=active != 0.0)
        return status
