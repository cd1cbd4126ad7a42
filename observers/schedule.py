"""Speed scheduling of the discrete observers.

The 3-DOF model depends on ``v_x`` (through the ``1/v_x`` tyre terms and the
``v_x r`` terms) and the speed changes during a maneuver.  Each observer is
designed offline on a speed grid (ZOH model, pole placement and an
observability check at every grid speed) and its matrices are interpolated
linearly in speed at run time, vectorised over runs: speeds ``(n,)`` ->
matrices ``(n, 4, 4)`` etc.

Model effects (``vehicle_models.effects``) enter through
:func:`~vehicle_models.effects.augmented_matrices` with ``pade=True``: the
observer model then has ``n = 4 + k`` states (steering lag, a Padé state for
a positive dead time, lagged slips) and modified output rows; its constant
output offset (``sensor_bias``) is kept in :attr:`ScheduledObserver.offset`.
Without effects the tables are exactly those of ``linear_matrices``.

Interpolating the gain rather than re-placing the poles at every step keeps
the ECU task cheap.  Between grid speeds the error dynamics are not exactly the
target ``exp(p dt)``: with the default grid the spectral radius stays within
~0.015 of ``exp(max Re p dt)`` (the decay rate), while single eigenvalues move by
up to ~0.03 (pole placement with one output is ill-conditioned: the placed
eigenvalues move like the square root of the gain error).  A finer grid helps
linearly (tested).
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from diagbench.core.errors import ConfigError, ObservabilityError
from vehicle_models.effects import augmented_matrices, effects_of
from vehicle_models.linear import MIN_SPEED, OUTPUTS, STATES
from vehicle_models.params import VehicleParams

from observers.design import check_observable, discrete_observer_gain, discretise, observer_poles
from observers.lowspeed import BLEND, HEALTHY_NOISE_RATIO, LOW_SPEED_LIMIT, blend_weights, cross_noise, design_noise, kalman_gain

__all__ = ["DEFAULT_GRID", "speed_grid", "interpolate", "weights", "blend", "ScheduledObserver", "tabulate_model",
           "build_scheduled_observer"]

#: Default scheduling grid: 3 to 70 m/s in 0.5 m/s steps (finer below REFINE_BELOW).
DEFAULT_GRID = (3.0, 70.0, 0.5)
REFINE_BELOW = 10.0


def speed_grid(speed_range=None, step: float = DEFAULT_GRID[2], margin: float = 0.0,
               refine_below: float = REFINE_BELOW) -> np.ndarray:
    """Scheduling speeds [m/s].

    Parameters
    ----------
    speed_range : (float, float), optional
        Lowest and highest speed of the scenario; default (3, 70) m/s.  The
        grid starts at ``lo - margin`` (at least the model's ``MIN_SPEED``)
        and its last point is ``>= hi + margin``.
    step : float
        Grid step [m/s] above ``refine_below``.
    margin : float
        Extra speed [m/s] added below ``lo`` and above ``hi``.
    refine_below : float
        Below this speed [m/s] the spacing is relative, ``step / refine_below`` of
        the speed (geometric grid, 0.15 m/s at 3 m/s by default), because the
        model's ``1/v_x`` terms change fastest there.  0 disables it.

    Returns
    -------
    ndarray (g,)
        Strictly increasing speeds [m/s], ``g >= 2``.

    Raises
    ------
    ConfigError
        ``lo > hi``, a non-finite bound, ``step <= 0``, or a range entirely
        below ``MIN_SPEED``.

    Examples
    --------
    >>> speed_grid((12.0, 14.0)).tolist()
    [12.0, 12.5, 13.0, 13.5, 14.0]
    """
    lo, hi = DEFAULT_GRID[:2] if speed_range is None else (float(speed_range[0]), float(speed_range[1]))
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ConfigError(f"speed_range: expected (low, high) with low <= high in m/s, got {speed_range!r}")
    if not step > 0:
        raise ConfigError(f"speed grid step must be > 0 m/s, got {step!r}")
    lo, hi = max(lo - margin, MIN_SPEED), hi + margin
    if lo > hi:
        raise ConfigError(f"speed_range: {speed_range!r} lies below the model's minimum speed {MIN_SPEED:g} m/s")
    parts = []
    if refine_below > 0 and lo < refine_below:
        top = min(hi, refine_below)
        ratio = 1.0 + step / refine_below
        num = max(int(np.ceil(np.log(top / lo) / np.log(ratio) - 1e-9)) + 1, 2)
        parts.append(np.geomspace(lo, top, num) if top > lo else np.array([lo]))
        lo = top
    if hi > lo or not parts:
        count = max(int(np.ceil((hi - lo) / step - 1e-9)) + 1, 2)
        parts.append(lo + step * np.arange(count))
    grid = np.unique(np.concatenate(parts))
    return grid if grid.size >= 2 else np.array([grid[0], grid[0] + step])


def interpolate(grid: np.ndarray, table: np.ndarray, speed, what: str = "observer") -> np.ndarray:
    """Linear interpolation of ``table`` (g, ...) at ``speed`` (n,) -> (n, ...).

    Parameters
    ----------
    grid : ndarray (g,)
        Increasing grid speeds [m/s].
    table : ndarray (g, ...)
        Values at the grid speeds.
    speed : float or array_like (n,)
        Speeds [m/s]; a scalar is treated as ``n = 1``.
    what : str
        Name of the table's owner, for the error message.

    Returns
    -------
    ndarray (n, ...)

    Raises
    ------
    ConfigError
        For a non-finite speed or one outside the grid (beyond a relative
        tolerance of 1e-9; no silent extrapolation: widen the observer's
        ``speed_range`` instead).

    Examples
    --------
    >>> interpolate(np.array([10.0, 20.0]), np.array([1.0, 3.0]), [12.5, 20.0]).tolist()
    [1.5, 3.0]
    """
    return blend(table, *weights(grid, speed, what))


def weights(grid: np.ndarray, speed, what: str = "observer") -> tuple[np.ndarray, np.ndarray]:
    """Grid interval and weight of each speed: the part of :func:`interpolate` shared by all tables.

    Parameters
    ----------
    grid : ndarray (g,)
        Increasing grid speeds [m/s].
    speed : float or array_like (n,)
        Speeds [m/s]; a scalar is treated as ``n = 1``.
    what : str
        Name of the table's owner, for the error message.

    Returns
    -------
    i : ndarray (n,) of int
        Index of the grid interval ``[grid[i], grid[i + 1]]``.
    w : ndarray (n,)
        Weight of ``grid[i + 1]`` (0 .. 1).

    Raises
    ------
    ConfigError
        As :func:`interpolate`.
    """
    speed = np.asarray(speed, dtype=float)
    if speed.ndim == 0:
        speed = speed[None]
    lo, hi = grid[0], grid[-1]
    tol = 1e-9 * max(1.0, hi)
    if np.any(~np.isfinite(speed)) or np.any(speed < lo - tol) or np.any(speed > hi + tol):
        bad = speed[~np.isfinite(speed) | (speed < lo - tol) | (speed > hi + tol)][0]
        raise ConfigError(
            f"{what}: speed {bad:.4g} m/s is outside the scheduling grid [{lo:g}, {hi:g}] m/s; "
            "widen the observer's speed_range"
        )
    s = np.clip(speed, lo, hi)
    i = np.clip(np.searchsorted(grid, s, side="right") - 1, 0, grid.size - 2)
    return i, (s - grid[i]) / (grid[i + 1] - grid[i])


def blend(table: np.ndarray, i: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``table`` (g, ...) interpolated with the intervals and weights of :func:`weights` -> (n, ...).

    Parameters
    ----------
    table : ndarray (g, ...)
        Values at the grid speeds.
    i, w : ndarray (n,)
        From :func:`weights`.

    Returns
    -------
    ndarray (n, ...)
    """
    w = w.reshape(w.shape + (1,) * (table.ndim - 1))
    return (1.0 - w) * table[i] + w * table[i + 1]


@dataclass(frozen=True, eq=False)
class ScheduledObserver:
    """Discrete observer of one sensor, tabulated on a speed grid.

    Arrays have the grid as leading axis ``g``.  Error dynamics at a grid
    speed: predictor ``e+ = (Ad - L C_i) e``; current estimator
    ``e+ = (I - M C_i) Ad e`` with ``M = Ad^-1 L`` (same eigenvalues
    ``exp(p dt)``).

    Attributes
    ----------
    sensor : str
        The sensor whose measurement drives the observer (one of ``OUTPUTS``).
    poles : ndarray (n,) of complex
        The continuous poles [1/s] (``n`` = 4 + extra effect states).
    dt : float
        ECU sample time [s].
    grid : ndarray (g,)
        Scheduling speeds [m/s].
    Ad, Bd : ndarray (g, n, n), (g, n, 1)
        ZOH model.
    L, M : ndarray (g, n, 1)
        Predictor and current-estimator gains.
    Ci, Di : ndarray (g, 1, n), (g, 1, 1)
        The sensor's output row.
    C, D : ndarray (g, 3, n), (g, 3, 1)
        All outputs (``OUTPUTS`` order).
    names : tuple of str
        The tabulated matrices :meth:`at` interpolates.
    offset : ndarray (3,)
        Constant output offset (``y = C x + D u + offset``), in SI.
    states : tuple of str
        The ``n`` state names.
    weight : ndarray (g,) or None
        Share of the pole placement in the gain at each grid speed (0: the
        low-speed steady-state Kalman gain only, 1: placement only;
        :func:`~observers.lowspeed.blend_weights`).
    switch_speed : float or None
        Highest speed [m/s] where the placement is unhealthy (the Kalman gain
        is used up to there); None if never (:func:`unhealthy_speed`).
    """

    sensor: str
    poles: np.ndarray
    dt: float
    grid: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    L: np.ndarray
    M: np.ndarray
    Ci: np.ndarray
    Di: np.ndarray
    C: np.ndarray
    D: np.ndarray
    names: tuple = field(default=("Ad", "Bd", "L", "M", "Ci", "Di", "C", "D"), repr=False)
    offset: np.ndarray = field(default_factory=lambda: np.zeros(len(OUTPUTS)))
    states: tuple = STATES
    weight: np.ndarray | None = None
    switch_speed: float | None = None

    @property
    def n_states(self) -> int:
        """Number of observer states ``n``."""
        return self.Ad.shape[-1]

    def at(self, speed) -> dict[str, np.ndarray]:
        """All matrices interpolated at ``speed`` (n,): name -> (n, ...).

        Parameters
        ----------
        speed : float or array_like (n,)
            Speeds [m/s] inside the grid.

        Returns
        -------
        dict name -> ndarray (n, ...)
            Every matrix of :attr:`names`.
        """
        i, w = weights(self.grid, speed, f"observer '{self.sensor}'")
        return {k: blend(getattr(self, k), i, w) for k in self.names}

    def error_matrix(self, speed) -> np.ndarray:
        """Current-estimator error map ``(I - M C_i) Ad`` at ``speed`` (m,) -> (m, n, n).

        Parameters
        ----------
        speed : float or array_like (m,)
            Speeds [m/s] inside the grid.

        Returns
        -------
        ndarray (m, n, n)
            Interpolated gain with the interpolated model.
        """
        m = self.at(speed)
        n = m["Ad"].shape[-1]
        return (np.eye(n) - m["M"] @ m["Ci"]) @ m["Ad"]


def tabulate_model(vehicle: VehicleParams, grid, dt: float, effects=(), extra=None) -> dict:
    """Continuous ``A, B, C, D`` and ZOH ``Ad, Bd`` at every grid speed (g, ...).

    The model is ``augmented_matrices(vehicle, grid, effects, pade=True)``
    (without effects: the plain linear model); the dict also holds its
    ``offset`` (3,) and ``states`` (names).  A negative dead time (logging
    latency) is dropped there, not represented.

    Parameters
    ----------
    vehicle : VehicleParams
    grid : array_like (g,)
        Speeds [m/s].
    dt : float
        ECU sample time [s] of the ZOH model.
    effects : sequence of Effect
        Model effects; default none (the vehicle's ``effects:`` are not read here).
    extra : array_like (e,), optional
        More speeds [m/s] to tabulate in the same pass (one discretisation
        for all; the same numbers as a separate call).

    Returns
    -------
    dict
        ``A, B, C, D, Ad, Bd`` (g, ...) arrays, ``offset`` (3,) [SI] and
        ``states`` (tuple of n names); with ``extra``, also ``extra``: a
        mapping ``A, B, C, D, Ad, Bd`` -> (e, ...) arrays at those speeds.
    """
    grid = np.asarray(grid, dtype=float)
    g = grid.size
    speeds = grid if extra is None else np.concatenate([grid, np.asarray(extra, dtype=float).reshape(-1)])
    m = augmented_matrices(vehicle, speeds, list(effects), pade=True)
    Ad, Bd = discretise(m.A, m.B, dt)
    tables = {"A": m.A, "B": m.B, "C": m.C, "D": m.D, "Ad": Ad, "Bd": Bd}
    out = {k: v if extra is None else v[:g] for k, v in tables.items()}
    out.update({"offset": np.asarray(m.offset, dtype=float).copy(), "states": tuple(m.states),
                "output_states": dict(m.output_states)})
    if extra is not None:
        out["extra"] = {k: v[g:] for k, v in tables.items()}
    return out


def build_scheduled_observer(vehicle: VehicleParams, sensor: str, poles, dt: float,
                             grid: np.ndarray | None = None, model: dict | None = None,
                             effects=None) -> ScheduledObserver:
    """Design the discrete observer of ``sensor`` at every grid speed.

    Parameters
    ----------
    vehicle : VehicleParams
    sensor : {'ay', 'yaw_rate', 'roll_rate'}
    poles : sequence of continuous poles [1/s]
        4 (the body; extra effect states get default poles) or one per model
        state (see :func:`~observers.design.observer_poles`).
    dt : float
        ECU sample time [s].
    grid : (g,) array, optional
        Scheduling speeds; default :func:`speed_grid`.
    model : dict, optional
        :func:`tabulate_model` of the same vehicle, grid, dt and effects (shared by a bank).
    effects : sequence of Effect, optional
        Model effects (used when ``model`` is not given); default
        ``effects_of(vehicle.effects)``.

    Returns
    -------
    ScheduledObserver

    Raises
    ------
    ConfigError
        Unknown sensor, a grid that is not strictly increasing (or has fewer
        than two speeds), or invalid poles.
    ObservabilityError
        At the first (lowest) grid speed where ``(A, C_sensor)`` is not
        observable, or where the placement fails.
    """
    if sensor not in OUTPUTS:
        from diagbench.core.errors import closest

        raise ConfigError(f"observer sensor '{sensor}' is unknown; expected one of {list(OUTPUTS)}{closest(sensor, OUTPUTS)}")
    grid = speed_grid() if grid is None else np.asarray(grid, dtype=float)
    if grid.ndim != 1 or grid.size < 2 or np.any(np.diff(grid) <= 0):
        raise ConfigError("observer speed grid: expected at least two strictly increasing speeds")
    if model is None:
        effects = effects_of(vehicle.effects) if effects is None else effects
        model = tabulate_model(vehicle, grid, dt, effects)
    A, C, D, Ad, Bd = (model[k] for k in ("A", "C", "D", "Ad", "Bd"))
    n = A.shape[-1]
    states = tuple(model.get("states", STATES if n == len(STATES) else [f"x{j}" for j in range(n)]))
    offset = np.asarray(model.get("offset", np.zeros(len(OUTPUTS))), dtype=float)
    keep = _kept(model, sensor, n)
    kept_states = tuple(states[j] for j in keep)
    p = observer_poles(poles, kept_states, f"observer '{sensor}' poles", dt=dt)
    i = OUTPUTS.index(sensor)
    sigma = design_noise(vehicle.sensors, OUTPUTS)
    v_b = None
    if grid[0] < LOW_SPEED_LIMIT * (1.0 + BLEND):
        v_b = unhealthy_speed(vehicle, sensor, p, dt, effects_of(vehicle.effects) if effects is None else effects)
    weight = blend_weights(grid, v_b)
    Ci, Di = C[:, i : i + 1, :], D[:, i : i + 1, :]
    Ar, Cr, Adr, Bdr = A[:, keep][:, :, keep], Ci[:, :, keep], Ad[:, keep][:, :, keep], Bd[:, keep]
    for g, v in enumerate(grid):  # lowest failing speed first (where the placement is used)
        if weight[g] > 0.0:
            check_observable(Ar[g], Cr[g], sensor, float(v), kept_states)
    L = np.zeros((grid.size, n, 1))
    for g, v in enumerate(grid):
        if weight[g] == 1.0:
            L[g, keep] = _placed_gain(Adr[g], Cr[g], p, dt, sensor, float(v), form="L")
            continue
        Mg = (1.0 - weight[g]) * kalman_gain(Adr[g], Bdr[g], Cr[g], float(sigma[i]), sensor, float(v))
        if weight[g] > 0.0:  # blend the current-estimator gains of the two structures
            Mg = Mg + weight[g] * _placed_gain(Adr[g], Cr[g], p, dt, sensor, float(v))
        L[g, keep] = Adr[g] @ Mg
    M = np.linalg.solve(Ad, L)
    return ScheduledObserver(sensor, p, float(dt), grid, Ad, Bd, L, M, Ci.copy(), Di.copy(), C, D,
                             offset=offset.copy(), states=states, weight=weight, switch_speed=v_b)


def _kept(model: dict, sensor: str, n: int) -> np.ndarray:
    """Indices of the states an observer of ``sensor`` places poles on.

    The delay states of the *other* sensors' outputs do not reach this sensor:
    unobservable but stable, they keep their own pole (zero predictor gain
    ``L``; the current-estimator gain ``M = Ad^-1 L`` is not zero there);
    placement and the observability checks use the remaining states.
    """
    passive = sorted(j for s, j in model.get("output_states", {}).items() if s != sensor)
    return np.array([j for j in range(n) if j not in passive])


def _placed_gain(Adr, Cr, p, dt: float, sensor: str, v: float, form: str = "M") -> np.ndarray:
    """Gain of the pole placement at one speed: predictor ``L`` or current-estimator ``M = Ad^-1 L``."""
    try:
        L = discrete_observer_gain(Adr, Cr, p, dt, sensor)
    except ObservabilityError as err:
        raise ObservabilityError(f"{err} (at v_x = {v:.3g} m/s)") from None
    return L if form == "L" else np.linalg.solve(Adr, L)


def unhealthy_speed(vehicle: VehicleParams, sensor: str, poles, dt: float, effects=()) -> float | None:
    """Highest speed up to ``LOW_SPEED_LIMIT`` where the placement of ``poles`` is unhealthy.

    Searched on the fixed grid ``speed_grid((MIN_SPEED, LOW_SPEED_LIMIT))``:
    unhealthy = the placement fails, or a cross-estimate's steady-state noise
    exceeds ``HEALTHY_NOISE_RATIO`` times the compared sensor's noise
    (:mod:`observers.lowspeed`).

    Parameters
    ----------
    vehicle : VehicleParams
        Its sensors give the design noise.
    sensor : str
        The observer's sensor.
    poles : sequence of complex
        All continuous poles of the observer [1/s] (``observer_poles``).
    dt : float
        ECU period [s].
    effects : sequence of Effect
        The observers' model effects.

    Returns
    -------
    float or None
        The speed [m/s], or None if the placement is healthy at every speed of the grid.
    """
    effects = list(effects)
    fx = repr([(type(e).__name__, e.name, sorted(e.values.items())) for e in effects])  # exact float reprs
    p = np.asarray(poles, dtype=complex)
    key = ("speed", repr(vehicle), sensor, p.shape, p.tobytes(), float(dt), fx, MIN_SPEED, LOW_SPEED_LIMIT,
           HEALTHY_NOISE_RATIO)
    if key not in _MEMO:
        _remember(key, _unhealthy_speed(vehicle, sensor, poles, dt, effects, fx))
    _MEMO.move_to_end(key)
    return _MEMO[key]


#: results of :func:`unhealthy_speed` and the reference-grid models they are judged on, by their inputs: a
#: bank designs three observers on one model, and a vehicle's low-speed structure is the same for every
#: scenario (most recent last, at most :data:`_MEMO_SIZE`)
_MEMO: OrderedDict = OrderedDict()
_MEMO_SIZE = 32


def _remember(key, value) -> None:
    _MEMO[key] = value
    while len(_MEMO) > _MEMO_SIZE:
        _MEMO.popitem(last=False)


def _unhealthy_speed(vehicle, sensor, poles, dt, effects, fx) -> float | None:
    """:func:`unhealthy_speed`, computed (``fx``: the fingerprint of ``effects``)."""
    ref = speed_grid((MIN_SPEED, LOW_SPEED_LIMIT))
    key = ("model", repr(vehicle), float(dt), fx, ref.tobytes())
    if key not in _MEMO:
        _remember(key, tabulate_model(vehicle, ref, dt, effects))
    model = _MEMO[key]
    n = model["A"].shape[-1]
    keep = _kept(model, sensor, n)
    i = OUTPUTS.index(sensor)
    sigma = design_noise(vehicle.sensors, OUTPUTS)
    others = [j for j in range(len(OUTPUTS)) if j != i]
    worst = None
    for g, v in enumerate(ref):
        Ad, C = model["Ad"][g], model["C"][g]
        try:  # judged on the observer as built: L zero on the passive states, M = Ad^-1 L on all of them
            L = np.zeros((n, 1))
            L[keep] = _placed_gain(Ad[np.ix_(keep, keep)], C[i : i + 1][:, keep], poles, dt, sensor, float(v),
                                   form="L")
            M = np.linalg.solve(Ad, L)
            F = (np.eye(n) - M @ C[i : i + 1]) @ Ad
            ratio = cross_noise(F, M, C, i, sigma)[others] / sigma[others]
            healthy = bool(np.all(ratio <= HEALTHY_NOISE_RATIO))
        except (ObservabilityError, np.linalg.LinAlgError):
            healthy = False
        if not healthy:
            worst = float(v)
    return worst
