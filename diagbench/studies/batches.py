"""Simulate a batch of study runs and reduce it to one CSV row and a few numbers per run.

A batch holds runs of one design (:attr:`RunSpec.design_key`): one observer
bank, one plant simulation per distinct plant vehicle, then sensors, faults,
observers and residual evaluation batched over the runs.  Run ``i`` gets the
sensor noise, faults and thresholds of its own :class:`RunSpec`, so its result
does not depend on which runs share its batch.

Reduced per run (what ``tune`` needs; no time series are kept):

* ``ff_peak`` (6,): per residual, the largest value at a fault-free ECU step,
  after persistence (the minimum over the last ``persistence`` steps), so the
  run raises a false alarm at thresholds ``thr`` exactly when some residual
  of sensor ``s`` has ``ff_peak > thr[s]`` (fault-free runs);
* ``ff_time``: fault-free time [s] (ticks before the fault, a whole run's
  duration when fault-free);
* ``det`` and ``iso`` (H,): for a faulty run, the running maximum over the
  ECU steps after the fault start of the faulty sensor's residual pair, its
  larger (``det``: the sensor's residuals fire) and its smaller member
  (``iso``: both fire, the signature row of that sensor); NaN after the end
  of the run and for fault-free runs.  The fault is detected within ``j``
  steps at threshold ``thr`` when ``det[j] > thr``.

For the robust method these hold the residuals' scores ``(|r| - floor) / std``
(:meth:`diagbench.diagnosis.adaptive.AdaptiveEvaluator.scores`) instead of ``|r|``, and
``thr`` is a sensor's ``k_sigma``: the same comparisons give its decisions.
"""
from __future__ import annotations

import csv
import io
import json
import threading
from collections import OrderedDict

import numpy as np

from diagbench.simulation.faults import fault_active_mask
from diagbench.diagnosis.metrics import run_metrics
from diagbench.diagnosis.methods import run_diagnosis
from diagbench.diagnosis.residuals import RESIDUALS, SUMS, persistent
from diagbench.simulation.sensors import SensorBank
from diagbench.core.signals import SENSORS
from diagbench.studies.logruns import LOG_COLUMNS, simulate_log_batch
from diagbench.studies.plant import plant_signals, plant_vehicle

__all__ = ["simulate_batch", "batch_result", "columns", "RESIDUAL_NAMES"]

RESIDUAL_NAMES = tuple(RESIDUALS)
_BANKS: OrderedDict = OrderedDict()
_PLANTS: OrderedDict = OrderedDict()
_BANK_CACHE = 8
_LOCK = threading.Lock()
METRIC_COLUMNS = ("n_alarms", "first_alarm_time", "detection_delay", "isolated_sensor", "isolation_correct",
                  "false_alarm", "max_lateral_accel")


def columns(study) -> list:
    """The CSV columns of a study's ``results.csv``, in order.

    Parameters
    ----------
    study : Study

    Returns
    -------
    list of str
        ``run, scenario, maneuver, speed, duration, seed, fault_sensor,
        fault_kind, fault_magnitude, fault_start, fault_end, threshold_<sensor>``,
        one column per ``maneuver.*``, ``poles.*`` and ``vehicle.*`` axis (dots
        written as ``_``), then the metrics ``n_alarms, first_alarm_time,
        detection_delay, isolated_sensor, isolation_correct, false_alarm,
        max_lateral_accel``, ``peak_<residual>`` (SI) and ``peak_margin_<residual>``.
        A study on logs adds ``log, log_start, log_end`` after ``fault_end``
        (:data:`~diagbench.studies.logruns.LOG_COLUMNS`; ``scenario`` is ``logs``,
        ``maneuver`` ``log``, ``speed`` the mean logged speed of the run).
    """
    extra = [n.replace(".", "_") for n in study.axes if n.startswith(("maneuver.", "poles.", "vehicle."))]
    logs = list(LOG_COLUMNS) if getattr(study.base, "is_logs", False) else []
    return (["run", "scenario", "maneuver", "speed", "duration", "seed", "fault_sensor", "fault_kind",
             "fault_magnitude", "fault_start", "fault_end"] + logs + [f"threshold_{s}" for s in SENSORS] + extra
            + list(METRIC_COLUMNS) + [f"peak_{r}" for r in RESIDUAL_NAMES]
            + [f"peak_margin_{r}" for r in RESIDUAL_NAMES])


