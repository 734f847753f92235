"""Campaign specs: a YAML file naming a base scenario and what varies per run.

Example (``diagrams/campaigns/balance_robustness.yaml``)::

    name: balance_robustness
    base: ../balance_ekf.yaml          # the base scenario, relative to this file
    overrides: ["duration=8"]          # --set style overrides of the base
    runs: 1000                         # default run count (--runs N overrides)
    seed: 11                           # the campaign seed: run k draws from (seed, k)
    random_seed: per_run               # the run's sensor seed: drawn per run, or one integer
    initial_state:                     # uniform [low, high] (or one number), replacing the base's
      theta_p: [-0.4, 0.4]
      vy: [-1.0, 1.0]
    mismatch:
      apply_to: plant                  # plant: the physics is drawn, the model-based parts
                                       # assume the nominal; model: the other way round
      relative: {m_p: 0.2, h_p: 0.2}   # factor 1 + U(-r, r) on the nominal value
    vary: {controller.R: [3, 8]}       # any scalar scenario field, uniform
    faults:                            # the EKF's fault kinds with random timing
      - fault: {type: encoder_dropout, duration_s: 0.1}
        probability: 0.3
        start_s: [1.0, 6.0]
    pushes:                            # pushes on the body (cmd_drake.systems.push)
      - probability: 1.0
        time_s: [1.0, 6.0]             # when (a range), ...
        duration_s: 0.1                # how long
        magnitude_n: [10, 20]          # |f| (N), in a direction drawn from direction_rad
        direction_rad: [-3.1416, 3.1416]   # angle of f from the yaw frame's +x (default all)
        # or force_n: [[fx_low, fx_high], [fy_low, fy_high]] (N, yaw frame)
        height_m: null                 # where on the pendulum (null: its CoM; or a range)
        torque_nm: 0                   # yaw torque (N m), a range or one number
    calibrate:                         # each robot identifies itself before its run
      excitation: ../identify_excitation.yaml   # the manoeuvre (a scenario on the EKF)
      retry: ["reference.amplitude_m=0.1"]      # a second, gentler attempt after a fall
    success:
      upright: true                    # a fall is status "fell"
      max: {final_position_error_m: 0.05}   # a bound broken is "limit_violated"
      min: {}
      settle_s: 3.0                    # the *_settled_* metrics are over t >= settle_s
    report:
      plane: [theta_p, vy]             # the heat map's axes (initial-state names)
      worst: 10
      worst_by: final_position_error_m

Every field but ``name`` and ``base`` is optional.  Loading (`load_campaign`)
also loads the base scenario and checks every section against it (a field
that does not exist, a fault on a scenario without the EKF, ...), so a bad
spec fails before anything is created: one line ``<spec>: <field>: <reason>``
(`CampaignError`).
"""

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple, Union

from cmd_drake.errors import CmdError

#: State names for ``initial_state`` (the order of the state vector).
STATE_NAMES = ("x", "y", "phi", "theta_p", "vx", "vy", "dphi", "dtheta_p")

#: CmdParameters fields a mismatch can scale (the scalar physical ones).
MISMATCH_FIELDS = ("r_w", "r_r", "m_p", "m_w", "h_p", "I_pbx", "I_pby", "I_pbz", "I_wx",
                   "I_wyz", "k_vw", "k_vr", "k_rw")

#: Summary numbers a success criterion can bound (those marked ``ekf`` need
#: the EKF; ``min_clearance_m`` a trajectory reference; the velocity errors a
#: velocity reference).
METRICS = ("final_position_error_m", "rms_position_error_m", "final_yaw_error_rad",
           "max_abs_theta_p_rad", "final_abs_theta_p_rad", "max_abs_tau_Nm",
           "saturated_steps", "min_clearance_m", "final_velocity_error_mps",
           "rms_velocity_error_last_third_mps", "rms_theta_p_estimate_error_rad",
           "max_abs_theta_p_estimate_error_rad", "final_position_estimate_error_m",
           "final_yaw_estimate_error_rad", "rms_theta_p_estimate_error_settled_rad",
           "max_abs_theta_p_estimate_error_settled_rad")
