"""Speed scheduling of the discrete observers.

The 3-DOF model depends on ``v_x`` (through the ``1/v_x`` tyre terms and the
``v_x r`` terms) and the speed changes during a maneuver.  Each observer is
designed offline on a speed grid (ZOH model, pole placement and an
observability check at every grid speed) and its matrices are interpolated
linearly in speed at run time, vectorised over runs: speeds ``(n,)`` ->
matrices ``(n, 4, 4)`` etc. (:mod:`observers.grid`).

Designing one observer (:func:`build_scheduled_observer`) takes four steps,
each once and each from the module that owns it:

1. tabulate the model over speed (:func:`observers.model.tabulate_model`,
   shared by the three observers of a bank);
2. judge where pole placement is healthy
   (:func:`observers.lowspeed.unhealthy_speed`) and so the share of the
   placement in the gain at each grid speed
   (:func:`observers.lowspeed.blend_weights`);
3. place the poles (:func:`observers.design.placement_gain`, after the
   observability check) or take the steady-state Kalman gain at low speed
   (:func:`observers.lowspeed.kalman_gain`);
4. blend the two gains where both are used.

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

from dataclasses import dataclass, field

import numpy as np

from diagbench.core.errors import ConfigError, closest
from vehicle_models.effects import effects_of
from vehicle_models.linear import OUTPUTS, STATES
from vehicle_models.params import VehicleParams

from observers.design import check_observable, placement_gain
from observers.grid import blend, speed_grid, weights
from observers.lowspeed import BLEND, LOW_SPEED_LIMIT, blend_weights, design_noise, kalman_gain, unhealthy_speed
from observers.model import placed_states, tabulate_model
from observers.poles import observer_poles

__all__ = ["ScheduledObserver", "build_scheduled_observer"]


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
        is used up to there); None if never (:func:`~observers.lowspeed.unhealthy_speed`).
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
        state (see :func:`~observers.poles.observer_poles`).
    dt : float
        ECU sample time [s].
    grid : (g,) array, optional
        Scheduling speeds; default :func:`~observers.grid.speed_grid`.
    model : dict, optional
        :func:`~observers.model.tabulate_model` of the same vehicle, grid, dt and effects (shared by a bank).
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
    grid = _checked_grid(sensor, grid)
    # step 1: the model over speed (a bank tabulates it once for its three observers)
    if model is None:
        effects = effects_of(vehicle.effects) if effects is None else effects
        model = tabulate_model(vehicle, grid, dt, effects)
    C, D, Ad, Bd = (model[k] for k in ("C", "D", "Ad", "Bd"))
    n = model["A"].shape[-1]
    states = tuple(model.get("states", STATES if n == len(STATES) else [f"x{j}" for j in range(n)]))
    offset = np.asarray(model.get("offset", np.zeros(len(OUTPUTS))), dtype=float)
    keep = placed_states(model, sensor, n)
    kept_states = tuple(states[j] for j in keep)
    p = observer_poles(poles, kept_states, f"observer '{sensor}' poles", dt=dt)
    i = OUTPUTS.index(sensor)
    sigma = design_noise(vehicle.sensors, OUTPUTS)
    # step 2: where the placement is healthy, so its share of the gain at each grid speed
    v_b = None
    if grid[0] < LOW_SPEED_LIMIT * (1.0 + BLEND):
        v_b = unhealthy_speed(vehicle, sensor, p, dt, effects_of(vehicle.effects) if effects is None else effects)
    weight = blend_weights(grid, v_b)
    # steps 3 and 4: the placed or the Kalman gain at each grid speed, blended where both are used
    Ci, Di = C[:, i : i + 1, :], D[:, i : i + 1, :]
    L = _gain_table(model, Ci, keep, kept_states, sensor, p, dt, grid, weight, float(sigma[i]))
    M = np.linalg.solve(Ad, L)
    return ScheduledObserver(sensor, p, float(dt), grid, Ad, Bd, L, M, Ci.copy(), Di.copy(), C, D,
                             offset=offset.copy(), states=states, weight=weight, switch_speed=v_b)


def _checked_grid(sensor: str, grid) -> np.ndarray:
    """The scheduling grid of :func:`build_scheduled_observer` (default :func:`~observers.grid.speed_grid`),
    after checking the sensor and the grid."""
    if sensor not in OUTPUTS:
        raise ConfigError(f"observer sensor '{sensor}' is unknown; expected one of {list(OUTPUTS)}{closest(sensor, OUTPUTS)}")
    grid = speed_grid() if grid is None else np.asarray(grid, dtype=float)
    if grid.ndim != 1 or grid.size < 2 or np.any(np.diff(grid) <= 0):
        raise ConfigError("observer speed grid: expected at least two strictly increasing speeds")
    return grid


def _gain_table(model: dict, Ci, keep, kept_states, sensor: str, p, dt: float, grid, weight, sigma: float):
    """Predictor gains ``L`` (g, n, 1) of one observer at the grid speeds.

    The placement where ``weight`` is 1 (checked observable first, lowest
    failing speed first), the steady-state Kalman gain where it is 0, and in
    between the current-estimator gains of the two blended by ``weight``.
    Only the :func:`~observers.model.placed_states` ``keep`` get a gain.
    """
    A, Ad, Bd = model["A"], model["Ad"], model["Bd"]
    Ar, Cr, Adr, Bdr = A[:, keep][:, :, keep], Ci[:, :, keep], Ad[:, keep][:, :, keep], Bd[:, keep]
    for g, v in enumerate(grid):  # lowest failing speed first (where the placement is used)
        if weight[g] > 0.0:
            check_observable(Ar[g], Cr[g], sensor, float(v), kept_states)
    L = np.zeros((grid.size, Ad.shape[-1], 1))
    for g, v in enumerate(grid):
        if weight[g] == 1.0:
            L[g, keep] = placement_gain(Adr[g], Cr[g], p, dt, sensor, float(v), form="L")
            continue
        Mg = (1.0 - weight[g]) * kalman_gain(Adr[g], Bdr[g], Cr[g], sigma, sensor, float(v))
        if weight[g] > 0.0:  # blend the current-estimator gains of the two structures
            Mg = Mg + weight[g] * placement_gain(Adr[g], Cr[g], p, dt, sensor, float(v))
        L[g, keep] = Adr[g] @ Mg
    return L