def _cached(cache: OrderedDict, key, make):
    """``cache[key]``, made by ``make()`` on a miss; least recently used first out.

    Thread-safe: a Dask worker with several threads runs batches at once.  The
    value is made outside the lock (two threads may both make it; the first
    one stored wins, so every batch of a design uses the same object).
    """
    with _LOCK:
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
    value = make()
    with _LOCK:
        value = cache.setdefault(key, value)
        cache.move_to_end(key)
        while len(cache) > _BANK_CACHE:
            cache.popitem(last=False)
    return value


def _bank(key, scenario):
    from diagbench.simulation.pipeline import preflight

    return _cached(_BANKS, key, lambda: preflight(scenario))


def _nominal_plant(key, scenario):
    """The nominal plant of a design, simulated once per process (a design spans several batches)."""
    return _cached(_PLANTS, key, lambda: plant_signals(scenario))


def simulate_batch(study, specs, horizon_steps: int | None = None) -> dict:
    """Simulate runs of one design and reduce them.

    Parameters
    ----------
    study : Study
    specs : list of RunSpec
        Runs with one :attr:`~RunSpec.design_key`.
    horizon_steps : int, optional
        ECU steps kept after a fault start (``det``, ``iso``); default from
        ``study.tune["horizon"]``.

    Returns
    -------
    dict
        ``rows`` (list of dict, :func:`columns`), ``run`` (n,), ``ff_peak``
        (n, 6), ``ff_time`` (n,) fault-free time [s], ``det``, ``iso`` (n, H).
    """
    if getattr(study.base, "is_logs", False):  # faults injected onto a logged piece
        return simulate_log_batch(study, specs, horizon_steps)
    sc = study.design_scenario(specs[0])
    bank = _bank(study.cache_key(specs[0]), sc)
    dt = 1.0 / sc.diagnosis.ecu_rate
    H = horizon_steps or max(1, int(round(study.tune["horizon"] * sc.diagnosis.ecu_rate)))
    plants = sorted({s.vehicle for s in specs})
    vehicles = None if plants == [()] else [plant_vehicle(sc.vehicle, p, study.source) for p in plants]
    t, rec = _nominal_plant(study.cache_key(specs[0]), sc) if vehicles is None else plant_signals(sc, vehicles)
    row_of = np.array([plants.index(s.vehicle) for s in specs])
    from diagbench.simulation.pipeline import sensor_frame_signals

    frame = sensor_frame_signals(sc.vehicle, rec, dt)
    sensors = SensorBank(sc.vehicle.sensors)
    n, T = len(specs), t.size
    y = np.empty((n, T, len(SENSORS)))
    faults, active = [], np.zeros((n, T), dtype=bool)
    for j, s in enumerate(specs):
        p = row_of[j]
        f = study.fault_of(s, sc.duration)
        m = sensors.measure({k: frame[k][p:p + 1] for k in SENSORS}, [s.rng(study.seed)], faults=f, t=t)
        y[j] = np.stack([m[k][0] for k in SENSORS], axis=-1)
        faults.append(f)
        active[j] = fault_active_mask(f, t)
    # each run with its own thresholds; the scores (|r|, or the robust method's (|r| - floor) / std) answer every
    # threshold (or k_sigma) at once for tune
    diag = run_diagnosis(sc.vehicle, sc.diagnosis, rec["steer"][row_of], rec["speed"][row_of], y, bank=bank,
                         thresholds=[s.thresholds for s in specs], scores=True)
    max_ay = np.max(np.abs(rec["ay"]), axis=1)[row_of]
    values, margins = {}, {}
    metrics = [None] * n
    for idx, res in diag.groups:
        for a, j in enumerate(idx):
            metrics[j] = run_metrics(t, res.decision[a], {k: res.sums[k][a] for k in SENSORS}, faults[j], active[j],
                                     float(max_ay[j]))
        for r, v in res.values.items():
            values.setdefault(r, np.empty((n, T)))[idx] = v
        for r, v in res.margin().items():
            margins.setdefault(r, np.empty(n))[idx] = v.max(axis=1)
    out = _reduce(diag.scores, active, sc.diagnosis.persistence, H, specs, faults, dt)
    out["rows"] = [_row(study, sc, s, faults[j], metrics[j], {r: float(values[r][j].max()) for r in RESIDUAL_NAMES},
                        {r: float(margins[r][j]) for r in RESIDUAL_NAMES}) for j, s in enumerate(specs)]
    return out


