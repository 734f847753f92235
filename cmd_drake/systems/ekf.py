"""The thesis' EKF (4.6) as discrete Drake LeafSystems.

`CmdEkf` runs the filter (`cmd_drake.estimation.ekf.EkfCore`) on the readings
of its input ports; `SensorEkf` is the sensors
(`cmd_drake.systems.sensor_suite.SensorModels`) and the filter in one system.
The scenario-level wiring is `cmd_drake.config.ekf.add_ekf_estimator`.

Timing
------
`CmdEkf` updates periodically at ``rate_hz`` and processes the held readings
of its inputs (`cmd_drake.systems.sensor_suite.SensorSuite` samples at the
same instants, so the filter works on the sample taken one period earlier:
the pipeline latency of a real sample-then-compute loop).  `SensorEkf` does
both in one event, in that order (filter the held sample, then take the
next), which is why it gives the same estimate as the pair.  Its
``estimated_state`` output is the posterior propagated from the sample time
to the current time with the last rates (``theta_p += tau dtheta_p``,
``phi += tau dphi``, ``(x, y) += tau R(phi) (vx, vy)``, ``tau = t - t_sample``
<= 2 periods), so a consumer (the controller) and a logger see an estimate of
*now*, not of one or two samples ago.
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.errors import ParameterError
from cmd_drake.estimation.ekf import DIAGNOSTICS, N_X, EkfCore
from cmd_drake.estimation.ekf_parameters import EkfParameters
from cmd_drake.layout import VectorLayout
from cmd_drake.params import CmdParameters


def _declare_estimate_outputs(system, index, offset=0):
    """The filter's outputs, computed from ``s = xd[index][offset:offset +
    core.size]`` (and, for the estimate, the time)."""
    core = system.core
    end = offset + core.size

    def s_of(context):
        return context.get_discrete_state(index).value()[offset:end]

    def calc_estimate(context, output):
        output.SetFromVector(core.estimate(s_of(context), context.get_time()))

    L = core.layout

    def calc_bias(context, output):
        s = s_of(context)
        output.SetFromVector([s[L.b_p], s[L.b_q], core.b_r])

    def calc_covariance(context, output):
        output.SetFromVector(np.diag(core.covariance(s_of(context))))

    def calc_diagnostics(context, output):
        output.SetFromVector(core.diagnostics(s_of(context)))

    xd = {system.xd_ticket()}
    system._est_port = system.DeclareVectorOutputPort(
        "estimated_state", 8, calc_estimate,
        prerequisites_of_calc={system.time_ticket(), system.xd_ticket()})
    system._bias_port = system.DeclareVectorOutputPort(
        "bias_estimates", 3, calc_bias, prerequisites_of_calc=xd)
    system._cov_port = system.DeclareVectorOutputPort(
        "covariance", N_X, calc_covariance, prerequisites_of_calc=xd)
    system._diag_port = system.DeclareVectorOutputPort(
        "diagnostics", len(DIAGNOSTICS), calc_diagnostics, prerequisites_of_calc=xd)


class _EstimateOutputs:
    """Getters of the filter's output ports (`_declare_estimate_outputs`)."""

    def get_estimated_state_output_port(self):
        return self._est_port

    def get_bias_estimates_output_port(self):
        return self._bias_port

    def get_covariance_output_port(self):
        return self._cov_port

    def get_diagnostics_output_port(self):
        return self._diag_port


