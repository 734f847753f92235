"""All three of the prototype's sensors (thesis 4.5) in one sampled LeafSystem.

`SensorSuite` samples the wheel encoders, the gyroscope and the accelerometer
in a single periodic discrete update (1 kHz by default).  It reproduces the
three separate systems of `cmd_drake.systems.sensors` exactly: the same error
models, the same fixed errors drawn from each sensor's seed, and the same
noise streams (``SeedSequence([seed, 2])`` per sensor, re-created at
initialization), so a suite and the separate ``WheelEncoders``, ``Gyroscope``
and ``Accelerometer`` with the same parameters give bit-identical readings
(``tests/test_ekf_system.py`` checks it).

Why one system: every periodic event of a Python system costs a callback,
and every event time stops the integrator.  The three separate 1 kHz sensors
cost three callbacks per millisecond; the suite costs one.

Ports
-----
inputs
    ``state`` (8) and ``wheel_angles`` (n_w) of `CmdPlant`; ``wheel_torques``
    (n_w), the torques applied to the plant (the accelerometer's ``dv``).
outputs (held between samples, from discrete state: no direct feedthrough)
    ``encoder_angles`` (n_w) rad, ``gyro_rates`` (3) rad/s,
    ``specific_force`` (3) m/s^2 (the readings, see `cmd_drake.systems.sensors`);
    ``sample_time`` (1) s, the time the held readings were taken;
    ``gyro_bias`` (3) rad/s, the gyro's true current bias, and
    ``sampled_state`` (8), the true plant state at ``sample_time`` (both for
    evaluating an estimator, never for feeding one).

Timing is that of the separate sensors: an initialization sample at the
start, then periodic samples at ``t_k = k / rate_hz`` (including t = 0), each
visible from just after ``t_k``.  All three sensors share one rate (the
suite's ``rate_hz``; the per-sensor ``rate_hz`` fields are ignored).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.errors import ParameterError
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters
from cmd_drake.systems.sensors import (DEFAULT_RATE_HZ, AccelerometerParameters,
                                       EncoderParameters, GyroscopeParameters,
                                       _draw_linear_errors, specific_force)


class SensorSuite(LeafSystem):
    """Wheel encoders (4.5.1), gyroscope (4.5.2) and accelerometer (4.5.3)
    sampled together (module docstring).

    Parameters
    ----------
    params : CmdParameters
        The robot (wheel count, encoder resolution, dynamics and ``g``).
    encoders, gyroscope, accelerometer : optional
        `EncoderParameters`, `GyroscopeParameters`, `AccelerometerParameters`
        (defaults: the MPU9250-class defaults of `cmd_drake.systems.sensors`).
    rate_hz : float
        Sample rate of all three (Hz).

    Attributes
    ----------
    gyro_scale, gyro_misalignment, gyro_initial_bias : ndarray
        The gyro's ``S`` (3), ``M`` (3 x 3) and ``b_0`` (3) in use.
    accel_scale, accel_misalignment, accel_bias : ndarray
        The accelerometer's ``S``, ``M`` and constant ``b`` in use.
    """

    def __init__(self, params: CmdParameters | None = None,
                 encoders: EncoderParameters | None = None,
                 gyroscope: GyroscopeParameters | None = None,
                 accelerometer: AccelerometerParameters | None = None,
                 rate_hz: float = DEFAULT_RATE_HZ):
        LeafSystem.__init__(self)
        params = params if params is not None else CmdParameters.prototype()
        encoders = encoders if encoders is not None else EncoderParameters()
        gyroscope = gyroscope if gyroscope is not None else GyroscopeParameters()
        accelerometer = accelerometer if accelerometer is not None else AccelerometerParameters()
        for p in (encoders, gyroscope, accelerometer):
            p.validate()
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) \
                or not math.isfinite(rate_hz) or rate_hz <= 0:
            raise ParameterError(f"sensors.rate_hz: must be a positive number, got {rate_hz!r}")
        self.params = params
        self.encoders, self.gyroscope, self.accelerometer = encoders, gyroscope, accelerometer
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        n = params.n_w
        self.n_w = n
        self.model = CmdModel(params)

        counts = encoders.counts_per_rev or params.motor.encoder_counts_per_rev
        self.counts_per_rev = int(counts)
        self.encoder_step = 2.0 * math.pi / self.counts_per_rev

        S, M, b0 = _draw_linear_errors(
            gyroscope, np.random.default_rng(np.random.SeedSequence([gyroscope.seed, 1])))
        self.gyro_scale, self.gyro_misalignment, self.gyro_initial_bias = S, M, b0
        self._gyro_D = np.diag(S) @ np.linalg.inv(M)
        self._gyro_walk = gyroscope.bias_random_walk * math.sqrt(self.period)

        S, M, b = _draw_linear_errors(
            accelerometer,
            np.random.default_rng(np.random.SeedSequence([accelerometer.seed, 1])))
        self.accel_scale, self.accel_misalignment, self.accel_bias = S, M, b
        self._accel_D = np.diag(S) @ np.linalg.inv(M)
        self._accel_r = np.asarray(accelerometer.position, dtype=float)
        self._reset_streams()

        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)
        self._torque_port = self.DeclareVectorInputPort("wheel_torques", n)

        self._i_enc = self.DeclareDiscreteState(n)
        self._i_gyro = self.DeclareDiscreteState(3)
        self._i_acc = self.DeclareDiscreteState(3)
        self._i_time = self.DeclareDiscreteState(1)
        self._i_bias = self.DeclareDiscreteState(3)
        self._i_x = self.DeclareDiscreteState(8)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._on_sample)

        self._enc_out = self.DeclareStateOutputPort("encoder_angles", self._i_enc)
        self._gyro_out = self.DeclareStateOutputPort("gyro_rates", self._i_gyro)
        self._acc_out = self.DeclareStateOutputPort("specific_force", self._i_acc)
        self._time_out = self.DeclareStateOutputPort("sample_time", self._i_time)
        self._bias_out = self.DeclareStateOutputPort("gyro_bias", self._i_bias)
        self._x_out = self.DeclareStateOutputPort("sampled_state", self._i_x)

    # -- sampling ------------------------------------------------------------
    def _reset_streams(self):
        self._rng_enc = np.random.default_rng(np.random.SeedSequence([self.encoders.seed, 2]))
        self._rng_gyro = np.random.default_rng(np.random.SeedSequence([self.gyroscope.seed, 2]))
        self._rng_acc = np.random.default_rng(
            np.random.SeedSequence([self.accelerometer.seed, 2]))

    def _sample(self, context, discrete_state, bias):
        x = self._state_port.Eval(context)
        theta = self._wheel_port.Eval(context)
        tau = self._torque_port.Eval(context)
        th, dphi = x[3], x[6]
        # encoders (4.5.1): theta_i - theta_p (+ noise), quantised
        theta_e = theta - th
        if self.encoders.noise_std > 0:
            theta_e = theta_e + self.encoders.noise_std * self._rng_enc.standard_normal(self.n_w)
        step = self.encoder_step
        enc = step * np.floor(theta_e / step)
        # gyroscope (4.5.2): S M^-1 Omega + b + n, random-walk bias
        w = self._rng_gyro.standard_normal(6)
        if bias is None:
            bias = self.gyro_initial_bias.copy()
        else:
            bias = bias + self._gyro_walk * w[3:]
        omega = np.array([x[7], math.sin(th) * dphi, math.cos(th) * dphi])
        gyro = self._gyro_D @ omega + bias + self.gyroscope.noise_std * w[:3]
        # accelerometer (4.5.3): S M^-1 f + b + n
        dv = self.model.forward_dynamics(x[:4], x[4:8], tau)
        acc = self._accel_D @ specific_force(x, dv, self._accel_r, self.params.g) \
            + self.accel_bias
        if self.accelerometer.noise_std > 0:
            acc = acc + self.accelerometer.noise_std * self._rng_acc.standard_normal(3)
        discrete_state.get_mutable_vector(self._i_enc).SetFromVector(enc)
        discrete_state.get_mutable_vector(self._i_gyro).SetFromVector(gyro)
        discrete_state.get_mutable_vector(self._i_acc).SetFromVector(acc)
        discrete_state.get_mutable_vector(self._i_time).SetAtIndex(0, context.get_time())
        discrete_state.get_mutable_vector(self._i_bias).SetFromVector(bias)
        discrete_state.get_mutable_vector(self._i_x).SetFromVector(x)

    def _on_initialize(self, context, discrete_state):
        self._reset_streams()
        self._sample(context, discrete_state, None)

    def _on_sample(self, context, discrete_state):
        self._sample(context, discrete_state, context.get_discrete_state(self._i_bias).value())

    # -- ports ---------------------------------------------------------------
    def get_state_input_port(self):
        return self._state_port

    def get_wheel_angles_input_port(self):
        return self._wheel_port

    def get_wheel_torques_input_port(self):
        return self._torque_port

    def get_encoder_angles_output_port(self):
        return self._enc_out

    def get_gyro_rates_output_port(self):
        return self._gyro_out

    def get_specific_force_output_port(self):
        return self._acc_out

    def get_sample_time_output_port(self):
        return self._time_out

    def get_gyro_bias_output_port(self):
        return self._bias_out

    def get_sampled_state_output_port(self):
        return self._x_out

    # -- calibration the estimator may be given ------------------------------
    def gyro_correction(self) -> np.ndarray:
        """``M S^-1`` of the gyro (4.5.2): the matrix a perfect calibration
        applies to the readings, ``Omega = M S^-1 (m - b)``."""
        return np.linalg.inv(self._gyro_D)

    def accelerometer_correction(self):
        """``(M S^-1, b)`` of the accelerometer (4.5.3): a perfect calibration,
        ``f = M S^-1 (m - b)``."""
        return np.linalg.inv(self._accel_D), self.accel_bias.copy()
