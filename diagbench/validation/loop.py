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
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from diagbench.errors import ArgumentError, DataError
from diagbench.signals import SENSORS
from vehicle_models.response import simulate_model

__all__ = ["DEFAULT_TOLERANCE", "ModelInputs", "model_inputs", "CompareResult", "compare", "fit", "explain"]

#: error tolerances of the "where it fails" intervals, SI
DEFAULT_TOLERANCE = {"ay": 0.5, "yaw_rate": np.deg2rad(1.5), "roll_rate": np.deg2rad(1.5)}


@dataclass(frozen=True)
class ModelInputs:
    """What the model needs from a measurement, checked: uniform time, complete inputs.

    Parameters
    ----------
    t : (T,) array
        Time from the first sample [s], uniform.
    steer : (T,) array
        Road-wheel angle [rad].
    speed : (T,) array
        Forward speed [m/s], >= 1 m/s.
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate`` (SI, NaN where missing).
    source : str
        The measurement's file, for messages.
    """

    t: np.ndarray
    steer: np.ndarray
    speed: np.ndarray
    y: np.ndarray
    source: str = ""

    @property
    def measured(self) -> dict:
        """``ay, yaw_rate, roll_rate`` -> (T,) arrays."""
        return {k: self.y[:, i] for i, k in enumerate(SENSORS)}


def model_inputs(m) -> ModelInputs:
    """Check a measurement for what the model needs and return its inputs and outputs.

    Parameters
    ----------
    m : Measurement

    Returns
    -------
    ModelInputs

    Raises
    ------
    DataError
        For non-uniform sampling, missing input values or a speed below 1 m/s, naming the file and column.
    """
    src = str(getattr(m, "path", "") or getattr(m, "source", "") or "measurement")
    t = np.asarray(m.time, float) - float(m.time[0])
    dt = np.diff(t)
    med = float(np.median(dt))
    bad = np.flatnonzero(np.abs(dt - med) > 0.01 * med)
    if bad.size:
        raise DataError(f"{src}: time: sampling is not uniform ({bad.size} irregular interval(s), the first at "
                        f"t = {t[bad[0]]:.3f} s, median step {med:g} s); the model is simulated on a uniform grid: "
                        "resample the log or cut it at the gap")
    for k in ("steer", "speed"):
        x = np.asarray(m.signals[k], float)
        if not np.all(np.isfinite(x)):
            i = int(np.flatnonzero(~np.isfinite(x))[0])
            raise DataError(f"{src}: column '{k}': {int((~np.isfinite(x)).sum())} missing value(s), the first at "
                            f"t = {t[i]:.3f} s; the model needs a complete input signal")
    speed = np.asarray(m.signals["speed"], float)
    if float(np.min(speed)) < 1.0:
        raise DataError(f"{src}: column 'speed' drops below 1 m/s (min {float(np.min(speed)):.2f}); the 3-DOF "
                        "model is not defined near standstill: cut the log to the driving part")
    y = np.stack([np.asarray(m.signals[k], float) for k in SENSORS], axis=-1)
    return ModelInputs(t, np.asarray(m.signals["steer"], float), speed, y, src)


def _vehicle(v):
    if isinstance(v, (str, Path)):
        from vehicle_models.params import load_vehicle

        return load_vehicle(v)
    return v


def _inputs(measurement, vehicle) -> tuple:
    if isinstance(measurement, ModelInputs):
        return measurement, None
    if isinstance(measurement, (str, Path)):
        from diagbench.measurements import load_measurement

        measurement = load_measurement(measurement, vehicle=vehicle)
    return model_inputs(measurement), measurement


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
    measurement : Measurement or None
        The loaded measurement (None if :class:`ModelInputs` were given).
    """

    summary: dict
    simulated: dict
    inputs: ModelInputs
    baseline: dict | None = None
    baseline_simulated: dict | None = None
    measurement: object = None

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


def _summary(vehicle, inp: ModelInputs, tolerance) -> tuple[dict, dict]:
    from .metrics import compare_summary

    sim = simulate_model(vehicle, inp.t, inp.steer, inp.speed)
    s = compare_summary(inp.measured, sim, inp.t, {"steer": inp.steer, "speed": inp.speed}, tolerance,
                        min_duration=0.05, merge_gap=0.2)
    s["vehicle"] = vehicle.name
    s["effects"] = {k: dict(p) for k, p in vehicle.effects.items()}
    return s, sim


def compare(vehicle, measurement, tolerance=None, baseline=None) -> CompareResult:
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
            from diagbench.errors import closest

            raise ArgumentError("tolerance", f"unknown signal '{k}'{closest(k, tol)}; expected {sorted(tol)}")
        if not float(val) > 0:
            raise ArgumentError("tolerance", f"{k}: must be > 0, got {val!r}")
        tol[k] = float(val)
    v = _vehicle(vehicle)
    inp, m = _inputs(measurement, v)
    summary, sim = _summary(v, inp, tol)
    out = CompareResult(summary, sim, inp, measurement=m)
    if baseline is not None:
        out.baseline, out.baseline_simulated = _summary(_vehicle(baseline), inp, tol)
    return out


def fit(vehicle, measurement, params, max_nfev: int = 60):
    """Estimate vehicle (or effect) parameters by simulation-error minimisation.

    Parameters
    ----------
    vehicle : VehicleParams, str or Path
        The model; its effects stay in it.
    measurement : Measurement, ModelInputs, str or Path
    params : sequence of str
        Vehicle keys (``cornering_stiffness_front``) or ``effect.param``.
    max_nfev : int
        Most function evaluations of the least-squares search.

    Returns
    -------
    FitResult
        ``vehicle_`` and ``effects_`` hold the fitted model.

    Raises
    ------
    ArgumentError
        For an unknown, duplicated or not fittable parameter name (argument ``names``).
    """
    from .fit import fit_parameters

    v = _vehicle(vehicle)
    inp, _ = _inputs(measurement, v)
    return fit_parameters(v, v.effects, list(params), inp.t, inp.steer, inp.speed, inp.y, max_nfev=max_nfev)


def explain(vehicle, measurement, candidates=None, steps: int = 1, fit_fraction: float = 0.7):
    """Rank the catalogue effects the model lacks and name the one the data need.

    Parameters
    ----------
    vehicle : VehicleParams, str or Path
        The model (its effects are the baseline).
    measurement : Measurement, ModelInputs, str or Path
    candidates : sequence of str, optional
        Effect names to try; default every catalogue effect the model lacks.
    steps : int
        Add each verdict and explain again, at most this many times.
    fit_fraction : float
        Share of the record the candidates are fitted on (the rest scores them).

    Returns
    -------
    ExplainResult
        The first step; ``.steps`` holds every step, ``.final_effects()`` the extended model's effects.

    Raises
    ------
    ArgumentError
        For ``steps < 1`` or an unknown candidate.
    """
    from vehicle_models.effects import EFFECTS

    from .explain import explain_steps

    if int(steps) < 1:
        raise ArgumentError("steps", "expected an integer >= 1")
    for c in candidates or ():
        if c not in EFFECTS:
            from diagbench.errors import closest

            raise ArgumentError("candidates", f"unknown effect '{c}'{closest(c, EFFECTS)}; known: {sorted(EFFECTS)}")
    v = _vehicle(vehicle)
    inp, _ = _inputs(measurement, v)
    return explain_steps(v, inp.t, inp.steer, inp.speed, inp.y, steps=steps, candidates=candidates,
                         fit_fraction=fit_fraction)
