"""A batch of a study on measured logs: faults injected onto one logged piece, reduced as a sweep reduces.

The batch's runs share one gap-free piece of one log (:attr:`RunSpec.design`: ``log``,
``piece``): the piece is diagnosed once as logged (every fault-free window of it) and once per
faulty run (its fault injected in log time by :func:`~diagbench.simulation.faults.apply_faults`),
all in one :func:`~diagbench.diagnosis.methods.run_diagnosis` call with one observer bank per
(vehicle, diagnosis), designed over the speeds of all the logs.  The first ``settle`` seconds of
the piece carry no decision (:func:`~diagbench.diagnosis.logs.settled`; the scores there are
``-inf`` after persistence), exactly as ``diagnose`` does.

The reduction is :mod:`~diagbench.studies.batches`' (``ff_peak``, ``ff_time``, ``det``,
``iso``): a window's ``ff_peak`` is the largest persistent score inside it and its ``ff_time``
its length; a faulty run's ``ff_peak`` and ``ff_time`` cover its piece before the fault, its
``det`` and ``iso`` the ``H`` steps from the fault start.
"""
from __future__ import annotations

import hashlib
import json
import threading
from pathlib import Path

import numpy as np

from diagbench.core.signals import SENSORS
from diagbench.diagnosis.residuals import RESIDUALS, SUMS, persistent

__all__ = ["simulate_log_batch", "log_diagnosis", "log_bank", "LOG_COLUMNS"]

#: columns a study on logs adds to ``results.csv``: the log file and the run's span in log time [s]
LOG_COLUMNS = ("log", "log_start", "log_end")
_BANKS: dict = {}
_LOCK = threading.Lock()


def log_diagnosis(study, spec):
    """The diagnosis of a run of a study on logs: the base's, with the run's ``poles.<sensor>`` values.

    Parameters
    ----------
    study : Study
    spec : RunSpec

    Returns
    -------
    Diagnosis
    """
    poles = {k.split(".", 1)[1]: v for k, v in spec.design.items() if k.startswith("poles.")}
    if not poles:
        return study.base.diagnosis
    from diagbench.simulation.scenario import read_diagnosis

    raw = dict(study.base.raw.get("diagnosis") or {})
    raw["poles"] = {**(raw.get("poles") or {}), **poles}
    return read_diagnosis(raw, f"{study.source}: axes {', '.join(f'poles.{k}' for k in poles)}: diagnosis")


def log_bank(study, diagnosis):
    """One observer bank per (vehicle, diagnosis) over the speeds of all the study's logs (cached per process).

    Parameters
    ----------
    study : Study
    diagnosis : Diagnosis

    Returns
    -------
    object
        From :func:`~diagbench.diagnosis.methods.make_bank`.
    """
    from diagbench.diagnosis.calibration import real_driving
    from diagbench.diagnosis.methods import make_bank

    diagnosis = real_driving(diagnosis)  # measured logs: as `diagnose` does
    key = hashlib.sha256(json.dumps([study.base.raw, diagnosis.to_dict()], sort_keys=True,
                                    default=str).encode()).hexdigest()
    with _LOCK:
        if key in _BANKS:
            return _BANKS[key]
    bank = make_bank(study.base.vehicle, diagnosis, study.base.speed_range)
    with _LOCK:
        while len(_BANKS) >= 8:
            _BANKS.pop(next(iter(_BANKS)))
        return _BANKS.setdefault(key, bank)


def _measured(study, specs, t, cols):
    """The piece as logged (row 0) and with each faulty run's fault; the faults, per row."""
    from diagbench.simulation.faults import apply_faults

    logged = np.stack([cols[s] for s in SENSORS], axis=-1)
    ys, faults = [logged], [[]]
    for s in specs:
        if s.fault is None:
            continue
        f = study.fault_of(s, float(t[-1]) + 1.0)
        m = apply_faults(f, t, {k: cols[k][None, :] for k in SENSORS}, [s.rng(study.seed)])
        ys.append(np.stack([m[k][0] for k in SENSORS], axis=-1))
        faults.append(f)
    return np.stack(ys), faults


