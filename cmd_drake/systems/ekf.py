"""The thesis' EKF (4.6) as a discrete Drake LeafSystem: `CmdEkf`.

`CmdEkf` runs the filter (`cmd_drake.estimation.ekf.EkfCore`, its compiled
step `cmd_drake.estimation.kernels.ekf_update`: one call per update) on the
``measurements`` of a sensor system, by default
`cmd_drake.systems.sensor_suite.SensorSuite`; any system that produces the
same vector (`cmd_drake.systems.sensor_suite.measurement_layout`: readings
and their time stamps) can take the suite's place, and the suite's readings
can be tapped on their own ports.  The scenario-level wiring is
`cmd_drake.config.ekf.add_ekf_filter`.

Calibration (what the filter knows of the sensors' errors)
----------------------------------------------------------
``calibration = "given"``: the corrections of its `EkfParameters`.
``"ideal"``: the exact inverse of the run's drawn errors, read at
initialization from the sensors' ``sensor_errors`` output (its
``sensor_errors`` input) and kept in the filter's state for the run.
``"fitted"``: the thesis' calibration procedures (4.5) simulated at
initialization on the run's errors (`cmd_drake.calibration.simulated`), their
own noise from a local generator seeded by the ``calibration_seed`` input (a
uniform number drawn in the Context), including the wheel radius from turns on
the spot on the floor, simulated on the true robot (the sensors' ``params``)
and fitted with this filter's wheel layout: the encoders' model becomes
``k_w W`` with ``k_w = r_w / r_w_fitted``.  Either way the calibration is a
function of the Context, so `Diagram.SetRandomContext` gives each run its
own.

Timing
------
`CmdEkf` updates periodically at ``rate_hz`` and processes the held readings
of its input (`SensorSuite` samples at the same instants, so the filter works
on the sample taken one period earlier: the pipeline latency of a real
sample-then-compute loop).  Its ``estimated_state`` output is the posterior
propagated from the sample time to the current time with the last rates
(``theta_p += tau dtheta_p``, ``phi += tau dphi``, ``(x, y) += tau R(phi)
(vx, vy)``, ``tau = t - t_sample`` <= 2 periods), so a consumer (the
controller) and a logger see an estimate of *now*, not of one or two samples
ago.

The same estimate for the readers at the update times, without a Python
callback per read: every update also writes the estimate propagated to the
*next* update time into the state (``EkfCore.layout.next``, the last 8
entries of the ``filter_state`` output, a state output port).  Drake runs
every reader at an update time -- periodic updates and the loggers' publish
alike -- on the state before that update, so there the held entries equal
``estimated_state`` bit for bit; between update times they are stale.  The
wiring layer (`cmd_drake.config.ekf.EkfEstimator.estimate_port`) feeds them
to the controller, the compensation and the logs when every one of them reads
on the filter's grid (benchmarks/BENCHMARKS.md, "Fewer port reads per tick").
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.errors import ParameterError
from cmd_drake.estimation.ekf import DIAGNOSTICS, EkfCore
from cmd_drake.estimation.ekf_parameters import N_X, EkfParameters
from cmd_drake.estimation.kernels import ekf_estimate as _ekf_estimate, ekf_update_held as _ekf_update
from cmd_drake.params import CmdParameters
from cmd_drake.systems.ports import OptionalInput
from cmd_drake.systems.sensor_suite import measurement_layout
from cmd_drake.systems.sensors import SensorErrors

#: `CmdEkf`'s ``calibration`` choices (module docstring).
FILTER_CALIBRATIONS = ("given", "ideal", "fitted")


class CmdEkf(LeafSystem):
    """The EKF of 4.6 as a discrete system (module docstring).

    Input ports
        ``measurements`` (n_w + 10): the sensors' held readings and their
        time stamps, fields `measurement_layout` (``encoder_angles`` (n_w,
        rad), ``gyro_rates`` (3, rad/s), ``specific_force`` (3, m/s^2),
        ``sample_time`` (s, when the readings were taken) and the
        ``reading_times`` (3, s) of each sensor, of which the filter uses the
        encoders' to notice a dropout); ``torque_command`` (n_w, N m),
        optional: the torque command (for the acceleration compensation);
        ``sensor_errors`` (30, `SensorErrors.to_vector`), read at
        initialization with ``calibration`` ``"ideal"`` or ``"fitted"``;
        ``calibration_seed`` (1, uniform in [0, 1)), read at initialization
        with ``"fitted"``.
    Output ports
        ``estimated_state`` (8): ``[x, y, phi, theta_p, vx, vy, dphi,
        dtheta_p]`` propagated to the current time; ``bias_estimates`` (3):
        ``(b_p, b_q, b_r)`` (rad/s; ``b_r`` fixed); ``covariance`` (5): the
        diagonal of P; ``diagnostics`` (len `DIAGNOSTICS`): steps filtered,
        readings rejected (non-finite), encoder and accelerometer updates
        skipped, bias resets, encoder rows gated, accelerometer readings
        gated (`EkfParameters.accelerometer_gate_probability`); ``filter_state``
        (`EkfCore.layout`): the whole state ``s``, a state output port (its last 8
        entries: the estimate at the next update time, module docstring).  None
        depends on an input (no feedthrough).

    Parameters
    ----------
    params : CmdParameters
    ekf : EkfParameters, optional
    initial_state : array_like (8), optional
        The initial estimate (default zeros: "all states initialised at the
        origin", Fig 4.20).
    calibration : {"given", "ideal", "fitted"}
        Where the filter's sensor calibration comes from (module docstring).
    sensors : SensorModels, optional
        The sensors' models (noise levels, rate, encoder resolution): needed
        by ``"fitted"``.
    """

    def __init__(self, params: CmdParameters | None = None, ekf: EkfParameters | None = None,
                 initial_state=None, calibration: str = "given", sensors=None):
        LeafSystem.__init__(self)
        params = params if params is not None else CmdParameters.prototype()
        ekf = ekf if ekf is not None else EkfParameters()
        self.params, self.ekf = params, ekf
        if calibration not in FILTER_CALIBRATIONS:
            raise ParameterError(f"ekf.calibration: must be one of "
                                 f"{', '.join(FILTER_CALIBRATIONS)}, got {calibration!r}")
        if calibration == "fitted" and sensors is None:
            raise ParameterError("ekf.calibration: 'fitted' needs the sensors' models")
        self.calibration, self.sensor_models = calibration, sensors
        self.core = core = EkfCore(params, ekf)
        self.n_w = n = params.n_w
        self.period = core.period
        self.measurement_layout = measurement_layout(n)
        self._meas_port = self.DeclareVectorInputPort("measurements", self.measurement_layout.size)
        self._torque_port = self.DeclareVectorInputPort("torque_command", n)
        self._errors_port = self.DeclareVectorInputPort("sensor_errors", SensorErrors.SIZE)
        self._seed_port = self.DeclareVectorInputPort("calibration_seed", 1)
        self._index = self.DeclareDiscreteState(core.initial_state(initial_state))
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._bind_update())
        self._declare_outputs()

    def _declare_outputs(self):
        index, L = self._index, self.core.layout

        def calc_estimate(context, output, estimate=_ekf_estimate):   # `EkfCore.estimate`
            estimate(context.get_discrete_state(index).value(), context.get_time(), True,
                     output.get_mutable_value())

        # the logged outputs pick their entries of s with one index array each
        # (`EkfCore.covariance`'s diagonal, `EkfCore.diagnostics`)
        bias = np.array([L.b_p, L.b_q, L.b_r])
        cov = L.P.start + (N_X + 1) * np.arange(N_X)
        diag = np.array([L.steps, L.rejected, L.skip_enc, L.skip_acc, L.resets, L.gated,
                         L.acc_gated])

        def calc_bias(context, output):
            output.SetFromVector(context.get_discrete_state(index).value()[bias])

        def calc_covariance(context, output):
            output.SetFromVector(context.get_discrete_state(index).value()[cov])

        def calc_diagnostics(context, output):
            output.SetFromVector(context.get_discrete_state(index).value()[diag])

        xd = {self.xd_ticket()}
        self._est_port = self.DeclareVectorOutputPort(
            "estimated_state", 8, calc_estimate,
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket()})
        self._bias_port = self.DeclareVectorOutputPort(
            "bias_estimates", 3, calc_bias, prerequisites_of_calc=xd)
        self._cov_port = self.DeclareVectorOutputPort(
            "covariance", N_X, calc_covariance, prerequisites_of_calc=xd)
        self._diag_port = self.DeclareVectorOutputPort(
            "diagnostics", len(DIAGNOSTICS), calc_diagnostics, prerequisites_of_calc=xd)
        self._filter_state_port = self.DeclareStateOutputPort("filter_state", index)
        #: where the logged outputs sit in ``filter_state`` (`EkfEstimator`'s logs)
        self.filter_state_rows = {"bias_estimates": bias, "covariance": cov,
                                  "diagnostics": diag}

    def _on_initialize(self, context, discrete_state):
        # Keep whatever estimate the context was given
        # but forget any held sample; take this run's calibration.
        s = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        self.core.forget_sample(s)
        if self.calibration == "given":
            return
        for port in (self._errors_port,) + ((self._seed_port,) if self.calibration == "fitted"
                                            else ()):
            if not port.HasValue(context):
                raise RuntimeError(f"{self.get_name()}: calibration {self.calibration!r} needs "
                                   f"the input port {port.get_name()!r} connected")
        errors = SensorErrors.from_vector(self._errors_port.Eval(context))
        if self.calibration == "ideal":
            Tg = errors.gyro_correction()
            Ta, ba = errors.accelerometer_correction()
            self.core.set_calibration(s, Tg, Ta, ba, float((Tg @ errors.gyro_initial_bias)[2]))
            return
        from cmd_drake.calibration.simulated import fit_sensor_calibration
        fitted = fit_sensor_calibration(self.sensor_models, errors,
                                        calibration_seed(self._seed_port.Eval(context)[0]),
                                        drawing=self.params)
        self.core.set_calibration(s, fitted.gyro_correction, fitted.accelerometer_correction,
                                  fitted.accelerometer_bias, fitted.b_r,
                                  float(self.params.r_w) / fitted.wheel_radius)
        L = self.core.layout
        s[L.b_p], s[L.b_q] = fitted.initial_bias

    def _bind_update(self):
        """The periodic update as one callback, its ports, arrays and constants
        bound once (no attribute look-ups per step)."""
        core, index = self.core, self._index
        meas, torque = self._meas_port.Eval, OptionalInput(self._torque_port)
        kc, W, no_tau, update = core._kc, core.W, core._no_tau, _ekf_update
        period, pack_for = self.period, core.pack_for   # (it keeps the model of the last k_w)

        def on_update(context, discrete_state):
            # discrete_state holds a copy of the current state: update it in
            # place, one compiled call (`cmd_drake.estimation.kernels.ekf_update`):
            # the command read now is held for the next step, the one read at
            # the previous update was in effect when the held sample was taken
            s = discrete_state.get_mutable_value(index)
            pack = pack_for(s)
            tau, t = torque.read(context), context.get_time()
            if tau is not None:
                update(s, meas(context), tau, True, t, period, kc, W, pack)
            else:
                update(s, meas(context), no_tau, False, t, period, kc, W, pack)
        return on_update

    # -- ports ---------------------------------------------------------------
    def get_measurements_input_port(self):
        return self._meas_port

    def get_torque_command_input_port(self):
        return self._torque_port

    def get_sensor_errors_input_port(self):
        return self._errors_port

    def get_calibration_seed_input_port(self):
        return self._seed_port

    def get_estimated_state_output_port(self):
        return self._est_port

    def get_bias_estimates_output_port(self):
        return self._bias_port

    def get_covariance_output_port(self):
        return self._cov_port

    def get_diagnostics_output_port(self):
        return self._diag_port

    def get_filter_state_output_port(self):
        """The whole filter state ``s`` (a state output port, module docstring)."""
        return self._filter_state_port


def calibration_seed(u: float) -> int:
    """The integer seed (0 .. 2^32 - 1) of the fitted calibration's local
    generator from a uniform draw ``u`` in [0, 1)."""
    return int(float(u) * 2.0 ** 32) % (1 << 32)