EKF_METRICS = ("rms_theta_p_estimate_error_rad", "max_abs_theta_p_estimate_error_rad",
               "final_position_estimate_error_m", "final_yaw_estimate_error_rad",
               "rms_theta_p_estimate_error_settled_rad",
               "max_abs_theta_p_estimate_error_settled_rad")
#: Default ``success.settle_s`` (s): where the ``*_settled_*`` metrics start.
SETTLE_S = 3.0

#: Scenario fields that ``vary`` may not touch (they have their own section).
_OWN_SECTION = {"initial_state": "initial_state", "random_seed": "random_seed",
                "estimator.faults": "faults", "plant": "mismatch", "model": "mismatch"}

_TOP = ("name", "description", "base", "overrides", "runs", "seed", "random_seed",
        "initial_state", "mismatch", "vary", "faults", "pushes", "calibrate", "success",
        "report")


class CampaignError(CmdError, ValueError):
    """A campaign spec, its options or its output folder is invalid (one line)."""


@dataclass(frozen=True)
class Range:
    """A uniform range ``[low, high]`` (``low == high``: a fixed value)."""

    low: float
    high: float

    @property
    def mid(self) -> float:
        return 0.5 * (self.low + self.high)

    def to_json(self):
        return [self.low, self.high]


@dataclass
class Mismatch:
    """``apply_to``: ``plant`` (the drawn parameters are the physics, the
    controller, planner, EKF and compensation assume the base's) or ``model``
    (the physics is the base's, the model-based parts assume the drawn
    ones); ``relative``: field -> r, the factor ``1 + U(-r, r)``."""

    apply_to: str = "plant"
    relative: Dict[str, float] = field(default_factory=dict)


@dataclass
class FaultDraw:
    """A fault template (`cmd_drake.systems.faults.SensorFault` fields but
    ``start_s``) switched on with ``probability``, starting at ``U(start_s)``;
    ``duration_s`` / ``magnitude`` ranges, when given, are drawn too."""

    fault: dict
    probability: float = 1.0
    start_s: Range = Range(0.0, 0.0)
    duration_s: Optional[Range] = None
    magnitude: Optional[Range] = None


@dataclass
class PushDraw:
    """A push (`cmd_drake.systems.push.Push`) switched on with
    ``probability``: its ``time_s``, ``duration_s``, force, ``height_m``
    (None: the pendulum's CoM) and ``torque_nm`` drawn uniformly.  The force
    is either ``force_n`` (ranges of f_x and f_y, yaw frame) or, when
    ``magnitude_n`` is given, ``|f|`` from it in a direction (from +x) drawn
    from ``direction_rad``."""

    probability: float = 1.0
    time_s: Range = Range(0.0, 0.0)
    duration_s: Range = Range(0.1, 0.1)
    force_n: Tuple[Range, Range] = (Range(0.0, 0.0), Range(0.0, 0.0))
    magnitude_n: Optional[Range] = None
    direction_rad: Range = Range(-math.pi, math.pi)
    height_m: Optional[Range] = None
    torque_nm: Range = Range(0.0, 0.0)


@dataclass
class Calibrate:
    """``calibrate:``: before its run each drawn robot runs the scenario
    ``excitation`` (its file's path, resolved, and text) on its own plant, with
    the run's model as the nominal one, sensor errors from a seed derived from
    the run's, and none of the campaign's faults or pushes; it is identified
    from the filter's inputs and estimates (`cmd_drake.calibration.identify`,
    Savitzky-Golay window ``window_s``) and the identified model becomes the
    run's ``model`` (`cmd_drake.campaign.calibrate`).  ``retry``: ``KEY=VALUE``
    overrides of the excitation for a second attempt when the first one
    falls (a gentler manoeuvre; empty: no second attempt)."""

    excitation: str
    excitation_text: str
    window_s: float = 0.01
    retry: List[str] = field(default_factory=list)

    def scenario(self, retry: bool = False):
        """The excitation `Scenario` (with ``retry``: the second attempt's)."""
        from cmd_drake.scenario import load_scenario
        return load_scenario(text=self.excitation_text, base_dir=Path(self.excitation).parent,
                             overrides=list(self.retry) if retry else [])


