"""Fixed-step integration of batched dynamics ``xdot = f(t, x, u)``.

The integrators are independent of the models: ``f`` takes a state of shape
``(n, nx)`` and an input of shape ``(n, nu)`` and returns ``(n, nx)``.
:func:`run_plant` is the one loop that steps a vehicle plant (scenario runs
with a driver in the loop, and the validation model on measured inputs).  The
input is held constant over each step (zero-order hold), as an ECU or a
driver model would output it.  Its steps run in the compiled loop of
:mod:`vehicle_models.kernel` (numba, optional) where that supports the plant,
else in :func:`rk4_step` on numpy arrays (the loop runs over time, numpy
handles the batch); both evaluate the same right-hand side and agree to
rounding.  With a steering actuator (and the vehicle's steer path) between a
driver and the plant (``run_plant(..., actuator=...)``), the compiled loop
also steps those (:mod:`vehicle_models.kernel.steer`), and Python is called
only when the driver updates its command.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from diagbench.core.errors import ConfigError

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


def run_plant(plant, t, speed, steer, x0=None, record=None, signals=None, kernel=None, actuator=None,
              steer_path=None, every=1, actuator_angle=None, accel=None, output_inputs=None):
    """Step a vehicle plant with RK4 over a time grid; the one plant loop of diagbench.

    At step ``k`` the input ``u = [steer_k, speed_k]`` is held over
    ``[t_k, t_{k+1})`` (``[steer_k, speed_k, accel_k]`` for a plant with an
    ``a_x`` input, ``plant.accel_input``: the nonlinear plant).  The state and input of each recorded step are kept
    and the outputs are evaluated from them once, after the loop (the same
    numbers as evaluating them step by step).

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
        a driver and an actuator).  ``x`` (n, nx) is the state at ``t_k``,
        read-only and valid during the call only (copy it to keep it).  The
        callable may also return a block ``(n, m)``: the steer of steps
        ``k .. k+m-1``, integrated in one go; the next call is then at step
        ``k + m`` (a driver that updates every ``m`` steps needs the state only
        there; a block past the grid's end is cut).
    x0 : (n, nx) array, optional
        Initial state; default ``plant.x0(n)`` (rest).  ``n`` is taken from
        ``x0``, else from an array ``steer``, else (callable ``steer``) from
        the plant (its number of vehicles, or 1).
    record : array of int, optional
        Steps to record, strictly increasing and in ``[0, N)``; default all.
    signals : sequence of str, optional
        Outputs (keys of ``plant.outputs``) or state names to record; default
        all outputs and states.
    kernel : {None, 'numba', 'numpy'}, optional
        How to step: the compiled loop of :mod:`vehicle_models.kernel` or
        numpy's :func:`rk4_step`.  Default: the compiled loop when it is
        :func:`~vehicle_models.kernel.loop.available` and supports the plant
        (the two agree to rounding, ~1e-13 relative).
    actuator : SteeringActuator, optional
        A steering actuator (built for the ``n`` runs) between ``steer`` and
        the plant: ``steer`` is then the actuator's *command*, an ``(n, N)``
        array or a callable ``steer(k, t_k, x) -> (n,)`` called at the steps
        ``k = 0, every, 2 every, ...`` only (a driver), its command held until
        the next call; at each step the road-wheel angle at the tyres is
        ``steer_path.step(actuator.step(command))``.  With the compiled loop,
        the actuator and the steer path run inside it (the same functions,
        :mod:`vehicle_models.kernel.steer`, the same numbers), so Python is
        called only every ``every`` steps.  Both objects are advanced.
    steer_path : SteerPath, optional
        With ``actuator``: the steer path between it and the tyres (built for
        the ``n`` runs); default none (the tyres see the actuator's angle).
    every : int
        With ``actuator`` and a callable ``steer``: steps between its calls (>= 1).
    actuator_angle : (n, N) array, optional
        With ``actuator``: filled with the actuator's angle at every step.
    accel : (N,) array, optional
        Longitudinal acceleration ``a_x`` [m/s^2] at each step (the same for all
        runs), for a plant with ``accel_input`` (its longitudinal load transfer);
        default the time derivative of ``speed`` (central differences on ``t``).
    output_inputs : (n, N, nu) array, optional
        The inputs at which the recorded outputs are evaluated, in place of
        the held step inputs (``nu`` as for ``u``: steer, speed[, accel]).  A
        caller that holds each step's *midpoint* input (a first-order hold of
        a sampled signal) passes the samples' own inputs here, so the
        feed-through of the outputs (``a_y``) is not shifted by half a step.

    Returns
    -------
    t_rec : (R,) array
        Times of the recorded steps [s].
    rec : dict name -> (n, R) array
        The recorded outputs and states (SI).

    Raises
    ------
    ConfigError
        ``kernel='numba'`` where the compiled loop is not available or does not support the plant;
        ``steer_path``, ``every`` or ``actuator_angle`` without ``actuator``, ``every < 1``.
    """
    t = np.asarray(t, dtype=float)
    speed = np.array(np.broadcast_to(np.asarray(speed, dtype=float), t.shape))  # own, writable, contiguous
    N = t.size
    steer_arr = None if callable(steer) else np.asarray(steer, dtype=float)
    n = None if steer_arr is None else steer_arr.shape[0]
    x = plant.x0(n) if x0 is None else np.array(x0, dtype=float)
    n, nx = x.shape
    rec_idx = np.arange(N) if record is None else np.asarray(record, dtype=int)
    slot = np.full(N, -1, dtype=np.int64)
    slot[rec_idx] = np.arange(rec_idx.size)
    nu = 3 if getattr(plant, "accel_input", False) else 2
    x_rec, u_rec = np.empty((n, rec_idx.size, nx)), np.empty((n, rec_idx.size, nu))
    if nu == 3:
        if accel is None:
            accel = _derivative(speed, t)
        accel = np.array(np.broadcast_to(np.asarray(accel, dtype=float), t.shape))
    else:
        accel = None
    advance, compiled = _stepper(plant, kernel, accel)
    if actuator is not None:
        _run_actuated(advance, compiled, x, t, speed, steer, steer_arr, slot, x_rec, u_rec, actuator, steer_path,
                      every, actuator_angle)
    elif steer_path is not None or every != 1 or actuator_angle is not None:
        raise ConfigError("run_plant: steer_path, every and actuator_angle need an actuator")
    elif steer_arr is None:
        buf = np.empty((n, N))
        view = x.view()
        view.flags.writeable = False
        k = 0
        while k < N:
            s = np.asarray(steer(k, t[k], view), dtype=float)
            m = 1 if s.ndim < 2 else min(s.shape[1], N - k)  # (n,): this step; (n, m): a block of steps
            if s.ndim < 2:
                buf[:, k] = s
            else:
                buf[:, k:k + m] = s[:, :m]
            x_new = advance(x, t, speed, buf, k, k + m, slot, x_rec, u_rec)
            k += m
            if x_new is not x:  # the numpy loop returns a new state, the compiled one updates it in place
                x, view = x_new, x_new.view()
                view.flags.writeable = False
    else:
        buf = np.array(np.broadcast_to(steer_arr, (n, N)))
        advance(x, t, speed, buf, 0, N, slot, x_rec, u_rec)
    if output_inputs is not None:
        ui = np.asarray(output_inputs, dtype=float)
        if ui.shape != (n, N, nu):
            raise ConfigError(f"run_plant: output_inputs must have shape ({n}, {N}, {nu}), got {ui.shape}")
        u_rec = np.ascontiguousarray(ui[:, rec_idx])
    return t[rec_idx], _recorded_outputs(plant, t[rec_idx], x_rec, u_rec, signals)


def _run_actuated(advance, compiled, x, t, speed, steer, steer_arr, slot, x_rec, u_rec, actuator, path, every,
                  angle_out):
    """The loop of :func:`run_plant` with a steering actuator (and a steer path) between ``steer`` and the plant."""
    n, N = x.shape[0], t.size
    if int(every) != every or every < 1:
        raise ConfigError(f"run_plant: every must be a whole number of steps >= 1, got {every!r}")
    every = int(every)
    if angle_out is not None and np.shape(angle_out) != (n, N):
        raise ConfigError(f"run_plant: actuator_angle must have shape ({n}, {N}), got {np.shape(angle_out)}")
    angle = np.empty((n, N))  # the actuator's angle (copied to angle_out at the end)
    if compiled is not None and path is None:
        from vehicle_models.effects.chain import SteerPath

        path = SteerPath.pass_through(n)
    cmd = np.empty((n, N)) if steer_arr is None else np.array(np.broadcast_to(steer_arr, (n, N)))
    buf = np.empty((n, N))  # the angle at the tyres
    view = x.view()
    view.flags.writeable = False
    k = 0
    while k < N:
        m = N - k if steer_arr is not None else min(every, N - k)
        if steer_arr is None:
            c = np.asarray(steer(k, t[k], view), dtype=float)
            cmd[:, k:k + m] = (c if c.shape == (n,) else np.broadcast_to(c, (n,)))[:, None]
        if compiled is not None:
            compiled.advance_steer(x, t, speed, cmd, k, k + m, slot, x_rec, u_rec, actuator, path, buf, angle,
                                   compiled.accel)
        else:
            for q in range(k, k + m):  # the steer does not depend on the state within a block
                angle[:, q] = actuator.step(cmd[:, q])
                buf[:, q] = angle[:, q] if path is None else path.step(angle[:, q])
            x_new = advance(x, t, speed, buf, k, k + m, slot, x_rec, u_rec)
            if x_new is not x:
                x, view = x_new, x_new.view()
                view.flags.writeable = False
        k += m
    if angle_out is not None:
        angle_out[...] = angle


def _derivative(v, t) -> np.ndarray:
    """``dv/dt`` by central differences (one-sided at the ends): exactly zero where ``v`` is constant."""
    out = np.zeros(t.size)
    if t.size > 1:
        out[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2])
        out[0] = (v[1] - v[0]) / (t[1] - t[0])
        out[-1] = (v[-1] - v[-2]) / (t[-1] - t[-2])
    return out


#: recorded samples per ``plant.outputs`` call (chunks along time: cache-sized temporaries)
_CHUNK = 16384


def _recorded_outputs(plant, t_rec, x_rec, u_rec, signals) -> dict:
    """``plant.outputs`` of the recorded states and inputs (n, R, .), in chunks.

    The outputs are evaluated sample by sample (elementwise), so the chunks
    do not change the numbers.  A diagbench plant of one vehicle for all runs
    is cut into blocks of whole runs (contiguous copies into the records),
    other plants (a vehicle per run: parameters that follow the runs) and
    long records along time.
    """
    from vehicle_models.plant import PlantBase

    n, R = x_rec.shape[:2]
    names = list(plant.state_names)
    by_runs = isinstance(plant, PlantBase) and plant.n is None and 0 < R <= _CHUNK
    step = max(1, _CHUNK // max(R if by_runs else n, 1))
    rec: dict = {}
    for a in range(0, max(n if by_runs else R, 1), step):
        b = min(a + step, n if by_runs else R)
        cut = (slice(a, b), slice(None)) if by_runs else (slice(None), slice(a, b))
        out = plant.outputs(t_rec if by_runs else t_rec[a:b], x_rec[cut], u_rec[cut])
        if not rec:
            keys = list(out) + names if signals is None else list(signals)
            rec = {key: np.empty((n, R)) for key in keys}
        for key, arr in rec.items():
            arr[cut] = out[key] if key in out else x_rec[cut + (names.index(key),)]
    return rec


def _stepper(plant, kernel, accel=None):
    """``(advance, compiled)``: ``advance(x, t, speed, steer, k0, k1, slot, x_rec, u_rec) -> x``, the compiled
    or the numpy loop, and the :class:`~vehicle_models.kernel.loop.PlantKernel` (``None`` for numpy); ``accel``
    (N,): the plant's ``a_x`` input (None: a plant without one)."""
    from vehicle_models.kernel import loop as _kernel
    if kernel not in (None, "numba", "numpy"):
        raise ConfigError(f"run_plant: kernel must be None, 'numba' or 'numpy', got {kernel!r}")
    if kernel == "numba" and not _kernel.supports(plant):
        raise ConfigError(f"run_plant: the compiled kernel supports NonlinearPlant, not {type(plant).__name__}")
    compiled = None if kernel == "numpy" else _kernel.plant_kernel(plant)
    if kernel == "numba" and compiled is None:
        raise ConfigError("run_plant: the compiled kernel is not available (install numba: pip install "
                          "'diagbench[fast]'; or DIAGBENCH_KERNEL=numpy is set)")
    if compiled is not None:
        compiled.accel = accel

        def advance(x, t, speed, steer, k0, k1, slot, x_rec, u_rec):
            compiled.advance(x, t, speed, steer, k0, k1, slot, x_rec, u_rec, accel)
            return x
        return advance, compiled

    def advance(x, t, speed, steer, k0, k1, slot, x_rec, u_rec):
        u = np.empty((x.shape[0], 2 if accel is None else 3))
        for k in range(k0, k1):
            u[:, 0], u[:, 1] = steer[:, k], speed[k]
            if accel is not None:
                u[:, 2] = accel[k]
            if slot[k] >= 0:
                x_rec[:, slot[k]], u_rec[:, slot[k]] = x, u
            if k < t.size - 1:
                x = rk4_step(plant.derivatives, t[k], x, u, t[k + 1] - t[k])
        return x
    return advance, None
