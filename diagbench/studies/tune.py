"""Threshold tuning from a sweep: false-alarm rates, detection curves, recommended thresholds.

No run is simulated again: residual values do not depend on thresholds, so
each run's reduced residuals (:mod:`~diagbench.studies.batches`) answer
every threshold at once.  The statistics are in :mod:`~diagbench.studies.confidence`,
the detection curves in :mod:`~diagbench.studies.detection`.  Definitions:

* A fault-free run raises a false alarm on sensor ``s`` at threshold ``thr``
  when the fault-free peak of one of its two residuals exceeds ``thr``; on the
  system when any sensor does (exact for fault-free runs: the decision leaves
  ``none`` as soon as one residual bit is set).
* Per-run false-alarm probability ``p = k / n`` (``k`` of ``n`` fault-free runs),
  with a two-sided Clopper-Pearson interval at ``confidence`` and the
  one-sided upper bound at ``confidence`` (what a demonstration uses).  The rate per
  hour of fault-free driving is ``-ln(1 - p) / T`` (``T`` = mean fault-free
  run length; a Poisson process), for the estimate and both bounds.
* Recommended thresholds: each sensor's threshold at its ``k+1``-th largest
  fault-free peak, for the largest ``k`` whose *system* false-alarm upper
  bound is at most the target (:func:`recommend_threshold`), rounded up to 3
  significant digits in the sensor's unit.  When even zero false alarms in
  ``n`` runs cannot show the target (too few runs: about ``3 / p`` are needed
  at 95 %), they are the largest fault-free peaks, flagged ``demonstrated:
  false`` with the number of fault-free runs that would do.
* A fault on sensor ``s`` is detected within ``d`` at threshold ``thr`` when
  one of ``s``'s residuals exceeds ``thr`` at an ECU step no later than
  ``start + d``; it is isolated when both do (its signature row).
"""
from __future__ import annotations

import math

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.diagnosis.residuals import SUMS
from diagbench.diagnosis.adaptive import ROBUST_FIELDS
from diagbench.diagnosis.methods import METHODS, evaluator_of
from diagbench.core.signals import DISPLAY_UNITS, SENSORS
from diagbench.studies.batches import RESIDUAL_NAMES
from diagbench.studies.confidence import clopper_pearson, per_run_probability, rate_per_hour, upper_bound
from diagbench.studies.detection import detection_curves, first_onset

__all__ = ["recommend_threshold", "check_tunable", "tune", "false_alarms_by",
           "threshold_units", "base_thresholds", "GRID_POINTS", "K_SIGMA_MIN"]

GRID_POINTS = 120
#: the smallest k_sigma_<sensor> a scenario accepts (from :data:`diagbench.diagnosis.adaptive.ROBUST_FIELDS`)
K_SIGMA_MIN = ROBUST_FIELDS["k_sigma_ay"].minimum


def recommend_threshold(peaks, p_max: float, confidence: float = 0.95) -> dict:
    """Smallest thresholds whose false-alarm upper bound is at most ``p_max``.

    One threshold per column (sensor); the family searched puts each
    sensor's threshold at its ``k+1``-th largest fault-free peak (``k`` false
    alarms per sensor), and a run alarms when any sensor's peak exceeds its
    threshold.  The largest ``k`` whose one-sided Clopper-Pearson upper bound
    of the alarming runs is at most ``p_max`` is taken.

    Parameters
    ----------
    peaks : (n,) or (n, m) array
        Fault-free peak of each statistic (column) in each fault-free run.
    p_max : float
        Largest acceptable false-alarm probability per run.
    confidence : float
        Level of the upper bound.

    Returns
    -------
    dict
        ``thresholds`` (m,) list, ``false_alarm_runs`` (runs alarming at
        them), ``runs``, ``demonstrated`` and ``runs_needed`` (fault-free runs
        that would demonstrate ``p_max`` with no false alarm; None when
        demonstrated).  When not demonstrated the thresholds are the largest peaks.

    Raises
    ------
    ConfigError
        No fault-free run.
    """
    P = np.asarray(peaks, dtype=float)
    P = P[:, None] if P.ndim == 1 else P
    n = P.shape[0]
    if n == 0:
        raise ConfigError("tune: the study has no fault-free run: add none to the fault.sensor choices")
    S = -np.sort(-P, axis=0)

    def alarms(k):
        return int(np.sum(np.any(P > S[k], axis=1)))

    need = math.ceil(math.log(1 - confidence) / math.log1p(-p_max))
    if upper_bound(alarms(0), n, confidence) > p_max:
        return {"thresholds": S[0].tolist(), "false_alarm_runs": alarms(0), "runs": n, "demonstrated": False,
                "runs_needed": need}
    lo, hi = 0, n - 1  # upper_bound(alarms(k)) is non-decreasing in k: bisect for the last k that passes
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if upper_bound(alarms(mid), n, confidence) <= p_max:
            lo = mid
        else:
            hi = mid - 1
    return {"thresholds": S[lo].tolist(), "false_alarm_runs": alarms(lo), "runs": n, "demonstrated": True,
            "runs_needed": None}


