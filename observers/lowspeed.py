"""Low-speed structure of the observers: where pole placement stops making sense.

The user's poles are fixed in speed, the vehicle's are not: the lateral and
yaw modes of the 3-DOF model scale like ``1/v_x`` (about -120 and -70 1/s at
2 m/s for the shipped sedan, against the default observer poles -5±9j, -8,
-14).  Placing slow poles on fast modes takes large gains, and a single-output
pair passes near unobservability at some low speed (the a_y pair of the
shipped vehicles near 7.6 m/s, where a transmission zero meets a mode): the
gain there is singular.  Both amplify the one sensor's noise into the other
estimates: at 5 m/s the yaw-rate observer's a_y estimate of the sedan has a
noise of about 1.3 m/s^2 from a 0.15 deg/s gyro, above the 1.2 m/s^2
threshold (the false alarms of a fault-free straight run).

So each observer has two structures:

* **pole placement** (the paper) where it is *healthy*: the placement
  succeeds and the steady-state noise of every cross-estimate it feeds into a
  residual stays within :data:`HEALTHY_NOISE_RATIO` times the noise of the
  sensor it is compared with (:func:`cross_noise`);
* a **steady-state Kalman filter** below the highest unhealthy speed
  ``v_b`` (:func:`unhealthy_speed`: searched on a fixed grid from the model's
  minimum speed up to :data:`LOW_SPEED_LIMIT`, so it is a property of the
  vehicle, poles and sensors and not of the scenario's speed range).  Its gain comes from the
  discrete Riccati equation with the sensor's own noise as ``R`` and a steer
  uncertainty as process noise (:func:`kalman_gain`): defined wherever the
  pair is detectable (the vehicle is stable), smooth in speed, and it leaves
  weakly observable modes alone instead of forcing them.

Between ``v_b`` and ``v_b (1 + BLEND)`` the current-estimator gains are blended
with a smooth step (:func:`blend_weights`); the bank checks the stability of
the result between grid speeds.  Above :data:`LOW_SPEED_LIMIT` the user's
placement is always kept (a noisy design there is the user's choice, and the
predicted residual noise, :func:`residual_noise`, lets ``diagbench check`` warn
about thresholds the noise alone would cross).

The module reads in the order of the design of one observer
(:func:`observers.schedule.build_scheduled_observer`): the noise a placement
feeds into the cross-estimates, the judge of where the placement is healthy,
the Kalman gain below, the blend weights in between.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np

from diagbench.core.errors import ObservabilityError
from vehicle_models.linear import MIN_SPEED, OUTPUTS
from vehicle_models.params import VehicleParams

from observers.design import placement_gain
from observers.grid import speed_grid
from observers.model import placed_states, tabulate_model

__all__ = ["LOW_SPEED_LIMIT", "HEALTHY_NOISE_RATIO", "BLEND", "STEER_UNCERTAINTY", "design_noise",
           "cross_noise", "unhealthy_speed", "kalman_gain", "blend_weights", "residual_noise"]

#: Highest speed [m/s] at which the low-speed structure may replace the user's placement.
LOW_SPEED_LIMIT = 12.0
#: Largest steady-state noise of a cross-estimate, in units of the compared sensor's noise.
HEALTHY_NOISE_RATIO = 3.0
#: Blend band above ``v_b``, relative to ``v_b``.
BLEND = 0.25
#: Steer-input uncertainty [rad] per ECU step, the Kalman filter's process noise.
STEER_UNCERTAINTY = np.deg2rad(0.1)
#: Noise floors [SI] of the design when a sensor is given as noiseless (a_y, yaw rate, roll rate).
NOISE_FLOOR = (0.01, np.deg2rad(0.02), np.deg2rad(0.02))


def design_noise(sensors, names) -> np.ndarray:
    """Noise standard deviation [SI] per sensor that the observer design assumes.

    White noise and quantisation (``resolution / sqrt(12)``) add in variance;
    a noiseless sensor gets the floor :data:`NOISE_FLOOR`.

    Parameters
    ----------
    sensors : mapping name -> SensorSpec
        The vehicle's sensors (``noise_std``, ``resolution``).
    names : sequence of str
        Sensor names, in output order.

    Returns
    -------
    ndarray (len(names),)
    """
    out = []
    for k, name in enumerate(names):
        s = sensors.get(name) if hasattr(sensors, "get") else None
        var = 0.0 if s is None else float(s.noise_std) ** 2 + float(s.resolution) ** 2 / 12.0
        out.append(max(np.sqrt(var), NOISE_FLOOR[k]))
    return np.asarray(out)


def cross_noise(F: np.ndarray, M: np.ndarray, C: np.ndarray, i: int, sigma: np.ndarray) -> np.ndarray:
    """Steady-state noise of each output estimate of one observer (own-sensor white noise).

    The current-estimator error obeys ``e[k] = F e[k-1] - M w[k]`` with
    ``F = (I - M C_i) Ad`` and ``w`` the white noise of sensor ``i``, so its
    covariance solves ``P = F P F^T + sigma_i^2 M M^T``; the estimate of output
    ``j`` has the noise ``sqrt(C_j P C_j^T)``.

    Parameters
    ----------
    F : (n, n) array
        Error map; must be stable.
    M : (n, 1) array
        Current-estimator gain.
    C : (p, n) array
        All output rows.
    i : int
        Index of the observer's own sensor.
    sigma : (p,) array
        Sensor noise [SI].

    Returns
    -------
    ndarray (p,)
        Estimate noise [SI] of every output; ``inf`` if ``F`` is not stable.
    """
    if np.max(np.abs(np.linalg.eigvals(F))) >= 1.0:
        return np.full(C.shape[0], np.inf)
    import scipy.linalg as sl  # here, not at import: a cached bank needs no scipy

    P = sl.solve_discrete_lyapunov(F, (M @ M.T) * sigma[i] ** 2)
    return np.sqrt(np.maximum(np.einsum("jk,kl,jl->j", C, P, C), 0.0))


def unhealthy_speed(vehicle: VehicleParams, sensor: str, poles, dt: float, effects=()) -> float | None:
    """Highest speed up to ``LOW_SPEED_LIMIT`` where the placement of ``poles`` is unhealthy.

    Searched on the fixed grid ``speed_grid((MIN_SPEED, LOW_SPEED_LIMIT))``:
    unhealthy = the placement fails, or a cross-estimate's steady-state noise
    exceeds ``HEALTHY_NOISE_RATIO`` times the compared sensor's noise
    (:func:`cross_noise`).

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
    keep = placed_states(model, sensor, n)
    i = OUTPUTS.index(sensor)
    sigma = design_noise(vehicle.sensors, OUTPUTS)
    others = [j for j in range(len(OUTPUTS)) if j != i]
    worst = None
    for g, v in enumerate(ref):
        Ad, C = model["Ad"][g], model["C"][g]
        try:  # judged on the observer as built: L zero on the passive states, M = Ad^-1 L on all of them
            L = np.zeros((n, 1))
            L[keep] = placement_gain(Ad[np.ix_(keep, keep)], C[i : i + 1][:, keep], poles, dt, sensor, float(v),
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


def kalman_gain(Ad: np.ndarray, Bd: np.ndarray, Ci: np.ndarray, r: float, name: str = "",
                speed: float | None = None) -> np.ndarray:
    """Steady-state current-estimator Kalman gain ``M`` (n, 1) of one sensor.

    Process noise ``Q = s^2 Bd Bd^T + 1e-12 I`` (``s`` =
    :data:`STEER_UNCERTAINTY`: the model is driven by an uncertain steer),
    measurement noise ``R = r^2``.  ``P`` solves the discrete Riccati equation
    of the prediction covariance and ``M = P C^T (C P C^T + R)^-1``.

    Parameters
    ----------
    Ad, Bd : (n, n), (n, 1) arrays
        ZOH model.
    Ci : (1, n) array
        The sensor's output row.
    r : float
        The sensor's noise [SI], > 0.
    name : str
        Sensor name, for the error message.
    speed : float, optional
        Speed [m/s], for the error message.

    Returns
    -------
    ndarray (n, 1)

    Raises
    ------
    ObservabilityError
        If the Riccati equation has no stabilising solution (an unstable
        unobservable mode).
    """
    n = Ad.shape[0]
    Q = STEER_UNCERTAINTY ** 2 * (Bd @ Bd.T) + 1e-12 * np.eye(n)
    import scipy.linalg as sl  # here, not at import: a cached bank needs no scipy

    try:
        P = sl.solve_discrete_are(Ad.T, Ci.T, Q, np.array([[r * r]]))
    except (np.linalg.LinAlgError, ValueError) as err:
        at = "" if speed is None else f" at v_x = {speed:.3g} m/s"
        raise ObservabilityError(f"observer '{name}': no steady-state Kalman gain{at} ({err}); "
                                 "the pair is not detectable") from None
    S = float((Ci @ P @ Ci.T)[0, 0]) + r * r
    return (P @ Ci.T) / S


def blend_weights(grid: np.ndarray, v_b: float | None) -> np.ndarray:
    """Weight of the placement gain at each grid speed (0 = Kalman only, 1 = placement only).

    Parameters
    ----------
    grid : (g,) array
        Speeds [m/s].
    v_b : float or None
        Highest speed where the placement is unhealthy; None = placement everywhere.

    Returns
    -------
    ndarray (g,)
        0 up to ``v_b``, a quintic smooth step up to ``v_b (1 + BLEND)``, then 1.

    Examples
    --------
    >>> blend_weights(np.array([4.0, 5.0, 5.625, 6.25, 7.0]), 5.0).tolist()
    [0.0, 0.0, 0.5, 1.0, 1.0]
    """
    grid = np.asarray(grid, dtype=float)
    if v_b is None:
        return np.ones_like(grid)
    u = np.clip((grid - v_b) / (BLEND * v_b), 0.0, 1.0)
    return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)


def residual_noise(bank, residuals: dict) -> dict:
    """Fault-free steady-state noise of every residual at the bank's grid speeds.

    A residual compares sensor ``j`` with observer ``i``'s estimate of it; its
    noise is ``sqrt(C_j P C_j^T + sigma_j^2)`` with ``P`` from :func:`cross_noise`
    (the sensors' white noise and quantisation, :func:`design_noise`; model
    error is not included).

    Parameters
    ----------
    bank : ObserverBank
    residuals : mapping name -> (measured sensor, observer sensor)
        E.g. :data:`diagbench.diagnosis.residuals.RESIDUALS`.

    Returns
    -------
    dict name -> ndarray (g,)
        Standard deviation [SI] at ``bank.grid``.
    """
    names = list(bank.observers)
    sigma = design_noise(bank.vehicle.sensors, names)
    noise = {}
    for s, ob in bank.observers.items():
        i = names.index(s)
        F = ob.error_matrix(ob.grid)
        noise[s] = np.array([cross_noise(F[g], ob.M[g], ob.C[g], i, sigma) for g in range(ob.grid.size)])
    return {k: np.hypot(noise[o][:, names.index(m)], sigma[names.index(m)]) for k, (m, o) in residuals.items()}
