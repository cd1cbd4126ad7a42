"""Compiled plant loop: the RK4 steps of :func:`~vehicle_models.integrate.run_plant` in numba.

The physics is not written here: the right-hand side is
:func:`vehicle_models.kernel_rhs.make_nonlinear_rhs` and the tyre law
:func:`vehicle_models.tyres.tyre_force`, the very functions the numpy path
evaluates on arrays, compiled here for one run's scalars.  This module only
adds the loop: for each run, for each step, record the state and input if the
step is recorded, then one classical RK4 step with the input held (the same
arithmetic, in the same order, as :func:`~vehicle_models.integrate.rk4_step`).
The two paths agree to rounding (a few 1e-15 relative on a lane change at the
limit; the compiled transcendental functions are the C library's, numpy's are
its own SIMD ones), not bit for bit.  :meth:`PlantKernel.advance_steer` also
steps a steering actuator and a steer path in the loop, compiled from
:mod:`vehicle_models.kernel_steer` (the functions the classes call on numpy:
those numbers are the same bit for bit).

numba is optional (``pip install diagbench[fast]``).  Without it, or with the
environment variable ``DIAGBENCH_KERNEL=numpy``, :func:`available` is false and
the plant loop runs on numpy.  The compiled code is cached on disk
(:data:`vehicle_models.kernel_numba.CACHE_DIR`, a folder named after the
contents of the physics sources): the first run after an install or an edit
compiles for 5-10 s, later processes load it in about 0.25 s (plus 0.3 s to
import numba).  Supported: :class:`~vehicle_models.plant.NonlinearPlant` (tyre
relaxation and steering compliance included); other plants (the linear one)
run on numpy.
"""
from __future__ import annotations

import os
import threading
from collections import namedtuple
from dataclasses import fields

import numpy as np

from diagbench.errors import ConfigError
from .plant import NonlinearPlant, PlantParams

__all__ = ["available", "supports", "PlantKernel", "plant_kernel", "THREADED_MIN_RUNS", "THREADED_MIN_STEPS"]

#: one run's parameters in the kernel: the scalar fields of :class:`~vehicle_models.plant.PlantParams`
KernelParams = namedtuple("KernelParams", [f.name for f in fields(PlantParams)
                                           if f.name not in ("wheel_fz0", "wheel_c", "tyre")])


def available() -> bool:
    """Whether the compiled kernel can be used: numba imports and ``DIAGBENCH_KERNEL`` is not ``numpy``.

    Returns
    -------
    bool
    """
    if os.environ.get("DIAGBENCH_KERNEL", "").strip().lower() == "numpy":
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def supports(plant) -> bool:
    """Whether :func:`plant_kernel` can compile ``plant`` (a :class:`NonlinearPlant`, not a subclass).

    Parameters
    ----------
    plant : object
        A plant.

    Returns
    -------
    bool
    """
    return type(plant) is NonlinearPlant


def _compiled():
    """:mod:`vehicle_models.kernel_numba` (its functions compile, or load from the cache, on first call)."""
    from . import kernel_numba

    return kernel_numba


