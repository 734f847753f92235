"""Sensor faults, typed and scheduled in time.

A scenario switches faults on in its estimator section::

    estimator:
      type: ekf
      faults:
        - {type: encoder_dropout, start_s: 3.0, duration_s: 0.1}
        - {type: gyro_bias_step, start_s: 4.0, magnitude: 0.05, axis: 0}
        - {type: accelerometer_vibration, start_s: 5.0, duration_s: 1.0, magnitude: 5.0}
        - {type: stuck, sensor: accelerometer, start_s: 6.0, duration_s: 0.2}
        - {type: non_finite, sensor: gyroscope, start_s: 7.0, duration_s: 0.005, value: nan}

Every fault acts on the readings the sensors produce (`SensorFault.type`),
not on the filter, and is active for ``start_s <= t < start_s + duration_s``
(``duration_s: .inf``: to the end):

``encoder_dropout``
    The encoders deliver no new data: the held angles and their time stamp
    (output ``reading_times[0]`` of the sensors) stay those of the last good
    sample, as on a bus whose encoder frames stop arriving.  A filter that
    read the held angles as fresh would see a zero increment, i.e. "the
    wheels stopped"; `cmd_drake.estimation.ekf` checks the time stamp instead.
``gyro_bias_step``
    ``magnitude`` (rad/s) is added to the gyro's bias about ``axis``
    (0, 1, 2 = p_x, p_y, p_z) from ``start_s`` on (the true bias output
    includes it; ``duration_s`` defaults to the end of the run).
``accelerometer_vibration``
    Bursts of white vibration: during ``[start_s, start_s + duration_s)``,
    within each ``burst_period_s`` the first ``burst_s`` seconds add
    ``N(0, magnitude^2)`` (m/s^2) to the ``channels`` (default all three).
    The normals are the sensors' ``vibration`` noise channels, drawn in the
    Context like all their noise (`cmd_drake.systems.sensor_suite`) and
    used by nothing else, so a fault leaves the other noise untouched.
``stuck``
    ``sensor`` (encoders, gyroscope or accelerometer) repeats its last value
    on ``channels`` (default all), still time-stamped as new: the hardware
    does not know it is stuck.
``non_finite``
    ``sensor``'s ``channels`` read ``value`` (``nan``, ``inf`` or ``-inf``).

A faulted sample never changes the sensors' noise or bias random walk (the
noise is drawn first, the fault applied after), so a run with a fault and one
without share every other sample exactly.

What the filter does with each is in `cmd_drake.estimation.ekf` (and
tests/test_faults.py).  One limit: a bias step about p_z (``axis: 2``) is
not observable (4.6: ``b_r`` is fixed), so the heading drifts at the step's
rate and the dead reckoning with it (0.05 rad/s on balance.yaml: 42 mm of
position-estimate error 8 s later; the pitch estimate is unaffected).

`FaultSchedule` is the pure, per-sample implementation used by
`cmd_drake.systems.sensor_suite.SensorSuite`.
"""

import math
from dataclasses import dataclass, field
from functools import partial
from typing import List, Optional

import numpy as np

from cmd_drake.errors import ParameterError
from cmd_drake.validation import count, finite_number, real_number

#: ``SensorFault.type`` choices.
FAULT_TYPES = ("encoder_dropout", "gyro_bias_step", "accelerometer_vibration", "stuck",
               "non_finite")
#: ``SensorFault.sensor`` choices (``stuck``, ``non_finite``), index = reading group.
SENSORS = ("encoders", "gyroscope", "accelerometer")
_NON_FINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}
_number = partial(finite_number, error=ParameterError)


@dataclass
class SensorFault:
    """One fault of the readings (module docstring).

    Attributes
    ----------
    type : str
        One of `FAULT_TYPES`.
    start_s : float
        When it starts (s, simulated time).
    duration_s : float or None
        How long it lasts (s; ``.inf``: to the end).  None: the type's
        default, 0.1 s (an encoder dropout) except for
        ``gyro_bias_step`` (to the end).
    sensor : str
        ``stuck`` and ``non_finite``: which sensor (`SENSORS`).  Ignored by
        the other types, whose sensor is in their name.
    channels : list of int
        Which elements (encoder index 0..n_w-1, or axis 0..2); empty: all.
    magnitude : float
        ``gyro_bias_step``: the step (rad/s, default 0.05);
        ``accelerometer_vibration``: the burst noise std (m/s^2, default 5).
    axis : int
        ``gyro_bias_step``: the gyro axis (0 = p_x, the pitch axis).
    burst_s, burst_period_s : float
        ``accelerometer_vibration``: burst length and repetition (s).
    value : str
        ``non_finite``: ``nan``, ``inf`` or ``-inf``.
    """

    type: str = "encoder_dropout"
    start_s: float = 0.0
    duration_s: Optional[float] = None
    sensor: str = ""
    channels: List[int] = field(default_factory=list)
    magnitude: Optional[float] = None
    axis: int = 0
    burst_s: float = 0.05
    burst_period_s: float = 0.2
    value: str = "nan"

    def __post_init__(self):
        self.validate()

    @property
    def sensor_index(self) -> int:
        """Index in `SENSORS` of the sensor this fault acts on."""
        if self.type == "encoder_dropout":
            return 0
        if self.type == "gyro_bias_step":
            return 1
        if self.type == "accelerometer_vibration":
            return 2
        return SENSORS.index(self.sensor)

    @property
    def duration(self) -> float:
        """``duration_s`` with the type's default."""
        if self.duration_s is not None:
            return float(self.duration_s)
        return math.inf if self.type == "gyro_bias_step" else 0.1

    @property
    def amount(self) -> float:
        """``magnitude`` with the type's default (0.05 rad/s, 5 m/s^2, else 0)."""
        if self.magnitude is not None:
            return float(self.magnitude)
        return {"gyro_bias_step": 0.05, "accelerometer_vibration": 5.0}.get(self.type, 0.0)

    def validate(self, where: str = "fault") -> None:
        if self.type not in FAULT_TYPES:
            raise ParameterError(f"{where}.type: must be one of {', '.join(FAULT_TYPES)}, "
                                 f"got {self.type!r}")
        _number(f"{where}.start_s", self.start_s, nonnegative=True)
        if self.duration_s is not None:    # .inf: to the end of the run
            real_number(f"{where}.duration_s", self.duration_s, positive=True,
                        error=ParameterError)
        if self.type in ("stuck", "non_finite") and self.sensor not in SENSORS:
            raise ParameterError(f"{where}.sensor: {self.type} needs one of "
                                 f"{', '.join(SENSORS)}, got {self.sensor!r}")
        if self.magnitude is not None:
            _number(f"{where}.magnitude", self.magnitude,
                    nonnegative=self.type == "accelerometer_vibration")
        for i, c in enumerate(self.channels):
            count(f"{where}.channels[{i}]", c, error=ParameterError)
        if isinstance(self.axis, bool) or self.axis not in (0, 1, 2):
            raise ParameterError(f"{where}.axis: must be 0, 1 or 2, got {self.axis!r}")
        _number(f"{where}.burst_s", self.burst_s, positive=True)
        _number(f"{where}.burst_period_s", self.burst_period_s, positive=True)
        if self.burst_s > self.burst_period_s:
            raise ParameterError(f"{where}.burst_s: must be <= burst_period_s, "
                                 f"got {self.burst_s} > {self.burst_period_s}")
        if self.value not in _NON_FINITE:
            raise ParameterError(f"{where}.value: must be nan, inf or -inf, got {self.value!r}")

    def active(self, t: float) -> bool:
        """True while the fault acts at time ``t``."""
        return self.start_s <= t < self.start_s + self.duration