def _round_up(value_si: float, unit_scale):
    unit, scale = unit_scale
    v = value_si / scale
    if v <= 0:
        return 0.0, unit
    e = math.floor(math.log10(v)) - 2
    return float(f"{math.ceil(v / 10.0 ** e - 1e-9) * 10.0 ** e:.12g}"), unit


def _method(study) -> str:
    return getattr(study.base.diagnosis, "method", "paper")


def check_tunable(study) -> None:
    """Refuse a study whose diagnosis ``tune`` cannot tune (before any run is simulated).

    Both methods are tunable: the paper's fixed thresholds, and the robust
    method's ``k_sigma_<sensor>`` (a sweep of the robust method keeps each
    residual's score ``(|r| - floor) / std``, which crosses ``k`` exactly when
    the residual crosses its adaptive limit).

    Parameters
    ----------
    study : Study

    Raises
    ------
    ConfigError
        A diagnosis method other than ``paper`` and ``robust``.
    """
    method = _method(study)
    if method not in tuple(METHODS):
        raise ConfigError(f"{study.source}: tune knows the methods paper and robust, not '{method}'")


def threshold_units(study) -> dict:
    """Sensor -> (unit text, SI per unit) of the quantity ``tune`` recommends.

    The paper's thresholds in :data:`~diagbench.core.signals.DISPLAY_UNITS` (ASCII); the robust method's
    ``k_sigma`` in standard deviations (``sigma``, dimensionless).

    Parameters
    ----------
    study : Study

    Returns
    -------
    dict
    """
    if _method(study) == "robust":
        return {s: ("sigma", 1.0) for s in SENSORS}
    return {s: (DISPLAY_UNITS[s].ascii, DISPLAY_UNITS[s].to_si) for s in SENSORS}


def base_thresholds(study) -> dict:
    """Sensor -> the base scenario's value of what ``tune`` recommends (SI threshold, or robust k_sigma).

    Parameters
    ----------
    study : Study

    Returns
    -------
    dict
    """
    d = study.base.diagnosis
    if _method(study) == "robust":
        return dict(evaluator_of(d).k)
    return dict(d.thresholds)