class PlantKernel:
    """A :class:`NonlinearPlant`'s parameters packed for the compiled loop, and the loop.

    A call that integrates at least :data:`THREADED_MIN_RUNS` runs and
    :data:`THREADED_MIN_STEPS` run-steps (an open-loop batch, not one closed-loop
    step) is spread over numba's threads (``NUMBA_NUM_THREADS``, default one per
    core; only from the main thread); each run is integrated alone, so the
    numbers do not depend on the thread count.

    Parameters
    ----------
    plant : NonlinearPlant
        The plant (its parameters are read once here).
    """

    def __init__(self, plant):
        if not supports(plant):
            raise TypeError(f"plant kernel: supports NonlinearPlant, got {type(plant).__name__}")
        prm = plant.params
        cols = [np.ravel(np.asarray(getattr(prm, k), dtype=float)) for k in KernelParams._fields]
        m = max(c.size for c in cols)
        self.P = np.ascontiguousarray(np.stack([np.broadcast_to(c, (m,)) for c in cols], axis=1))
        self.relax = plant.relaxation_length is not None
        if self.relax:
            lag, rate = plant._relax[0]
            self.lag = np.array(np.broadcast_to(np.ravel(lag), (m,)), dtype=np.bool_)
            self.rate = np.array(np.broadcast_to(np.ravel(rate), (m,)), dtype=float)
        else:
            self.lag, self.rate = np.zeros(m, dtype=np.bool_), np.zeros(m)
        self.compliant = bool(plant.compliant)
        compiled = _compiled()
        self._serial, self._threaded, self._n_state = (compiled.advance_serial, compiled.advance_threaded,
                                                       compiled.N_STATE)
        self._steer_serial, self._steer_threaded = compiled.advance_steer_serial, compiled.advance_steer_threaded
        self._work = np.zeros((0, 6, self._n_state))

    def advance(self, x, t, speed, steer, k0, k1, slot, x_rec, u_rec) -> None:
        """Record and step runs from step ``k0`` to ``k1`` (exclusive); ``x`` is updated in place.

        Parameters
        ----------
        x : ndarray (n, nx), float, C-contiguous, writable
            State at step ``k0``; on return the state at step ``k1`` (or at the last step).
        t, speed : ndarray (N,), writable
            Time grid and speed [s, m/s].
        steer : ndarray (n, N), writable
            Road-wheel angle at the tyres [rad]; columns ``k0 .. k1-1`` are read.
        k0, k1 : int
            Step range.
        slot : ndarray (N,) of int64
            Record slot of each step, ``-1`` for steps not recorded.
        x_rec : ndarray (n, R, nx)
            Recorded states (written at the recorded steps).
        u_rec : ndarray (n, R, 2)
            Recorded inputs ``[steer, speed]``.

        Raises
        ------
        ConfigError
            ``x`` has another number of runs than the plant's vehicles.
        """
        n = x.shape[0]
        if self.P.shape[0] > 1 and n != self.P.shape[0]:
            raise ConfigError(f"plant: built for {self.P.shape[0]} runs, got a state with leading size {n}")
        if self._work.shape[0] != n:
            self._work = np.zeros((n, 6, self._n_state))  # per run: x, stage x, k1..k4
        threaded = n >= THREADED_MIN_RUNS and n * (int(k1) - int(k0)) >= THREADED_MIN_STEPS and _threads() > 1
        fn = self._threaded if threaded else self._serial
        fn(self.P, self.lag, self.rate, self.relax, self.compliant, x, t, speed, steer, int(k0), int(k1), slot,
           x_rec, u_rec, self._work)


    def advance_steer(self, x, t, speed, cmd, k0, k1, slot, x_rec, u_rec, actuator, path, steer, angle_out) -> None:
        """:meth:`advance` with a steering actuator and a steer path stepped in the loop.

        At each step the actuator is driven by ``cmd``, its angle by the steer
        path, and the result (the angle at the tyres) by the plant, with
        :func:`~vehicle_models.kernel_steer.actuator_step` and
        :func:`~vehicle_models.kernel_steer.steer_path_step`: the numbers of
        :meth:`SteeringActuator.step <vehicle_models.actuators.SteeringActuator.step>`
        and :meth:`SteerPath.step <vehicle_models.effect_chain.SteerPath.step>`.
        The two objects' states are advanced in place.

        Parameters
        ----------
        x, t, speed, k0, k1, slot, x_rec, u_rec
            As :meth:`advance`.
        cmd : ndarray (n, N)
            The actuator's command [rad]; columns ``k0 .. k1-1`` are read.
        actuator : SteeringActuator
            Built for ``n`` runs.
        path : SteerPath or None
            Built for ``n`` runs; ``None``: the actuator's angle reaches the tyres.
        steer : ndarray (n, N), writable
            Receives the angle at the tyres at steps ``k0 .. k1-1``.
        angle_out : ndarray (n, N), writable
            Receives the actuator's angle at steps ``k0 .. k1-1``.

        Raises
        ------
        ConfigError
            ``x`` has another number of runs than the plant's vehicles, the actuator or the path.
        """
        n = x.shape[0]
        if self.P.shape[0] > 1 and n != self.P.shape[0]:
            raise ConfigError(f"plant: built for {self.P.shape[0]} runs, got a state with leading size {n}")
        delay, angle, (a_whole, a_frac, max_angle, alpha, max_step) = actuator.kernel_state()
        if path is None:
            path = _pass_through(n)
        pd = path.dead_time
        if delay.n != n or pd.n != n or angle.shape != (n,):
            raise ConfigError(f"plant: the steering actuator and steer path must be built for {n} runs")
        if self._work.shape[0] != n:
            self._work = np.zeros((n, 6, self._n_state))
        threaded = n >= THREADED_MIN_RUNS and n * (int(k1) - int(k0)) >= THREADED_MIN_STEPS and _threads() > 1
        fn = self._steer_threaded if threaded else self._steer_serial
        aprm = np.array([a_whole, a_frac, max_angle, alpha, max_step], dtype=float)
        pprm = np.array([pd.whole, pd.frac], dtype=float)
        fn(self.P, self.lag, self.rate, self.relax, self.compliant, x, t, speed, cmd, int(k0), int(k1), slot,
           x_rec, u_rec, self._work, delay.buf, angle, int(delay.k), aprm, pd.buf, path.z, int(pd.k), pprm,
           path.alpha, steer, angle_out)
        delay.k += int(k1) - int(k0)
        pd.k += int(k1) - int(k0)


def _pass_through(n):
    """A steer path without dead time or lags (the tyres see the actuator's angle)."""
    from .effect_chain import SteerPath

    return SteerPath(0.0, (), 1.0, n)


#: batches from this many runs use numba's threads ...
THREADED_MIN_RUNS = 64
#: ... when a call integrates at least this many run-steps (a thread launch per plant step of a closed
#: loop costs more than it saves, and stalls when the other cores are busy)
THREADED_MIN_STEPS = 200_000


def _threads() -> int:
    """numba's thread count; 1 outside the main thread (numba's default threading layer is not
    safe for launches from several Python threads at once, e.g. a threaded dask worker)."""
    import numba

    if threading.current_thread() is not threading.main_thread():
        return 1
    return numba.get_num_threads()


def plant_kernel(plant) -> PlantKernel | None:
    """The compiled loop for ``plant``, or ``None`` (numba missing, disabled, or the plant unsupported).

    Parameters
    ----------
    plant : object
        A plant.

    Returns
    -------
    PlantKernel or None
    """
    if not (supports(plant) and available()):
        return None
    return PlantKernel(plant)