class CmdEkf(_EstimateOutputs, LeafSystem):
    """The EKF of 4.6 as a discrete system (module docstring).

    Input ports
        ``encoder_angles`` (n_w, rad), ``gyro_rates`` (3, rad/s),
        ``specific_force`` (3, m/s^2), each held by the sensor between
        samples; ``sample_time`` (1, s), the time the held readings were
        taken -- optional: unconnected, a reading is taken to be one period
        old; ``reading_times`` (3, s), optional: the time stamp of each
        sensor's reading (`SensorSuite`), of which the filter uses the
        encoders' to notice a dropout; ``wheel_torques`` (n_w, N m),
        optional: the torque command (for the acceleration compensation).
    Output ports
        ``estimated_state`` (8): ``[x, y, phi, theta_p, vx, vy, dphi,
        dtheta_p]`` propagated to the current time; ``bias_estimates`` (3):
        ``(b_p, b_q, b_r)`` (rad/s; ``b_r`` fixed); ``covariance`` (5): the
        diagonal of P; ``diagnostics`` (len `DIAGNOSTICS`): steps filtered,
        readings rejected (non-finite), encoder and accelerometer updates
        skipped.  None depends on an input (no feedthrough).

    Parameters
    ----------
    params : CmdParameters
    ekf : EkfParameters, optional
    initial_state : array_like (8), optional
        The initial estimate (default zeros: "all states initialised at the
        origin", Fig 4.20).
    """

    def __init__(self, params: CmdParameters | None = None, ekf: EkfParameters | None = None,
                 initial_state=None):
        LeafSystem.__init__(self)
        params = params if params is not None else CmdParameters.prototype()
        ekf = ekf if ekf is not None else EkfParameters()
        self.params, self.ekf = params, ekf
        self.core = EkfCore(params, ekf)
        self.n_w = params.n_w
        self.period = self.core.period
        self._s0 = self.core.initial_state(initial_state)
        self._enc_port = self.DeclareVectorInputPort("encoder_angles", self.n_w)
        self._gyro_port = self.DeclareVectorInputPort("gyro_rates", 3)
        self._acc_port = self.DeclareVectorInputPort("specific_force", 3)
        self._time_port = self.DeclareVectorInputPort("sample_time", 1)
        self._stamps_port = self.DeclareVectorInputPort("reading_times", 3)
        self._torque_port = self.DeclareVectorInputPort("wheel_torques", self.n_w)
        self._index = self.DeclareDiscreteState(self._s0)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._on_update)
        _declare_estimate_outputs(self, self._index)

    def set_initial_estimate(self, context, initial_state) -> None:
        """Reset the filter in ``context`` to an initial estimate (8) and P_0."""
        context.get_mutable_discrete_state(self._index).SetFromVector(
            self.core.initial_state(initial_state))

    def _on_initialize(self, context, discrete_state):
        # Keep whatever estimate the context was given (set_initial_estimate)
        # but forget any held sample.
        self.core.forget_sample(discrete_state.get_mutable_vector(self._index).get_mutable_value())

    def _on_update(self, context, discrete_state):
        # discrete_state holds a copy of the current state: update it in place
        s = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        if self._time_port.HasValue(context):
            t = float(self._time_port.Eval(context)[0])
        else:
            t = context.get_time() - self.period
        t_enc = None
        if self._stamps_port.HasValue(context):
            t_enc = float(self._stamps_port.Eval(context)[0])
        core = self.core
        held_tau = core.layout.tau
        tau = None
        if self._torque_port.HasValue(context):
            # the command in effect when the held sample was taken is the one
            # read at the previous update (module docstring)
            tau = s[held_tau].copy()
        core.step(s, t, self._enc_port.Eval(context), self._gyro_port.Eval(context),
                  self._acc_port.Eval(context), tau, t_enc)
        if tau is not None:
            s[held_tau] = self._torque_port.Eval(context)

    # -- ports ---------------------------------------------------------------
    def get_encoder_angles_input_port(self):
        return self._enc_port

    def get_gyro_rates_input_port(self):
        return self._gyro_port

    def get_specific_force_input_port(self):
        return self._acc_port

    def get_sample_time_input_port(self):
        return self._time_port

    def get_reading_times_input_port(self):
        return self._stamps_port

    def get_wheel_torques_input_port(self):
        return self._torque_port