def tune(data, study, false_alarm_rate: float | None = None, confidence: float | None = None,
         detect_within: float | None = None, detection_probability: float | None = None) -> dict:
    """Analyse a sweep: everything ``tune.json`` holds.

    Parameters
    ----------
    data : SweepData
        From :func:`~diagbench.studies.load_sweep`.
    study : Study
        The study that produced it (targets default to its ``tune`` section).
    false_alarm_rate : float, optional
        Target false alarms per second of fault-free driving (SI; ``0.1 /h`` = 2.78e-5).
    confidence : float, optional
    detect_within : float, optional
        Detection deadline after the fault start [s].
    detection_probability : float, optional
        Probability that defines the minimal detectable fault.

    Returns
    -------
    dict
        ``target``; ``demonstrated``, ``runs_needed``; ``recommended.<sensor>``
        (``threshold`` SI, ``value`` and ``unit`` as written in
        ``thresholds.yaml``, ``false_alarm_runs``, ``probability``,
        ``rate_per_hour``, ``ci_per_hour``, ``upper_bound_per_hour``);
        ``system`` and ``baseline`` (the same for any residual, at the
        recommended and at the base scenario's thresholds);
        ``sensors.<sensor>``: ``thresholds`` (grid, SI), ``false_alarm_probability``
        and ``false_alarm_rate_per_hour`` on it, ``detection`` (per fault kind and
        magnitude: ``probability_within`` and ``median_delay`` on the grid),
        ``at_recommended`` (per kind and magnitude: ``detected_within``,
        ``probability``, ``ci``, ``isolated_within``, ``median_delay``,
        ``p90_delay``), ``minimal_detectable`` (kind -> magnitude or None);
        ``residuals.<name>.false_alarm_probability`` on its sensor's grid;
        ``false_alarms_by.<column>.<baseline|recommended>`` (:func:`false_alarms_by`).
        SI values, rates per hour.

    Notes
    -----
    For a study of the robust method every "threshold" above is a sensor's
    ``k_sigma`` (dimensionless; ``unit`` ``sigma``) and the residual values are
    scores ``(|r| - floor) / std`` (:mod:`~diagbench.studies.batches`): the
    recommendation is written as ``diagnosis.robust.k_sigma_<sensor>``, raised
    to the smallest accepted value (1) where the runs would allow less
    (``raised_to_minimum``).  ``method`` and ``threshold_units`` say which.

    Raises
    ------
    ConfigError
        No fault-free run, or a deadline beyond the stored horizon.
    """
    check_tunable(study)
    cfg = _targets(study, data.det.shape[1], false_alarm_rate=false_alarm_rate, confidence=confidence,
                   detect_within=detect_within, detection_probability=detection_probability)
    conf = cfg["confidence"]
    rate = study.base.diagnosis.ecu_rate
    sensor_col = data.column("fault_sensor", numeric=False)
    ff = sensor_col == ""
    n_ff = int(ff.sum())
    if n_ff == 0:
        raise ConfigError(f"{study.source}: the study has no fault-free run: tune needs some "
                          "(add none to the fault.sensor choices)")
    T = float(np.mean(data.ff_time[ff]))
    p_target = per_run_probability(cfg["false_alarm_rate"], T)
    idx = {r: i for i, r in enumerate(RESIDUAL_NAMES)}
    M = {s: np.maximum(data.ff_peak[:, idx[a]], data.ff_peak[:, idx[b]]) for s, (a, b) in SUMS.items()}

    def fa(k):
        lo, hi = clopper_pearson(k, n_ff, conf)
        return {"false_alarm_runs": int(k), "probability": k / n_ff, "rate_per_hour": float(rate_per_hour(k / n_ff, T)),
                "ci_per_hour": [float(rate_per_hour(lo, T)), float(rate_per_hour(hi, T))],
                "upper_bound_per_hour": float(rate_per_hour(upper_bound(k, n_ff, conf), T))}

    rec = recommend_threshold(np.stack([M[s][ff] for s in SENSORS], axis=1), p_target, conf)
    units, robust = threshold_units(study), _method(study) == "robust"
    recommended, thr_rec = {}, {}
    for j, s in enumerate(SENSORS):
        value, unit = _round_up(rec["thresholds"][j], units[s])
        raised = robust and value < K_SIGMA_MIN  # a smaller k is not accepted; a larger one only alarms less
        value = max(value, K_SIGMA_MIN) if robust else value
        thr_rec[s] = value * units[s][1]
        recommended[s] = {"threshold": thr_rec[s], "value": value, "unit": unit,
                          "key": f"robust.k_sigma_{s}" if robust else f"thresholds.{s}",
                          "raised_to_minimum": bool(raised), **fa(int(np.sum(M[s][ff] > thr_rec[s])))}

    def system(thr):
        hit = np.zeros(n_ff, dtype=bool)
        for s in SENSORS:
            hit |= M[s][ff] > thr[s]
        return {"thresholds": dict(thr), **fa(int(hit.sum()))}

    base_thr = base_thresholds(study)
    start = data.column("fault_start")
    mag = data.column("fault_magnitude")
    kind = data.column("fault_kind", numeric=False)
    onset = first_onset(start, rate)
    sensors = {}
    for s in SENSORS:
        a, b = SUMS[s]
        hi = max(float(np.max(M[s])), float(np.nanmax(data.det[sensor_col == s], initial=0.0)))
        lo = max(float(np.min(M[s][ff])) * 0.5, hi * 1e-4)
        grid = np.unique(np.concatenate([np.geomspace(lo, hi * 1.05, GRID_POINTS), [thr_rec[s], base_thr[s]]]))
        k_grid = np.array([int(np.sum(M[s][ff] > g)) for g in grid])
        sensors[s] = {"thresholds": grid.tolist(), "false_alarm_probability": (k_grid / n_ff).tolist(),
                      "false_alarm_rate_per_hour": rate_per_hour(k_grid / n_ff, T).tolist(),
                      **detection_curves(data, sensor_col == s, kind, mag, start, onset, rate, grid, thr_rec[s], cfg)}
    residuals = {}
    for r in RESIDUAL_NAMES:
        s = next(x for x, pair in SUMS.items() if r in pair)
        grid = np.asarray(sensors[s]["thresholds"])
        pk = data.ff_peak[ff, idx[r]]
        residuals[r] = {"sensor": s, "false_alarm_probability": [float(np.mean(pk > g)) for g in grid]}
    by = {c: {"baseline": false_alarms_by(data, ff, M, base_thr, c, conf),
              "recommended": false_alarms_by(data, ff, M, thr_rec, c, conf)} for c in ("speed", "max_lateral_accel")}
    return {"study": study.name, "method": _method(study), "snippet": _snippet(study, recommended),
            "threshold_units": {s: units[s][0] for s in SENSORS}, "runs": len(data.rows), "fault_free_runs": n_ff, "fault_free_hours": n_ff * T / 3600,
            "run_time": T,
            "target": {"false_alarm_rate_per_hour": cfg["false_alarm_rate"] * 3600, "per_run_probability": p_target,
                       "confidence": conf,
                       "detect_within": cfg["detect_within"], "detection_probability": cfg["detection_probability"]},
            "demonstrated": rec["demonstrated"], "runs_needed": rec["runs_needed"],
            "recommended": recommended, "system": system(thr_rec), "baseline": system(base_thr),
            "sensors": sensors, "residuals": residuals, "false_alarms_by": by}


