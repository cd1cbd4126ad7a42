"""Cross-validation over logs: do thresholds tuned on some logs hold their false-alarm bound on the others?

For a sweep of a study on logs (:mod:`~diagbench.studies.logbase`) with two logs or more,
leave-one-log-out: for each log, :func:`~diagbench.studies.tune.tune` recommends thresholds
(or robust ``k_sigma``) from the runs of the *other* logs, with their system false-alarm
upper bound per hour (``bound``, at the study's confidence); then the fault-free windows of the
held-back log are counted at those thresholds (a window alarms when a residual's persistent
score exceeds its sensor's threshold after ``settle``: exactly a ``diagnose`` alarm inside it).

Per held-back log: ``false_alarm_windows`` of ``windows``, ``hours`` of diagnosed driving,
``rate_per_hour = false_alarm_windows / hours``, ``below_bound = rate_per_hour <= bound``,
``p_value``: the probability of that many alarming windows or more if false alarms came as a
Poisson process at the bound, and ``holds = p_value >= 1 - confidence``: the held-back log does
not contradict the bound.  (On a short held-back log one alarm is already a high rate: one
in 2 min is 30 /h, so ``below_bound`` alone would fail a log that agrees with the bound.)
Pooled over the folds: ``pooled.false_alarm_windows``, ``hours``, ``rate_per_hour`` (the
cross-validated false-alarm rate of the procedure) against the largest bound.  The held-back
faulty runs give ``detected_within`` at the same thresholds.
"""
from __future__ import annotations

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.signals import SENSORS
from diagbench.diagnosis.residuals import RESIDUALS, SUMS
from diagbench.studies.detection import first_onset

__all__ = ["cross_validate", "subset", "window_alarms"]


def subset(data, keep):
    """The runs ``keep`` (a boolean mask) of a sweep read back.

    Parameters
    ----------
    data : SweepData
    keep : (n,) bool array

    Returns
    -------
    SweepData
    """
    from dataclasses import replace

    idx = np.flatnonzero(keep)
    return replace(data, rows=[data.rows[i] for i in idx], run=data.run[idx], ff_peak=data.ff_peak[idx],
                   ff_time=data.ff_time[idx], det=data.det[idx], iso=data.iso[idx])


def window_alarms(ff_peak, thresholds: dict) -> np.ndarray:
    """Which runs alarm at ``thresholds``: a residual's fault-free peak above its sensor's threshold.

    Parameters
    ----------
    ff_peak : (n, 6) array
        :attr:`~diagbench.studies.runner.SweepData.ff_peak`.
    thresholds : dict sensor -> float
        SI threshold, or robust ``k_sigma``.

    Returns
    -------
    (n,) bool array
    """
    col = {r: i for i, r in enumerate(RESIDUALS)}
    hit = np.zeros(ff_peak.shape[0], dtype=bool)
    for s, (a, b) in SUMS.items():
        hit |= np.maximum(ff_peak[:, col[a]], ff_peak[:, col[b]]) > thresholds[s]
    return hit


def _detected(data, sel, thr, within, rate) -> tuple:
    """Faulty runs ``sel`` detected within ``within`` seconds at ``thr``: (detected, runs)."""
    rows = np.flatnonzero(sel)
    if rows.size == 0:
        return 0, 0
    start = data.column("fault_start")[rows]
    sensor = data.column("fault_sensor", numeric=False)[rows]
    jmax = np.floor((start + within) * rate + 1e-6) - first_onset(start, rate)
    jmax = np.clip(jmax, 0, data.det.shape[1] - 1).astype(int)
    got = data.det[rows, jmax] > np.array([thr[s] for s in sensor])
    return int(got.sum()), int(rows.size)


def cross_validate(data, study, **targets) -> dict:
    """Leave-one-log-out cross-validation of the recommended thresholds (module docstring).

    Parameters
    ----------
    data : SweepData
        From :func:`~diagbench.studies.load_sweep` of a study on logs.
    study : Study
    **targets
        ``false_alarm_rate``, ``confidence``, ``detect_within``, ``detection_probability``
        (as for :func:`~diagbench.studies.tune.tune`).

    Returns
    -------
    dict
        ``method: leave-one-log-out``, ``folds`` (per held-back log: ``log``, ``thresholds``
        (SI), ``values`` (as written, in ``threshold_units``), ``demonstrated``, ``train_windows``,
        ``train_hours``, ``bound_per_hour``, ``windows``, ``hours``, ``false_alarm_windows``,
        ``rate_per_hour``, ``below_bound``, ``p_value``, ``holds``, ``detected_within``, ``faulty_runs``),
        ``holds_on_all``, ``pooled``, ``target_per_hour``, ``confidence``, ``threshold_units``.

    Raises
    ------
    ConfigError
        Not a study on logs, or fewer than two logs with fault-free windows.
    """
    from scipy.stats import poisson

    from diagbench.studies.tune import tune

    if not study.on_logs:
        raise ConfigError(f"{study.source}: cross-validation over logs needs a study on logs (base: logs)")
    logs = data.column("log", numeric=False)
    ff = data.column("fault_sensor", numeric=False) == ""
    names = [n for n in dict.fromkeys(logs[ff].tolist())]
    if len(names) < 2:
        raise ConfigError(f"{study.source}: cross-validation over logs needs two logs or more, got {len(names)}")
    folds = []
    for name in names:
        r = tune(subset(data, logs != name), study, **targets)
        thr = {s: r["recommended"][s]["threshold"] for s in SENSORS}
        held = ff & (logs == name)
        k = int(window_alarms(data.ff_peak[held], thr).sum())
        hours = float(data.ff_time[held].sum()) / 3600
        bound = r["system"]["upper_bound_per_hour"]
        det, nf = _detected(data, ~ff & (logs == name), thr, r["target"]["detect_within"],
                            study.base.diagnosis.ecu_rate)
        folds.append({"log": name, "thresholds": thr, "values": {s: r["recommended"][s]["value"] for s in SENSORS},
                      "demonstrated": r["demonstrated"], "train_windows": r["fault_free_runs"],
                      "train_hours": r["fault_free_hours"], "bound_per_hour": bound, "windows": int(held.sum()),
                      "hours": hours, "false_alarm_windows": k, "rate_per_hour": k / hours,
                      "below_bound": bool(k / hours <= bound),
                      "p_value": float(poisson.sf(k - 1, bound * hours)) if k else 1.0,
                      "detected_within": det, "faulty_runs": nf})
        folds[-1]["holds"] = bool(folds[-1]["p_value"] >= 1 - r["target"]["confidence"])
    k_all, h_all = sum(f["false_alarm_windows"] for f in folds), sum(f["hours"] for f in folds)
    pooled = {"false_alarm_windows": k_all, "hours": h_all, "rate_per_hour": k_all / h_all,
              "bound_per_hour": max(f["bound_per_hour"] for f in folds)}
    pooled["below_bound"] = bool(pooled["rate_per_hour"] <= pooled["bound_per_hour"])
    return {"method": "leave-one-log-out", "folds": folds, "holds_on_all": all(f["holds"] for f in folds),
            "pooled": pooled, "target_per_hour": r["target"]["false_alarm_rate_per_hour"],
            "confidence": r["target"]["confidence"], "threshold_units": r["threshold_units"]}