@dataclass
class Success:
    """``upright``: a fall fails the run; ``max`` / ``min``: metric bounds;
    ``settle_s``: the start of the window of the ``*_settled_*`` metrics
    (the lean-estimate error after the initial transient,
    `cmd_drake.campaign.draws.settled_metrics`)."""

    upright: bool = True
    max: Dict[str, float] = field(default_factory=dict)
    min: Dict[str, float] = field(default_factory=dict)
    settle_s: float = SETTLE_S


@dataclass
class ReportOptions:
    """The spec's ``report:`` section: the plot's ``plane`` (two drawn quantities), how
    many ``worst`` runs to list and the summary entry ``worst_by`` that ranks them."""

    plane: Tuple[str, str] = ("theta_p", "vy")
    worst: int = 10
    worst_by: str = "max_abs_theta_p_rad"


@dataclass
class CampaignSpec:
    """A loaded, checked campaign (module docstring for the fields).

    ``base_text`` is the base scenario file's text, carried to the workers
    with the spec (they need no access to the spec's folder; relative paths
    inside the base scenario, e.g. a ``.trj`` file, are taken from the base
    file's folder, as for ``cmd-drake run``)."""

    name: str
    source: str
    base: str
    base_text: str
    description: str = ""
    overrides: List[str] = field(default_factory=list)
    runs: int = 100
    seed: int = 0
    random_seed: Union[str, int] = "per_run"
    initial_state: Dict[str, Range] = field(default_factory=dict)
    mismatch: Mismatch = field(default_factory=Mismatch)
    vary: Dict[str, Range] = field(default_factory=dict)
    faults: List[FaultDraw] = field(default_factory=list)
    pushes: List[PushDraw] = field(default_factory=list)
    calibrate: Optional[Calibrate] = None
    success: Success = field(default_factory=Success)
    report: ReportOptions = field(default_factory=ReportOptions)

    def results_fields(self) -> dict:
        """Everything that decides a run's record (not ``runs``, ``report``,
        ``description`` or where the files are)."""
        d = asdict(self)
        for k in ("source", "base", "runs", "report", "description", "name"):
            d.pop(k)
        if d["calibrate"] is None:     # a spec without it keeps the identity it had
            d.pop("calibrate")
        else:
            d["calibrate"].pop("excitation")      # where the file is: its text decides
        return d

    def identity(self) -> str:
        """sha256 of `results_fields`: two specs with the same identity give
        the same record for every run index."""
        text = json.dumps(self.results_fields(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def base_scenario(self):
        """The base `Scenario` (the base file with ``overrides``)."""
        from cmd_drake.scenario import load_scenario
        return load_scenario(text=self.base_text, overrides=self.overrides,
                             base_dir=Path(self.base).parent)


# ----------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------
def _one_line(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_mapping(value, where, empty_ok=True) -> dict:
    """``value`` if it is a mapping (None: ``{}`` when ``empty_ok``), else a
    one-line `CampaignError` naming ``where``."""
    if value is None and empty_ok:
        return {}
    if not isinstance(value, dict):
        raise CampaignError(f"{where}: must be a mapping, got {value!r}")
    return value


def check_keys(value: dict, known, where):
    """Raise a one-line `CampaignError` for the first key of ``value`` not in ``known``."""
    for k in value:
        if k not in known:
            raise CampaignError(f"{where}.{k}: unknown field (known: {', '.join(known)})")


def _number(value, where, lo=None, hi=None, lo_open=False, hi_open=False) -> float:
    if not _is_number(value):
        raise CampaignError(f"{where}: must be a finite number, got {value!r}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise CampaignError(f"{where}: must be {'>' if lo_open else '>='} {lo:g}, got {value!r}")
    if hi is not None and (value > hi or (hi_open and value == hi)):
        raise CampaignError(f"{where}: must be {'<' if hi_open else '<='} {hi:g}, got {value!r}")
    return float(value)


def check_integer(value, where, lo=0, hi=None) -> int:
    """``value`` if it is an integer (not a bool) in ``[lo, hi)``, else a one-line
    `CampaignError` naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise CampaignError(f"{where}: must be an integer, got {value!r}")
    if value < lo or (hi is not None and value >= hi):
        raise CampaignError(f"{where}: must be in [{lo}, {hi if hi is not None else 'inf'}), "
                            f"got {value!r}")
    return value


def _range(value, where, lo=None) -> Range:
    """``[low, high]`` or one number."""
    if _is_number(value):
        value = [value, value]
    if not isinstance(value, list) or len(value) != 2:
        raise CampaignError(f"{where}: must be [low, high] or one number, got {value!r}")
    low = _number(value[0], f"{where}[0]", lo=lo)
    high = _number(value[1], f"{where}[1]", lo=lo)
    if low > high:
        raise CampaignError(f"{where}: low must be <= high, got [{low:g}, {high:g}]")
    return Range(low, high)


def _probability(value, where) -> float:
    return _number(value, where, lo=0.0, hi=1.0)


def read_spec_yaml(path):
    """The parsed YAML of the spec file ``path`` (a campaign's or a comparison's).
    Raises `CampaignError` (one line) for a missing file or invalid YAML."""
    from cmd_drake.errors import ScenarioError
    from cmd_drake.fileio import load_yaml
    from cmd_drake.scenario import read_scenario_text
    try:
        text = read_scenario_text(path)
    except ScenarioError as e:
        raise CampaignError(_one_line(e)) from None
    try:
        return load_yaml(text)
    except Exception as e:
        raise CampaignError(f"{path}: not valid YAML ({_one_line(e)})") from None


def load_campaign(path, *, runs: Optional[int] = None) -> CampaignSpec:
    """Load and check a campaign spec (module docstring); ``runs`` overrides
    the spec's.  Raises `CampaignError` (one line, naming the field)."""
    source = str(path)
    raw = read_spec_yaml(path)
    if not isinstance(raw, dict):
        raise CampaignError(f"{source}: the document must be a mapping of campaign fields "
                            f"(at least name and base)")
    try:
        spec = _from_dict(raw, source, Path(path).resolve().parent)
        if runs is not None:
            spec.runs = check_integer(runs, "--runs", lo=1)
        _check_against_base(spec)
    except CampaignError as e:
        message = str(e)
        raise CampaignError(message if message.startswith(("--", source)) else
                            f"{source}: {message}") from None
    return spec


def _from_dict(raw: dict, source: str, folder: Path) -> CampaignSpec:
    check_keys(raw, _TOP, "")
    for key in ("name", "base"):
        if raw.get(key) is None:
            raise CampaignError(f"{key}: missing required field")
    name = raw["name"]
    if not isinstance(name, str) or not name.strip() or any(c in name for c in "/\\"):
        raise CampaignError(f"name: must be a non-empty name without path separators, "
                            f"got {name!r}")
    base = raw["base"]
    if not isinstance(base, str) or not base.strip():
        raise CampaignError(f"base: must be the path of a scenario file, got {base!r}")
    base_path = (folder / base).resolve()
    from cmd_drake.errors import ScenarioError
    from cmd_drake.scenario import read_scenario_text
    try:
        base_text = read_scenario_text(base_path)
    except ScenarioError as e:
        raise CampaignError(f"base: {_one_line(e)}") from None
    description = raw.get("description") or ""
    if not isinstance(description, str):
        raise CampaignError(f"description: must be text, got {description!r}")
    overrides = raw.get("overrides") or []
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise CampaignError(f"overrides: must be a list of KEY=VALUE strings, got {overrides!r}")
    spec = CampaignSpec(name=name, source=source, base=str(base_path), base_text=base_text,
                        description=description, overrides=list(overrides))
    if "runs" in raw:
        spec.runs = check_integer(raw["runs"], "runs", lo=1)
    if "seed" in raw:
        spec.seed = check_integer(raw["seed"], "seed", lo=0, hi=2 ** 63)
    rs = raw.get("random_seed", "per_run")
    if rs != "per_run":
        rs = check_integer(rs, "random_seed", lo=0, hi=2 ** 32) if not isinstance(rs, str) else None
        if rs is None:
            raise CampaignError(f"random_seed: must be per_run or an integer in [0, 2^32), "
                                f"got {raw.get('random_seed')!r}")
    spec.random_seed = rs
    init = check_mapping(raw.get("initial_state"), "initial_state")
    check_keys(init, STATE_NAMES, "initial_state")
    spec.initial_state = {k: _range(v, f"initial_state.{k}") for k, v in init.items()}
    spec.mismatch = _mismatch(check_mapping(raw.get("mismatch"), "mismatch"))
    vary = check_mapping(raw.get("vary"), "vary")
    for k in vary:
        if not isinstance(k, str) or not k.strip():
            raise CampaignError(f"vary: keys must be dotted scenario fields, got {k!r}")
        for prefix, section in _OWN_SECTION.items():
            if k == prefix or k.startswith(prefix + "."):
                raise CampaignError(f"vary.{k}: set it in the {section} section")
    spec.vary = {k: _range(v, f"vary.{k}") for k, v in vary.items()}
    faults = raw.get("faults") or []
    if not isinstance(faults, list):
        raise CampaignError(f"faults: must be a list, got {faults!r}")
    spec.faults = [_fault(f, f"faults[{i}]") for i, f in enumerate(faults)]
    pushes = raw.get("pushes") or []
    if not isinstance(pushes, list):
        raise CampaignError(f"pushes: must be a list, got {pushes!r}")
    spec.pushes = [_push(p, f"pushes[{i}]") for i, p in enumerate(pushes)]
    if raw.get("calibrate") is not None:
        spec.calibrate = _calibrate(raw["calibrate"], folder)
    spec.success = _success(check_mapping(raw.get("success"), "success"))
    spec.report = _report(check_mapping(raw.get("report"), "report"))
    return spec


def _mismatch(raw: dict) -> Mismatch:
    check_keys(raw, ("apply_to", "relative"), "mismatch")
    apply_to = raw.get("apply_to", "plant")
    if apply_to not in ("plant", "model"):
        raise CampaignError(f"mismatch.apply_to: must be plant or model, got {apply_to!r}")
    rel = check_mapping(raw.get("relative"), "mismatch.relative")
    check_keys(rel, MISMATCH_FIELDS, "mismatch.relative")
    return Mismatch(apply_to=apply_to, relative={
        k: _number(v, f"mismatch.relative.{k}", lo=0.0, hi=1.0, hi_open=True)
        for k, v in rel.items()})


def _calibrate(raw, folder: Path) -> Calibrate:
    raw = check_mapping(raw, "calibrate", empty_ok=False)
    check_keys(raw, ("excitation", "window_s", "retry"), "calibrate")
    path = raw.get("excitation")
    if not isinstance(path, str) or not path.strip():
        raise CampaignError(f"calibrate.excitation: must be the path of a scenario file (the "
                            f"excitation manoeuvre, e.g. ../identify_excitation.yaml), got "
                            f"{path!r}")
    from cmd_drake.errors import ScenarioError
    from cmd_drake.scenario import read_scenario_text
    resolved = (folder / path).resolve()
    try:
        text = read_scenario_text(resolved)
    except ScenarioError as e:
        raise CampaignError(f"calibrate.excitation: {_one_line(e)}") from None
    window = _number(raw.get("window_s", 0.01), "calibrate.window_s", lo=0.0, lo_open=True,
                     hi=1.0)
    retry = raw.get("retry") or []
    if not isinstance(retry, list) or not all(isinstance(o, str) for o in retry):
        raise CampaignError(f"calibrate.retry: must be a list of KEY=VALUE strings (overrides "
                            f"of the excitation), got {raw.get('retry')!r}")
    return Calibrate(excitation=str(resolved), excitation_text=text, window_s=window,
                     retry=list(retry))


def _check_calibrate(spec: CampaignSpec, base) -> None:
    """The excitation scenario loads, runs on the EKF with its estimate
    logged at the filter's rate, and has the base's wheels."""
    from cmd_drake.errors import ParameterError, ScenarioError
    try:
        exc = spec.calibrate.scenario()
    except (ScenarioError, ParameterError) as e:
        raise CampaignError(f"calibrate.excitation: {_one_line(e)}") from None
    if spec.calibrate.retry:
        try:
            spec.calibrate.scenario(retry=True)
        except (ScenarioError, ParameterError) as e:
            raise CampaignError(f"calibrate.retry: {_one_line(e)}") from None
    name = Path(spec.calibrate.excitation).name
    from cmd_drake.config.ekf import EkfEstimatorConfig
    if not isinstance(exc.estimator, EkfEstimatorConfig):
        raise CampaignError(f"calibrate.excitation: {name} has no estimator (the "
                            f"identification reads the EKF's inputs: estimator: ekf)")
    if exc.log_rate_hz != exc.estimator.rate_hz:
        raise CampaignError(f"calibrate.excitation: {name} logs at {exc.log_rate_hz:g} Hz, its "
                            f"filter runs at {exc.estimator.rate_hz:g} Hz (the identification "
                            f"needs the filter's rates at the sensor rate: log_rate_hz equal "
                            f"to estimator.rate_hz)")
    if exc.plant.n_w != base.plant.n_w:
        raise CampaignError(f"calibrate.excitation: {name} has {exc.plant.n_w} wheels, the base "
                            f"{base.plant.n_w}")


def _fault(raw, where) -> FaultDraw:
    raw = check_mapping(raw, where, empty_ok=False)
    check_keys(raw, ("fault", "probability", "start_s", "duration_s", "magnitude"), where)
    template = check_mapping(raw.get("fault"), f"{where}.fault", empty_ok=False)
    if "start_s" in template:
        raise CampaignError(f"{where}.fault.start_s: give the range as {where}.start_s")
    if "start_s" not in raw:
        raise CampaignError(f"{where}.start_s: missing (the range the start is drawn from)")
    fd = FaultDraw(fault=dict(template), start_s=_range(raw["start_s"], f"{where}.start_s",
                                                        lo=0.0))
    if "probability" in raw:
        fd.probability = _probability(raw["probability"], f"{where}.probability")
    if raw.get("duration_s") is not None:
        fd.duration_s = _range(raw["duration_s"], f"{where}.duration_s", lo=0.0)
        if fd.duration_s.low <= 0:
            raise CampaignError(f"{where}.duration_s: must be > 0, got {raw['duration_s']!r}")
    if raw.get("magnitude") is not None:
        fd.magnitude = _range(raw["magnitude"], f"{where}.magnitude")
    fd.fault = _fault_template(fd, where)
    return fd


def _fault_template(fd: FaultDraw, where) -> dict:
    """The template loaded as a `SensorFault` (midpoint values) to check it."""
    from cmd_drake.errors import ParameterError, ScenarioError
    from cmd_drake.scenario import load_typed
    from cmd_drake.systems.faults import SensorFault
    trial = dict(fd.fault, start_s=fd.start_s.mid)
    if fd.duration_s is not None:
        trial["duration_s"] = fd.duration_s.mid
    if fd.magnitude is not None:
        trial["magnitude"] = fd.magnitude.mid
    try:
        fault = load_typed(SensorFault, trial, f"{where}.fault", "campaign")
        fault.validate(f"{where}.fault")
    except (ScenarioError, ParameterError) as e:
        message = _one_line(e)
        raise CampaignError(message[len("campaign: "):] if message.startswith("campaign: ")
                            else message) from None
    return fd.fault


_PUSH_FIELDS = ("probability", "time_s", "duration_s", "force_n", "magnitude_n",
                "direction_rad", "height_m", "torque_nm")


def _push(raw, where) -> PushDraw:
    raw = check_mapping(raw, where, empty_ok=False)
    check_keys(raw, _PUSH_FIELDS, where)
    p = PushDraw()
    if "probability" in raw:
        p.probability = _probability(raw["probability"], f"{where}.probability")
    if "time_s" not in raw:
        raise CampaignError(f"{where}.time_s: missing (the range the push time is drawn from)")
    p.time_s = _range(raw["time_s"], f"{where}.time_s", lo=0.0)
    if "duration_s" in raw:
        p.duration_s = _range(raw["duration_s"], f"{where}.duration_s", lo=0.0)
        if p.duration_s.low <= 0:
            raise CampaignError(f"{where}.duration_s: must be > 0, got {raw['duration_s']!r}")
    if "force_n" in raw and "magnitude_n" in raw:
        raise CampaignError(f"{where}: give force_n or magnitude_n (with direction_rad), "
                            f"not both")
    if "direction_rad" in raw and "magnitude_n" not in raw:
        raise CampaignError(f"{where}.direction_rad: needs magnitude_n")
    if "force_n" in raw:
        v = raw["force_n"]
        if not isinstance(v, list) or len(v) != 2:
            raise CampaignError(f"{where}.force_n: must be 2 ranges [f_x, f_y] (N, yaw frame), "
                                f"got {v!r}")
        p.force_n = tuple(_range(r, f"{where}.force_n[{i}]") for i, r in enumerate(v))
    if "magnitude_n" in raw:
        p.magnitude_n = _range(raw["magnitude_n"], f"{where}.magnitude_n", lo=0.0)
        if "direction_rad" in raw:
            p.direction_rad = _range(raw["direction_rad"], f"{where}.direction_rad")
    if raw.get("height_m") is not None:
        p.height_m = _range(raw["height_m"], f"{where}.height_m", lo=0.0)
    if "torque_nm" in raw:
        p.torque_nm = _range(raw["torque_nm"], f"{where}.torque_nm")
    return p


def _success(raw: dict) -> Success:
    check_keys(raw, ("upright", "max", "min", "settle_s"), "success")
    s = Success()
    if "settle_s" in raw:
        s.settle_s = _number(raw["settle_s"], "success.settle_s", lo=0.0)
    if "upright" in raw:
        if not isinstance(raw["upright"], bool):
            raise CampaignError(f"success.upright: must be true or false, got {raw['upright']!r}")
        s.upright = raw["upright"]
    for side in ("max", "min"):
        bounds = check_mapping(raw.get(side), f"success.{side}")
        check_keys(bounds, METRICS, f"success.{side}")
        setattr(s, side, {k: _number(v, f"success.{side}.{k}") for k, v in bounds.items()})
    return s


def _report(raw: dict) -> ReportOptions:
    check_keys(raw, ("plane", "worst", "worst_by"), "report")
    r = ReportOptions()
    if "plane" in raw:
        plane = raw["plane"]
        if not isinstance(plane, list) or len(plane) != 2 or \
                not all(p in STATE_NAMES for p in plane) or plane[0] == plane[1]:
            raise CampaignError(f"report.plane: must be two different state names "
                                f"({', '.join(STATE_NAMES)}), got {plane!r}")
        r.plane = tuple(plane)
    if "worst" in raw:
        r.worst = check_integer(raw["worst"], "report.worst", lo=0, hi=10 ** 6)
    if "worst_by" in raw:
        if raw["worst_by"] not in METRICS:
            raise CampaignError(f"report.worst_by: must be one of {', '.join(METRICS)}, "
                                f"got {raw['worst_by']!r}")
        r.worst_by = raw["worst_by"]
    return r


def _check_against_base(spec: CampaignSpec) -> None:
    """The base loads and every section fits it (one line naming the field)."""
    from cmd_drake.errors import ParameterError, ScenarioError
    from cmd_drake.scenario import override_scenario
    try:
        base = spec.base_scenario()
    except (ScenarioError, ParameterError) as e:
        raise CampaignError(f"base: {_one_line(e)}") from None
    for key, r in spec.vary.items():
        try:
            override_scenario(base, [f"{key}={r.mid!r}"], source="campaign")
        except (ScenarioError, ParameterError) as e:
            message = _one_line(e)
            if message.startswith("campaign: "):
                message = message[len("campaign: "):]
            raise CampaignError(f"vary.{key}: {message}") from None
    if spec.faults and base.estimator is None:
        raise CampaignError("faults: the base scenario has no estimator (sensor faults need "
                            "estimator: ekf)")
    for i, f in enumerate(spec.faults):
        channels = f.fault.get("channels") or []
        from cmd_drake.systems.faults import SENSORS
        kind = f.fault.get("type")
        sensor = {"encoder_dropout": "encoders", "gyro_bias_step": "gyroscope",
                  "accelerometer_vibration": "accelerometer"}.get(kind, f.fault.get("sensor"))
        size = base.plant.n_w if sensor == SENSORS[0] else 3
        for c in channels:
            if c >= size:
                raise CampaignError(f"faults[{i}].fault.channels: index {c} out of range for "
                                    f"{sensor} ({size} channels)")
    for side in ("max", "min"):
        for k in getattr(spec.success, side):
            if k in EKF_METRICS and base.estimator is None:
                raise CampaignError(f"success.{side}.{k}: needs the EKF (the base scenario "
                                    f"has estimator: none)")
    _check_pushes(spec, base)
    if spec.calibrate is not None:
        _check_calibrate(spec, base)
    settled = [k for side in ("max", "min") for k in getattr(spec.success, side)
               if "_settled_" in k]
    if settled and spec.success.settle_s >= base.duration:
        raise CampaignError(f"success.settle_s: must be below the base's duration "
                            f"({base.duration:g} s) to judge {settled[0]}, "
                            f"got {spec.success.settle_s:g}")
    limit = base.upright_limit_rad
    r = spec.initial_state.get("theta_p")
    if r is not None and max(abs(r.low), abs(r.high)) >= limit:
        raise CampaignError(f"initial_state.theta_p: the range reaches the base's "
                            f"upright_limit_rad = {limit:g}")


def _check_pushes(spec: CampaignSpec, base) -> None:
    """Every drawn push acts within the run, and no two can overlap (a
    scenario's pushes may not: `cmd_drake.systems.push.validate_pushes`)."""
    windows = list(base.pushes and [(p.time_s, p.end_s) for p in base.pushes] or [])
    for i, p in enumerate(spec.pushes):
        if p.time_s.low >= base.duration:
            raise CampaignError(f"pushes[{i}].time_s: starts at or after the base's duration "
                                f"({base.duration:g} s): the push would never act")
        lo, hi = p.time_s.low, p.time_s.high + p.duration_s.high
        for j, (a, b) in enumerate(windows):
            if lo < b and a < hi:
                other = f"pushes[{j - len(base.pushes)}]" if j >= len(base.pushes) else \
                    f"the base's pushes[{j}]"
                raise CampaignError(f"pushes[{i}]: its window [{lo:g}, {hi:g}) s can overlap "
                                    f"{other}'s (pushes may not overlap)")
        windows.append((lo, hi))