def _targets(study, horizon_steps: int, **overrides) -> dict:
    """The study's ``tune`` section with the given targets (not None) put in; the deadline checked against the horizon."""
    cfg = dict(study.tune)
    for k, v in overrides.items():
        if v is not None:
            cfg[k] = float(v)
    rate, H = study.base.diagnosis.ecu_rate, horizon_steps
    if cfg["detect_within"] > (H - 1) / rate + 1e-9:
        raise ConfigError(f"--detect-within: {cfg['detect_within']:g} s is beyond the horizon the sweep kept "
                          f"({(H - 1) / rate:g} s, the study's tune.horizon)")
    return cfg


def _snippet(study, recommended: dict) -> dict:
    """The ``diagnosis:`` mapping ``thresholds.yaml`` writes (values as text with their unit).

    The paper's method: ``thresholds``.  The robust method: ``method: robust``,
    the base scenario's ``persistence`` (when given) and its ``robust`` settings
    with ``k_sigma_<sensor>`` set, so the snippet replaces a scenario's
    ``diagnosis:`` without losing what the study was run with.
    """
    if _method(study) != "robust":
        return {"thresholds": {s: f"{recommended[s]['value']:g} {recommended[s]['unit']}" for s in SENSORS}}
    raw = dict(study.base.raw.get("diagnosis") or {})
    out = {"method": "robust"}
    if "persistence" in raw:
        out["persistence"] = raw["persistence"]
    rob = {k: v for k, v in dict(raw.get("robust") or {}).items() if k not in {f"k_sigma_{x}" for x in SENSORS}}
    rob.update({f"k_sigma_{s}": float(f"{recommended[s]['value']:g}") for s in SENSORS})
    out["robust"] = rob
    return out


def false_alarms_by(data, ff, M, thresholds, column: str, confidence: float = 0.95, bins: int = 6) -> dict:
    """Share of fault-free runs with a false alarm, per value (or bin) of a CSV column.

    Parameters
    ----------
    data : SweepData
    ff : (n,) bool array
        Fault-free runs.
    M : dict sensor -> (n,) array
        Fault-free peak of each sensor's residual pair.
    thresholds : dict sensor -> float
    column : str
        ``speed`` or ``max_lateral_accel`` (any numeric column).
    confidence : float
    bins : int
        Equal-width bins when the column has more distinct values than this.

    Returns
    -------
    dict
        ``column``, ``centers``, ``runs``, ``false_alarm_runs``, ``probability``,
        ``ci_low``, ``ci_high`` (lists, one entry per value or bin).
    """
    x = data.column(column)[ff]
    hit = np.zeros(x.size, dtype=bool)
    for s in SENSORS:
        hit |= M[s][ff] > thresholds[s]
    vals = np.unique(x)
    if vals.size <= bins:
        lab, centers = np.searchsorted(vals, x), vals
    else:
        edges = np.linspace(vals[0], vals[-1], bins + 1)
        lab = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
        centers = 0.5 * (edges[:-1] + edges[1:])
    runs = np.bincount(lab, minlength=len(centers))
    k = np.bincount(lab, weights=hit, minlength=len(centers)).astype(int)
    keep = runs > 0
    lo, hi = clopper_pearson(k[keep], runs[keep], confidence)
    return {"column": column, "centers": np.asarray(centers)[keep].tolist(), "runs": runs[keep].tolist(),
            "false_alarm_runs": k[keep].tolist(), "probability": (k[keep] / runs[keep]).tolist(),
            "ci_low": np.atleast_1d(lo).tolist(), "ci_high": np.atleast_1d(hi).tolist()}
