"""Fixed-step integration of batched dynamics ``xdot = f(t, x, u)``.

The integrators are independent of the models: ``f`` takes a state of shape
``(n, nx)`` and an input of shape ``(n, nu)`` and returns ``(n, nx)``.
:func:`run_plant` is the one loop that steps a vehicle plant (scenario runs
with a driver in the loop, and the validation model on measured inputs).  The
input is held constant over each step (zero-order hold), as an ECU or a
driver model would output it.  The loop runs over time only; the batch is
handled by numpy.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from diagbench.errors import ConfigError

__all__ = ["rk4_step", "simulate", "run_plant"]


def rk4_step(f: Callable, t: float, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step of ``dt`` from ``(t, x)`` with ``u`` held.

    Parameters
    ----------
    f : callable
        ``f(t, x, u) -> xdot``, shape of ``x``.
    t : float
        Time at the start of the step [s].
    x : ndarray (n, nx)
        State at ``t``.
    u : ndarray (n, nu)
        Input, held constant over the step.
    dt : float
        Step [s].

    Returns
    -------
    ndarray (n, nx)
        State at ``t + dt``.

    Examples
    --------
    >>> x = rk4_step(lambda t, x, u: -x, 0.0, np.ones((1, 1)), None, 0.1)  # x' = -x
    >>> float(x[0, 0])  # exact: exp(-0.1) = 0.9048374...
    0.9048375
    """
    h = 0.5 * dt
    k1 = f(t, x, u)
    k2 = f(t + h, x + h * k1, u)
    k3 = f(t + h, x + h * k2, u)
    k4 = f(t + dt, x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def simulate(f: Callable, x0, t_grid, u) -> np.ndarray:
    """Open-loop batched simulation on a time grid with RK4.

    Parameters
    ----------
    f : callable
        ``f(t, x, u) -> xdot`` with ``x`` of shape ``(n, nx)``.
    x0 : array_like, shape (n, nx)
        Initial states.
    t_grid : array_like, shape (T,)
        Increasing times; the steps may differ.
    u : array_like of shape (n, T, nu), or callable ``u(t) -> (n, nu)``
        Inputs; ``u[:, k]`` is held over ``[t_k, t_{k+1})``.

    Returns
    -------
    numpy.ndarray, shape (n, T, nx)
        States, ``x[:, 0] = x0``.
    """
    x = np.array(x0, dtype=float)
    t_grid = np.asarray(t_grid, dtype=float)
    if x.ndim != 2:
        raise ConfigError(f"simulate: x0 must have shape (n, nx), got {x.shape}")
    if t_grid.ndim != 1 or t_grid.size < 1 or np.any(np.diff(t_grid) <= 0):
        raise ConfigError("simulate: t_grid must be a 1-D increasing array")
    if callable(u):
        def u_at(k):
            return np.asarray(u(t_grid[k]), dtype=float)
    else:
        u_arr = np.asarray(u, dtype=float)
        if u_arr.ndim != 3 or u_arr.shape[:2] != (x.shape[0], t_grid.size):
            raise ConfigError(
                f"simulate: u must have shape (n, T, nu) = ({x.shape[0]}, {t_grid.size}, nu), got {u_arr.shape}"
            )

        def u_at(k):
            return u_arr[:, k]

    out = np.empty((x.shape[0], t_grid.size, x.shape[1]))
    out[:, 0] = x
    for k in range(t_grid.size - 1):
        t = t_grid[k]
        x = rk4_step(f, t, x, u_at(k), t_grid[k + 1] - t)
        out[:, k + 1] = x
    return out


def run_plant(plant, t, speed, steer, x0=None, record=None, signals=None):
    """Step a vehicle plant with RK4 over a time grid; the one plant loop of diagbench.

    At step ``k`` the input ``u = [steer_k, speed_k]`` is held over
    ``[t_k, t_{k+1})``; outputs are evaluated at the recorded steps from the
    state and the input of that step.

    Parameters
    ----------
    plant : NonlinearPlant or LinearPlant
        Anything with ``derivatives(t, x, u)``, ``outputs(t, x, u)``,
        ``x0(n)`` and ``state_names``.
    t : (N,) array
        Time grid [s] (steps may differ).
    speed : (N,) array
        Forward speed [m/s] at each step (the same for all runs).
    steer : (n, N) array or callable
        The road-wheel angle at the tyres [rad] per run and step, or
        ``steer(k, t_k, x) -> (n,)`` called once per step in order (closed loop:
        a driver and an actuator).
    x0 : (n, nx) array, optional
        Initial state; default ``plant.x0(n)`` (rest).  ``n`` is taken from
        ``x0``, else from an array ``steer``, else (callable ``steer``) from
        the plant (its number of vehicles, or 1).
    record : array of int, optional
        Steps to record, strictly increasing and in ``[0, N)``; default all.
    signals : sequence of str, optional
        Outputs (keys of ``plant.outputs``) or state names to record; default
        all outputs and states.

    Returns
    -------
    t_rec : (R,) array
        Times of the recorded steps [s].
    rec : dict name -> (n, R) array
        The recorded outputs and states (SI).
    """
    t = np.asarray(t, dtype=float)
    speed = np.asarray(speed, dtype=float)
    N = t.size
    if callable(steer):
        steer_of = steer
        n = None
    else:
        steer_arr = np.asarray(steer, dtype=float)
        n = steer_arr.shape[0]

        def steer_of(k, tk, x):
            return steer_arr[:, k]
    if x0 is None:
        x = plant.x0(n)
    else:
        x = np.array(x0, dtype=float)
    n = x.shape[0]
    rec_idx = np.arange(N) if record is None else np.asarray(record, dtype=int)
    names = list(plant.state_names)
    rec: dict = {}
    u = np.empty((n, 2))
    r = 0
    for k in range(N):
        u[:, 0] = steer_of(k, t[k], x)
        u[:, 1] = speed[k]
        if r < rec_idx.size and k == rec_idx[r]:
            out = plant.outputs(t[k], x, u)
            if not rec:
                keys = list(out) + names if signals is None else list(signals)
                rec = {key: np.empty((n, rec_idx.size)) for key in keys}
            for key in rec:
                rec[key][:, r] = out[key] if key in out else x[:, names.index(key)]
            r += 1
        if k < N - 1:
            x = rk4_step(plant.derivatives, t[k], x, u, t[k + 1] - t[k])
    return t[rec_idx], rec
