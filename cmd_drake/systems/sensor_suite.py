"""The prototype's three sensors (thesis 4.5) as one sampled LeafSystem.

`SensorSuite` samples the wheel encoders, the gyroscope and the accelerometer
in a single periodic discrete update (1 kHz by default) with the error models
of `cmd_drake.systems.sensors`: fixed errors drawn from each sensor's seed
(``SeedSequence([seed, 1])``) and noise streams from ``SeedSequence([seed,
2])``, re-created at initialization, so every simulation that starts with
``Simulator.Initialize()`` reproduces its readings.  (The streams live on the
system: one suite must not drive two simulations at the same time.)  One
system for the three because every periodic event of a Python system costs a
callback and every event time stops the integrator.

Ports
-----
inputs
    ``state`` (8) and ``wheel_angles`` (n_w) of `CmdPlant`; ``wheel_torques``
    (n_w), the torques applied to the plant (the accelerometer's ``dv``).
outputs (held between samples, from discrete state: no direct feedthrough)
    ``measurements`` (n_w + 10): the readings and their time stamps in one
    vector, the input of `cmd_drake.systems.ekf.CmdEkf`; its fields
    (`measurement_layout`) are also outputs of their own, to tap:
    ``encoder_angles`` (n_w) rad, ``gyro_rates`` (3) rad/s,
    ``specific_force`` (3) m/s^2 (the readings);
    ``sample_time`` (1) s, the time the held readings were taken;
    ``reading_times`` (3) s, the time stamp of each sensor's held reading
    (encoders, gyro, accelerometer): equal to ``sample_time`` except for
    the encoders during a dropout (`cmd_drake.systems.faults`), whose
    stamp stays that of their last delivered sample.
    For evaluating an estimator, never for feeding one: ``gyro_bias`` (3)
    rad/s, the gyro's true current bias (with any bias-step fault), and
    ``sampled_state`` (8), the true plant state at ``sample_time``.

Faults (``faults``, a list of `cmd_drake.systems.faults.SensorFault`) act on
the readings after the noise is drawn, so the noise streams are the same with
and without them.

The sampling itself is the pure method `SensorModels.sample` (no Drake
context).  The dynamics at the sample is
`cmd_drake.estimation.sensor_kinematics.specific_force_function`.

Timing: an initialization sample at the start, then periodic samples at
``t_k = k / rate_hz`` (including t = 0), each visible from just after
``t_k`` (a logger publishing at ``t_k`` sees the sample of ``t_{k-1}``).
All three sensors share one rate (the suite's ``rate_hz``; the per-sensor
``rate_hz`` fields are ignored).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.errors import ParameterError
from cmd_drake.estimation.sensor_kinematics import specific_force_function
from cmd_drake.layout import VectorLayout
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters
from cmd_drake.validation import finite_number
from cmd_drake.systems.faults import FaultSchedule
from cmd_drake.systems.sensors import (DEFAULT_RATE_HZ, AccelerometerParameters,
                                       EncoderParameters, GyroscopeParameters,
                                       _draw_linear_errors)


#: Samples of gyro and accelerometer noise drawn per call of the generators.
NOISE_BLOCK = 250


class SensorModels:
    """The error models, fixed errors, noise streams and faults of the three
    sensors, and their sampling as a pure method (no Drake context).

    Parameters are those of `SensorSuite`; attributes ``gyro_scale``,
    ``gyro_misalignment``, ``gyro_initial_bias``, ``accel_scale``,
    ``accel_misalignment``, ``accel_bias`` (the errors in use), ``n_w``,
    ``period``, ``faults`` (a `FaultSchedule`).
    """

    def __init__(self, params: CmdParameters | None = None,
                 encoders: EncoderParameters | None = None,
                 gyroscope: GyroscopeParameters | None = None,
                 accelerometer: AccelerometerParameters | None = None,
                 rate_hz: float = DEFAULT_RATE_HZ, faults=None):
        self._setup(params, encoders, gyroscope, accelerometer, rate_hz, faults)

    def _setup(self, params, encoders, gyroscope, accelerometer, rate_hz, faults):
        """Parameters, fixed errors and noise streams."""
        params = params if params is not None else CmdParameters.prototype()
        encoders = encoders if encoders is not None else EncoderParameters()
        gyroscope = gyroscope if gyroscope is not None else GyroscopeParameters()
        accelerometer = accelerometer if accelerometer is not None else AccelerometerParameters()
        for p in (encoders, gyroscope, accelerometer):
            p.validate()
        finite_number("sensors.rate_hz", rate_hz, positive=True, error=ParameterError)
        self.params = params
        self.encoders, self.gyroscope, self.accelerometer = encoders, gyroscope, accelerometer
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        n = params.n_w
        self.n_w = n
        self.model = CmdModel(params)
        self.faults = FaultSchedule(faults, n)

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
        self._accel_bias_list = [float(v) for v in b]
        self._accel_r = [float(v) for v in accelerometer.position]
        self._g = float(params.g)
        self._specific_force = specific_force_function(self.model, self._accel_r, self._g)
        self.reset()

    # -- sampling (pure) -------------------------------------------------------
    def reset(self):
        """Re-create the noise streams (at the simulation's initialization)."""
        self._rng_enc = np.random.default_rng(np.random.SeedSequence([self.encoders.seed, 2]))
        self._rng_gyro = np.random.default_rng(np.random.SeedSequence([self.gyroscope.seed, 2]))
        self._rng_acc = np.random.default_rng(
            np.random.SeedSequence([self.accelerometer.seed, 2]))
        # The gyro's and the accelerometer's normals are drawn in blocks of
        # NOISE_BLOCK samples: a Generator fills an array sequentially, so the
        # stream is the one of one draw per sample, at a fraction of the calls.
        self._gyro_noise, self._acc_noise = [], []
        self._i_noise_gyro = self._i_noise_acc = 0
        self.faults.reset()

    _reset_streams = reset

    def sample(self, t, x, theta, tau, walk=None, previous=None):
        """One sample of all three sensors at time ``t`` (pure; advances the
        noise streams).

        Parameters
        ----------
        t : float
        x : ndarray (8)
            True plant state.
        theta : ndarray (n_w)
            True wheel angles (relative to the yaw frame).
        tau : ndarray (n_w)
            Wheel torques applied to the plant.
        walk : ndarray (3) or None
            The gyro bias's random-walk state at the previous sample; None:
            the first sample (the initial bias).
        previous : tuple of 3 ndarray or None
            The readings held from the previous sample (needed by faults).

        Returns
        -------
        enc, gyro, acc, walk, bias, fresh
            Readings (lists of float), the new random-walk state, the true
            bias (walk plus any bias step) and False when the encoders
            delivered no new data.
        """
        xl = x.tolist()
        th, dphi = xl[3], xl[6]
        # encoders (4.5.1): theta_i - theta_p (+ noise), quantised.  Written
        # in scalars: the same operations as step * floor((theta - th) / step)
        # elementwise (math.floor is exact), at a third of numpy's cost.
        step = self.encoder_step
        enc = None
        if self.encoders.noise_std == 0:
            try:
                floor = math.floor
                enc = [step * floor((v - th) / step) for v in theta.tolist()]
            except (ValueError, OverflowError):     # a non-finite angle: numpy's NaN
                enc = None
        if enc is None:
            theta_e = theta - th
            if self.encoders.noise_std > 0:
                theta_e = theta_e + self.encoders.noise_std * self._rng_enc.standard_normal(
                    self.n_w)
            enc = (step * np.floor(theta_e / step)).tolist()
        # gyroscope (4.5.2): S M^-1 Omega + b + n, random-walk bias
        i = self._i_noise_gyro
        if i == len(self._gyro_noise):
            self._gyro_noise = self._rng_gyro.standard_normal((NOISE_BLOCK, 6)).tolist()
            i = 0
        w0, w1, w2, w3, w4, w5 = self._gyro_noise[i]
        self._i_noise_gyro = i + 1
        if walk is None:
            walk = self.gyro_initial_bias.tolist()
        else:
            gw = self._gyro_walk
            b0, b1, b2 = walk.tolist() if isinstance(walk, np.ndarray) else walk
            walk = [b0 + gw * w3, b1 + gw * w4, b2 + gw * w5]
        bias = walk
        faults = self.faults
        if not faults.empty:
            step_b = faults.bias_step(t)
            if step_b is not None:
                bias = [walk[i] + float(step_b[i]) for i in range(3)]
        omega = np.array([xl[7], math.sin(th) * dphi, math.cos(th) * dphi])
        d0, d1, d2 = (self._gyro_D @ omega).tolist()
        sg = self.gyroscope.noise_std
        gyro = [d0 + bias[0] + sg * w0, d1 + bias[1] + sg * w1, d2 + bias[2] + sg * w2]
        # accelerometer (4.5.3): S M^-1 f + b + n
        f0, f1, f2 = (self._accel_D @ np.array(self._specific_force(x, tau))).tolist()
        ab = self._accel_bias_list
        acc = [f0 + ab[0], f1 + ab[1], f2 + ab[2]]
        sa = self.accelerometer.noise_std
        if sa > 0:
            i = self._i_noise_acc
            if i == len(self._acc_noise):
                self._acc_noise = self._rng_acc.standard_normal((NOISE_BLOCK, 3)).tolist()
                i = 0
            n0, n1, n2 = self._acc_noise[i]
            self._i_noise_acc = i + 1
            acc = [acc[0] + sa * n0, acc[1] + sa * n1, acc[2] + sa * n2]
        fresh = True
        if not faults.empty and previous is not None:
            enc, gyro, acc = np.array(enc), np.array(gyro), np.array(acc)
            fresh = faults.apply(t, (enc, gyro, acc), previous)
            enc, gyro, acc = enc.tolist(), gyro.tolist(), acc.tolist()
        return enc, gyro, acc, walk, bias, fresh

    # -- calibration the estimator may be given ------------------------------
    def gyro_correction(self) -> np.ndarray:
        """``M S^-1`` of the gyro (4.5.2): the matrix a perfect calibration
        applies to the readings, ``Omega = M S^-1 (m - b)``."""
        return np.linalg.inv(self._gyro_D)

    def accelerometer_correction(self):
        """``(M S^-1, b)`` of the accelerometer (4.5.3): a perfect calibration,
        ``f = M S^-1 (m - b)``."""
        return np.linalg.inv(self._accel_D), self.accel_bias.copy()


def measurement_layout(n_w: int) -> VectorLayout:
    """The fields of the ``measurements`` vector (`SensorSuite`'s output,
    `cmd_drake.systems.ekf.CmdEkf`'s input): ``encoder_angles`` (n_w),
    ``gyro_rates`` (3), ``specific_force`` (3), ``sample_time`` and the
    ``reading_times`` ``t_encoders``, ``t_gyro``, ``t_accelerometer``."""
    L = VectorLayout(("encoder_angles", n_w), ("gyro_rates", 3), ("specific_force", 3),
                     ("sample_time", None), ("t_encoders", None), ("t_gyro", None),
                     ("t_accelerometer", None))
    L.group("reading_times", "t_encoders", "t_accelerometer")
    return L


#: The truth held with each sample (`SensorSuite`'s second state group).
TRUTH_LAYOUT = VectorLayout(("gyro_bias", 3), ("sampled_state", 8), ("walk", 3))


class SensorSuite(SensorModels, LeafSystem):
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
    faults : list of SensorFault, optional
        Faults of the readings (`cmd_drake.systems.faults`).

    Attributes
    ----------
    gyro_scale, gyro_misalignment, gyro_initial_bias : ndarray
        The gyro's ``S`` (3), ``M`` (3 x 3) and ``b_0`` (3) in use.
    accel_scale, accel_misalignment, accel_bias : ndarray
        The accelerometer's ``S``, ``M`` and constant ``b`` in use.
    measurement_layout : VectorLayout
        The fields of ``measurements`` (`measurement_layout`).
    """

    def __init__(self, params: CmdParameters | None = None,
                 encoders: EncoderParameters | None = None,
                 gyroscope: GyroscopeParameters | None = None,
                 accelerometer: AccelerometerParameters | None = None,
                 rate_hz: float = DEFAULT_RATE_HZ, faults=None):
        LeafSystem.__init__(self)
        self._setup(params, encoders, gyroscope, accelerometer, rate_hz, faults)
        n = self.n_w
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)
        self._torque_port = self.DeclareVectorInputPort("wheel_torques", n)
        # two state groups, each written whole per sample: the measurements
        # (a state output port, cheap to read for the filter) and the truth
        self.measurement_layout = M = measurement_layout(n)
        self._i_meas = self.DeclareDiscreteState(M.size)
        self._i_truth = self.DeclareDiscreteState(TRUTH_LAYOUT.size)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._on_sample)
        self._meas_out = self.DeclareStateOutputPort("measurements", self._i_meas)
        xd = {self.xd_ticket()}

        def field_port(name, index, sl):
            def calc(context, output):
                output.SetFromVector(context.get_discrete_state(index).value()[sl])
            return self.DeclareVectorOutputPort(name, sl.stop - sl.start, calc,
                                                prerequisites_of_calc=xd)

        self._taps = {name: field_port(name, self._i_meas, sl) for name, sl in (
            ("encoder_angles", M.encoder_angles), ("gyro_rates", M.gyro_rates),
            ("specific_force", M.specific_force),
            ("sample_time", slice(M.sample_time, M.sample_time + 1)),
            ("reading_times", M.reading_times))}
        T = TRUTH_LAYOUT
        self._taps["gyro_bias"] = field_port("gyro_bias", self._i_truth, T.gyro_bias)
        self._taps["sampled_state"] = field_port("sampled_state", self._i_truth, T.sampled_state)

    def _store(self, context, discrete_state, first):
        M, T = self.measurement_layout, TRUTH_LAYOUT
        meas = discrete_state.get_mutable_vector(self._i_meas).get_mutable_value()
        truth = discrete_state.get_mutable_vector(self._i_truth).get_mutable_value()
        t = context.get_time()
        previous = None
        if not first and not self.faults.empty:
            previous = (meas[M.encoder_angles].copy(), meas[M.gyro_rates].copy(),
                        meas[M.specific_force].copy())
        x = self._state_port.Eval(context)
        enc, gyro, acc, walk, bias, fresh = self.sample(
            t, x, self._wheel_port.Eval(context), self._torque_port.Eval(context),
            None if first else truth[T.walk].tolist(), previous)
        t_enc = t if fresh else float(meas[M.t_encoders])
        # one write per group, in the layouts' order
        meas[:] = enc + gyro + acc + [t, t_enc, t, t]
        truth[:] = bias + x.tolist() + walk

    def _on_initialize(self, context, discrete_state):
        self.reset()
        self._store(context, discrete_state, True)

    def _on_sample(self, context, discrete_state):
        self._store(context, discrete_state, False)

    # -- ports ---------------------------------------------------------------
    def get_state_input_port(self):
        return self._state_port

    def get_wheel_angles_input_port(self):
        return self._wheel_port

    def get_wheel_torques_input_port(self):
        return self._torque_port

    def get_measurements_output_port(self):
        return self._meas_out

    def get_encoder_angles_output_port(self):
        return self._taps["encoder_angles"]

    def get_gyro_rates_output_port(self):
        return self._taps["gyro_rates"]

    def get_specific_force_output_port(self):
        return self._taps["specific_force"]

    def get_sample_time_output_port(self):
        return self._taps["sample_time"]

    def get_reading_times_output_port(self):
        return self._taps["reading_times"]

    def get_gyro_bias_output_port(self):
        return self._taps["gyro_bias"]

    def get_sampled_state_output_port(self):
        return self._taps["sampled_state"]
