"""The prototype's three sensors (thesis 4.5) as one sampled LeafSystem.

`SensorSuite` samples the wheel encoders, the gyroscope and the accelerometer
in a single periodic discrete update (1 kHz by default) with the error models
of `cmd_drake.systems.sensors`.  One system for the three because every
periodic event of a Python system costs a callback and every event time stops
the integrator.

Randomness in the Context
-------------------------
The suite holds no random generator: its randomness comes in on two input
ports, which `cmd_drake.config.ekf.add_ekf_sensors` connects to Drake
``RandomSource`` systems, so ``Diagram.SetRandomContext(context,
RandomGenerator(seed))`` draws a run and ``RandomSimulation`` /
``MonteCarloSimulation`` work:

``noise`` (`noise_layout`: 12 + n_w standard normals per sample)
    the gyro's white noise and bias random-walk increments, the
    accelerometer's noise, the vibration of an ``accelerometer_vibration``
    fault and the encoders' angle noise, each scaled by its ``*_std``.  With
    ``noise_block = B`` (default 1) the input holds B samples' normals, read
    and held in the suite's state every B samples (the initialization sample
    takes the first slot of the block its source drew at ``SetRandomContext``,
    periodic sample k slot (k + 1) mod B, a new block read whenever the slot is
    0): the source then samples every B periods and, drawing the same normals
    in the same order, gives the same numbers per sample as a source of one
    sample per period.  The scenarios' diagrams use `NOISE_BLOCK` (10): every
    ``RandomSource`` event (an unrestricted update) makes the Simulator
    redetermine the witness functions of every Python system, so one event
    per 10 ms instead of per millisecond (benchmarks/BENCHMARKS.md, "Speed of
    the estimation loops");
``errors`` (`N_ERROR_DRAWS` uniform numbers, constant over a run)
    the run's scale, misalignment and bias errors, `draw_sensor_errors`.  The
    suite transforms and latches them at initialization (a ``RandomSource``
    with a sampling interval longer than any run still draws once more at
    t = 0; the latch keeps the value the run started with), and reports the
    errors in use on its ``sensor_errors`` output (`SensorErrors.to_vector`),
    from which the filter takes an ``ideal`` or ``fitted`` calibration at its
    own initialization.

Unconnected, ``noise`` reads as zeros (noise-free sensors) and ``errors`` as
0.5 everywhere (no scale, misalignment or bias error), unless the sensor
parameters give the errors explicitly.

Ports
-----
inputs
    ``state`` (8) and ``wheel_angles`` (n_w) of `CmdPlant`; ``wheel_torques``
    (n_w), the torques applied to the plant (the accelerometer's ``dv``);
    ``noise`` (``noise_block`` x (12 + n_w)), ``errors`` (above);
    ``disturbance`` (4, optional), the push on the body that the plant's
    ``disturbance`` input receives (`cmd_drake.systems.push`), so that the
    accelerometer's ``dv`` is the plant's: ``M^-1 (F v + B tau + Q - C v -
    G)`` with the push's generalised force ``Q``
    (`cmd_drake.model.disturbance`).  Unconnected: no push (bit for bit the
    suite without the port).  The wiring layer connects the plant's own held
    push (`cmd_drake.diagram.apply_pushes_config`): at a sample ``t_k`` both
    it and the torques are read before that instant's updates, i.e. the
    sample sees the acceleration at ``t_k^-`` under the push held over the
    tick that ends there.
outputs (held between samples, from discrete state: no direct feedthrough from the plant)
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
    rad/s, the gyro's true current bias (with any bias-step fault),
    ``sampled_state`` (8), the true plant state at ``sample_time``, and
    ``sensor_errors`` (30), the run's errors.

Faults (``faults``, a list of `cmd_drake.systems.faults.SensorFault`) act on
the readings after the noise is added, so a run with a fault and one without
share every other sample.

The sampling itself is the pure method `SensorModels.sample` (no Drake
context); the system evaluates the same arithmetic compiled, one call per
sample (`cmd_drake.estimation.kernels.sensor_sample`), and applies the faults
to its readings in Python.  The dynamics at the sample is
`cmd_drake.estimation.kernels.specific_force_pushed`.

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
from cmd_drake.estimation.kernels import sensor_sample_pushed as _sensor_sample, specific_force_pushed
from cmd_drake.layout import VectorLayout
from cmd_drake.model.disturbance import DISTURBANCE_SIZE
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.model.kernels import NO_PUSH
from cmd_drake.params import CmdParameters
from cmd_drake.systems.faults import FaultSchedule
from cmd_drake.systems.ports import OptionalInput
from cmd_drake.systems.sensors import (
    DEFAULT_RATE_HZ,
    N_ERROR_DRAWS,
    AccelerometerParameters,
    EncoderParameters,
    GyroscopeParameters,
    SensorErrors,
    draw_sensor_errors,
)
from cmd_drake.validation import check_rate


def noise_layout(n_w: int) -> VectorLayout:
    """The fields of the ``noise`` input (standard normals, one vector per
    sample): ``gyro`` (3), ``gyro_walk`` (3, the bias random walk's
    increments), ``accelerometer`` (3), ``vibration`` (3, an
    ``accelerometer_vibration`` fault's) and ``encoders`` (n_w)."""
    return VectorLayout(("gyro", 3), ("gyro_walk", 3), ("accelerometer", 3), ("vibration", 3),
                        ("encoders", n_w))


#: The errors latched at initialization (`SensorSuite`'s third state group):
#: the 30 numbers of `SensorErrors.to_vector` (group ``drawn``), the two
#: distortions ``S M^-1`` the samples use, and 1 once latched.
ERRORS_LAYOUT = VectorLayout(
    ("gyro_scale", 3), ("gyro_misalignment", 9), ("gyro_initial_bias", 3),
    ("accel_scale", 3), ("accel_misalignment", 9), ("accel_bias", 3),
    ("gyro_distortion", 9), ("accel_distortion", 9), ("latched", None))
ERRORS_LAYOUT.group("drawn", "gyro_scale", "accel_bias")


class SensorModels:
    """The error models, noise levels and faults of the three sensors, and
    their sampling as a pure method (no Drake context, no random state).

    Parameters are those of `SensorSuite`; attributes ``params``,
    ``encoders``, ``gyroscope``, ``accelerometer`` (the parameters), ``n_w``,
    ``rate_hz``, ``period``, ``counts_per_rev``, ``encoder_step``,
    ``faults`` (a `FaultSchedule`), ``noise_layout`` (`noise_layout`).
    """

    def __init__(self, params: CmdParameters | None = None,
                 encoders: EncoderParameters | None = None,
                 gyroscope: GyroscopeParameters | None = None,
                 accelerometer: AccelerometerParameters | None = None,
                 rate_hz: float = DEFAULT_RATE_HZ, faults=None):
        self._setup(params, encoders, gyroscope, accelerometer, rate_hz, faults)

    def _setup(self, params, encoders, gyroscope, accelerometer, rate_hz, faults):
        params = params if params is not None else CmdParameters.prototype()
        encoders = encoders if encoders is not None else EncoderParameters()
        gyroscope = gyroscope if gyroscope is not None else GyroscopeParameters()
        accelerometer = accelerometer if accelerometer is not None else AccelerometerParameters()
        for p in (encoders, gyroscope, accelerometer):
            p.validate()
        check_rate("sensors.rate_hz", rate_hz, error=ParameterError)
        self.params = params
        self.encoders, self.gyroscope, self.accelerometer = encoders, gyroscope, accelerometer
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        n = params.n_w
        self.n_w = n
        self.model = CmdModel(params)
        self.faults = FaultSchedule(faults, n)
        self.noise_layout = noise_layout(n)
        counts = encoders.counts_per_rev or params.motor.encoder_counts_per_rev
        self.counts_per_rev = int(counts)
        self.encoder_step = 2.0 * math.pi / self.counts_per_rev
        self._gyro_walk = gyroscope.bias_random_walk * math.sqrt(self.period)
        self._accel_r = [float(v) for v in accelerometer.position]
        self._g = float(params.g)
        self._pack = self.model.kernel_pack
        self._kc = self.kernel_constants()

    def kernel_constants(self) -> np.ndarray:
        """The constants of `cmd_drake.estimation.kernels.sensor_sample`
        (indices ``S_*`` there)."""
        from cmd_drake.estimation import kernels as ek
        k = np.zeros(ek.N_SENSOR_CONSTANTS)
        k[ek.S_STEP], k[ek.S_ENC_STD] = self.encoder_step, self.encoders.noise_std
        k[ek.S_GYRO_WALK], k[ek.S_GYRO_STD] = self._gyro_walk, self.gyroscope.noise_std
        k[ek.S_ACC_STD], k[ek.S_G] = self.accelerometer.noise_std, self._g
        k[ek.S_MOUNT:ek.S_MOUNT + 3] = self._accel_r
        return k

    def draw_errors(self, u=None) -> SensorErrors:
        """The run's errors for the `N_ERROR_DRAWS` uniform draws ``u``
        (None: 0.5 everywhere, i.e. only the explicitly given errors)."""
        u = np.full(N_ERROR_DRAWS, 0.5) if u is None else u
        return draw_sensor_errors(self.gyroscope, self.accelerometer, u)

    # -- sampling (pure) -------------------------------------------------------
    def sample(self, t, x, theta, tau, noise, errors, walk=None, previous=None, d=None):
        """One sample of all three sensors at time ``t`` (pure).

        Parameters
        ----------
        t : float
        x : ndarray (8)
            True plant state.
        theta : ndarray (n_w)
            True wheel angles (relative to the yaw frame).
        tau : ndarray (n_w)
            Wheel torques applied to the plant.
        noise : list of float
            Standard normals, fields `noise_layout`.
        errors : list of float
            The latched errors, fields `ERRORS_LAYOUT` (the distortions and
            biases are used; the gyro's initial bias on the first sample).
        walk : list of 3 float or None
            The gyro bias's random-walk state at the previous sample; None:
            the first sample (the initial bias).
        previous : tuple of 3 ndarray or None
            The readings held from the previous sample (needed by faults).
        d : ndarray (4) or None
            The push on the body ``(f_x, f_y, h, tau_z)``
            (`cmd_drake.model.disturbance`); None: none.

        Returns
        -------
        enc, gyro, acc, walk, bias, fresh
            Readings (lists of float), the new random-walk state, the true
            bias (walk plus any bias step) and False when the encoders
            delivered no new data.
        """
        N, E = self.noise_layout, ERRORS_LAYOUT
        xl = x.tolist()
        th, dphi = xl[3], xl[6]
        # encoders (4.5.1): theta_i - theta_p (+ noise), to the nearest count, in scalars
        # (math.floor is exact; numpy for non-finite angles: its NaN)
        step = self.encoder_step
        se = self.encoders.noise_std
        th_list = theta.tolist()
        if se > 0:
            th_list = [(v - th) + se * w for v, w in zip(th_list, noise[N.encoders])]
        else:
            th_list = [v - th for v in th_list]
        try:
            floor = math.floor
            enc = [step * floor(v / step + 0.5) for v in th_list]
        except (ValueError, OverflowError):
            enc = (step * np.floor(np.array(th_list) / step + 0.5)).tolist()
        # gyroscope (4.5.2): S M^-1 Omega + b + n, random-walk bias
        w0, w1, w2 = noise[N.gyro]
        w3, w4, w5 = noise[N.gyro_walk]
        if walk is None:
            walk = errors[E.gyro_initial_bias]
        else:
            gw = self._gyro_walk
            b0, b1, b2 = walk
            walk = [b0 + gw * w3, b1 + gw * w4, b2 + gw * w5]
        bias = walk
        faults = self.faults
        if not faults.empty:
            step_b = faults.bias_step(t)
            if step_b is not None:
                bias = [walk[i] + float(step_b[i]) for i in range(3)]
        o0, o1, o2 = xl[7], math.sin(th) * dphi, math.cos(th) * dphi
        g00, g01, g02, g10, g11, g12, g20, g21, g22 = errors[E.gyro_distortion]
        sg = self.gyroscope.noise_std
        gyro = [g00 * o0 + g01 * o1 + g02 * o2 + bias[0] + sg * w0,
                g10 * o0 + g11 * o1 + g12 * o2 + bias[1] + sg * w1,
                g20 * o0 + g21 * o1 + g22 * o2 + bias[2] + sg * w2]
        # accelerometer (4.5.3): S M^-1 f + b + n
        rx, ry, rz = self._accel_r
        f0, f1, f2 = specific_force_pushed(
            self._pack, np.asarray(tau, dtype=float), NO_PUSH if d is None else
            np.asarray(d, dtype=float), float(x[3]), float(x[4]), float(x[5]), float(x[6]),
            float(x[7]), rx, ry, rz, self._g)
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = errors[E.accel_distortion]
        ab0, ab1, ab2 = errors[E.accel_bias]
        sa = self.accelerometer.noise_std
        n0, n1, n2 = noise[N.accelerometer]
        acc = [a00 * f0 + a01 * f1 + a02 * f2 + ab0 + sa * n0,
               a10 * f0 + a11 * f1 + a12 * f2 + ab1 + sa * n1,
               a20 * f0 + a21 * f1 + a22 * f2 + ab2 + sa * n2]
        fresh = True
        if not faults.empty and previous is not None:
            enc, gyro, acc = np.array(enc), np.array(gyro), np.array(acc)
            fresh = faults.apply(t, (enc, gyro, acc), previous, noise[N.vibration])
            enc, gyro, acc = enc.tolist(), gyro.tolist(), acc.tolist()
        return enc, gyro, acc, walk, bias, fresh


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


#: The truth held with each sample (the head of `SensorSuite`'s book).
TRUTH_LAYOUT = VectorLayout(("gyro_bias", 3), ("sampled_state", 8), ("walk", 3))


def book_layout(noise_size: int) -> VectorLayout:
    """`SensorSuite`'s second state group: the truth of the held sample
    (`TRUTH_LAYOUT` fields), the ``errors`` latched at initialization
    (`ERRORS_LAYOUT`), ``noise_count`` (the number of the held sample since
    initialization) and the ``noise`` block in use (``noise_size`` normals:
    the last ``noise`` input read)."""
    L = VectorLayout(("gyro_bias", 3), ("sampled_state", 8), ("walk", 3),
                     ("errors", ERRORS_LAYOUT.size), ("noise_count", None),
                     ("noise", noise_size))
    L.group("truth", "gyro_bias", "walk")
    return L


#: Offsets in the book that the compiled sample relies on (a test checks them).
_ERRORS = TRUTH_LAYOUT.size
_NOISE_COUNT = _ERRORS + ERRORS_LAYOUT.size
_NOISE = _NOISE_COUNT + 1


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
    noise_block : int
        Samples per block of the ``noise`` input (module docstring).

    Attributes
    ----------
    measurement_layout : VectorLayout
        The fields of ``measurements`` (`measurement_layout`).
    noise_layout : VectorLayout
        The fields of one sample's normals in the ``noise`` input (`noise_layout`).
    book_layout : VectorLayout
        The fields of the second state group (`book_layout`).
    """

    def __init__(self, params: CmdParameters | None = None,
                 encoders: EncoderParameters | None = None,
                 gyroscope: GyroscopeParameters | None = None,
                 accelerometer: AccelerometerParameters | None = None,
                 rate_hz: float = DEFAULT_RATE_HZ, faults=None, noise_block: int = 1):
        LeafSystem.__init__(self)
        self._setup(params, encoders, gyroscope, accelerometer, rate_hz, faults)
        n = self.n_w
        if isinstance(noise_block, bool) or not isinstance(noise_block, int) or noise_block < 1:
            raise ParameterError(f"sensors.noise_block: must be a positive integer, "
                                 f"got {noise_block!r}")
        self.noise_block = B = noise_block
        m = self.noise_layout.size
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)
        self._torque_port = self.DeclareVectorInputPort("wheel_torques", n)
        self._noise_port = self.DeclareVectorInputPort("noise", B * m)
        self._errors_port = self.DeclareVectorInputPort("errors", N_ERROR_DRAWS)
        self._d_port = self.DeclareVectorInputPort("disturbance", DISTURBANCE_SIZE)
        self._no_push = np.zeros(DISTURBANCE_SIZE)
        self._no_noise = np.zeros(B * m)
        self._no_step = np.zeros(3)
        # optional inputs read every sample: connected or not is asked once
        self._noise = OptionalInput(self._noise_port, self._no_noise)
        self._push = OptionalInput(self._d_port, self._no_push)
        # two state groups: the measurements (a state output port, cheap to
        # read for the filter) and the book (`book_layout`: the truth per
        # sample, the errors latched at initialization, the noise in use), each
        # read and written through one view per sample
        self.measurement_layout = M = measurement_layout(n)
        self.book_layout = book_layout(B * m)
        self._i_meas = self.DeclareDiscreteState(M.size)
        self._i_book = self.DeclareDiscreteState(self.book_layout.size)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        # the periodic sample is one bound callback (`_bind_sample`); with faults,
        # the general `_store` only while one of them acts
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._bind_sample())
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
        self._taps["gyro_bias"] = field_port("gyro_bias", self._i_book, T.gyro_bias)
        self._taps["sampled_state"] = field_port("sampled_state", self._i_book, T.sampled_state)
        self._errors_out = self.DeclareVectorOutputPort(
            "sensor_errors", SensorErrors.SIZE, self._calc_sensor_errors,
            prerequisites_of_calc={self.xd_ticket(),
                                   self.input_port_ticket(self._errors_port.get_index())})

    # -- the run's errors ----------------------------------------------------
    def errors_in(self, context) -> SensorErrors:
        """The errors this context's run uses: latched at initialization, or
        before it the transform of the ``errors`` input (what it will latch)."""
        latched = context.get_discrete_state(self._i_book).value()[self.book_layout.errors]
        if latched[ERRORS_LAYOUT.latched] > 0:
            return SensorErrors.from_vector(latched[ERRORS_LAYOUT.drawn])
        u = self._errors_port.Eval(context) if self._errors_port.HasValue(context) else None
        return self.draw_errors(u)

    def _calc_sensor_errors(self, context, output):
        output.SetFromVector(self.errors_in(context).to_vector())

    # -- sampling ------------------------------------------------------------
    def _store(self, context, discrete_state, first):
        # one compiled sample (`cmd_drake.estimation.kernels.sensor_sample`,
        # the arithmetic of `SensorModels.sample`) into the two state groups,
        # then the faults on the readings in place
        meas = discrete_state.get_mutable_value(self._i_meas)
        book = discrete_state.get_mutable_value(self._i_book)
        t = context.get_time()
        # this sample's normals: the ``noise`` input (zeros unconnected) is
        # read into the book every ``noise_block`` samples (module docstring)
        k = 0 if first else int(book[_NOISE_COUNT]) + 1
        slot = k % self.noise_block
        if slot == 0:
            book[_NOISE:] = self._noise.read(context)
        book[_NOISE_COUNT] = k
        off = _NOISE + slot * self.noise_layout.size
        faults = self.faults
        d = self._push.read(context)
        if faults.empty:
            _sensor_sample(t, self._state_port.Eval(context), self._wheel_port.Eval(context),
                           self._torque_port.Eval(context), d, book, off, first, self._no_step,
                           self._kc, self._pack, meas)
            return
        M = self.measurement_layout
        previous = None
        if not first:
            previous = (meas[M.encoder_angles].copy(), meas[M.gyro_rates].copy(),
                        meas[M.specific_force].copy())
            t_enc = float(meas[M.t_encoders])
        step = faults.bias_step(t)
        _sensor_sample(t, self._state_port.Eval(context), self._wheel_port.Eval(context),
                       self._torque_port.Eval(context), d, book, off, first,
                       self._no_step if step is None else step, self._kc, self._pack, meas)
        if previous is not None:
            v = self.noise_layout.vibration
            fresh = faults.apply(t, (meas[M.encoder_angles], meas[M.gyro_rates],
                                     meas[M.specific_force]), previous,
                                 book[off + v.start:off + v.stop])
            if not fresh:
                meas[M.t_encoders] = t_enc

    def _bind_sample(self):
        """`_store` of a periodic sample without faults as one callback, its
        ports, arrays and constants bound once: per sample the block's noise
        slot, one compiled call (`cmd_drake.estimation.kernels.sensor_sample`)
        and no attribute look-ups (benchmarks/BENCHMARKS.md, "Speed of the
        estimation loops").  With faults, that callback wherever no fault acts
        (`FaultSchedule.any_active`: the same sample), `_store` where one does."""
        i_meas, i_book = self._i_meas, self._i_book
        state, wheel, torque = (p.Eval for p in (
            self._state_port, self._wheel_port, self._torque_port))
        noise, push, no_step = self._noise, self._push, self._no_step
        block, size, kc, pack = self.noise_block, self.noise_layout.size, self._kc, self._pack
        count, start, sample = _NOISE_COUNT, _NOISE, _sensor_sample
        faults, general = self.faults, self._on_sample

        def on_sample(context, discrete_state):
            book = discrete_state.get_mutable_value(i_book)
            k = int(book[count]) + 1
            slot = k % block
            if slot == 0:
                book[start:] = noise.read(context)
            book[count] = k
            sample(context.get_time(), state(context), wheel(context), torque(context),
                   push.read(context), book,
                   start + slot * size, False, no_step, kc, pack,
                   discrete_state.get_mutable_value(i_meas))

        def on_sample_with_faults(context, discrete_state):
            # outside every fault's window the sample is the fault-free one
            if faults.any_active(context.get_time()):
                general(context, discrete_state)
            else:
                on_sample(context, discrete_state)
        return on_sample if faults.empty else on_sample_with_faults

    def _on_initialize(self, context, discrete_state):
        e = self.errors_in(context)
        errors = e.to_vector() + e.gyro_distortion.ravel().tolist() \
            + e.accel_distortion.ravel().tolist() + [1.0]
        discrete_state.get_mutable_value(self._i_book)[self.book_layout.errors] = errors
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

    def get_noise_input_port(self):
        return self._noise_port

    def get_errors_input_port(self):
        return self._errors_port

    def get_disturbance_input_port(self):
        """The optional push on the body (4, the plant's ``disturbance``; module docstring)."""
        return self._d_port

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

    def get_sensor_errors_output_port(self):
        return self._errors_out


#: Samples per block of the ``noise`` input in the diagrams the scenarios
#: build (`add_random_sources`, `cmd_drake.config.ekf.add_ekf_sensors`): one
#: RandomSource event per 10 samples instead of per sample (module docstring).
NOISE_BLOCK = 10

#: Sampling interval (s) of the random source of per-run constants: longer
#: than any run, so the run's errors are drawn once (`add_random_sources`).
RUN_CONSTANT_INTERVAL_S = 1e9


def add_random_sources(builder, suite: SensorSuite, prefix: str = "") -> dict:
    """Add and connect the suite's randomness: a ``RandomSource`` of standard
    normals sampled every sensor period into ``noise`` (named
    ``prefix + "sensor_noise"``) and one of uniform numbers sampled every
    `RUN_CONSTANT_INTERVAL_S` into ``errors`` (``prefix + "sensor_errors"``).
    Returns ``{name: RandomSource}``; ``Diagram.SetRandomContext`` draws
    them."""
    from pydrake.common import RandomDistribution
    from pydrake.systems.primitives import RandomSource
    noise = builder.AddNamedSystem(prefix + "sensor_noise", RandomSource(
        RandomDistribution.kGaussian, suite.get_noise_input_port().size(),
        suite.period * suite.noise_block))
    errors = builder.AddNamedSystem(prefix + "sensor_errors", RandomSource(
        RandomDistribution.kUniform, N_ERROR_DRAWS, RUN_CONSTANT_INTERVAL_S))
    builder.Connect(noise.get_output_port(), suite.get_noise_input_port())
    builder.Connect(errors.get_output_port(), suite.get_errors_input_port())
    return {noise.get_name(): noise, errors.get_name(): errors}
