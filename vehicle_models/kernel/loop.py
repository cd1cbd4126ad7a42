"""Compiled plant loop: the RK4 steps of :func:`~vehicle_models.integrate.run_plant` in numba.

The physics is not written here: the right-hand side is
:func:`vehicle_models.kernel.rhs.make_nonlinear_rhs` and the tyre law
:func:`vehicle_models.tyres.tyre_force`, the very functions the numpy path
evaluates on arrays, compiled for one run's scalars and vectorised across runs
(:mod:`vehicle_models.kernel.compiled`).  The loop: for each step, record the
state and input if the step is recorded, then one classical RK4 step of every
run with the input held (the same arithmetic, in the same order, as
:func:`~vehicle_models.integrate.rk4_step`).  The two paths agree to rounding
(about 1e-14 relative on a lane change at the limit: the compiled arctan, sin
and cos are the kernel's own, within 2 ulp; numpy's are its own), not bit for
bit.  :meth:`PlantKernel.advance_steer` also
steps a steering actuator and a steer path in the loop, compiled from
:mod:`vehicle_models.kernel.steer` (the functions the classes call on numpy:
those numbers are the same bit for bit).

numba is optional (``pip install diagbench[fast]``).  Without it, or with the
environment variable ``DIAGBENCH_KERNEL=numpy``, :func:`available` is false and
the plant loop runs on numpy.  The compiled code is cached on disk
(:data:`vehicle_models.kernel.compiled.CACHE_DIR`, a folder named after the
contents of the physics sources): the first run after an install or an edit
compiles for 10-20 s, later processes load it in about 7 ms, after numba's own
start (about 0.15 s to import numba and 0.15-0.3 s for its first cache load).  Supported: :class:`~vehicle_models.plant.NonlinearPlant` (tyre
relaxation and steering compliance included); other plants (the linear one)
run on numpy.
"""
from __future__ import annotations

import os
import threading
import numpy as np

from diagbench.core.errors import ConfigError
from vehicle_models.kernel.params import KernelParams
from vehicle_models.plant import NonlinearPlant

__all__ = ["available", "supports", "PlantKernel", "plant_kernel", "THREADED_MIN_RUNS", "THREADED_MIN_STEPS"]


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
    """:mod:`vehicle_models.kernel.compiled` (its functions compile, or load from the cache, on first use)."""
    from vehicle_models.kernel import compiled as kernel_numba
    return kernel_numba


#: the compiled entry points in use, by ``compliant``
_ENTRIES: dict = {}
_ENTRIES_LOCK = threading.Lock()


def _entry(compliant: bool):
    """The compiled loop for ``compliant``: compiled, or loaded from numba's cache, for its one signature the
    first time, and from then on refusing other argument types (no compile at a call)."""
    with _ENTRIES_LOCK:
        if compliant not in _ENTRIES:
            compiled = _compiled()
            fn = compiled.ENTRY_POINTS[compliant]
            fn.compile(compiled.SIGNATURE)
            fn.disable_compile()
            _ENTRIES[compliant] = fn
        return _ENTRIES[compliant]


_POOLS: dict = {}


def _run_blocks(fn, calls) -> None:
    """``fn(*args)`` for each block's ``args``, on threads if there are several blocks."""
    if len(calls) == 1:
        fn(*calls[0])
        return
    from concurrent.futures import ThreadPoolExecutor

    pool = _POOLS.get(len(calls))
    if pool is None:
        pool = _POOLS[len(calls)] = ThreadPoolExecutor(len(calls), thread_name_prefix="diagbench-kernel")
    for f in [pool.submit(fn, *args) for args in calls]:
        f.result()