class SensorEkf(_EstimateOutputs, LeafSystem):
    """`SensorSuite` and `CmdEkf` fused into one discrete system: one 1 kHz
    event filters the held sample and then takes the next one.

    Exactly the pair ``SensorSuite -> CmdEkf`` wired by `add_ekf_estimator`
    with ``fused: false`` (same readings, same estimate: a test checks they
    agree to 1e-12), at a fraction of the cost: one Python event per period
    instead of two and no port evaluations between sensor and filter (the
    readings stay in this system's state).  The price is modularity: to run
    the filter on other readings (a log, another sensor model) use
    `CmdEkf`.

    Input ports
        ``state`` (8), ``wheel_angles`` (n_w): from `CmdPlant`;
        ``wheel_torques`` (n_w): the torques applied to the plant (the
        accelerometer's physics); ``torque_command`` (n_w), optional: the
        command the filter's acceleration compensation uses.
    Output ports
        The filter's (`CmdEkf`): ``estimated_state``, ``bias_estimates``,
        ``covariance``, ``diagnostics``; the sensors' (`SensorSuite`):
        ``encoder_angles``, ``gyro_rates``, ``specific_force``,
        ``sample_time``, ``reading_times``, ``gyro_bias``, ``sampled_state``.

    Parameters
    ----------
    params : CmdParameters
    sensors : SensorModels
        The sensor models (`cmd_drake.systems.sensor_suite.SensorModels`).
    ekf : EkfParameters
        The filter (its ``rate_hz`` must equal the sensors').
    initial_state : array_like (8), optional
        The initial estimate.
    """

    def __init__(self, params: CmdParameters, sensors, ekf: EkfParameters,
                 initial_state=None):
        LeafSystem.__init__(self)
        self.params, self.ekf, self.sensor_models = params, ekf, sensors
        self.core = core = EkfCore(params, ekf)
        if abs(core.period - sensors.period) > 1e-12 * sensors.period:
            raise ParameterError(f"ekf.rate_hz: must equal the sensors' rate "
                                 f"{sensors.rate_hz}, got {ekf.rate_hz}")
        n = self.n_w = params.n_w
        self.period = sensors.period
        # the one discrete state vector: the filter's s, then the readings
        # (in the order `_sample` writes them) and the truth
        self.layout = L = VectorLayout(
            ("filter", core.size), ("encoder_angles", n), ("gyro_rates", 3),
            ("specific_force", 3), ("sample_time", 1),
            ("t_encoders", None), ("t_gyro", None), ("t_accelerometer", None),
            ("walk", 3), ("gyro_bias", 3), ("sampled_state", 8))
        L.group("reading_times", "t_encoders", "t_accelerometer")
        L.group("sample", "encoder_angles", "gyro_bias")
        v0 = np.zeros(L.size)
        v0[L.filter] = core.initial_state(initial_state)
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)
        self._torque_port = self.DeclareVectorInputPort("wheel_torques", n)
        self._command_port = self.DeclareVectorInputPort("torque_command", n)
        self._index = self.DeclareDiscreteState(v0)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._on_update)
        _declare_estimate_outputs(self, self._index)
        xd = {self.xd_ticket()}
        index = self._index

        def reading(sl):
            def calc(context, output):
                output.SetFromVector(context.get_discrete_state(index).value()[sl])
            return calc

        ports = {}
        for name in ("encoder_angles", "gyro_rates", "specific_force", "sample_time",
                     "reading_times", "gyro_bias", "sampled_state"):
            sl = getattr(L, name)
            ports[name] = self.DeclareVectorOutputPort(name, sl.stop - sl.start, reading(sl),
                                                       prerequisites_of_calc=xd)
        self._reading_ports = ports

    # -- events --------------------------------------------------------------
    def set_initial_estimate(self, context, initial_state) -> None:
        """Reset the filter in ``context`` to an initial estimate (8) and P_0."""
        v = context.get_mutable_discrete_state(self._index).get_mutable_value()
        v[self.layout.filter] = self.core.initial_state(initial_state)

    def _sample(self, context, v, first):
        models, L = self.sensor_models, self.layout
        t = context.get_time()
        previous = None
        if not first and not models.faults.empty:
            previous = (v[L.encoder_angles].copy(), v[L.gyro_rates].copy(),
                        v[L.specific_force].copy())
        x = self._state_port.Eval(context)
        enc, gyro, acc, walk, bias, fresh = models.sample(
            t, x, self._wheel_port.Eval(context), self._torque_port.Eval(context),
            None if first else v[L.walk].tolist(), previous)
        t_enc = t if fresh else float(v[L.t_encoders])
        # one write of the whole sample, in the layout's order
        v[L.sample] = enc + gyro + acc + [t, t_enc, t, t] + walk + bias
        v[L.sampled_state] = x

    def _on_initialize(self, context, discrete_state):
        v = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        self.core.forget_sample(v)
        self.sensor_models.reset()
        self._sample(context, v, True)

    def _on_update(self, context, discrete_state):
        v = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        core, L = self.core, self.layout
        s = v[L.filter]
        # 1. filter the sample held since the previous period (CmdEkf._on_update)
        held_tau = core.layout.tau
        tau = s[held_tau].tolist() if self._command_port.HasValue(context) else None
        core.step(s, float(v[L.sample_time.start]), v[L.encoder_angles].tolist(),
                  v[L.gyro_rates], v[L.specific_force], tau, float(v[L.t_encoders]))
        if tau is not None:
            s[held_tau] = self._command_port.Eval(context)
        # 2. take the next sample (SensorSuite._on_sample)
        self._sample(context, v, False)

    # -- calibration the estimator may be given (the sensors') ---------------
    @property
    def gyro_initial_bias(self):
        return self.sensor_models.gyro_initial_bias

    def gyro_correction(self):
        return self.sensor_models.gyro_correction()

    def accelerometer_correction(self):
        return self.sensor_models.accelerometer_correction()

    # -- ports ---------------------------------------------------------------
    def get_state_input_port(self):
        return self._state_port

    def get_wheel_angles_input_port(self):
        return self._wheel_port

    def get_wheel_torques_input_port(self):
        return self._torque_port

    def get_torque_command_input_port(self):
        return self._command_port

    def get_encoder_angles_output_port(self):
        return self._reading_ports["encoder_angles"]

    def get_gyro_rates_output_port(self):
        return self._reading_ports["gyro_rates"]

    def get_specific_force_output_port(self):
        return self._reading_ports["specific_force"]

    def get_sample_time_output_port(self):
        return self._reading_ports["sample_time"]

    def get_reading_times_output_port(self):
        return self._reading_ports["reading_times"]

    def get_gyro_bias_output_port(self):
        return self._reading_ports["gyro_bias"]

    def get_sampled_state_output_port(self):
        return self._reading_ports["sampled_state"]
