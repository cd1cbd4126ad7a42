"""The model's measured accuracy on a log: the ``model_error:`` section ``fit`` and ``explain`` write.

:func:`out_of_sample` predicts every sample from a model that did not see it:
the record is cut into the folds ``explain`` scores on (interleaved blocks of
about 2 s, or the logs when there are several, :class:`~diagbench.validation.scoring.Problem`);
the parameters that were fitted (``names``) are re-fitted on the other folds,
started from the fitted values, and the fold is simulated.  Without fitted
parameters the model's prediction is out of sample already.

:func:`measure_model_error` reduces ``measured - predicted`` to the cells of
:class:`vehicle_models.model_error.ModelError`: by ``|a_y|`` band
(:data:`AY_EDGES`, the measured |a_y|) and, where a band holds at least
:data:`MIN_SECONDS` in two or more speed bands (:data:`SPEED_EDGES`), by speed
too.  The first :data:`SKIP_SECONDS` of every piece are left out (the initial
state's transient, which the diagnosis does not judge either: ``--settle``).
Per cell and signal: the mean and the standard deviation of the error, the
99.9th percentile of its magnitude, and its correlation time, the lag where the autocorrelation (pooled over the cell's
contiguous runs) falls below ``1/e`` (at most :data:`MAX_LAG` s).
"""
from __future__ import annotations

import numpy as np

from diagbench.core.signals import SENSORS

__all__ = ["AY_EDGES", "SPEED_EDGES", "MIN_SECONDS", "SKIP_SECONDS", "MAX_LAG", "out_of_sample",
           "measure_model_error", "with_model_error"]

#: |a_y| band edges [m/s^2]
AY_EDGES = (0.0, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0, np.inf)
#: speed band edges [m/s]
SPEED_EDGES = (0.0, 10.0, 20.0, 30.0, 40.0, np.inf)
#: least time [s] for a cell to be written
MIN_SECONDS = 1.0
#: seconds left out at the start of every piece
SKIP_SECONDS = 0.5
#: longest lag [s] of the correlation time
MAX_LAG = 2.0


def out_of_sample(vehicle, inp, names=(), max_nfev: int = 30) -> np.ndarray:
    """Out-of-sample predictions ``(T, 3)`` of the model on the record (module docstring).

    Parameters
    ----------
    vehicle : VehicleParams
        The fitted model (its ``effects`` included).
    inp : ModelInputs
        The record (inputs, measured outputs, pieces, logs, initial-state and intersample modes).
    names : sequence of str
        The parameters that were fitted on the record (vehicle keys or ``effect.param``).
    max_nfev : int
        Most function evaluations of each fold's re-fit.

    Returns
    -------
    ndarray (T, 3)
        ``ay, yaw_rate, roll_rate`` [SI].
    """
    from diagbench.validation.fit import fit_parameters
    from diagbench.validation.scoring import Problem

    log_index = np.zeros(inp.t.size, int) if inp.log_index is None else np.asarray(inp.log_index)
    prob = Problem(vehicle, inp.t, inp.steer, inp.speed, inp.y, tuple(inp.segments) or ((0, inp.t.size),),
                   log_index, (), inp.initial, inp.intersample)
    if not names:
        return prob.simulate([(vehicle, vehicle.effects)])[0]
    out = np.full(inp.y.shape, np.nan)
    for k in range(prob.n_folds):
        test = prob.fold == k
        fr = fit_parameters(vehicle, vehicle.effects, list(names), inp.t, inp.steer, inp.speed, inp.y,
                            mask=(prob.fold >= 0) & ~test, max_nfev=max_nfev, segments=prob.segments,
                            initial=inp.initial, intersample=inp.intersample)
        sim = prob.simulate([(fr.vehicle_, fr.effects_)])[0]
        out[test] = sim[test]
    return out


def _correlation_time(e: np.ndarray, runs: list, dt: float) -> float:
    """Lag [s] where the autocorrelation of ``e`` over the contiguous ``runs`` falls below 1/e."""
    n_lag = max(1, int(round(MAX_LAG / dt)))
    c0 = sum(float(np.dot(e[a:b], e[a:b])) for a, b in runs)
    n0 = sum(b - a for a, b in runs)
    if c0 <= 0 or n0 == 0:
        return 0.0
    prev = 1.0
    for lag in range(1, n_lag + 1):
        num = sum(float(np.dot(e[a:b - lag], e[a + lag:b])) for a, b in runs if b - a > lag)
        cnt = sum(b - a - lag for a, b in runs if b - a > lag)
        if cnt < 10:
            return lag * dt
        rho = (num / cnt) / (c0 / n0)
        if rho < np.exp(-1.0):
            frac = (prev - np.exp(-1.0)) / (prev - rho) if prev > rho else 1.0
            return (lag - 1 + frac) * dt
        prev = rho
    return MAX_LAG


