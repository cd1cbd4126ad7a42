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

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from diagbench.core.errors import ArgumentError, DataError
from diagbench.core.signals import SENSORS

__all__ = ["DEFAULT_TOLERANCE", "MIN_MODEL_SPEED", "MIN_PIECE", "ModelInputs", "model_inputs", "CompareResult", "checks",
           "compare", "fit", "explain"]

#: error tolerances of the "where it fails" intervals, SI
DEFAULT_TOLERANCE = {"ay": 0.5, "yaw_rate": np.deg2rad(1.5), "roll_rate": np.deg2rad(1.5)}


#: below this speed [m/s] a log is not used (the 3-DOF model divides by v_x; a car braking to a stop)
MIN_MODEL_SPEED = 2.0
#: shortest piece of a log [s] worth simulating (shorter pieces are dropped, and said so)
MIN_PIECE = 1.0
#: relative jitter of the time steps above which a segment is resampled onto a uniform grid
RESAMPLE_TOL = 0.01


@dataclass(frozen=True)
class ModelInputs:
    """What the model needs from one or several measurements, checked and cut into usable pieces.

    The pieces of every log are concatenated; each is simulated on its own from
    its own initial state (``segments``).

    Parameters
    ----------
    t : (T,) array
        Model time [s]: uniform with step ``dt`` over the concatenated pieces.
    steer : (T,) array
        Road-wheel angle [rad].
    speed : (T,) array
        Forward speed [m/s], >= :data:`MIN_MODEL_SPEED`.
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate`` (SI, NaN where missing).
    source : str
        The measurement file(s), for messages.
    log_time : (T,) array, optional
        Seconds of log time (since each file's first sample) of every sample; default ``t``.
    segments : tuple of (int, int), optional
        Index ranges of the pieces (half-open); default one piece.
    log_index : (T,) int array, optional
        Which log (index into ``logs``) each sample comes from; default all 0.
    logs : tuple of str, optional
        The files, in order.
    findings : tuple of str
        What was done to make the data usable (resampled, cut below a speed, pieces dropped).
    dt : float
        Sample step [s].
    initial : {"estimate", "steady", "zero"}
        How each piece's initial state is chosen
        (:func:`vehicle_models.response.simulate_models`).
    intersample : {"foh", "zoh"}
        How the logged inputs vary between samples: linearly (default) or held
        (:func:`vehicle_models.response.simulate_models`).
    """

    t: np.ndarray
    steer: np.ndarray
    speed: np.ndarray
    y: np.ndarray
    source: str = ""
    log_time: np.ndarray | None = None
    segments: tuple = ()
    log_index: np.ndarray | None = None
    logs: tuple = ()
    findings: tuple = ()
    dt: float = 0.0
    initial: str = "estimate"
    intersample: str = "foh"

    def __post_init__(self):
        T = self.t.size
        if self.log_time is None:
            object.__setattr__(self, "log_time", self.t)
        if not self.segments:
            object.__setattr__(self, "segments", ((0, T),))
        if self.log_index is None:
            object.__setattr__(self, "log_index", np.zeros(T, int))
        if not self.logs:
            object.__setattr__(self, "logs", (self.source,))
        if not self.dt:
            object.__setattr__(self, "dt", float(np.median(np.diff(self.t))) if T > 1 else 0.01)

    @property
    def measured(self) -> dict:
        """``ay, yaw_rate, roll_rate`` -> (T,) arrays."""
        return {k: self.y[:, i] for i, k in enumerate(SENSORS)}

    def simulate(self, variants) -> np.ndarray:
        """Outputs (n, T, 3) of model variants on these inputs, piece by piece from matched initial states.

        Parameters
        ----------
        variants : list of (VehicleParams, sequence of Effect)

        Returns
        -------
        (n, T, 3) array
        """
        from vehicle_models.response import simulate_models

        return simulate_models(variants, self.t, self.steer, self.speed, segments=self.segments, y=self.y,
                               initial=self.initial, intersample=self.intersample)

    def startup_mask(self, seconds: float | None = None) -> np.ndarray:
        """True on the first ``seconds`` (default the initial-state window) of every piece.

        Parameters
        ----------
        seconds : float, optional
            Default :data:`vehicle_models.initial_estimate.INITIAL_WINDOW`.

        Returns
        -------
        (T,) bool array
        """
        from vehicle_models.initial_estimate import INITIAL_WINDOW

        n = int(round((INITIAL_WINDOW if seconds is None else seconds) / self.dt))
        m = np.zeros(self.t.size, bool)
        for a, b in self.segments:
            m[a:min(b, a + n)] = True
        return m

    def to_log_time(self, t_model):
        """Model time(s) -> log time(s) (for reports: where in the file).

        Parameters
        ----------
        t_model : float or array
            Seconds on :attr:`t`.

        Returns
        -------
        float or array
        """
        idx = np.clip(np.rint(np.asarray(t_model, float) / self.dt).astype(int), 0, self.t.size - 1)
        return self.log_time[idx] if np.ndim(idx) else float(self.log_time[idx])

    @classmethod
    def concat(cls, parts) -> "ModelInputs":
        """Several logs as one set of inputs (their pieces side by side).

        Parameters
        ----------
        parts : sequence of ModelInputs
            With the same sample step (within 1 %).

        Returns
        -------
        ModelInputs

        Raises
        ------
        DataError
            If the logs have different sample steps.
        """
        parts = list(parts)
        if len(parts) == 1:
            return parts[0]
        dt = parts[0].dt
        for p in parts[1:]:
            if abs(p.dt - dt) > RESAMPLE_TOL * dt:
                raise DataError(f"{p.source}: sample step {p.dt:g} s differs from {parts[0].source}'s {dt:g} s; "
                                "give logs of one rate")
        segs, off, logs, idx, finds = [], 0, [], [], []
        for i, p in enumerate(parts):
            segs += [(a + off, b + off) for a, b in p.segments]
            idx.append(np.full(p.t.size, i))
            logs.append(p.source)
            finds += [f"{Path(p.source).name}: {f}" for f in p.findings]
            off += p.t.size
        T = off
        return cls(np.arange(T) * dt, np.concatenate([p.steer for p in parts]),
                   np.concatenate([p.speed for p in parts]), np.concatenate([p.y for p in parts]),
                   source=", ".join(logs), log_time=np.concatenate([p.log_time for p in parts]),
                   segments=tuple(segs), log_index=np.concatenate(idx), logs=tuple(logs), findings=tuple(finds),
                   dt=dt)