def batch_result(study, batch, cols=None) -> tuple:
    """Simulate one batch (in the sweep's process or in a worker): its CSV lines and reduced arrays.

    Parameters
    ----------
    study : Study
    batch : list of RunSpec
        Runs with one :attr:`~RunSpec.design_key`.
    cols : list of str, optional
        The CSV columns; default :func:`columns` of the study.

    Returns
    -------
    tuple
        ``(lines, arrays)``: one ``results.csv`` line per run (with its newline), and the
        reduced arrays of :func:`simulate_batch` (``run``, ``ff_peak``, ``ff_time``, ``det``, ``iso``).
    """
    res = simulate_batch(study, batch)
    return _csv_lines(cols or columns(study), res.pop("rows")), res


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, default=str)
    return str(v)


def _csv_lines(cols, rows) -> list:
    out = []
    for r in rows:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([_fmt(r.get(c)) for c in cols])
        out.append(buf.getvalue())
    return out


def _reduce(values, active, persistence, H, specs, faults, dt) -> dict:
    n = active.shape[0]
    w = {r: persistent(v, persistence) for r, v in values.items()}  # -inf for the first k-1 steps
    ff_peak = np.stack([np.where(~active, w[r], -np.inf).max(axis=1) for r in RESIDUAL_NAMES], axis=1)
    ff_peak = np.maximum(ff_peak, 0.0)  # a run without fault-free steps
    det = np.full((n, H), np.nan)
    iso = np.full((n, H), np.nan)
    for j, f in enumerate(faults):
        if not f or not active[j].any():
            continue
        k0 = int(np.argmax(active[j]))
        a, b = SUMS[f[0].sensor]  # the first fault's sensor (the one the CSV names)
        seg_a, seg_b = w[a][j, k0:k0 + H], w[b][j, k0:k0 + H]
        det[j, :seg_a.size] = np.maximum.accumulate(np.maximum(seg_a, seg_b))
        iso[j, :seg_a.size] = np.maximum.accumulate(np.minimum(seg_a, seg_b))
    return {"run": np.array([s.index for s in specs], dtype=np.int64), "ff_peak": ff_peak,
            "ff_time": ((~active).sum(axis=1) - ~active[:, -1]) * dt, "det": det, "iso": iso}


def _row(study, sc, s, faults, m, peaks, margins) -> dict:
    f = faults[0] if faults else None
    row = {"run": s.index, "scenario": sc.name, "maneuver": sc.maneuver.kind,
           "speed": float(np.asarray(sc.maneuver.speed(np.array([0.0])), dtype=float).ravel()[0]),
           "duration": sc.duration, "seed": study.seed if s.noise_seed is None else s.noise_seed,
           "fault_sensor": f.sensor if f else None, "fault_kind": f.kind if f else None,
           "fault_magnitude": f.magnitude if f else None, "fault_start": f.start if f else None,
           "fault_end": f.end if f else None}
    row.update({f"threshold_{k}": s.thresholds[k] for k in SENSORS})
    for name in study.axes:
        if name.startswith(("maneuver.", "poles.")):
            row[name.replace(".", "_")] = s.design.get(name)
        elif name.startswith("vehicle."):
            row[name.replace(".", "_")] = dict(s.vehicle).get(name.split(".", 1)[1])
    row.update({"n_alarms": len(m["alarms"]), **{k: m[k] for k in METRIC_COLUMNS if k != "n_alarms"}})
    row.update({f"peak_{r}": v for r, v in peaks.items()})
    row.update({f"peak_margin_{r}": v for r, v in margins.items()})  # residual / threshold or adaptive limit
    return row
