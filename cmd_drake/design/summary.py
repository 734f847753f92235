"""The numbers of thesis 3.3 in one dictionary (``design.json``).

Every key is defined in docs/api/guide/design.md; ``thesis``
holds the printed value next to ours, and ``friction`` names the friction
variant the power numbers use (docs/api/guide/conventions.md,
"Where the thesis text and the author's code disagree", item 1).
"""

import math

from cmd_drake.design import acceleration as _acc, power as _pow, sets as _sets

#: The motors of Figs 3.7 (label -> (K_t, R)).
THESIS_MOTORS = {"Kt 0.037, R 0.61": (0.037, 0.61), "Kt 0.01, R 1.2": (0.01, 1.2)}

#: What the thesis prints (3.3.1-3.3.7).
THESIS_VALUES = {
    "best_accel_roller_angle_deg": {"3: a,-a,a": 14.0, "3: a,a,-a": 14.0,
                                    "4: a,-a,a,-a": 15.5, "4: a,-a,-a,a": 15.5},
    "best_power_roller_angle_deg": {"Kt 0.037, R 0.61": 74.0, "Kt 0.01, R 1.2": 65.0},
    "equal_power_roller_angle_deg": 56.0,
    "ordering_dvx_gain_percent": 3.7,
    "central_wheel_gain_percent": 6.3,
    "three_wheel_power_angle_gap_deg": 10.0,
    "three_wheel_bx_power_saving_percent": 45.0,
}

EX = (1.0, 0.0, 0.0, 0.0)


def design_summary(base=None) -> dict:
    """The 3.3 numbers for the base parameters (default: the prototype)."""
    from cmd_drake.params import CmdParameters
    base = base if base is not None else CmdParameters.prototype()
    deg = math.degrees
    out = {}
    out["best_accel_roller_angle_deg"] = {
        k: deg(_acc.best_accel_angle(s, base)) for k, s in _acc.ORDERINGS.items()}
    s4 = _acc.ORDERINGS["4: a,-a,-a,a"]
    out["best_power_roller_angle_deg"] = {
        k: deg(_pow.best_power_angle(s4, K, R, base)) for k, (K, R) in THESIS_MOTORS.items()}
    out["equal_power_roller_angle_deg"] = deg(_pow.equal_power_angle(s4, 0.037, 0.61, base))
    out["ordering_dvx_gain_percent"] = _acc.ordering_dvx_gain_percent(base)
    out["central_wheel_gain_percent"] = _acc.central_wheel_gain_percent(base)
    a4 = _acc.best_accel_angle(s4, base)
    out["equal_dvx_spread_at_best_angle"] = {
        k: _acc.equal_dvx_spread(s, _acc.best_accel_angle(s, base), base)
        for k, s in _acc.ORDERINGS.items()}
    s1, s2 = _acc.ORDERINGS["3: a,-a,a"], _acc.ORDERINGS["3: a,a,-a"]
    b1 = _pow.best_power_angle_along(s1, 0.037, 0.61, EX, base)
    b2 = _pow.best_power_angle_along(s2, 0.037, 0.61, EX, base)
    out["three_wheel_bx_power_roller_angle_deg"] = {"3: a,-a,a": deg(b1), "3: a,a,-a": deg(b2)}
    out["three_wheel_power_angle_gap_deg"] = abs(deg(b1) - deg(b2))
    out["three_wheel_bx_power_saving_percent"] = 100.0 * (
        1.0 - _pow.power_along(s1, b1, 0.037, 0.61, EX, base)
        / _pow.power_along(s2, b2, 0.037, 0.61, EX, base))
    tau_max = base.motor.controller_torque_limit
    out["accel_set_volume"] = _sets.set_volumes(base, tau_max)
    out["accel_set_volume_at"] = {"alpha": list(base.alpha), "l": list(base.l),
                                  "torque_limit_Nm": tau_max,
                                  "unit": "(m s^-2)^2 rad s^-2"}
    out["best_accel_four_wheel_dvx_per_Nm"] = _acc.total_dvx(s4, a4, base)
    out["friction"] = "text (roller self-friction)" if base.roller_self_friction else \
        "code (no roller self-friction)"
    out["pendulum_inertia"] = base.pendulum_inertia
    out["three_wheel_l"] = [-_acc.THREE_WHEEL_D, 0.0, _acc.THREE_WHEEL_D]
    # Sensitivity: one tenth of the code's roller friction k_vr reproduces the
    # thesis' power optima (docs/api/guide/design.md); reported, not the default.
    low = base.replace(k_vr=base.k_vr / 10.0)
    out["power_with_k_vr_over_10"] = {
        "k_vr": low.k_vr,
        "best_power_roller_angle_deg": {
            k: deg(_pow.best_power_angle(s4, K, R, low)) for k, (K, R) in THESIS_MOTORS.items()},
        "equal_power_roller_angle_deg": deg(_pow.equal_power_angle(s4, 0.037, 0.61, low)),
    }
    out["thesis"] = THESIS_VALUES
    return out
