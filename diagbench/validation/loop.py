"""The model-validation loop as library calls: ``compare``, ``fit`` and ``explain`` on a measurement.

These are the public entry points (``import diagbench as db; db.compare(...)``);
the CLI commands of the same names are thin layers over them.  Each takes a
vehicle (a :class:`~vehicle_models.params.VehicleParams`, a path or a shipped
vehicle name) and a measurement (a :class:`~diagbench.measurements.Measurement`
or a path, loaded with :func:`~diagbench.measurements.load_measurement`), and
returns a result object:

* :func:`compare` -> :class:`CompareResult` (where the model fails);
* :func:`fit` -> :class:`~diagbench.validation.fit.FitResult` (parameters);
* :func:`explain` -> :class:`~diagbench.validation.explain.ExplainResult`
  (which effect is missing).

The measurement as the model sees it is a
:class:`~diagbench.measurements.inputs.ModelInputs`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from diagbench.core.errors import ArgumentError
from diagbench.core.signals import SENSORS
from diagbench.measurements.inputs import ModelInputs, model_inputs

__all__ = ["DEFAULT_TOLERANCE", "CompareResult", "checks", "model_outputs", "compare", "fit", "explain"]

#: error tolerances of the "where it fails" intervals, SI
DEFAULT_TOLERANCE = {"ay": 0.5, "yaw_rate": np.deg2rad(1.5), "roll_rate": np.deg2rad(1.5)}


def _vehicle(v):
    if isinstance(v, (str, Path)):
        from vehicle_models.params import load_vehicle

        return load_vehicle(v)
    return v


def _inputs(measurement, vehicle) -> tuple:
    """``(ModelInputs, [Measurement, ...])`` from a Measurement, ModelInputs, path, or a list of them."""
    items = list(measurement) if isinstance(measurement, (list, tuple)) else [measurement]
    parts, loaded = [], []
    for item in items:
        if isinstance(item, ModelInputs):
            parts.append(item)
            continue
        if isinstance(item, (str, Path)):
            from diagbench.measurements import load_measurement

            item = load_measurement(item, vehicle=vehicle)
        loaded.append(item)
        parts.append(model_inputs(item))
    if not parts:
        raise ArgumentError("measurement", "give at least one measurement")
    return ModelInputs.concat(parts), loaded


@dataclass
class CompareResult:
    """Outcome of :func:`compare`.

    Parameters
    ----------
    summary : dict
        The ``compare.json`` structure of the model: per-signal ``fit_percent``,
        ``nrmse``, lag, failure intervals, binned and band errors, residual
        correlations; ``overall_nrmse``, ``vehicle``, ``effects``.
    simulated : dict
        ``ay, yaw_rate, roll_rate`` -> (T,) model outputs.
    inputs : ModelInputs
        The measurement as the model saw it.
    baseline : dict or None
        The same structure for the baseline vehicle, if one was given.
    baseline_simulated : dict or None
        Its outputs.
    measurement : Measurement, list of Measurement or None
        The loaded measurement(s) (None if :class:`ModelInputs` were given).
    warnings : list of str
        What the user must see (:func:`checks`).
    """

    summary: dict
    simulated: dict
    inputs: ModelInputs
    baseline: dict | None = None
    baseline_simulated: dict | None = None
    measurement: object = None
    warnings: list = field(default_factory=list)

    @property
    def overall_nrmse(self) -> float:
        """Mean NRMSE over ``ay, yaw_rate, roll_rate``."""
        return float(self.summary["overall_nrmse"])

    def fit_percent(self) -> dict:
        """Per-signal fit [%] (100 = perfect, as MATLAB's ``compare``).

        Returns
        -------
        dict
        """
        return {k: float(self.summary["signals"][k]["fit_percent"]) for k in SENSORS}


def _intervals_to_log_time(summary: dict, inp: ModelInputs) -> None:
    """Failure-interval times of ``compare_summary`` (model time) -> seconds of log time, in place."""
    for w in summary.get("where_it_fails", {}).values():
        for key, val in w.items():
            if isinstance(val, list) and val and isinstance(val[0], dict) and "start" in val[0]:
                for iv in val:
                    for k in ("start", "end", "peak_time"):
                        if iv.get(k) is not None:
                            iv[k] = round(float(inp.to_log_time(iv[k])), 6)


def startup_error(inp: ModelInputs, y: np.ndarray) -> dict:
    """The error of the first seconds of every piece apart from the rest (``compare.json`` ``startup``).

    Each part's RMS error is divided by the signal's spread over the whole
    record, so the two NRMSE add up as shares of one scale.

    Parameters
    ----------
    inp : ModelInputs
    y : (T, 3) array
        The model's outputs.

    Returns
    -------
    dict
        ``initial`` (how the state was chosen), ``window_s``, and per signal
        ``nrmse_start`` and ``nrmse_rest``.
    """
    from vehicle_models.initial_estimate import INITIAL_WINDOW

    m = inp.startup_mask()
    out = {"initial": inp.initial, "intersample": inp.intersample, "window_s": INITIAL_WINDOW, "signals": {}}
    for i, k in enumerate(SENSORS):
        a, b = inp.y[:, i], y[:, i]
        ok = np.isfinite(a) & np.isfinite(b)
        sd = float(np.std(a[ok])) if ok.any() else 0.0
        row = {}
        for name, sel in (("nrmse_start", m & ok), ("nrmse_rest", ~m & ok)):
            row[name] = round(float(np.sqrt(np.mean((a[sel] - b[sel]) ** 2)) / sd), 6) if sel.any() and sd > 0 \
                else None
        out["signals"][k] = row
    return out


def _summary(vehicle, inp: ModelInputs, tolerance) -> tuple[dict, dict]:
    from vehicle_models.effects import effects_of

    from diagbench.validation.excitation import excitation
    from diagbench.validation.metrics import compare_summary

    y = inp.simulate([(vehicle, effects_of(vehicle.effects))])[0]
    sim = {k: y[:, i] for i, k in enumerate(SENSORS)}
    s = compare_summary(inp.measured, sim, inp.t, {"steer": inp.steer, "speed": inp.speed}, tolerance,
                        min_duration=0.05, merge_gap=0.2)
    s["startup"] = startup_error(inp, y)
    s["excitation"] = excitation(inp.t, inp.steer, inp.speed, inp.y, inp.segments)
    _intervals_to_log_time(s, inp)
    s["vehicle"] = vehicle.name
    s["effects"] = {k: dict(p) for k, p in vehicle.effects.items()}
    return s, sim


def checks(vehicle, inp: ModelInputs, simulated: dict, measurements=()) -> list:
    """Every warning a user must see before trusting a comparison.

    Data quality and sign findings of the loader, model-based sign and
    steer-gain checks (:mod:`~diagbench.validation.sanity`) and an
    oversteering vehicle.

    Parameters
    ----------
    vehicle : VehicleParams
    inp : ModelInputs
    simulated : dict
        The model's outputs on ``inp``.
    measurements : sequence of Measurement
        The loaded logs (their quality warnings).

    Returns
    -------
    list of str
    """
    from diagbench.validation.sanity import sign_checks, steer_gain_check, vehicle_info

    out = []
    for m in measurements:
        q = getattr(m, "quality", None)
        for w in getattr(q, "warnings", []) or []:
            out.append(f"{Path(m.source).name}: {w}" if len(measurements) > 1 else str(w))
    out += sign_checks(inp.measured, simulated)
    g = steer_gain_check(inp.measured["yaw_rate"], simulated["yaw_rate"], vehicle.steering.ratio)
    if g:
        out.append(g)
    info = vehicle_info(vehicle)
    if info["warning"]:
        out.append(info["warning"])
    return out


def model_outputs(inp: ModelInputs, vehicle, effects) -> dict:
    """The model's ``ay, yaw_rate, roll_rate`` on the inputs (what :func:`checks` compares with the log).

    Parameters
    ----------
    inp : ModelInputs
    vehicle : VehicleParams
    effects : mapping
        Effect name -> parameters of the simulated model (e.g. ``vehicle.effects``).

    Returns
    -------
    dict
        ``ay, yaw_rate, roll_rate`` -> (T,) arrays.
    """
    from vehicle_models.effects import effects_of

    y = inp.simulate([(vehicle, effects_of(effects))])[0]
    return {k: y[:, i] for i, k in enumerate(SENSORS)}


def _initial(inp: ModelInputs, initial: str, intersample: str = "foh") -> ModelInputs:
    from dataclasses import replace

    from vehicle_models.response import INITIAL_MODES, INTERSAMPLE

    if initial not in INITIAL_MODES:
        raise ArgumentError("initial", f"expected one of {', '.join(INITIAL_MODES)}, got {initial!r}")
    if intersample not in INTERSAMPLE:
        raise ArgumentError("intersample", f"expected one of {', '.join(INTERSAMPLE)}, got {intersample!r}")
    return replace(inp, initial=initial, intersample=intersample)


def compare(vehicle, measurement, tolerance=None, baseline=None, initial: str = "estimate",
            intersample: str = "foh") -> CompareResult:
    """Compare the model with a measurement: fit per signal, where and how it fails.

    Parameters
    ----------
    vehicle : VehicleParams, str or Path
        The model (with its ``effects``).
    measurement : Measurement, ModelInputs, str or Path
        The log.
    tolerance : mapping, optional
        Sensor -> error tolerance (SI) of the failure intervals; default :data:`DEFAULT_TOLERANCE`.
    baseline : VehicleParams, str or Path, optional
        A second model, compared on the same data.
    initial : {"estimate", "steady", "zero"}
        Each piece's initial state: fitted to its first seconds (default),
        matched to its first samples near steady state, or rest.
    intersample : {"foh", "zoh"}
        The logged steer and speed vary linearly between samples (default: a
        sampled continuous signal) or are held until the next sample (an input
        that really is stepped, e.g. a steer-by-wire command logged at its task
        rate); MATLAB's ``InterSample``.

    Returns
    -------
    CompareResult

    Raises
    ------
    ArgumentError
        For an unknown sensor in ``tolerance`` or a tolerance <= 0.
    DataError
        If the measurement cannot drive the model.
    """
    tol = dict(DEFAULT_TOLERANCE)
    for k, val in (tolerance or {}).items():
        if k not in tol:
            from diagbench.core.errors import closest

            raise ArgumentError("tolerance", f"unknown signal '{k}'{closest(k, tol)}; expected {sorted(tol)}")
        if not float(val) > 0:
            raise ArgumentError("tolerance", f"{k}: must be > 0, got {val!r}")
        tol[k] = float(val)
    v = _vehicle(vehicle)
    inp, ms = _inputs(measurement, v)
    inp = _initial(inp, initial, intersample)
    summary, sim = _summary(v, inp, tol)
    out = CompareResult(summary, sim, inp, measurement=ms[0] if len(ms) == 1 else ms,
                        warnings=checks(v, inp, sim, ms))
    if baseline is not None:
        out.baseline, out.baseline_simulated = _summary(_vehicle(baseline), inp, tol)
    return out


def fit(vehicle, measurement, params, max_nfev: int = 60, initial: str = "estimate", intersample: str = "foh"):
    """Estimate vehicle (or effect) parameters by simulation-error minimisation.

    Parameters
    ----------
    vehicle : VehicleParams, str or Path
        The model; its effects stay in it.
    measurement : Measurement, ModelInputs, str, Path or a list of them
        One log or several (fitted together).
    params : sequence of str
        Vehicle keys (``cornering_stiffness_front``) or ``effect.param``.
    max_nfev : int
        Most function evaluations of the least-squares search.
    initial : {"estimate", "steady", "zero"}
        Each piece's initial state (as in :func:`compare`), re-estimated for every variant tried.
    intersample : {"foh", "zoh"}
        As in :func:`compare`.

    Returns
    -------
    FitResult
        ``vehicle_`` and ``effects_`` hold the fitted model.

    Raises
    ------
    ArgumentError
        For an unknown, duplicated or not fittable parameter name (argument ``names``).
    """
    from diagbench.validation.fit import fit_parameters

    v = _vehicle(vehicle)
    inp, _ = _inputs(measurement, v)
    inp = _initial(inp, initial, intersample)
    return fit_parameters(v, v.effects, list(params), inp.t, inp.steer, inp.speed, inp.y, max_nfev=max_nfev,
                          segments=inp.segments, initial=inp.initial, intersample=inp.intersample)


def explain(vehicle, measurement, candidates=None, steps: int = 1, fit=(), progress=None, initial: str = "estimate",
            intersample: str = "foh"):
    """Rank the catalogue effects the model lacks and name the ones the data need.

    Parameters
    ----------
    vehicle : VehicleParams, str or Path
        The model (its effects are the baseline).
    measurement : Measurement, ModelInputs, str, Path or a list of them
        One log or several of the same car (then scored across the logs).
    candidates : sequence of str, optional
        Effect names to try; default every catalogue effect the model lacks.
    steps : int
        Add each verdict and explain again, at most this many times.
    fit : sequence of str
        Vehicle parameters fitted jointly with every candidate and the baseline.
    progress : callable, optional
        ``progress(done, total, label)`` after each candidate.
    initial : {"estimate", "steady", "zero"}
        Each piece's initial state (as in :func:`compare`), re-estimated for every candidate and fit.
    intersample : {"foh", "zoh"}
        As in :func:`compare`.

    Returns
    -------
    ExplainResult
        The first step; ``.steps`` holds every step, ``.final_vehicle()`` the extended model.

    Raises
    ------
    ArgumentError
        For ``steps < 1``, an unknown candidate or a bad ``fit`` name.
    """
    from vehicle_models.effects import EFFECTS

    from diagbench.validation.explain import explain_steps
    from diagbench.validation.fit import Parameterisation

    if int(steps) < 1:
        raise ArgumentError("steps", "expected an integer >= 1")
    for c in candidates or ():
        if c not in EFFECTS:
            from diagbench.core.errors import closest

            raise ArgumentError("candidates", f"unknown effect '{c}'{closest(c, EFFECTS)}; known: {sorted(EFFECTS)}")
    v = _vehicle(vehicle)
    if fit:
        try:
            Parameterisation(v, v.effects, list(fit))
        except ArgumentError as err:
            raise ArgumentError("fit", err.detail) from None
    inp, _ = _inputs(measurement, v)
    inp = _initial(inp, initial, intersample)
    return explain_steps(v, inp.t, inp.steer, inp.speed, inp.y, steps=steps, candidates=candidates, fit=tuple(fit),
                         segments=inp.segments, log_index=inp.log_index, progress=progress, initial=inp.initial,
                         intersample=inp.intersample)
