"""The observer model over speed: the linear model (with its effects) tabulated on a speed grid.

The first step of every observer design: :func:`tabulate_model` gives the
continuous and ZOH matrices at each scheduling speed; :func:`placed_states`
says which of their states an observer places poles on, and
:func:`vehicle_modes` gives the body modes the user's poles are compared with.
"""
from __future__ import annotations

import numpy as np

from vehicle_models.effects import augmented_matrices
from vehicle_models.linear import linear_model
from vehicle_models.params import VehicleParams

__all__ = ["tabulate_model", "placed_states", "vehicle_modes"]


def vehicle_modes(vehicle: VehicleParams, speed: float = 23.6) -> np.ndarray:
    """Eigenvalues [1/s] of the vehicle's linear 3-DOF model at ``speed``.

    Parameters
    ----------
    vehicle : VehicleParams
    speed : float
        Longitudinal speed [m/s]; default 23.6 m/s (85 km/h).

    Returns
    -------
    ndarray (4,) of complex
        Eigenvalues of ``A`` (the body modes, no model effects), in the order
        :func:`numpy.linalg.eigvals` returns them.
    """
    return np.linalg.eigvals(linear_model(vehicle, speed).A)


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
    Ad, Bd = m.discretise(dt)
    tables = {"A": m.A, "B": m.B, "C": m.C, "D": m.D, "Ad": Ad, "Bd": Bd}
    out = {k: v if extra is None else v[:g] for k, v in tables.items()}
    out.update({"offset": np.asarray(m.offset, dtype=float).copy(), "states": tuple(m.states),
                "output_states": dict(m.output_states)})
    if extra is not None:
        out["extra"] = {k: v[g:] for k, v in tables.items()}
    return out


def placed_states(model: dict, sensor: str, n: int) -> np.ndarray:
    """Indices of the states an observer of ``sensor`` places poles on.

    The delay states of the *other* sensors' outputs do not reach this sensor:
    unobservable but stable, they keep their own pole (zero predictor gain
    ``L``; the current-estimator gain ``M = Ad^-1 L`` is not zero there);
    placement and the observability checks use the remaining states.

    Parameters
    ----------
    model : dict
        :func:`tabulate_model` (its ``output_states``: output -> delay state index).
    sensor : str
        The observer's sensor.
    n : int
        Number of model states.

    Returns
    -------
    ndarray of int
        The indices, increasing.
    """
    passive = sorted(j for s, j in model.get("output_states", {}).items() if s != sensor)
    return np.array([j for j in range(n) if j not in passive])
