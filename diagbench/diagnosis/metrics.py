"""Diagnosis metrics of one run: alarms, detection delay, isolation, false alarms.

Definitions (the ``summary.json`` contract):

* an *alarm* is raised each time the decision changes to a state other than
  ``none``; it is listed with its time, the decided ``sensor`` and the residual
  ``sums`` at that step;
* ``first_alarm_time``: the first alarm's time, or null;
* ``detection_delay``: the first alarm at or after the (earliest) fault start
  minus that start, or null;
* ``isolated_sensor``: the first decision other than ``none``/``unknown`` at or
  after the fault start, or null;
* ``isolation_correct``: ``isolated_sensor`` equals the faulty sensor (null
  without faults);
* ``false_alarm``: an alarm was raised while no fault was active.
"""
from __future__ import annotations

import numpy as np

from diagbench.diagnosis.residuals import DECISIONS, SENSORS

__all__ = ["run_metrics"]

_NONE, _UNKNOWN = DECISIONS.index("none"), DECISIONS.index("unknown")


def _r(x, nd: int = 6):
    return None if x is None else round(float(x), nd)


def run_metrics(t: np.ndarray, decision: np.ndarray, sums: dict, faults: list, fault_active: np.ndarray,
                max_lateral_accel: float) -> dict:
    """Metrics of one run (definitions in the module docstring).

    Parameters
    ----------
    t : ndarray (T,)
        ECU times [s].
    decision : ndarray (T,) of int
        Decision codes, indices into :data:`~diagbench.diagnosis.residuals.DECISIONS`.
    sums : dict
        Sensor name -> (T,) residual sums (for every sensor of
        :data:`~diagbench.diagnosis.residuals.SENSORS`).
    faults : list of Fault
        Injected faults (only ``sensor`` and ``start`` are used); empty if none.
    fault_active : ndarray (T,) of bool
        True where any fault is active.
    max_lateral_accel : float
        Peak |a_y| of the plant [m/s^2], copied into the result.

    Returns
    -------
    dict
        ``alarms`` (list of ``{time, sensor, sums}``), ``first_alarm_time``,
        ``detection_delay`` [s], ``isolated_sensor``, ``isolation_correct``,
        ``false_alarm`` and ``max_lateral_accel``; times rounded to 1e-6 s,
        ``None`` where undefined.
    """
    prev = np.concatenate([[_NONE], decision[:-1]])
    raised = np.flatnonzero((decision != prev) & (decision != _NONE))
    alarms = [
        {"time": _r(t[k]), "sensor": DECISIONS[decision[k]], "sums": {s: int(sums[s][k]) for s in SENSORS}}
        for k in raised
    ]
    first_alarm = _r(t[raised[0]]) if raised.size else None
    false_alarm = bool(np.any(~fault_active[raised])) if raised.size else False
    detection_delay = isolated = correct = None
    if faults:
        start = min(f.start for f in faults)
        # a decision is sampled at the ECU tick; allow for float round-off of the tick times
        after = t >= start - 1e-9
        hits = raised[after[raised]]
        if hits.size:
            detection_delay = _r(max(t[hits[0]] - start, 0.0))
        iso = np.flatnonzero(after & (decision != _NONE) & (decision != _UNKNOWN))
        if iso.size:
            isolated = DECISIONS[decision[iso[0]]]
        faulty = sorted({f.sensor for f in faults})
        correct = isolated is not None and isolated in faulty
    return {
        "alarms": alarms,
        "first_alarm_time": first_alarm,
        "detection_delay": detection_delay,
        "isolated_sensor": isolated,
        "isolation_correct": correct,
        "false_alarm": false_alarm,
        "max_lateral_accel": _r(max_lateral_accel, 4),
    }