def _runs(mask: np.ndarray) -> list:
    """(start, stop) of the runs of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _cell(err, sel, dt, abs_ay, speed):
    from vehicle_models.model_error import ErrorStat, ModelErrorCell

    runs = _runs(sel)
    stats = []
    for j, s in enumerate(SENSORS):
        e = err[:, j]
        ok = sel & np.isfinite(e)
        x = e[ok]
        centred = np.where(ok, e - x.mean(), 0.0)
        stats.append((s, ErrorStat(float(x.mean()), float(x.std()), _correlation_time(centred, runs, dt),
                                   float(np.percentile(np.abs(x), 99.9)))))
    return ModelErrorCell(abs_ay=abs_ay, speed=speed, seconds=float(sel.sum() * dt), stats=tuple(stats))


def measure_model_error(inp, yhat, source: str = "", method: str = ""):
    """The model-error cells of a record from its out-of-sample predictions (module docstring).

    Parameters
    ----------
    inp : ModelInputs
        The record: ``y`` measured, ``speed``, ``segments``, ``dt``.
    yhat : ndarray (T, 3)
        Out-of-sample predictions (:func:`out_of_sample`).
    source, method : str
        Written into the section.

    Returns
    -------
    ModelError or None
        None when no cell holds :data:`MIN_SECONDS` of data.
    """
    from vehicle_models.model_error import ModelError

    y = np.asarray(inp.y, float)
    err = y - np.asarray(yhat, float)
    dt = float(inp.dt) if inp.dt else float(np.median(np.diff(inp.t)))
    use = np.zeros(y.shape[0], bool)
    skip = int(round(SKIP_SECONDS / dt))
    for a, b in (tuple(inp.segments) or ((0, y.shape[0]),)):
        use[a + skip:b] = True
    use &= np.all(np.isfinite(err), axis=1)
    a_abs, v = np.abs(y[:, 0]), np.asarray(inp.speed, float)
    need = int(np.ceil(MIN_SECONDS / dt))
    cells = []
    for lo, hi in zip(AY_EDGES, AY_EDGES[1:]):
        band = use & (a_abs >= lo) & (a_abs < hi)
        if band.sum() < need:
            continue
        cells.append(_cell(err, band, dt, (lo, hi), None))
        sub = [(s0, s1, band & (v >= s0) & (v < s1)) for s0, s1 in zip(SPEED_EDGES, SPEED_EDGES[1:])]
        sub = [x for x in sub if x[2].sum() >= need]
        if len(sub) >= 2:
            cells += [_cell(err, m, dt, (lo, hi), (s0, s1)) for s0, s1, m in sub]
    if not cells:
        return None
    return ModelError(cells=tuple(cells), source=source, method=method)


def with_model_error(vehicle, inp, names=(), source: str = ""):
    """``vehicle`` with the ``model_error`` it shows on the record (what ``fit`` and ``explain`` write).

    Parameters
    ----------
    vehicle : VehicleParams
        The fitted model.
    inp : ModelInputs
        The calibration record.
    names : sequence of str
        The parameters fitted on it (re-fitted per fold).
    source : str
        What measured it (e.g. ``explain on slalom.csv``).

    Returns
    -------
    VehicleParams
        With :attr:`~vehicle_models.params.VehicleParams.model_error` set (None when the record
        is too short for a cell).
    """
    import dataclasses

    log_index = np.zeros(inp.t.size, int) if inp.log_index is None else np.asarray(inp.log_index)
    folds = "the logs" if np.unique(log_index).size > 1 else "2 folds of interleaved blocks"
    how = (f"out-of-sample: {', '.join(names)} re-fitted on the other folds ({folds})" if names
           else "the model as given (nothing fitted on the record)")
    me = measure_model_error(inp, out_of_sample(vehicle, inp, names), source=source, method=how)
    return dataclasses.replace(vehicle, model_error=me)
