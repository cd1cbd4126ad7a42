"""Where the linear model stops being valid, measured on a run.

The observers use the linear 3-DOF model; the plant's tyres are nonlinear.
For each ECU step we compare each axle's tyre force with the linear force
``C_alpha * alpha`` for the same slip angle.  The *linear limit* of a run is the
|a_y| at which the larger of the two deviations first exceeds
``tolerance`` (10 % by default).  A false alarm is explained by the |a_y|,
slip angles and tyre-force deviation at the time it was raised.
"""
from __future__ import annotations

import numpy as np

__all__ = ["tyre_force_deviation", "validity_report"]


def tyre_force_deviation(force: np.ndarray, force_linear: np.ndarray, floor: float = 500.0) -> np.ndarray:
    """Relative shortfall of the tyre force below the linear force, ``1 - F / F_lin``.

    Parameters
    ----------
    force : array_like
        Tyre (axle) lateral force [N].
    force_linear : array_like
        Linear force ``C_alpha * alpha`` at the same slip angle [N], same shape.
    floor : float
        Below this ``|F_lin|`` [N] the ratio is not meaningful and the result is 0.

    Returns
    -------
    ndarray
        ``1 - F / F_lin`` (positive: the tyre delivers less than linear), 0
        where ``|F_lin| <= floor``.
    """
    force, force_linear = np.asarray(force, float), np.asarray(force_linear, float)
    big = np.abs(force_linear) > floor
    out = np.zeros_like(force)
    np.divide(force, force_linear, out=out, where=big)
    return np.where(big, 1.0 - out, 0.0)


def _f(x, nd=4):
    return None if x is None else round(float(x), nd)


def validity_report(t, true: dict, metrics: dict, fault_active, tolerance: float = 0.10,
                    peak_margin: float | None = None) -> dict:
    """Validity figures of one run for ``summary.json`` and the report.

    Parameters
    ----------
    t : ndarray (T,)
        ECU times [s], uniformly spaced.
    true : dict
        True plant signals of the run, each (T,): ``ay`` [m/s^2],
        ``slip_front``/``slip_rear`` [rad], ``force_front``/``force_rear`` and
        ``force_front_linear``/``force_rear_linear`` [N].
    metrics : dict
        The run's :func:`~diagbench.diagnosis.metrics.run_metrics` (its ``alarms``).
    fault_active : ndarray (T,) of bool
        True where any fault is active; alarms there are not false alarms.
    tolerance : float
        Tyre-force deviation (fraction, 0.10 = 10 %) that ends the linear region.
    peak_margin : float or None
        Largest fault-free residual / threshold, quoted in the explanation.

    Returns
    -------
    dict
        ``tolerance``, ``max_abs_ay`` [m/s^2], ``max_slip_front_deg``,
        ``max_slip_rear_deg`` [deg], ``max_tyre_force_deviation``,
        ``linear_limit_time`` [s] and ``linear_limit_ay`` [m/s^2] (``None`` if
        never left), ``time_outside_linear_region`` [s], ``false_alarms`` (list
        of dicts), ``peak_fault_free_residual_margin`` and ``explanation`` (text).
    """
    ay = np.abs(true["ay"])
    dev_f = tyre_force_deviation(true["force_front"], true["force_front_linear"])
    dev_r = tyre_force_deviation(true["force_rear"], true["force_rear_linear"])
    dev = np.maximum(dev_f, dev_r)
    beyond = np.flatnonzero(dev > tolerance)
    limit_ay = float(ay[beyond[0]]) if beyond.size else None
    out = {
        "tolerance": tolerance,
        "max_abs_ay": _f(ay.max()),
        "max_slip_front_deg": _f(np.degrees(np.abs(true["slip_front"]).max()), 3),
        "max_slip_rear_deg": _f(np.degrees(np.abs(true["slip_rear"]).max()), 3),
        "max_tyre_force_deviation": _f(dev.max()),
        "linear_limit_time": _f(t[beyond[0]]) if beyond.size else None,
        "linear_limit_ay": _f(limit_ay),
        "time_outside_linear_region": _f(beyond.size * (t[1] - t[0]) if t.size > 1 else 0.0, 3),
        "false_alarms": [],
        "peak_fault_free_residual_margin": _f(peak_margin),
        "explanation": "",
    }
    for a in metrics["alarms"]:
        k = int(np.argmin(np.abs(t - a["time"])))
        if fault_active[k]:
            continue
        out["false_alarms"].append({
            "time": a["time"], "sensor": a["sensor"], "ay": _f(true["ay"][k]),
            "slip_front_deg": _f(np.degrees(true["slip_front"][k]), 3),
            "slip_rear_deg": _f(np.degrees(true["slip_rear"][k]), 3),
            "tyre_force_deviation_front": _f(dev_f[k]), "tyre_force_deviation_rear": _f(dev_r[k]),
        })
    out["explanation"] = _explain(out)
    return out


