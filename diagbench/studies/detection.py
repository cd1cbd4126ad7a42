"""Detection curves of a sweep's faulty runs: probability of detection within a deadline, delays, minimal faults.

What :func:`~diagbench.studies.tune.tune` reports per sensor from the reduced
``det`` and ``iso`` arrays (:mod:`~diagbench.studies.batches`): a fault is
detected within ``d`` at threshold ``thr`` when one of its sensor's residuals
exceeds ``thr`` at an ECU step no later than ``start + d``; it is isolated when both do.
"""
from __future__ import annotations

import numpy as np

from diagbench.studies.confidence import clopper_pearson

__all__ = ["detection_curves", "detection_delays", "first_onset", "MAX_LEVELS"]

#: a fault kind with more magnitudes than this is shown in 6 equal-count bins
MAX_LEVELS = 12


def _levels(mag: np.ndarray):
    """Group labels for magnitudes: the values themselves, or 6 equal-count bins (median label)."""
    vals = np.unique(mag)
    if vals.size <= MAX_LEVELS:
        return mag.copy()
    edges = np.quantile(mag, np.linspace(0, 1, 7))
    b = np.clip(np.searchsorted(edges, mag, side="right") - 1, 0, 5)
    labels = np.array([np.median(mag[b == i]) if np.any(b == i) else np.nan for i in range(6)])
    return labels[b]


def first_onset(start, rate):
    """The first ECU step at or after each fault start.

    Parameters
    ----------
    start : array
        Fault start [s].
    rate : float
        ECU rate [Hz].

    Returns
    -------
    array
        Step indices (floats; NaN for a NaN start).
    """
    return np.ceil((start - 1e-9) * rate - 1e-6)


def detection_curves(data, sel, kind, mag, start, onset, rate, grid, thr, cfg) -> dict:
    """Detection curves of the faults on one sensor, per fault kind and magnitude level.

    Parameters
    ----------
    data : SweepData
    sel : (n,) bool array
        The runs with a fault on that sensor.
    kind, mag, start : (n,) arrays
        Each run's fault kind, magnitude and start [s] (CSV columns).
    onset : (n,) array
        The first ECU step at or after each fault start (:func:`first_onset`).
    rate : float
        ECU rate [Hz].
    grid : (m,) array
        The thresholds (or robust ``k_sigma``) of the curves.
    thr : float
        The recommended threshold.
    cfg : dict
        The tune targets (``confidence``, ``detect_within``, ``detection_probability``).

    Returns
    -------
    dict
        ``detection`` (per kind and magnitude: ``probability_within`` and
        ``median_delay`` on the grid), ``at_recommended`` (per kind and magnitude at
        ``thr``), ``minimal_detectable`` (kind -> magnitude or None; None without runs).
    """
    out, at_rec = [], []
    rows = np.flatnonzero(sel)
    if rows.size == 0:
        return {"detection": [], "at_recommended": [], "minimal_detectable": None}
    levels = _levels(mag[rows])
    H = data.det.shape[1]
    conf = cfg["confidence"]
    for kd in sorted(set(kind[rows])):
        for lv in sorted(set(levels[kind[rows] == kd].tolist()), key=abs):
            idx = rows[(kind[rows] == kd) & (levels == lv)]
            det = data.det[idx]
            # last step index (after the onset) that is still within the deadline, per run
            jmax = np.floor((start[idx] + cfg["detect_within"]) * rate + 1e-6) - onset[idx]
            jmax = np.clip(jmax, 0, H - 1).astype(int)
            within = det[np.arange(idx.size), jmax]
            p_grid = [float(np.mean(within > g)) for g in grid]
            delays = detection_delays(det, thr, onset[idx], start[idx], rate)
            k = int(np.sum(within > thr))
            lo, hi = clopper_pearson(k, idx.size, conf)
            iso_within = data.iso[idx][np.arange(idx.size), jmax]
            med = [np.median(detection_delays(det, g, onset[idx], start[idx], rate)) for g in grid]
            out.append({"kind": kd, "magnitude": float(lv), "runs": int(idx.size), "probability_within": p_grid,
                        "median_delay": [float(m) if np.isfinite(m) else None for m in med]})
            fin = delays[np.isfinite(delays)]
            at_rec.append({"kind": kd, "magnitude": float(lv), "runs": int(idx.size), "detected_within": k,
                           "probability": k / idx.size, "ci": [lo, hi],
                           "isolated_within": int(np.sum(iso_within > thr)),
                           "median_delay": float(np.median(fin)) if fin.size else None,
                           "p90_delay": float(np.quantile(fin, 0.9)) if fin.size else None,
                           "detected_in_horizon": int(fin.size)})
    minimal = {}
    for kd in sorted({e["kind"] for e in at_rec}):
        entries = [e for e in at_rec if e["kind"] == kd]
        best = None
        for e in reversed(entries):  # from the largest magnitude down
            if e["probability"] >= cfg["detection_probability"]:
                best = e["magnitude"]
            else:
                break
        minimal[kd] = best
    return {"detection": out, "at_recommended": at_rec, "minimal_detectable": minimal}


def detection_delays(det, thr, onset, start, rate):
    """Detection delay [s] of each run at threshold ``thr`` (inf when not within the horizon).

    Parameters
    ----------
    det : (n, H) array
        Running maxima after the fault start (:mod:`~diagbench.studies.batches`).
    thr : float
    onset : (n,) array
        First ECU step of each fault (:func:`first_onset`).
    start : (n,) array
        Fault start [s].
    rate : float
        ECU rate [Hz].

    Returns
    -------
    (n,) array
        Delays [s], >= 0, ``inf`` for a run not detected within the horizon.
    """
    hit = det > thr
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
    d = (onset + first) / rate - start
    return np.where(first >= 0, np.maximum(d, 0.0), np.inf)
