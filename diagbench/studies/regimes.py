"""The minimal detectable sensor bias of a scenario's vehicle and diagnosis, per driving regime.

A regime is steady cornering at one speed and one lateral acceleration
(straight driving for ``a_y = 0``).  For each, one fault-free run of the
scenario (its vehicle, diagnosis method, thresholds, seed) with the manoeuvre
replaced, and the minimal isolated bias of each sensor from its residuals
(:func:`~diagbench.diagnosis.detectability.minimal_detectable_bias`, the
``benchmarks/minimal_detectable_fault.py`` figure for one speed): the bias
isolated at ``quantile`` of the instants after ``start``.  NaN where the
method false-alarms without a fault.
"""
from __future__ import annotations

import math

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.signals import SENSORS
from diagbench.diagnosis.detectability import minimal_detectable_bias

__all__ = ["DEFAULT_AYS", "minimal_detectable_regimes"]

#: lateral accelerations of the default regimes [m/s^2]
DEFAULT_AYS = (0.0, 2.0, 4.0, 6.0, 8.0)


def minimal_detectable_regimes(scenario, ays=DEFAULT_AYS, speed: float | None = None, duration: float = 6.0,
                               start: float = 3.0, quantile: float = 0.95) -> dict:
    """The minimal detectable bias of each sensor in steady cornering at each lateral acceleration.

    Parameters
    ----------
    scenario : Scenario
        Its vehicle, diagnosis and seed are used; its manoeuvre and faults are not.
    ays : sequence of float
        Lateral accelerations [m/s^2], each ``>= 0``.
    speed : float, optional
        Speed [m/s]; default the scenario manoeuvre's speed.
    duration : float
        Length of each run [s].
    start : float
        The first ``start`` seconds (the entry into the turn) are not counted [s].
    quantile : float
        Share of the instants at which the returned bias is isolated.

    Returns
    -------
    dict
        ``speed`` [m/s], ``method``, ``quantile``, ``rows``: one mapping per
        regime with ``ay`` (asked) and ``ay_reached`` (the plant's mean
        ``|a_y|`` after ``start``; less where the tyres saturate) [m/s^2], and
        ``bias`` (sensor -> SI value or None where the method false-alarms).

    Raises
    ------
    ConfigError
        No speed (a manoeuvre without one and no ``speed``), or a negative lateral acceleration.
    """
    from diagbench.simulation.pipeline import simulate

    if speed is None:
        try:
            speed = scenario.maneuver.v0
        except (KeyError, AttributeError):
            raise ConfigError(f"{scenario.source}: maneuver {scenario.maneuver.kind!r} has no speed; "
                              "give the regimes' speed (--speed, e.g. '100 km/h')") from None
    if any(not a >= 0 for a in ays):
        raise ConfigError(f"lateral accelerations of the regimes: expected values >= 0, got {list(ays)}")
    rows = []
    for ay in ays:
        man = {"kind": "straight", "speed": speed} if ay == 0 else \
            {"kind": "steady_state", "speed": speed, "radius": speed * speed / ay}
        r = simulate(scenario.replace(maneuver=man, faults=[], duration=duration), 1)
        bias = {s: minimal_detectable_bias(r, s, quantile, start=start) for s in SENSORS}
        reached = float(np.mean(np.abs(r.true["ay"][:, r.t >= start])))
        rows.append({"ay": float(ay), "ay_reached": reached,
                     "bias": {s: None if math.isnan(b) else b for s, b in bias.items()}})
    return {"speed": float(speed), "method": scenario.diagnosis.method, "quantile": quantile, "rows": rows}