def _explain(v: dict) -> str:
    if v["linear_limit_ay"] is None:
        lin = (f"The tyres stayed within {v['tolerance']:.0%} of the linear model throughout "
               f"(peak |a_y| {v['max_abs_ay']:.2f} m/s^2, peak slip {v['max_slip_front_deg']:.2f} deg front / "
               f"{v['max_slip_rear_deg']:.2f} deg rear): the run stays in the linear model's valid region.")
    else:
        lin = (f"The linear model leaves its valid region at t = {v['linear_limit_time']:.2f} s, |a_y| = "
               f"{v['linear_limit_ay']:.2f} m/s^2, where a tyre force first falls more than {v['tolerance']:.0%} "
               f"below C_alpha*alpha; the run spends {v['time_outside_linear_region']:.2f} s there (peak |a_y| "
               f"{v['max_abs_ay']:.2f} m/s^2, peak slip {v['max_slip_front_deg']:.2f} deg front / "
               f"{v['max_slip_rear_deg']:.2f} deg rear, tyre force up to {v['max_tyre_force_deviation']:.0%} "
               "below linear).")
    if not v["false_alarms"]:
        m = v.get("peak_fault_free_residual_margin")
        if m is not None:
            lin += (f" The fault-free residuals peak at {m:.0%} of their thresholds, so the model error stays inside "
                    "the diagnosis tolerance and no false alarm is raised.")
        return lin
    fa = v["false_alarms"][0]
    wrong = sum(1 for a in v["false_alarms"] if a["sensor"] != "unknown")
    mis = (f" {wrong} of the {len(v['false_alarms'])} false alarms even match a row of the signature table and "
           "would blame a healthy sensor." if wrong else "")
    first = (lin + f" The first false alarm ({fa['sensor']}) is raised at t = {fa['time']:.2f} s with a_y = "
             f"{fa['ay']:.2f} m/s^2, slip {fa['slip_front_deg']:.2f} deg front / {fa['slip_rear_deg']:.2f} deg rear and "
             f"tyre forces {fa['tyre_force_deviation_front']:.0%} (front) / {fa['tyre_force_deviation_rear']:.0%} (rear) "
             "below the linear model")
    if max(fa["tyre_force_deviation_front"], fa["tyre_force_deviation_rear"]) > v["tolerance"]:
        return (first + ": the observers, built on the linear model, predict more lateral force than the "
                "saturating tyres deliver, and the residuals cross their thresholds without any sensor fault." + mis)
    return (first + f", inside the {v['tolerance']:.0%} the linear model allows: not tyre saturation. The residual "
            "crossed its threshold for another reason: sensor noise or quantisation against a tight threshold, "
            "an observer that amplifies its sensor's noise at this speed, or a model error other than the tyres "
            "(compare the model with a measurement: `diagbench explain`)." + mis)