def _pieces(m, seg, min_speed: float, min_piece: float, findings: list):
    """Index ranges of one loader segment that the model can use (speed high enough, inputs finite)."""
    a, b = seg
    speed = np.asarray(m.signals["speed"][a:b], float)
    steer = np.asarray(m.signals["steer"][a:b], float)
    ok = np.isfinite(speed) & np.isfinite(steer) & (speed >= min_speed)
    lt = np.asarray(m.log_time)
    if not ok.all():
        slow = np.isfinite(speed) & (speed < min_speed)
        if slow.any():
            i = int(np.flatnonzero(slow)[0])
            findings.append(f"speed below {min_speed:g} m/s ({int(slow.sum())} samples from t = {lt[a + i]:.2f} s): "
                            "not used (the model is not defined near standstill)")
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    out = []
    for s0, s1 in zip(edges[::2], edges[1::2]):
        dur = (s1 - s0) * (np.median(np.diff(lt[a:b])) if b - a > 1 else 0.0)
        if dur < min_piece:
            findings.append(f"piece {lt[a + s0]:.2f}-{lt[a + s1 - 1]:.2f} s ({dur:.2f} s) dropped: shorter than "
                            f"{min_piece:g} s")
            continue
        out.append((a + s0, a + s1))
    return out


def _uniform(t, cols: dict, src: str, findings: list):
    """Resample columns onto a uniform grid if the time steps jitter (a logger's clock)."""
    dt = np.diff(t)
    med = float(np.median(dt))
    if np.all(np.abs(dt - med) <= RESAMPLE_TOL * med):
        return t, cols, med
    tu = t[0] + med * np.arange(int(np.floor((t[-1] - t[0]) / med + 1e-9)) + 1)
    findings.append(f"time steps jitter up to {np.max(np.abs(dt - med)) / med:.0%} of {med:g} s from "
                    f"t = {t[0]:.2f} s: resampled onto a uniform {med:g} s grid (linear interpolation)")
    return tu, {k: np.interp(tu, t, v) for k, v in cols.items()}, med


def model_inputs(m, min_speed: float = MIN_MODEL_SPEED, min_piece: float = MIN_PIECE) -> ModelInputs:
    """The pieces of a measurement the model can be driven by, on a uniform grid.

    Each segment of the loader (:attr:`Measurement.segments`) is cut where the
    speed falls below ``min_speed`` (a car braking out of a manoeuvre),
    resampled if its time steps jitter, and dropped if shorter than
    ``min_piece``; all of it is said in :attr:`ModelInputs.findings`.

    Parameters
    ----------
    m : Measurement
    min_speed : float
        Lowest usable speed [m/s].
    min_piece : float
        Shortest usable piece [s].

    Returns
    -------
    ModelInputs

    Raises
    ------
    DataError
        If no piece is left, naming the file and why.
    """
    src = str(getattr(m, "source", "") or "measurement")
    segs = [(s.start, s.stop) for s in getattr(m, "segments", [])] or [(0, len(m.time))]
    lt = np.asarray(getattr(m, "log_time", np.asarray(m.time) - m.time[0]), float)
    findings: list = []
    parts = []
    for seg in segs:
        for a, b in _pieces(m, seg, min_speed, min_piece, findings):
            cols = {k: np.asarray(m.signals[k][a:b], float) for k in ("steer", "speed") + SENSORS}
            tl, cols, step = _uniform(lt[a:b], cols, src, findings)
            parts.append((tl, cols, step))
    if not parts:
        speed = np.asarray(m.signals["speed"], float)
        raise DataError(f"{src}: no usable piece: the model needs at least {min_piece:g} s of driving above "
                        f"{min_speed:g} m/s with a complete steer and speed (speed {np.nanmin(speed):.2f} to "
                        f"{np.nanmax(speed):.2f} m/s){'; ' + findings[-1] if findings else ''}")
    dt = float(np.median([p[2] for p in parts]))
    segments, off = [], 0
    for tl, cols, _ in parts:
        segments.append((off, off + tl.size))
        off += tl.size
    cat = {k: np.concatenate([p[1][k] for p in parts]) for k in parts[0][1]}
    return ModelInputs(np.arange(off) * dt, cat["steer"], cat["speed"], np.stack([cat[k] for k in SENSORS], -1),
                       source=src, log_time=np.concatenate([p[0] for p in parts]), segments=tuple(segments),
                       findings=tuple(findings), dt=dt)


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