class PlantKernel:
    """A :class:`NonlinearPlant`'s parameters packed for the compiled loop, and the loop.

    A call that integrates at least :data:`THREADED_MIN_RUNS` runs and
    :data:`THREADED_MIN_STEPS` run-steps (an open-loop batch, not one closed-loop
    step) is spread over threads, one block of runs each (as many as numba's
    threads: ``NUMBA_NUM_THREADS``, default one per core; only from the main
    thread); each run is integrated alone, with the same operations wherever it
    sits, so the numbers do not depend on the thread count or the batch size.
    Both methods call one compiled function
    (:func:`~vehicle_models.kernel.compiled.advance_serial`, or its twin for steering
    compliance), so a process loads one function from numba's cache.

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
        #: (m, fields): one row per vehicle (m = 1: the same vehicle for every run)
        self.P = np.ascontiguousarray(np.stack([np.broadcast_to(c, (m,)) for c in cols], axis=1))
        self.relax = plant.relaxation_length is not None
        if self.relax:
            lag, rate = plant._relax[0]
            self.lag = np.array(np.broadcast_to(np.ravel(lag), (m,)), dtype=np.bool_)
            self.rate = np.array(np.broadcast_to(np.ravel(rate), (m,)), dtype=float)
        else:
            self.lag, self.rate = np.zeros(m, dtype=np.bool_), np.zeros(m)
        self.compliant = bool(plant.compliant)
        #: the plant's a_x input per step (set by :func:`~vehicle_models.integrate.run_plant`; None: zero)
        self.accel = None
        self._n_state = _compiled().N_STATE
        self._cache = {}
        self._flags = {a: np.array([self.relax, self.compliant, a], dtype=np.int64) for a in (False, True)}

    def _blocks(self, n, threads):
        """Per block of runs (one per thread): its runs ``(lo, hi)``, parameter columns and work space (kept)."""
        if self.P.shape[0] > 1 and n != self.P.shape[0]:
            raise ConfigError(f"plant: built for {self.P.shape[0]} runs, got a state with leading size {n}")
        key = (n, threads)
        if key not in self._cache:
            j = np.minimum(np.arange(n), self.P.shape[0] - 1)  # one row for all runs, or one per run
            size = -(-n // threads)
            blocks = []
            for lo in range(0, n, size):
                hi = min(n, lo + size)
                blocks.append((lo, hi, np.ascontiguousarray(self.P[j[lo:hi]].T),
                               np.ascontiguousarray(self.lag[j[lo:hi]]), np.ascontiguousarray(self.rate[j[lo:hi]]),
                               np.zeros((6, self._n_state * (hi - lo))), np.zeros(hi - lo)))
            if len(self._cache) >= 4:  # a few batch sizes at most
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = blocks
        return self._cache[key]

    def _call(self, x, t, speed, accel, steer, cmd, k0, k1, actuated, ka, kp, slot, x_rec, u_rec, act, angle_out):
        """The compiled loop over steps ``k0 .. k1-1`` (``act``: the actuator's and steer path's arrays).

        The arrays go to the compiled function as they are (one compiled signature:
        C-contiguous float64, int64 ``slot``); only if one is not of that kind (numba
        then refuses the call rather than compiling another version) does the call
        go through copies, the written ones copied back.
        """
        n = x.shape[0]
        threads = _threads() if n >= THREADED_MIN_RUNS and n * (int(k1) - int(k0)) >= THREADED_MIN_STEPS else 1
        fn = _ENTRIES.get(self.compliant) or _entry(self.compliant)
        if accel is None:
            accel = np.zeros(np.shape(t))
        calls = [[P, lag, rate, self._flags[actuated], x, t, speed, accel, steer, steer if cmd is None else cmd,
                  np.array([k0, k1, ka, kp, lo, hi], dtype=np.int64), slot, x_rec, u_rec, W, delta, *act, angle_out]
                 for lo, hi, P, lag, rate, W, delta in self._blocks(n, threads)]
        try:
            _run_blocks(fn, calls)
        except TypeError:  # an array of another dtype or layout (no matching compiled signature)
            _call_normalised(fn, calls, actuated)

    def advance(self, x, t, speed, steer, k0, k1, slot, x_rec, u_rec, accel=None) -> None:
        """Record and step runs from step ``k0`` to ``k1`` (exclusive); ``x`` is updated in place.

        Parameters
        ----------
        x : ndarray (n, nx), float, writable
            State at step ``k0``; on return the state at step ``k1`` (or at the last step).
        t, speed : ndarray (N,)
            Time grid and speed [s, m/s].
        steer : ndarray (n, N)
            Road-wheel angle at the tyres [rad]; columns ``k0 .. k1-1`` are read.
        k0, k1 : int
            Step range.
        slot : ndarray (N,) of int
            Record slot of each step, ``-1`` for steps not recorded.
        x_rec : ndarray (n, R, nx), writable
            Recorded states (written at the recorded steps).
        u_rec : ndarray (n, R, 2) or (n, R, 3), writable
            Recorded inputs ``[steer, speed]`` (and ``a_x`` in a third column).
        accel : ndarray (N,), optional
            Longitudinal acceleration ``a_x`` [m/s^2] at each step (held like the
            speed; the plant's longitudinal load transfer); default zero.

        Raises
        ------
        ConfigError
            ``x`` has another number of runs than the plant's vehicles.
        """
        self._call(x, t, speed, accel, steer, None, k0, k1, False, 0, 0, slot, x_rec, u_rec, _NO_ACTUATOR,
                   _NO_ANGLE)

    def advance_steer(self, x, t, speed, cmd, k0, k1, slot, x_rec, u_rec, actuator, path, steer, angle_out,
                      accel=None) -> None:
        """:meth:`advance` with a steering actuator and a steer path stepped in the loop.

        At each step the actuator is driven by ``cmd``, its angle by the steer
        path, and the result (the angle at the tyres) by the plant, with
        :func:`~vehicle_models.kernel.steer.actuator_step` and
        :func:`~vehicle_models.kernel.steer.steer_path_step`: the numbers of
        :meth:`SteeringActuator.step <vehicle_models.actuators.SteeringActuator.step>`
        and :meth:`SteerPath.step <vehicle_models.effects.chain.SteerPath.step>`.
        The two objects' states are advanced in place.

        Parameters
        ----------
        x, t, speed, k0, k1, slot, x_rec, u_rec, accel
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
            from vehicle_models.effects.chain import SteerPath

            path = SteerPath.pass_through(n)
        pd = path.dead_time
        if delay.n != n or pd.n != n or angle.shape != (n,):
            raise ConfigError(f"plant: the steering actuator and steer path must be built for {n} runs")
        aprm = np.array([a_whole, a_frac, max_angle, alpha, max_step, pd.whole, pd.frac, path.offset], dtype=float)
        self._call(x, t, speed, accel, steer, cmd, k0, k1, True, int(delay.k), int(pd.k), slot, x_rec, u_rec,
                   (delay.buf, angle, aprm, pd.buf, path.z, path.alpha), angle_out)
        delay.k += int(k1) - int(k0)
        pd.k += int(k1) - int(k0)


#: positions in the compiled function's arguments of the caller's arrays: written (x, x_rec, u_rec,
#: angle_out; the steer when actuated), read (t, speed, accel, the steer when not actuated, cmd), and slot
_WRITTEN, _READ, _SLOT = (4, 12, 13, 22), (5, 6, 7, 8, 9), 11
_STEER, _CMD = 8, 9


def _call_normalised(fn, calls, actuated) -> None:
    """:func:`_run_blocks` with the caller's arrays made C-contiguous float64 (int64 ``slot``) where they are
    not; the written ones through writable copies, copied back."""
    args = calls[0]
    written = _WRITTEN + ((_STEER,) if actuated else ())
    new, back = {}, []
    for i in set(written) | set(_READ) | {_SLOT}:
        a = np.asarray(args[i])
        dtype = np.int64 if i == _SLOT else np.float64
        new[i] = a
        if not (a.flags.c_contiguous and a.dtype == dtype and (a.flags.writeable or i not in written)):
            new[i] = np.array(a, dtype=dtype, order="C")
            if i in written:
                back.append((args[i], new[i]))
    if not actuated:  # the command is not read: the steer stands in for it
        new[_CMD] = new[_STEER]
    _run_blocks(fn, [[new.get(i, a) for i, a in enumerate(c)] for c in calls])
    for a, b in back:
        a[...] = b


# the actuator and steer path that advance() passes and the compiled loop does not touch (actuated is false):
# the actuator's dead time, angle, parameters, the path's dead time, lags, coefficients; the angle per step
_NO_ACTUATOR = (np.zeros((2, 1)), np.zeros(1), np.zeros(8), np.zeros((2, 1)), np.zeros((1, 1)), np.zeros(0))
_NO_ANGLE = np.zeros((1, 1))


#: batches from this many runs are spread over threads (as many as numba's) ...
THREADED_MIN_RUNS = 64
#: ... when a call integrates at least this many run-steps (a thread launch per plant step of a closed
#: loop costs more than it saves, and stalls when the other cores are busy)
THREADED_MIN_STEPS = 200_000


def _threads() -> int:
    """numba's thread count; 1 outside the main thread (a threaded dask worker already runs batches side by
    side)."""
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