def simulate_log_batch(study, specs, horizon_steps: int | None = None) -> dict:
    """Diagnose runs of one logged piece and reduce them (what :func:`~diagbench.studies.batches.simulate_batch` gives).

    Parameters
    ----------
    study : Study
        Its base is a :class:`~diagbench.studies.logbase.LogBase`.
    specs : list of RunSpec
        Runs with one :attr:`~RunSpec.design_key` (one piece of one log).
    horizon_steps : int, optional
        ECU steps kept after a fault start; default from ``study.tune["horizon"]``.

    Returns
    -------
    dict
        ``rows`` (list of dict), ``run``, ``ff_peak``, ``ff_time``, ``det``, ``iso``.
    """
    from diagbench.diagnosis.logs import settled
    from diagbench.diagnosis.methods import run_diagnosis
    from diagbench.simulation.faults import fault_active_mask

    base, d = study.base, log_diagnosis(study, specs[0])
    p = specs[0].design["piece"]
    _, t, cols = base.pieces[p]
    rate, n0 = float(d.ecu_rate), base.settle_steps(p)
    H = horizon_steps or max(1, int(round(study.tune["horizon"] * rate)))
    y, faults = _measured(study, specs, t, cols)
    row_of = np.zeros(len(specs), dtype=int)
    row_of[[j for j, s in enumerate(specs) if s.fault is not None]] = np.arange(1, len(faults))
    thr = [dict(base.diagnosis.thresholds)] + [s.thresholds for s in specs if s.fault is not None]
    m = y.shape[0]
    out = run_diagnosis(base.vehicle, d, np.tile(cols["steer"], (m, 1)), np.tile(cols["speed"], (m, 1)), y,
                        bank=log_bank(study, d), thresholds=thr, scores=True)
    w = {r: persistent(v, d.persistence) for r, v in out.scores.items()}
    for v in w.values():
        v[:, :n0] = -np.inf
    res_of = {}
    for idx, res in out.groups:
        res = settled(res, n0) if n0 else res
        margin = res.margin()
        for a, row in enumerate(idx):
            res_of[row] = (res, a, margin)
    active = np.stack([fault_active_mask(f, t) for f in faults])
    n = len(specs)
    red = {"run": np.array([s.index for s in specs], dtype=np.int64), "ff_peak": np.zeros((n, len(RESIDUALS))),
           "ff_time": np.zeros(n), "det": np.full((n, H), np.nan), "iso": np.full((n, H), np.nan)}
    rows = []
    for j, s in enumerate(specs):
        row = row_of[j]
        a, b = (s.span[1], s.span[2]) if s.fault is None else (n0, s.span[1])
        red["ff_peak"][j] = [max(float(np.max(w[r][row, a:b], initial=-np.inf)), 0.0) for r in RESIDUALS]
        red["ff_time"][j] = (b - a) / rate
        if s.fault is not None:
            k0 = int(np.argmax(active[row])) if active[row].any() else s.span[1]
            sa, sb = SUMS[faults[row][0].sensor]
            seg_a, seg_b = w[sa][row, k0:k0 + H], w[sb][row, k0:k0 + H]
            red["det"][j, :seg_a.size] = np.maximum.accumulate(np.maximum(seg_a, seg_b))
            red["iso"][j, :seg_a.size] = np.maximum.accumulate(np.minimum(seg_a, seg_b))
            a, b = n0, t.size  # the row's metrics: the whole diagnosed piece
        rows.append(_row(study, s, faults[row], res_of[row], t, cols, a, b, active[row]))
    red["rows"] = rows
    return red


def _row(study, s, faults, res_a_margin, t, cols, a, b, active) -> dict:
    """One ``results.csv`` row (keys of :func:`~diagbench.studies.batches.columns`) over steps ``a:b``."""
    from diagbench.diagnosis.metrics import run_metrics

    res, k, margin = res_a_margin
    sl = slice(a, b)
    m = run_metrics(t[sl], res.decision[k, sl], {x: res.sums[x][k, sl] for x in SENSORS}, faults, active[sl],
                    float(np.max(np.abs(cols["ay"][sl]))))
    f = faults[0] if faults else None
    base = study.base
    row = {"run": s.index, "scenario": base.name, "maneuver": "log", "speed": float(np.mean(cols["speed"][sl])),
           "duration": (b - a) / float(base.diagnosis.ecu_rate),
           "seed": study.seed if s.noise_seed is None else s.noise_seed,
           "fault_sensor": f.sensor if f else None, "fault_kind": f.kind if f else None,
           "fault_magnitude": f.magnitude if f else None, "fault_start": f.start if f else None,
           "fault_end": f.end if f else None, "log": Path(base.paths[s.design["log"]]).name,
           "log_start": float(t[a]), "log_end": float(t[b - 1])}
    row.update({f"threshold_{x}": s.thresholds[x] for x in SENSORS})
    row.update({n.replace(".", "_"): s.design.get(n) for n in study.axes if n.startswith("poles.")})
    row.update({"n_alarms": len(m["alarms"]), **{x: v for x, v in m.items() if x != "alarms"}})
    row.update({f"peak_{r}": float(np.max(res.values[r][k, sl])) for r in RESIDUALS})
    row.update({f"peak_margin_{r}": float(np.max(margin[r][k, sl])) for r in RESIDUALS})
    return row

