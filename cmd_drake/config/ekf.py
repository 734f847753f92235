"""The EKF section of a scenario and its wiring into a diagram (thesis 4.5-4.6).

`EkfEstimatorConfig` is a scenario's ``estimator: {type: ekf, ...}``: the
sensors' models, what the filter knows of their errors, the filter's
parameters and the sensor faults.  `add_ekf_sensors` and `add_ekf_filter`
add the sensors and the filter (`cmd_drake.systems.sensor_suite`,
`cmd_drake.systems.ekf`) to a diagram builder, wired plant -> sensors -> EKF;
`EkfEstimator` is what they added, with its loggers, and `estimation_summary` the run's summary entries.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from functools import partial
from typing import List, Optional, Union

import numpy as np

from cmd_drake.config.registry import register_estimator
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.estimation.ekf_parameters import EkfParameters
from cmd_drake.params import CmdParameters
from cmd_drake.systems.faults import SensorFault, validate_faults
from cmd_drake.systems.sensor_suite import RUN_CONSTANT_INTERVAL_S
from cmd_drake.systems.sensors import AccelerometerParameters, EncoderParameters, GyroscopeParameters
from cmd_drake.validation import check_rate, finite_array, finite_number

#: ``EkfEstimatorConfig.calibrated`` choices (``true`` is ``"ideal"``, ``false`` ``"none"``).
CALIBRATION_MODES = ("ideal", "fitted", "none")

_number = partial(finite_number, error=ParameterError)
_array = partial(finite_array, error=ParameterError)


@register_estimator("ekf")
@dataclass
class EkfEstimatorConfig:
    """A scenario's ``estimator: {type: ekf, ...}``: sensors and filter.

    Attributes
    ----------
    type : str
        ``"ekf"``.
    seed : None
        Moved: the run's seed is the scenario's ``random_seed``
        (`cmd_drake.diagram.simulate` draws every random element of the
        diagram -- the sensors' errors and noise, the fitted calibration's
        noise -- with ``Diagram.SetRandomContext(context,
        RandomGenerator(random_seed))``; nothing random is held on the
        systems).  A scenario that still sets it is refused with a one-line
        error saying so.
    rate_hz : float
        Rate of the sensors and of the filter (Hz), 1 kHz as on the prototype.
    calibrated : {true, "ideal", "fitted", false, "none"}
        What the filter knows of the sensors' errors (`CALIBRATION_MODES`).
        ``"fitted"`` (the default: what a robot can know): the result of the
        thesis' procedures (4.5) run on the same run's sensor errors at the
        filter's initialization (`cmd_drake.calibration.simulated`): an
        ellipsoid fit of the accelerometer at rest in 200 orientations, its
        tilt about p_x and p_y aligned hanging at rest from the wheel axis
        (theta_p = pi; the rotation about p_z stays unobservable) with its
        bias from that pose and a second one hanging upright, the gyro
        matrix from a free swing against the encoders and turns about p_y and
        p_z on a rig, each repeated with the robot reversed on the rig (which
        cancels the rig's tilt), ``b_r`` and the initial ``(b_p, b_q)`` from a
        2 s standstill average, and the wheel radius from a turn on the spot
        on the floor each way (the gyro's yaw against the wheels' angles,
        simulated on the true robot, fitted with the model's wheel
        positions), which the filter's encoder model then uses.  ``true`` / ``"ideal"`` (an idealised mode,
        opt-in: for the filter's own tests and for comparisons, never a
        robot's): the exact
        inverse of the simulated sensors' scale and misalignment (gyro and
        accelerometer), the accelerometer's bias and, as ``b_r``, the gyro's
        bias about p_z at the start -- more than any procedure delivers.
        ``false`` / ``"none"``: ``filter``'s corrections as given (identity
        by default) and ``filter.b_r``.  How close ``fitted`` comes to
        ``ideal`` on the 100 sensor seeds of ``diagrams/campaigns/gap_seeds.yaml``
        is in docs/api/guide/estimation.md and benchmarks/BENCHMARKS.md
        ("Simulated calibration: effect on the estimate").  A
        scenario, a campaign or a filter built in code without this field
        calibrates as a built robot does (``fitted``); ``ideal`` only where
        it is written, with the reason beside it.
    initial_estimate : list of 8 float or None
        The filter's initial estimate.  None: the true initial pose
        ``(x, y, phi)`` (the robot starts where it is told it is) with
        ``theta_p`` and every velocity 0 (unknown, as in Fig 4.20).
    filter : EkfParameters
        Noise, P_0 and corrections.
    encoders, gyroscope, accelerometer :
        The sensor models (`cmd_drake.systems.sensors`).
    accelerometer_calibration : str or None
        A YAML written by ``cmd-drake calibrate accelerometer`` (a relative
        path is relative to the scenario file): the simulated accelerometer takes its bias,
        scale and misalignment from it (the prototype's measured errors) and
        the filter corrects with it.
    pendulum_calibration : str or None
        A YAML written by ``cmd-drake calibrate pendulum``: the simulated
        gyro's scale about p_x is its ``gyro_scale`` and the filter divides
        by it (the other axes keep the gyroscope section's scale, or 1).
    faults : list of SensorFault
        Faults of the sensors' readings, scheduled in time
        (`cmd_drake.systems.faults`; default none).
    fused : None
        Removed: sensors and filter are always the separate `SensorSuite`
        and `CmdEkf`; a scenario that still sets it is refused with a
        one-line error.
    """

    type: str = "ekf"
    seed: Optional[int] = field(default=None, metadata={"unit": "— (seed)"})
    rate_hz: float = 1000.0
    calibrated: Union[bool, str] = "fitted"
    initial_estimate: Optional[List[float]] = field(default=None, metadata={
        "unit": "m, m, rad, rad, m/s, m/s, rad/s, rad/s"})
    filter: EkfParameters = field(default_factory=EkfParameters)
    encoders: EncoderParameters = field(default_factory=EncoderParameters)
    gyroscope: GyroscopeParameters = field(default_factory=GyroscopeParameters)
    accelerometer: AccelerometerParameters = field(default_factory=AccelerometerParameters)
    accelerometer_calibration: Optional[str] = None
    pendulum_calibration: Optional[str] = None
    faults: List[SensorFault] = field(default_factory=list)
    fused: Optional[bool] = None

    def validate(self, where: str = "estimator") -> None:
        if self.type != "ekf":
            raise ParameterError(f"{where}.type: must be 'ekf', got {self.type!r}")
        if self.seed is not None:
            raise ParameterError(f"{where}.seed: moved: the run's seed is the scenario's "
                                 f"random_seed (write random_seed: {self.seed!r} at the top "
                                 f"level, or pass --seed)")
        check_rate(f"{where}.rate_hz", self.rate_hz, error=ParameterError)
        self.calibration_mode(where)
        if self.initial_estimate is not None:
            _array(f"{where}.initial_estimate", self.initial_estimate, (8,))
        self.filter.validate(f"{where}.filter")
        for name in ("encoders", "gyroscope", "accelerometer"):
            try:
                getattr(self, name).validate()
            except ParameterError as e:
                raise ParameterError(f"{where}.{e}") from None
        for name in ("accelerometer_calibration", "pendulum_calibration"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise ParameterError(f"{where}.{name}: must be a file name, got {value!r}")
        if self.fused is not None:
            raise ParameterError(f"{where}.fused: was removed (sensors and filter are always "
                                 f"the separate systems SensorSuite -> CmdEkf); delete the line")
        # channel ranges need n_w: checked again when the sensors are built
        validate_faults(self.faults, 1 << 30, f"{where}.faults")

    # -- the wiring layer's hooks (`cmd_drake.config.EstimatorConfig`) ----------
    def add_sensors(self, builder, plant, applied_torques, params):
        """The sensors and their random sources (`add_ekf_sensors`)."""
        return add_ekf_sensors(builder, plant, applied_torques, params, self)

    def add_filter(self, builder, sensors, commanded_torques, params, initial_state=None):
        """The filter on those sensors (`add_ekf_filter`)."""
        return add_ekf_filter(builder, sensors, commanded_torques, params, self, initial_state)

    @staticmethod
    def summary(times, states, logs) -> dict:
        """``summary.json`` entries of the run (`estimation_summary`)."""
        return estimation_summary(times, states, logs)

    def calibration_mode(self, where: str = "estimator") -> str:
        """``calibrated`` as one of ``"ideal"``, ``"fitted"``, ``"none"``."""
        c = self.calibrated
        if c is True or c is False:
            return "ideal" if c else "none"
        if isinstance(c, str) and c in CALIBRATION_MODES:
            return c
        raise ParameterError(f"{where}.calibrated: must be true, false or one of "
                             f"{', '.join(CALIBRATION_MODES)}, got {c!r}")

    def calibrations(self):
        """``(AccelerometerCalibration or None, PendulumCalibration or None)``
        loaded from the files (`CalibrationError`, one line, if one is bad)."""
        from cmd_drake.calibration import AccelerometerCalibration, PendulumCalibration
        acc = pend = None
        if self.accelerometer_calibration is not None:
            acc = AccelerometerCalibration.load(self.accelerometer_calibration)
        if self.pendulum_calibration is not None:
            pend = PendulumCalibration.load(self.pendulum_calibration)
        return acc, pend

    def sensor_parameters(self, g: float = 9.81, calibrations=None):
        """(encoders, gyroscope, accelerometer) with the errors of the
        calibration files."""
        acc_cal, pend_cal = calibrations if calibrations is not None else self.calibrations()
        enc, gyro, acc = self.encoders, self.gyroscope, self.accelerometer
        if acc_cal is not None:
            from_cal = AccelerometerParameters.from_calibration(acc_cal, g=g)
            acc = dataclasses.replace(acc, bias=from_cal.bias, scale=from_cal.scale,
                                      misalignment=from_cal.misalignment)
        if pend_cal is not None:
            scale = [1.0, 1.0, 1.0] if gyro.scale is None else list(gyro.scale)
            scale[0] = float(pend_cal.gyro_scale)
            gyro = dataclasses.replace(gyro, scale=scale)
        return enc, gyro, acc


#: Start of the window of the summary's estimate errors (s): the filter's
#: initial convergence from P_0 is left out (`estimation_summary`).
SETTLE_S = 1.0


@dataclass
class EkfEstimator:
    """The pieces `add_ekf_sensors` and `add_ekf_filter` add to a diagram (and its loggers):
    the `SensorSuite` ``sensors``, the `CmdEkf` ``ekf``, the filter's
    parameters, the configuration's ``info`` and the ``random_sources``
    (name -> `RandomSource`)."""

    sensors: object
    ekf: object
    filter: EkfParameters
    info: dict
    random_sources: dict = field(default_factory=dict)
    loggers: dict = field(default_factory=dict)
    #: the filter's inputs logged at its period (`add_loggers`, `collect_inputs`)
    input_loggers: dict = field(default_factory=dict)
    #: the estimate the loop reads (`estimate_port`), once chosen
    estimate: object = None
    #: with the held estimate: the readers' periods and the horizon checked (s)
    grid: tuple = None
    #: the port of the torque command the filter reads (its ``torque_command`` input)
    torque_command: object = None

    def estimate_port(self, builder, read_periods, duration: float):
        """The estimate for the loop's readers (the controller, a compensation,
        the logs), each reading every period of ``read_periods`` (s; 0: at any
        time, e.g. at the integrator's stages) over ``duration`` s.

        When every reader reads at update times of the filter (each period a
        whole multiple of the filter's, the event times equal to the
        filter's to the bit over the run), the held estimate of the filter's
        state (`cmd_drake.systems.ekf`: the last 8 entries of
        ``filter_state``, picked by a C++ ``Demultiplexer`` named
        ``held_estimate``): the same numbers without a Python callback per
        read.  Otherwise the ``estimated_state`` output, propagated to the time
        of each read.  The wiring layer (`cmd_drake.diagram.build`) lists the
        controller's and the logs' periods, 0 for loggers that publish at every
        step, and with a compensation on the estimate the plant's tick (0 for
        the continuous plant or when a Meshcat drawing reads the plant);
        `check_duration` guards a later, longer ``simulate``."""
        if self.estimate is not None:
            return self.estimate
        ekf = self.ekf
        port = ekf.get_estimated_state_output_port()
        if all(_on_grid(T, ekf.period, duration) for T in read_periods):
            self.grid = (tuple(read_periods), float(duration))
            from pydrake.systems.primitives import Demultiplexer
            full = ekf.get_filter_state_output_port()
            split = builder.AddNamedSystem("held_estimate",
                                           Demultiplexer([full.size() - 8, 8]))
            builder.Connect(full, split.get_input_port())
            port = split.get_output_port(1)
        self.estimate = port
        return port

    def check_duration(self, duration: float) -> None:
        """Raise `ScenarioError` (one line) when the held estimate was chosen for
        a shorter run and a reader would leave the filter's grid before
        ``duration`` s (`estimate_port` checked the scenario's duration)."""
        if self.grid is None or duration <= self.grid[1]:
            return
        if not all(_on_grid(T, self.ekf.period, duration) for T in self.grid[0]):
            raise ScenarioError(f"duration: {duration:g} s is longer than the {self.grid[1]:g} s "
                                f"the loop was built for, and its readers leave the filter's "
                                f"update times before it: build with that duration")
        self.grid = (self.grid[0], float(duration))

    def add_loggers(self, log, period: float) -> None:
        """Log the estimate (the one the loop reads, `estimate_port`), the bias
        estimates, the true gyro bias, the covariance diagonal and the
        diagnostics every ``period`` (s), named ``*_logger``, through ``log(port,
        period, name[, rows])`` (the wiring layer's logs, `cmd_drake.signal_logs`):
        the bias estimates, covariance and diagnostics as entries of the
        filter's state (``filter_state``, logged once, no Python callback)."""
        ekf = self.ekf
        est = self.estimate if self.estimate is not None else \
            ekf.get_estimated_state_output_port()
        self.loggers["estimated_state"] = (log(est, period, "estimated_state_logger"),
                                           ekf.get_estimated_state_output_port())
        state = ekf.get_filter_state_output_port()
        for name, port in (("bias_estimates", ekf.get_bias_estimates_output_port()),
                           ("covariance", ekf.get_covariance_output_port()),
                           ("diagnostics", ekf.get_diagnostics_output_port())):
            self.loggers[name] = (log(state, period, f"{name}_logger",
                                      ekf.filter_state_rows[name]), port)
        gyro = self.sensors.get_gyro_bias_output_port()
        self.loggers["true_gyro_bias"] = (log(gyro, period, "true_gyro_bias_logger"), gyro)
        # the filter's inputs as it reads them at each of its updates (a replay's input)
        self.input_loggers = {"measurements": log(
            self.sensors.get_measurements_output_port(), ekf.period, "ekf_measurements_logger")}
        if self.torque_command is not None:
            self.input_loggers["torque_command"] = log(
                self.torque_command, ekf.period, "ekf_torque_command_logger")

    def collect(self, root_context, times) -> dict:
        """The logs at ``times`` (the state log's times; a final sample at
        the end time is evaluated from the ports when the loggers miss it)."""
        out = {}
        for name, (logger, port) in self.loggers.items():
            log = logger.FindLog(root_context)
            data = log.data().T.copy()
            if data.shape[0] < len(times):
                sys_ctx = port.get_system().GetMyContextFromRoot(root_context)
                data = np.vstack([data, port.Eval(sys_ctx)[None, :]])
            out[name] = data[:len(times)]
        ekf_ctx = self.ekf.GetMyContextFromRoot(root_context)
        out["filter_calibration"] = self.ekf.core.calibration(
            ekf_ctx.get_discrete_state(0).value())
        out["sensor_errors"] = self.sensors.errors_in(
            self.sensors.GetMyContextFromRoot(root_context))
        out["true_gyro_bias_filter_frame"] = self.bias_in_filter_frame(
            out["true_gyro_bias"], out["filter_calibration"]["gyro_correction"])
        out["filter_inputs"] = self.collect_inputs(root_context)
        d = self.ekf.get_diagnostics_output_port().Eval(ekf_ctx)
        out["steps"], out["rejected"] = int(d[0]), int(d[1])
        out["encoder_skipped"], out["accelerometer_skipped"] = int(d[2]), int(d[3])
        out["bias_resets"], out["encoder_rows_gated"] = int(d[4]), int(d[5])
        out["accelerometer_rows_gated"] = int(d[6])
        return out

    def collect_inputs(self, root_context) -> dict:
        """What the filter read at each of its updates: ``t`` (M, the update
        times), ``measurements`` (M x (n_w + 10), `measurement_layout`) and
        ``torque_command`` (M x n_w; absent when the filter reads none); the
        initialization's sample (at t = 0, before the first update) left out."""
        logs = {name: lg.FindLog(root_context) for name, lg in self.input_loggers.items()}
        t = logs["measurements"].sample_times().copy()
        keep = np.ones(len(t), dtype=bool)
        if len(t) > 1 and t[0] == t[1]:   # the initialization's publish and the first update
            keep[0] = False
        out = {"t": t[keep]}
        for name, log in logs.items():
            out[name] = log.data().T[keep].copy()
        return out

    @staticmethod
    def bias_in_filter_frame(gyro_bias, gyro_correction) -> np.ndarray:
        """The gyro bias (rows (N, 3) or (3,)) as the filter estimates it: the
        bias of the corrected rates, ``T_g b``."""
        return np.asarray(gyro_bias, dtype=float) @ np.asarray(gyro_correction).T


#: The most reads `_on_grid` checks (a longer run reads the propagated estimate).
MAX_GRID_READS = 10_000_000


def _on_grid(period: float, filter_period: float, duration: float) -> bool:
    """Whether a reader every ``period`` s reads at the filter's update
    times over ``duration`` s: ``period`` a whole multiple ``k`` of
    ``filter_period`` and ``j period == (j k) filter_period`` for every read ``j``
    (the times Drake gives both periodic events, to the bit), checked in
    chunks; False beyond `MAX_GRID_READS` reads."""
    if not period > 0:
        return False
    k = round(period / filter_period)
    if k < 1 or k * filter_period != period:
        return False
    n = int(math.ceil(duration / period)) + 2
    if n > MAX_GRID_READS:
        return False
    for start in range(0, n, 100_000):
        j = np.arange(start, min(n, start + 100_000), dtype=float)
        if not np.array_equal(j * period, (j * k) * filter_period):
            return False
    return True


def estimation_summary(times, states, logs, settle_s: float = SETTLE_S) -> dict:
    """Summary entries of an EKF run (`cmd_drake.runner`'s summary.json).

    ``rms_theta_p_estimate_error_rad`` and ``max_abs_theta_p_estimate_error_rad``
    over ``t >= min(settle_s, t_end / 2)``; ``final_position_estimate_error_m``
    (dead reckoning: ``|(x, y)_hat - (x, y)|`` at the end),
    ``final_yaw_estimate_error_rad``, ``rms_velocity_estimate_error_m_s``
    (``vx``, ``vy``), ``final_gyro_bias_estimate_error_rad_s`` (``b_p``, ``b_q``
    against the true bias in the filter's frame), ``ekf_steps``,
    ``ekf_rejected_readings`` (non-finite readings, never used),
    ``ekf_encoder_updates_skipped`` and ``ekf_accelerometer_updates_skipped``
    (no new data, a non-finite or an unusable reading: see `EkfCore.step`),
    ``ekf_bias_resets`` (bias-step detections, `cmd_drake.estimation.kernels.detect_bias_step`),
    ``ekf_encoder_rows_gated``, ``ekf_accelerometer_rows_gated``
    (accelerometer readings the chi-square gate skipped); and what this run drew and used:
    ``sensor_errors`` (`SensorErrors.summary`) and ``filter_calibration``
    (the corrections and ``b_r`` the filter ran with).
    """
    times = np.asarray(times)
    est = logs["estimated_state"]
    err = est - states
    window = times >= min(settle_s, times[-1] / 2)
    e_th = err[window, 3]
    b_err = logs["bias_estimates"][-1, :2] - logs["true_gyro_bias_filter_frame"][-1, :2]
    return {
        "estimator": "ekf",
        "estimate_error_window_s": [float(times[window][0]), float(times[-1])],
        "rms_theta_p_estimate_error_rad": float(np.sqrt(np.mean(e_th ** 2))),
        "max_abs_theta_p_estimate_error_rad": float(np.max(np.abs(e_th))),
        "final_position_estimate_error_m": float(np.hypot(err[-1, 0], err[-1, 1])),
        "final_yaw_estimate_error_rad": float(abs(err[-1, 2])),
        "rms_velocity_estimate_error_m_s": [float(v) for v in
                                            np.sqrt(np.mean(err[window, 4:6] ** 2, axis=0))],
        "final_gyro_bias_estimate_error_rad_s": [float(v) for v in b_err],
        "ekf_steps": logs["steps"],
        "ekf_rejected_readings": logs["rejected"],
        "ekf_encoder_updates_skipped": logs.get("encoder_skipped", 0),
        "ekf_accelerometer_updates_skipped": logs.get("accelerometer_skipped", 0),
        "ekf_bias_resets": logs.get("bias_resets", 0),
        "ekf_encoder_rows_gated": logs.get("encoder_rows_gated", 0),
        "ekf_accelerometer_rows_gated": logs.get("accelerometer_rows_gated", 0),
        **({} if "sensor_errors" not in logs else
           {"sensor_errors": logs["sensor_errors"].summary()}),
        **({} if "filter_calibration" not in logs else
           {"filter_calibration": {k: np.asarray(v).tolist()
                                   for k, v in logs["filter_calibration"].items()}}),
    }


@dataclass
class EkfSensors:
    """What `add_ekf_sensors` adds: the `SensorSuite` ``suite``, its random
    sources by name and the calibration files' contents."""

    suite: object
    random_sources: dict
    calibrations: tuple


def add_ekf_sensors(builder, plant, applied_torques, params: CmdParameters,
                    config: EkfEstimatorConfig) -> EkfSensors:
    """Add the sensors (a `SensorSuite` named "sensors") wired to the plant, and
    their randomness: Drake ``RandomSource`` s in the Context, "sensor_noise"
    (standard normals, one vector per sensor period) and "sensor_errors"
    (uniform numbers, sampling interval `RUN_CONSTANT_INTERVAL_S`, longer than
    any run).  ``applied_torques`` is the port that drives the plant's
    ``wheel_torques`` (the accelerometer needs the applied torque for ``dv``)."""
    from cmd_drake.systems.sensor_suite import NOISE_BLOCK, SensorSuite, add_random_sources
    config.validate()
    calibrations = config.calibrations()
    enc, gyro, acc = config.sensor_parameters(params.g, calibrations)
    suite = builder.AddNamedSystem("sensors", SensorSuite(
        params, enc, gyro, acc, rate_hz=config.rate_hz, faults=list(config.faults),
        noise_block=NOISE_BLOCK))
    sources = add_random_sources(builder, suite)
    builder.Connect(plant.get_state_output_port(), suite.get_state_input_port())
    builder.Connect(plant.get_wheel_angles_output_port(), suite.get_wheel_angles_input_port())
    builder.Connect(applied_torques, suite.get_wheel_torques_input_port())
    return EkfSensors(suite=suite, random_sources=sources, calibrations=calibrations)


def add_ekf_filter(builder, sensors: EkfSensors, commanded_torques, params: CmdParameters,
                   config: EkfEstimatorConfig, initial_state=None) -> EkfEstimator:
    """Add the EKF (a `CmdEkf` named "ekf") fed by the sensors' ``measurements``.

    ``commanded_torques`` is the torque command the filter's acceleration
    compensation uses: the controller's command, the torque the robot means
    to apply (it cannot measure cogging or friction), unless the scenario's
    ``actuators.filter_torques`` says ``applied``.  ``initial_state`` is the
    true initial state (only its pose is used, for the default initial
    estimate).  With ``calibrated: fitted`` a "calibration_seed" source
    (uniform, in the Context) seeds the simulated calibration procedures at
    the filter's initialization.
    """
    from pydrake.common import RandomDistribution
    from pydrake.systems.primitives import RandomSource

    from cmd_drake.systems.ekf import CmdEkf
    suite, sources, calibrations = sensors.suite, dict(sensors.random_sources), \
        sensors.calibrations
    filt = filter_parameters(config, params, calibrations)
    mode = config.calibration_mode()
    x_hat0 = initial_estimate(config, initial_state)
    ekf = builder.AddNamedSystem("ekf", CmdEkf(
        params, filt, initial_state=x_hat0, sensors=suite,
        calibration={"none": "given"}.get(mode, mode)))
    builder.Connect(suite.get_measurements_output_port(), ekf.get_measurements_input_port())
    builder.Connect(commanded_torques, ekf.get_torque_command_input_port())
    if mode != "none":
        builder.Connect(suite.get_sensor_errors_output_port(), ekf.get_sensor_errors_input_port())
    if mode == "fitted":
        sources["calibration_seed"] = RandomSource(RandomDistribution.kUniform, 1,
                                                   RUN_CONSTANT_INTERVAL_S)
        builder.AddNamedSystem("calibration_seed", sources["calibration_seed"])
        builder.Connect(sources["calibration_seed"].get_output_port(),
                        ekf.get_calibration_seed_input_port())
    info = {"type": "ekf", "rate_hz": float(config.rate_hz),
            "calibrated": mode, "Q": list(map(float, filt.Q)),
            "accelerometer_calibration": config.accelerometer_calibration,
            "pendulum_calibration": config.pendulum_calibration,
            "r_encoder": filt.r_encoder, "r_accelerometer": filt.r_accelerometer,
            "r_pseudo": filt.r_pseudo, "accelerometer_gain": filt.accelerometer_gain,
            "acceleration_compensation": filt.acceleration_compensation,
            "initial_covariance": filt.initial_covariance,
            "b_r": filt.b_r if mode == "none" else None,     # else per run: filter_calibration
            "initial_estimate": [float(v) for v in x_hat0],
            "random_sources": sorted(sources),
            "faults": [dataclasses.asdict(f) for f in config.faults]}
    return EkfEstimator(sensors=suite, ekf=ekf, filter=filt, info=info, random_sources=sources,
                        torque_command=commanded_torques)


def filter_parameters(config: EkfEstimatorConfig, params: CmdParameters,
                      calibrations=None) -> EkfParameters:
    """The `EkfParameters` the scenario's filter runs with: ``config.filter`` at
    the sensors' rate, the accelerometer's mounting position, and with
    ``calibrated: none`` the calibration files' corrections
    (``calibrations``: `EkfEstimatorConfig.calibrations`, loaded when None)."""
    calibrations = calibrations if calibrations is not None else config.calibrations()
    acc = config.sensor_parameters(params.g, calibrations)[2]
    filt = config.filter.replace(rate_hz=config.rate_hz,
                                 accelerometer_position=list(map(float, acc.position)))
    if config.calibration_mode() == "none":
        if calibrations[0] is not None:
            filt = filt.with_accelerometer_calibration(calibrations[0], params.g)
        if calibrations[1] is not None:
            filt = filt.with_pendulum_calibration(calibrations[1])
    return filt


def initial_estimate(config: EkfEstimatorConfig, initial_state=None) -> np.ndarray:
    """The filter's initial estimate (8): ``config.initial_estimate``, or the
    true initial pose ``initial_state[:3]`` with zero lean and velocities."""
    if config.initial_estimate is not None:
        return np.asarray(config.initial_estimate, dtype=float)
    x_hat0 = np.zeros(8)
    if initial_state is not None:
        x_hat0[:3] = np.asarray(initial_state, dtype=float)[:3]
    return x_hat0

