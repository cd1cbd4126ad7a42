"""The observer bank of the paper: one Luenberger observer per inertial sensor.

Observer ``i`` (``ay``, ``yaw_rate`` or ``roll_rate``) is driven by the steer
input and by *its own sensor only*, and estimates all three outputs; its
estimates of the two other sensors are the analytical redundancy compared by
the residuals (``estimates[..., i, j]``: observer of sensor ``i``, estimate of
output ``j``, both in :data:`SENSORS` order).

Form: current estimator (zero extra delay).  At ECU step ``k``::

    x_bar[k] = Ad(v[k-1]) x_hat[k-1] + Bd(v[k-1]) u[k-1]           (time update)
    x_hat[k] = x_bar[k] + M(v[k]) (y_i[k] - C_i x_bar[k] - D_i u[k])  (measurement update)
    y_hat[k] = C x_hat[k] + D u[k]

with ``M = Ad^-1 L`` and ``eig(Ad - L C_i) = exp(p dt)``; the error obeys
``e[k] = (I - M C_i) Ad e[k-1]``, which has the same eigenvalues.  Unlike the
predictor form, ``y_hat[k]`` already uses ``y_i[k]``, so a sensor fault at step
``k`` shows in the other observers' residuals *and* in the faulty observer's
estimates at step ``k``.  The first step (after :meth:`ObserverBank.reset`)
skips the time update: ``x_bar[0]`` is the prior ``x0`` (:meth:`ObserverBank.run`:
by default each observer model's steady state for the first steer and speed, so
a record that starts in a turn starts without an observer transient).

Low speed: below the speed where the placement of the user's poles turns
singular or noisy, each observer switches to a steady-state Kalman gain and
blends back (:mod:`observers.lowspeed`); :attr:`ScheduledObserver.switch_speed`
says where.

Model effects: the observers are built on
``augmented_matrices(vehicle, grid, effects, pade=True)`` (default: the
vehicle file's ``effects:``), so each has ``n = 4 + k`` states.  The user
gives 4 poles per observer (the body) and the extra states get fixed fast
defaults (:func:`observers.poles.observer_poles`), or all ``n``.  A known
sensor offset (``sensor_bias``) is subtracted from the measurements before
the innovation and added back to the estimates: the estimates are those of
what the *sensor* reads, so residuals compare like with like.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from diagbench.core.errors import ObservabilityError, ConfigError, DataError, closest
from vehicle_models.effects import Effect, effects_of, validate_effects
from diagbench.core.signals import SENSORS
from vehicle_models.linear import STATES
from vehicle_models.params import VehicleParams

from observers import cache
from observers.grid import DEFAULT_GRID, blend, speed_grid, weights
from observers.lowspeed import BLEND
from observers.model import tabulate_model
from observers.poles import DEFAULT_POLES, format_poles
from observers.schedule import ScheduledObserver, build_scheduled_observer

__all__ = ["SENSORS", "DEFAULT_DT", "ObserverBank"]

#: Default ECU period [s].
DEFAULT_DT = 0.01
_TABLES = ("Ad", "Bd", "M", "Ci", "Di", "C", "D")
#: :meth:`ObserverBank.run` interpolates the matrices of this many (run, step) pairs at once
_RUN_ROWS = 4096


class ObserverBank:
    """Three speed-scheduled discrete observers, batched over runs.

    Parameters
    ----------
    vehicle : VehicleParams
        The vehicle the observers model.
    poles : mapping sensor -> continuous poles [1/s], optional
        4 body poles (extra effect states get default poles) or one per
        observer state.  Missing sensors use :data:`~observers.poles.DEFAULT_POLES`.
    dt_ecu : float
        ECU period [s].
    speed_range : (float, float), optional
        Speeds the observers must cover [m/s]; default 3 to 70 m/s.  When
        given, the stability between grid speeds is also checked
        (:meth:`check_interpolated_stability`).
    grid_step : float
        Scheduling grid step [m/s].
    effects : sequence of Effect or mapping name -> params, optional
        Model effects of the observers; default ``effects_of(vehicle.effects)``.
        Non-linear ones (``tire_saturation``) are listed but not modelled.

    Attributes
    ----------
    grid : ndarray (g,)
        Scheduling speeds [m/s].
    effects : list of Effect
        The model effects.
    states : tuple of str
        Observer state names (4 body states + the effects' extra states).
    offset : ndarray (3,)
        Known constant sensor offset [SI], :data:`SENSORS` order.
    observers : dict sensor -> ScheduledObserver
    poles : dict sensor -> tuple
        All placed continuous poles per observer [1/s] (4 body + the extra
        states'), real ones as float.

    Raises
    ------
    ConfigError
        Unknown sensor in ``poles``, invalid poles, speed range or effects.
    ObservabilityError
        If a pair ``(A, C_i)`` is unobservable at some grid speed, or (with
        ``speed_range``) the interpolated observer is unstable between grid speeds.
    """

    kind = "luenberger"

    def __init__(self, vehicle: VehicleParams, poles: Mapping | None = None, dt_ecu: float = DEFAULT_DT,
                 speed_range=None, grid_step: float = DEFAULT_GRID[2], effects=None):
        poles = dict(poles or {})
        for key in poles:
            if key not in SENSORS:
                raise ConfigError(f"observer poles: unknown sensor '{key}'; expected {list(SENSORS)}{closest(key, SENSORS)}")
        self.vehicle = vehicle
        self.dt = float(dt_ecu)
        self.speed_range = None if speed_range is None else (float(speed_range[0]), float(speed_range[1]))
        self.grid_step = float(grid_step)
        self.grid = speed_grid(self.speed_range, self.grid_step)
        self.effects: list[Effect] = _effects(vehicle, effects)
        #: known zero offset of the steer measurement (``steer_offset``), subtracted before the observers use it
        self.steer_offset = float(sum(e.input_offset() for e in self.effects))
        poles = {s: poles.get(s, DEFAULT_POLES[s]) for s in SENSORS}
        key = cache.bank_key(vehicle, poles, self.dt, self.speed_range, self.grid_step, self.effects)
        stored = cache.load_bank(key, SENSORS)  # designed before from the same inputs and code (observers.cache)
        if stored is None:
            self._design(vehicle, poles)
            cache.store_bank(key, self.states, self.offset, self.observers, getattr(self, "spectral_radius", None))
        else:
            self._between = None  # check_interpolated_stability() tabulates the model again if called
            self.states, self.offset, self.observers = stored["states"], stored["offset"], stored["observers"]
            if stored["spectral_radius"] is not None:
                self.spectral_radius = stored["spectral_radius"]
        #: all placed poles per observer (4 body + the extra states')
        self.poles = {s: tuple(complex(p) if p.imag else float(p.real) for p in self.observers[s].poles)
                      for s in SENSORS}
        # (g, 3 observers, ...) tables, interpolated once per step for all observers
        self._tables = {k: np.stack([getattr(self.observers[s], k) for s in SENSORS], axis=1) for k in _TABLES}
        self._has_offset = bool(np.any(self.offset != 0.0))
        self.n = 0
        self._xhat = None

    def _design(self, vehicle, poles: dict) -> None:
        """Tabulate the model, design the three observers and (with a speed range) check them between speeds."""
        # the model at the grid speeds and (for check_interpolated_stability) between them, in one pass
        model = tabulate_model(vehicle, self.grid, self.dt, self.effects,
                               extra=_midpoints(self.grid) if self.speed_range is not None else None)
        self._between = model.get("extra")
        self.states: tuple = model["states"]
        self.offset: np.ndarray = model["offset"]
        self.observers: dict[str, ScheduledObserver] = {
            s: build_scheduled_observer(vehicle, s, poles[s], self.dt, self.grid, model, self.effects)
            for s in SENSORS
        }
        if self.speed_range is not None:
            self.check_interpolated_stability()

    def check_interpolated_stability(self) -> dict:
        """Spectral radius of each scheduled observer's error dynamics between grid speeds.

        Placement is exact at the grid speeds; in between, the interpolated gain
        meets the exact plant.  Near a speed where a single-output pair is almost
        unobservable (a transmission zero meets a mode: the a_y pair of the
        shipped vehicles near 5-8 m/s) the gains become singular and the
        interpolated observer can turn unstable.  Checked at the midpoints of
        the grid intervals.

        Returns
        -------
        dict sensor -> float
            Largest spectral radius of ``(I - M C_i) Ad`` at the midpoints (also
            stored as :attr:`spectral_radius`); < 1 is stable.

        Raises
        ------
        ObservabilityError
            Naming the observer and the speed, if a spectral radius is >= 1.
        """
        mids = _midpoints(self.grid)
        m = self._between  # tabulated with the grid by the constructor
        if m is None:
            m = tabulate_model(self.vehicle, mids, self.dt, self.effects)
        Ad = m["Ad"]
        out = {}
        for s in SENSORS:
            i = SENSORS.index(s)
            F = (np.eye(self.n_states) - self.observers[s].at(mids)["M"] @ m["C"][:, [i]]) @ Ad
            rho = np.abs(np.linalg.eigvals(F)).max(axis=1)
            out[s] = float(rho.max())
            if rho.max() >= 1.0:
                k = int(np.argmax(rho))
                raise ObservabilityError(
                    f"observer '{s}': the speed-scheduled observer is unstable near v_x = {mids[k]:.1f} m/s "
                    f"(spectral radius {rho[k]:.3f}): the pair (A, C_{s}) is nearly unobservable there and its gain "
                    "is singular; choose other poles for this observer or keep the scenario away from that speed")
        self.spectral_radius = out
        return out

    @property
    def n_states(self) -> int:
        """Number of observer states (4 + the effects' extra states)."""
        return len(self.states)

    # ------------------------------------------------------------------ run time
    def matrices(self, speed) -> dict[str, np.ndarray]:
        """Interpolated matrices at ``speed`` (n,): name -> (n, 3 observers, ...).

        Parameters
        ----------
        speed : array_like (n,)
            Speeds [m/s] inside :attr:`grid`.

        Returns
        -------
        dict name -> ndarray (n, 3, ...)
            ``Ad, Bd, M, Ci, Di, C, D`` of the three observers (:data:`SENSORS` order).

        Raises
        ------
        ConfigError
            A speed outside the grid.
        """
        i, w = weights(self.grid, speed, "observer bank")
        return {k: blend(t, i, w) for k, t in self._tables.items()}

    def reset(self, n: int, x0=None) -> "ObserverBank":
        """Start ``n`` runs; ``x0`` is the prior state (default zero).

        Parameters
        ----------
        n : int
            Number of runs.
        x0 : array_like (k,) or (n, k), optional
            Prior state ``x_bar[0]`` of every observer, SI, order :attr:`states`:
            ``k`` = :attr:`n_states`, or ``k = 4`` (the body states; the extra
            states start at zero).

        Returns
        -------
        ObserverBank
            ``self``.

        Raises
        ------
        DataError
            ``x0`` of another shape.
        """
        self.n = int(n)
        ns = self.n_states
        xhat = np.zeros((self.n, len(SENSORS), ns))
        if x0 is not None:
            x0 = np.asarray(x0, float)
            k = x0.shape[-1] if x0.ndim else 0
            if x0.ndim not in (1, 2) or k not in (len(STATES), ns):
                raise DataError(f"observer bank: prior state x0 has shape {x0.shape}, expected ({ns},) or (n, {ns})"
                                f" (or {len(STATES)} body states)")
            xhat[..., :k] = np.broadcast_to(x0.reshape(-1, 1, k) if x0.ndim == 2 else x0, xhat[..., :k].shape)
        self._xhat = xhat
        self._prev = None  # (Ad, Bd, u) of the previous step
        return self

    @property
    def state(self) -> np.ndarray:
        """Current state estimates ``(n, 3 observers, n_states)`` (order :attr:`states`)."""
        return self._xhat

    def _vector(self, x, what: str) -> np.ndarray:
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size == 1 and self.n != 1:
            x = np.full(self.n, float(x[0]))
        if x.shape != (self.n,):
            raise DataError(f"observer bank: {what} has {x.size} values, expected {self.n} (one per run)")
        return x

    def step(self, y_meas: Mapping[str, np.ndarray], steer, speed) -> np.ndarray:
        """One ECU step for all runs.

        Parameters
        ----------
        y_meas : mapping sensor -> array_like (n,)
            Measured values [SI] of every sensor of :data:`SENSORS`.
        steer : array_like (n,)
            Front road-wheel angle [rad], positive left.
        speed : array_like (n,)
            Longitudinal speed [m/s].  Each of the three also takes a scalar
            (broadcast to all runs).

        Returns
        -------
        ndarray (n, 3, 3)
            Estimates ``[run, observer, output]`` [SI], of what the sensors read.

        Raises
        ------
        DataError
            Before :meth:`reset`, a missing sensor or a wrong number of values.
        ConfigError
            A speed outside the scheduling grid.
        """
        if self._xhat is None:
            raise DataError("observer bank: call reset(n) before step()")
        missing = [s for s in SENSORS if s not in y_meas]
        if missing:
            raise DataError(f"observer bank: measurement '{missing[0]}' missing; expected keys {list(SENSORS)}")
        y = np.stack([self._vector(y_meas[s], f"measurement '{s}'") for s in SENSORS], axis=1)
        return self._step(y, self._vector(steer, "steer") - self.steer_offset, self._vector(speed, "speed"))

    def _step(self, y: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        m = self.matrices(v)
        if self._has_offset:
            y = y - self.offset  # the observers model the sensor without its known offset
        if self._prev is None:
            xbar = self._xhat
        else:
            Ad, Bd, up = self._prev
            xbar = np.einsum("nokl,nol->nok", Ad, self._xhat) + Bd[..., 0] * up[:, None, None]
        innov = y - np.einsum("nol,nol->no", m["Ci"][:, :, 0, :], xbar) - m["Di"][:, :, 0, 0] * u[:, None]
        xhat = xbar + m["M"][..., 0] * innov[..., None]
        yhat = np.einsum("nojl,nol->noj", m["C"], xhat) + m["D"][..., 0] * u[:, None, None]
        if self._has_offset:
            yhat = yhat + self.offset  # estimates of what the sensors read
        self._xhat = xhat
        self._prev = (m["Ad"], m["Bd"], u)
        return yhat

    def run(self, y, steer, speed, x0=None) -> np.ndarray:
        """Run whole time series (resets the bank).

        Parameters
        ----------
        y : array_like (n, T, 3)
            Measurements [SI] in :data:`SENSORS` order, one row per ECU step.
        steer, speed : array_like (n, T)
            Front road-wheel angle [rad] and longitudinal speed [m/s].
        x0 : array_like (k,) or (n, k), optional
            Prior state, as for :meth:`reset`; default the observers' steady
            state for the first steer and speed (:meth:`steady_state`).

        Returns
        -------
        ndarray (n, T, 3, 3)
            Estimates ``[run, step, observer, output]`` [SI].

        Raises
        ------
        DataError
            Shapes do not match, or a bad ``x0``.
        ConfigError
            A speed outside the scheduling grid.
        """
        y = np.asarray(y, dtype=float)
        steer = np.asarray(steer, dtype=float) - self.steer_offset
        speed = np.asarray(speed, dtype=float)
        if y.ndim != 3 or y.shape[2] != len(SENSORS) or steer.shape != y.shape[:2] or speed.shape != y.shape[:2]:
            raise DataError(f"observer bank: expected y (n, T, 3), steer and speed (n, T); got {y.shape}, "
                            f"{steer.shape}, {speed.shape}")
        n, T = steer.shape
        self.reset(n, x0)
        if x0 is None and T:
            self._xhat = self.steady_state(steer[:, 0], speed[:, 0])
        out = np.empty((n, T, len(SENSORS), len(SENSORS)))
        # the step-by-step arithmetic of _step, with everything that does not depend on the state
        # (the interpolated matrices, their products with the steer, the output map) done for a block of
        # steps at once: the same operations on the same numbers
        xhat, prev = self._xhat, None  # prev: (Ad, Bd u) of the previous step
        block = max(1, _RUN_ROWS // max(n, 1))
        # runs at one speed (a batch of one scenario) share their matrices: interpolated once per step and
        # broadcast over the runs (the same numbers as interpolating each run's)
        shared = bool(np.all(speed == speed[:1]))
        for k0 in range(0, T, block):
            k1 = min(T, k0 + block)
            m = self._block_matrices(speed[:1, k0:k1] if shared else speed[:, k0:k1])  # (steps, n or 1, 3, ...)
            u = steer[:, k0:k1].T  # (steps, n)
            yk = y[:, k0:k1].transpose(1, 0, 2)
            if self._has_offset:
                yk = yk - self.offset  # the observers model the sensor without its known offset
            bdu = m["Bd"][..., 0] * u[:, :, None, None]
            ci, diu, gain = m["Ci"][:, :, :, 0, :], m["Di"][:, :, :, 0, 0] * u[:, :, None], m["M"][..., 0]
            # einsum is ~2.5x faster on contiguous operands than on broadcast ones: shared matrices are copied
            # out to every run for the two products with a state (a copy costs less than the interpolation)
            ad, c = (t if t.shape[1] == n else np.ascontiguousarray(np.broadcast_to(t, u.shape + t.shape[2:]))
                     for t in (m["Ad"], m["C"]))
            xs = np.empty((k1 - k0,) + xhat.shape)
            for j in range(k1 - k0):  # (in-place updates: the same operations, fewer temporaries)
                if prev is None:
                    xbar = xhat
                else:
                    xbar = np.einsum("nokl,nol->nok", prev[0], xhat)
                    xbar += prev[1]
                innov = yk[j] - np.einsum("nol,nol->no", ci[j], xbar)
                innov -= diu[j]
                xhat = np.add(xbar, gain[j] * innov[..., None], out=xs[j])
                prev = (ad[j], bdu[j])
            yhat = np.einsum("snojl,snol->snoj", c, xs) + m["D"][..., 0] * u[:, :, None, None]
            if self._has_offset:
                yhat = yhat + self.offset  # estimates of what the sensors read
            out[:, k0:k1] = yhat.transpose(1, 0, 2, 3)
        if T:
            self._xhat = xhat
            self._prev = (ad[-1], np.broadcast_to(m["Bd"][-1], (n,) + m["Bd"].shape[2:]), steer[:, -1].copy())
        return out

    def _block_matrices(self, speed: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`matrices` at the speeds ``(m, steps)`` of a block of steps: name -> (steps, m, 3, ...)."""
        steps, n = speed.shape[1], speed.shape[0]
        s = np.ascontiguousarray(speed.T).reshape(-1)  # step-major: a bad speed is reported as _step would
        i, w = weights(self.grid, s, "observer bank")
        return {k: blend(t, i, w).reshape((steps, n) + t.shape[1:]) for k, t in self._tables.items()}

    def steady_state(self, steer, speed) -> np.ndarray:
        """Each observer model's steady state for a constant ``steer`` at ``speed``.

        ``x = (I - Ad)^-1 Bd u``: the prior :meth:`run` starts from, so a
        record that begins in a turn does not start with an observer
        transient (the first step's measurement update then corrects it with
        the sensor).  Zero for a record that begins straight.

        Parameters
        ----------
        steer, speed : array_like (n,)
            Front road-wheel angle [rad] and speed [m/s] of each run.

        Returns
        -------
        ndarray (n, 3, n_states)
            Order :attr:`states`.
        """
        u = np.asarray(steer, dtype=float).reshape(-1)
        m = self.matrices(np.asarray(speed, dtype=float).reshape(-1))
        I = np.eye(self.n_states)
        return np.linalg.solve(I - m["Ad"], m["Bd"] * u[:, None, None, None])[..., 0]

    # ------------------------------------------------------------------ config
    def to_dict(self) -> dict:
        """Plain mapping that :func:`~observers.config.bank_from_config` reads back.

        Returns
        -------
        dict
            ``kind``, ``dt`` [s], ``grid_step`` [m/s], ``poles`` (all placed
            poles per sensor, complex ones as strings with 6 significant
            digits), ``effects`` and, if set, ``speed_range`` [m/s].
        """
        def pole(p):
            p = complex(p)
            return float(p.real) if p.imag == 0 else f"{p.real:g}{p.imag:+g}j"

        out = {"kind": self.kind, "dt": self.dt, "grid_step": self.grid_step,
               "poles": {s: [pole(p) for p in self.poles[s]] for s in SENSORS},
               "effects": {e.name: e.to_dict() for e in self.effects}}
        if self.speed_range is not None:
            out["speed_range"] = list(self.speed_range)
        return out

    def describe(self) -> str:
        """One line per observer (its poles), then the model effects and extra states.

        Returns
        -------
        str
        """
        lines = []
        for s in SENSORS:
            o = self.observers[s]
            low = ("" if o.switch_speed is None else
                   f"; steady-state Kalman gain up to {o.switch_speed:.1f} m/s, blended into the placement by "
                   f"{o.switch_speed * (1 + BLEND):.1f} m/s (placement singular or noisy below)")
            lines.append(f"{s}: poles {format_poles(o.poles)} 1/s, dt {self.dt:g} s{low}")
        used = [repr(e) + ("" if e.linear else " (not linear: not in the observers)") for e in self.effects]
        lines.append(f"effects: {', '.join(used) if used else 'none'}")
        if self.n_states > len(STATES):
            lines.append(f"states: {', '.join(self.states)}")
        return "\n".join(lines)


def _midpoints(grid: np.ndarray) -> np.ndarray:
    """The speeds halfway between neighbouring grid speeds (where :meth:`ObserverBank.check_interpolated_stability`
    looks)."""
    return 0.5 * (grid[:-1] + grid[1:])


def _effects(vehicle: VehicleParams, effects) -> list:
    """Effect objects from ``None`` (the vehicle's), a mapping name -> params, or a sequence of Effect."""
    if effects is None:
        return effects_of(vehicle.effects)
    if isinstance(effects, Mapping):
        return effects_of(validate_effects(effects, "observer effects"))
    out = list(effects)
    for e in out:
        if not isinstance(e, Effect):
            raise ConfigError(f"observer effects: expected Effect objects or a mapping name -> params, got {e!r}")
    return out