def validate_faults(faults, n_w: int, where: str = "estimator.faults") -> None:
    """Validate a list of `SensorFault` for ``n_w`` wheels (channel ranges)."""
    if not isinstance(faults, (list, tuple)):
        raise ParameterError(f"{where}: must be a list of faults, got {faults!r}")
    for i, f in enumerate(faults):
        w = f"{where}[{i}]"
        if not isinstance(f, SensorFault):
            raise ParameterError(f"{w}: must be a SensorFault, got {type(f).__name__}")
        f.validate(w)
        size = n_w if f.sensor_index == 0 else 3
        for c in f.channels:
            if c >= size:
                raise ParameterError(f"{w}.channels: index {c} out of range for "
                                     f"{SENSORS[f.sensor_index]} ({size} channels)")


class FaultSchedule:
    """The faults of one run, applied sample by sample (pure numpy).

    Parameters
    ----------
    faults : list of SensorFault
    n_w : int
        Wheel count (the encoder channel count).

    Notes
    -----
    `apply` is called once per sample, after the fault-free readings are
    formed and before they are stored; with no fault active it costs one
    comparison per fault (nothing with an empty list: check `empty`).
    """

    def __init__(self, faults, n_w: int):
        faults = list(faults or [])
        validate_faults(faults, n_w)
        self.faults = faults
        self.n_w = n_w
        self.empty = not faults
        sizes = (n_w, 3, 3)
        self._channels = [np.asarray(f.channels, dtype=int) if f.channels
                          else np.arange(sizes[f.sensor_index]) for f in faults]
        self._windows = [(float(f.start_s), float(f.start_s) + f.duration) for f in faults]

    def any_active(self, t: float) -> bool:
        """True when some fault acts at ``t`` (outside every window a sample is
        the fault-free one: the sensor suite then takes its fast path)."""
        for t0, t1 in self._windows:
            if t0 <= t < t1:
                return True
        return False

    def bias_step(self, t: float) -> np.ndarray | None:
        """The gyro bias added by active ``gyro_bias_step`` faults at ``t``
        (3), or None when there is none."""
        out = None
        for f, (t0, t1) in zip(self.faults, self._windows):
            if f.type == "gyro_bias_step" and t0 <= t < t1:
                if out is None:
                    out = np.zeros(3)
                out[f.axis] += f.amount
        return out

    def apply(self, t: float, readings, previous, vibration=(0.0, 0.0, 0.0)) -> bool:
        """Apply the faults active at ``t`` in place.

        Parameters
        ----------
        t : float
            Sample time.
        readings : tuple of 3 ndarray
            The new ``(encoders, gyro, accelerometer)`` readings (modified in
            place); the gyro already includes `bias_step`.
        previous : tuple of 3 ndarray
            The readings held from the previous sample (for ``stuck`` and
            ``encoder_dropout``).
        vibration : sequence of 3 float
            Standard normals for ``accelerometer_vibration`` (one per
            accelerometer axis, shared by all such faults).

        Returns
        -------
        bool
            False when the encoders delivered no new data (a dropout): the
            caller keeps their time stamp.
        """
        fresh = True
        for i, (f, (t0, t1)) in enumerate(zip(self.faults, self._windows)):
            if not t0 <= t < t1:
                continue
            k = f.sensor_index
            ch = self._channels[i]
            if f.type == "encoder_dropout":
                readings[0][:] = previous[0]
                fresh = False
            elif f.type == "stuck":
                readings[k][ch] = previous[k][ch]
            elif f.type == "non_finite":
                readings[k][ch] = _NON_FINITE[f.value]
            elif f.type == "accelerometer_vibration":
                if (t - t0) % f.burst_period_s < f.burst_s:
                    readings[2][ch] += f.amount * np.asarray(vibration, dtype=float)[ch]
        return fresh
