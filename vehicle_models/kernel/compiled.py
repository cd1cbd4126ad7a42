"""The numba-compiled functions of :mod:`vehicle_models.kernel` (imported only where numba is).

The physics is not written here: the right-hand side is
:func:`vehicle_models.kernel.rhs.make_nonlinear_rhs` and the tyre law
:func:`vehicle_models.tyres.tyre_force`, the very functions the numpy path
evaluates on arrays, compiled for one run's scalars; the steering actuator and
steer path are :mod:`vehicle_models.kernel.steer`'s.  This module adds

* the elementary functions the physics calls, :func:`atan`, :func:`sin` and
  :func:`cos` (:data:`KERNEL_NP`, numpy with these three replaced): plain
  arithmetic, so that LLVM vectorises them across runs (the C library's are
  scalar calls, and this numba/llvmlite has no vector math library: no SVML);
  accurate to about 2 ulp (numpy's own: 0.5 to 4 ulp);
* the loop, ordered for SIMD: for each step, the actuator and steer path of
  every run, then one RK4 step of every run, each run's step written as one
  expression of scalars (no arrays inside), so that the loop over runs
  vectorises (4 runs per AVX2 instruction).

Every run is integrated with the same operations in the same order whatever its
place in the batch (vector lane or scalar remainder, thread): the numbers do not
depend on the batch size or the thread count.

Only :func:`advance_serial` (and its twin for steering compliance) is compiled
as an entry point, cached on disk (``cache=True``, in :data:`CACHE_DIR`); it
releases the GIL, and :mod:`vehicle_models.kernel` runs blocks of runs on
threads with it.  The rates of a block of runs (:func:`_deriv_runs`) are
compiled once and evaluated in a loop over the four RK4 stages (one copy of
the physics in the machine code: a small cache file, loaded in a few ms); the
other helpers are inlined (``forceinline``: by LLVM; the steer functions by
numba, so that their state arrays are not reference-counted per run).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import types
from pathlib import Path

import numba
import numpy as np
from numba.core import types as nbtypes
from numba.extending import intrinsic

from vehicle_models.kernel.params import KernelParams
from vehicle_models.kernel.rhs import make_nonlinear_rhs
from vehicle_models.kernel.steer import delay_step, make_steer_steps
from vehicle_models.tyres import tyre_force

__all__ = ["advance_serial", "advance_serial_compliant", "ENTRY_POINTS", "SIGNATURE", "atan", "sin", "cos",
           "KERNEL_NP", "N_STATE", "CACHE_DIR"]

_HERE = Path(__file__).resolve().parent
_MODELS = _HERE.parent
# numba checks only this file's time stamp: the compiled physics also comes from these files, so the
# cache lives in a folder named after their contents (an edit of the physics cannot load stale code)
_SOURCES = ("kernel/compiled.py", "kernel/rhs.py", "kernel/steer.py", "tyres.py", "plant.py", "plant_params.py",
            "kernel/params.py", "kernel/loop.py", "kernel/__init__.py")
_STAMP = hashlib.blake2b(b"".join((_MODELS / f).read_bytes() for f in _SOURCES), digest_size=8).hexdigest()


def _cache_dir() -> Path:
    """The first writable of: ``$NUMBA_CACHE_DIR``, ``__pycache__`` here, the user's cache, the temp folder."""
    name = f"numba-{_STAMP}"
    user = os.environ.get("NUMBA_CACHE_DIR")
    candidates = [Path(user) / f"diagbench-{_STAMP}"] if user else []
    candidates += [_HERE / "__pycache__" / name,
                   Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "diagbench" / name,
                   Path(tempfile.gettempdir()) / f"diagbench-{name}"]
    for path in candidates:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(path, os.W_OK):
            return path
    return candidates[-1]  # pragma: no cover - numba then warns that it cannot cache


#: where the compiled functions are cached (one folder per version of the physics sources)
CACHE_DIR = _cache_dir()
if CACHE_DIR.parent == _HERE / "__pycache__":  # this source tree's own cache: drop older versions
    for _old in CACHE_DIR.parent.glob("numba-*"):
        if _old != CACHE_DIR:
            shutil.rmtree(_old, ignore_errors=True)
_saved_cache_dir = numba.config.CACHE_DIR
numba.config.CACHE_DIR = str(CACHE_DIR)  # read when each function below is decorated; restored at the end

#: the local state of one run: the 7 plant states, then the two lagged slips (0 without relaxation)
N_STATE = 9
_OPTS = dict(cache=True, nogil=True, error_model="numpy")  # numpy's float semantics (inf/nan, no raise)
# helpers: compiled into the two entry points (LLVM inlines them, so the loop over runs vectorises)
_INLINE = dict(forceinline=True, nogil=True, error_model="numpy")


# -- elementary functions ------------------------------------------------------------------------------

@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (IEEE fused multiply-add: the same bits in a vector lane and in scalar code)."""
    sig = nbtypes.float64(nbtypes.float64, nbtypes.float64, nbtypes.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


_PIO2_HI, _PIO2_LO = 1.5707963267948966, 6.123233995736766e-17  # pi/2 = hi + lo
_PIO4_HI, _PIO4_LO = 0.7853981633974483, 3.061616997868383e-17
_TAN_PI8, _TAN_3PI8 = 0.41421356237309503, 2.414213562373095


@numba.njit(**_INLINE)
def atan(x):
    """Arc tangent [rad] of a float, branch-free (vectorises); within 2 ulp of the exact value.

    ``|x|`` is reduced to ``|u| <= tan(pi/8)`` (``atan x = pi/4 + atan((x-1)/(x+1))``,
    ``pi/2 + atan(-1/x)``), then ``atan u = u + u^3 f(u^2)`` with ``f`` a degree-11
    polynomial (interpolating ``(atan u - u)/u^3`` at Chebyshev nodes of ``u^2 in
    [0, 0.1716]``, solved in exact rational arithmetic from its series).

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        In ``[-pi/2, pi/2]``; nan for nan.
    """
    a = abs(x)
    mid = a > _TAN_PI8
    big = a > _TAN_3PI8
    u = ((-1.0 if big else a - 1.0) if mid else a) / ((a if big else a + 1.0) if mid else 1.0)
    z = u * u
    f = _fma(z, 0.016283572356482586, -0.034568590668606895)
    f = _fma(f, z, 0.045515165635903104)
    f = _fma(f, z, -0.052304374642516874)
    f = _fma(f, z, 0.05878926715756726)
    f = _fma(f, z, -0.066664246872465)
    f = _fma(f, z, 0.07692296363979952)
    f = _fma(f, z, -0.09090908753118594)
    f = _fma(f, z, 0.11111111105147764)
    f = _fma(f, z, -0.14285714285659748)
    f = _fma(f, z, 0.19999999999999804)
    f = _fma(f, z, -0.3333333333333333)
    hi = (_PIO2_HI if big else _PIO4_HI) if mid else 0.0
    lo = (_PIO2_LO if big else _PIO4_LO) if mid else 0.0
    return np.copysign(hi + (u + _fma(u * z, f, lo)), x)


# pi/2 in three parts (the first two with 33 significant bits: k * part is exact for |k| < 2^20)
_TWO_OVER_PI = 0.6366197723675814
_PIO2_1, _PIO2_2, _PIO2_3 = 1.5707963267341256, 6.077100506303966e-11, 2.0222662487959506e-21


@numba.njit(**_INLINE)
def _sincos(x):
    """``(sin x, cos x)``: ``x = k pi/2 + r``, ``|r| <= pi/4``, Taylor polynomials of ``r``, quadrant ``k mod 4``."""
    k = np.rint(x * _TWO_OVER_PI)
    r = _fma(-k, _PIO2_3, _fma(-k, _PIO2_2, _fma(-k, _PIO2_1, x)))
    q = k - 4.0 * np.floor(0.25 * k)  # 0, 1, 2, 3
    z = r * r
    # sin r = r + r z S(z), S = sum_{j>=1} (-1)^j z^(j-1) / (2j+1)!  (to j = 8)
    ps = _fma(z, 2.8114572543455206e-15, -7.647163731819816e-13)
    ps = _fma(ps, z, 1.6059043836821613e-10)
    ps = _fma(ps, z, -2.505210838544172e-08)
    ps = _fma(ps, z, 2.7557319223985893e-06)
    ps = _fma(ps, z, -0.0001984126984126984)
    ps = _fma(ps, z, 0.008333333333333333)
    ps = _fma(ps, z, -0.16666666666666666)
    s = _fma(r * z, ps, r)
    # cos r = 1 - z/2 + z^2 C(z), C = sum_{j>=2} (-1)^j z^(j-2) / (2j)!  (to j = 8)
    pc = _fma(z, 4.779477332387385e-14, -1.1470745597729725e-11)
    pc = _fma(pc, z, 2.08767569878681e-09)
    pc = _fma(pc, z, -2.755731922398589e-07)
    pc = _fma(pc, z, 2.48015873015873e-05)
    pc = _fma(pc, z, -0.001388888888888889)
    pc = _fma(pc, z, 0.041666666666666664)
    c = _fma(z * z, pc, 1.0 - 0.5 * z)
    sin = (s if q == 0.0 else c) if q < 2.0 else (-s if q == 2.0 else -c)
    cos = (c if q == 0.0 else -s) if q < 2.0 else (-c if q == 2.0 else s)
    return sin, cos


@numba.njit(**_INLINE)
def sin(x):
    """Sine of a float [rad], branch-free (vectorises); within 2.5 ulp for ``|x| < 1e5`` (pi/2 reduction
    to ``|x| < 1e6``; larger arguments lose accuracy).

    Parameters
    ----------
    x : float

    Returns
    -------
    float
    """
    return _sincos(x)[0]


@numba.njit(**_INLINE)
def cos(x):
    """Cosine of a float [rad]: as :func:`sin`.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
    """
    return _sincos(x)[1]


class _KernelNumpy(types.ModuleType):
    """numpy, but with the kernel's :func:`atan`, :func:`sin` and :func:`cos` as ``arctan``, ``sin``, ``cos``."""

    arctan, sin, cos = atan, sin, cos

    def __getattr__(self, name):
        return getattr(np, name)


#: the namespace the compiled physics calls for ``np``: numpy with the vectorising elementary functions
KERNEL_NP = _KernelNumpy("vehicle_models.kernel.compiled.KERNEL_NP")


def _with_numpy(fn, xp):
    """``fn`` (the same code, so the same source) with its global ``np`` bound to ``xp``."""
    return types.FunctionType(fn.__code__, dict(fn.__globals__, np=xp), fn.__name__, fn.__defaults__,
                              fn.__closure__)


# -- the physics, compiled for one run's scalars --------------------------------------------------------

_force = numba.njit(**_INLINE)(_with_numpy(tyre_force, KERNEL_NP))


@numba.njit(**_INLINE)
def _where(cond, a, b):
    return a if cond else b


@numba.njit(**_INLINE)
def _axle_forces(alpha_f, alpha_r, dfz_f, dfz_r, dz, p):  # FL, FR, RL, RR at the loads fz0 -+ dz -+ dfz
    fl = _force(alpha_f, p.fz0f - (dz + dfz_f), p.fz0f, p.cf, p.friction, p.shape, p.curvature,
                p.stiffness_load_sensitivity, p.friction_load_sensitivity)
    fr = _force(alpha_f, p.fz0f + (dfz_f - dz), p.fz0f, p.cf, p.friction, p.shape, p.curvature,
                p.stiffness_load_sensitivity, p.friction_load_sensitivity)
    rl = _force(alpha_r, p.fz0r + (dz - dfz_r), p.fz0r, p.cr, p.friction, p.shape, p.curvature,
                p.stiffness_load_sensitivity, p.friction_load_sensitivity)
    rr = _force(alpha_r, p.fz0r + (dz + dfz_r), p.fz0r, p.cr, p.friction, p.shape, p.curvature,
                p.stiffness_load_sensitivity, p.friction_load_sensitivity)
    return fl + fr, rl + rr


_rhs = numba.njit(**_INLINE)(make_nonlinear_rhs(_where, _axle_forces, KERNEL_NP))

# params_col(P, i) -> KernelParams(P[0, i], P[1, i], ...): one run's column of the (fields, runs) parameters
exec(compile("def params_col(P, i):\n    return KernelParams("  # noqa: S102 - fixed, generated source
             + ", ".join(f"P[{f}, i]" for f in range(len(KernelParams._fields))) + ")\n", __file__, "exec"))
params_col = numba.njit(**_INLINE)(params_col)  # noqa: F821 - defined by the exec above


@numba.njit(**_INLINE)
def _deriv(x, delta, vx, ax, p, lag, rate, relax, compliant):
    """The nine state rates of one run (``x``: a 9-tuple)."""
    rates, _aux = _rhs(x[0], x[1], x[2], x[3], x[4], x[7], x[8], delta, vx, p, lag, rate, relax, compliant, ax)
    return rates


@numba.njit(**_INLINE)
def _deriv_loop(m, X, D, delta, vx, ax, P, lag, rate, relax, compliant):
    """``D = f(X)`` for the ``m`` runs of a block (run ``i``: ``[9 i, 9 i + 9)``).  The body is one run's
    rates on scalars: LLVM vectorises the loop across runs (indices from 0: no negative-index checks)."""
    for i in range(m):
        b = N_STATE * i
        x = (X[b], X[b + 1], X[b + 2], X[b + 3], X[b + 4], X[b + 5], X[b + 6], X[b + 7], X[b + 8])
        D[b], D[b + 1], D[b + 2], D[b + 3], D[b + 4], D[b + 5], D[b + 6], D[b + 7], D[b + 8] = _deriv(
            x, delta[i], vx, ax, params_col(P, i), lag[i], rate[i], relax, compliant)


# the rates of a block of runs: compiled on their own (one copy of the physics per entry point, called four
# times per step), one version without and one with steering compliance (three times the tyre evaluations)
_DERIV = dict(nogil=True, error_model="numpy", cache=True)


@numba.njit(**_DERIV)
def _deriv_runs(m, X, D, delta, vx, ax, P, lag, rate, relax):
    """:func:`_deriv_loop` of a plant without steering compliance."""
    _deriv_loop(m, X, D, delta, vx, ax, P, lag, rate, relax, False)


@numba.njit(**_DERIV)
def _deriv_runs_compliant(m, X, D, delta, vx, ax, P, lag, rate, relax):
    """:func:`_deriv_loop` of a plant with steering compliance."""
    _deriv_loop(m, X, D, delta, vx, ax, P, lag, rate, relax, True)


@numba.njit(**_INLINE)
def _rates(m, X, D, delta, vx, ax, P, lag, rate, relax, compliant):
    if compliant:
        _deriv_runs_compliant(m, X, D, delta, vx, ax, P, lag, rate, relax)
    else:
        _deriv_runs(m, X, D, delta, vx, ax, P, lag, rate, relax)


@numba.njit(**_INLINE)
def _stage(m, Xt, X, h, D):
    """``Xt = X + h D`` for the ``m`` runs of a block."""
    for j in range(N_STATE * m):
        Xt[j] = X[j] + h * D[j]


@numba.njit(**_INLINE)
def _step_runs(m, W, hs, delta, vx, ax, dt, P, lag, rate, relax, compliant):
    """One RK4 step of ``dt`` of the ``m`` runs of a block, the input held: the arithmetic of
    :func:`~vehicle_models.integrate.rk4_step`, in the same order.

    ``W`` (6, 9 n): the runs' states (updated in place), the stage state, the four stage rates;
    ``hs``: ``(dt/2, dt/2, dt, 0)``, the stages' steps (read from memory: the stage loop's body does not
    depend on the stage, so LLVM has no reason to peel one and copy the physics).
    """
    X, Xt = W[0], W[1]
    for j in range(N_STATE * m):
        Xt[j] = X[j]
    for stage in range(4):  # a loop, the same body each time: one copy of the physics in the compiled code
        D = W[2 + stage]
        _rates(m, Xt, D, delta, vx, ax, P, lag, rate, relax, compliant)
        _stage(m, Xt, X, hs[stage], D)  # the state of the next stage (after the last: unused)
    D1, D2, D3, D4 = W[2], W[3], W[4], W[5]
    w = dt / 6.0
    for j in range(N_STATE * m):
        X[j] = X[j] + w * (D1[j] + 2.0 * (D2[j] + D3[j]) + D4[j])


# the steer between a command and the tyres (vehicle_models.kernel.steer)
# (inlined by numba, not LLVM: no reference counting of the state arrays per run and step, and LLVM hoists
# the ring-buffer arithmetic, the same for every run, out of the loop over runs)
_STEER = dict(inline="always", nogil=True, error_model="numpy")
_delay_step = numba.njit(**_STEER)(delay_step)
_actuator_step, _steer_path_step = (numba.njit(**_STEER)(f) for f in make_steer_steps(_delay_step))


@numba.njit(**_INLINE)
def _advance_runs(lo, hi, compliant, P, lag, rate, flags, x, t, speed, accel, steer, cmd, ks, slot, x_rec, u_rec, W,
                  delta, abuf, angle, aprm, pbuf, pz, palpha, angle_out):
    """Record and step runs ``lo .. hi-1`` over steps ``ks[0] .. ks[1]-1`` (see :func:`advance_serial`);
    ``compliant`` is a constant of the caller (LLVM drops the other branch).  ``P``, ``lag``, ``rate``, ``W``
    and ``delta`` are the block's own (run ``lo`` at 0); the other arrays hold all runs."""
    relax, actuated = flags[0] != 0, flags[2] != 0
    k0, k1, ka, kp = ks[0], ks[1], ks[2], ks[3]
    a_whole, a_frac, max_angle, a_alpha, max_step = np.int64(aprm[0]), aprm[1], aprm[2], aprm[3], aprm[4]
    p_whole, p_frac, p_offset = np.int64(aprm[5]), aprm[6], aprm[7]
    nx = x.shape[1]
    nu = u_rec.shape[2]
    N = t.size
    hs = np.zeros(4)
    X = W[0]
    for i in range(lo, hi):
        for q in range(N_STATE):
            X[N_STATE * (i - lo) + q] = x[i, q] if q < nx else 0.0
    for k in range(k0, k1):
        if actuated:  # each run's column of the actuator's and path's states, in place
            for i in range(lo, hi):
                ang = _actuator_step(abuf, angle[i], ka + (k - k0), a_whole, a_frac, max_angle, a_alpha, max_step,
                                     cmd[i, k], i)
                angle[i] = angle_out[i, k] = ang
                steer[i, k] = delta[i - lo] = _steer_path_step(pbuf, pz, kp + (k - k0), p_whole, p_frac, palpha,
                                                               ang - p_offset, i)
        else:
            for i in range(lo, hi):
                delta[i - lo] = steer[i, k]
        vx = speed[k]
        ax = accel[k]
        s = slot[k]
        if s >= 0:
            for i in range(lo, hi):
                for q in range(nx):
                    x_rec[i, s, q] = X[N_STATE * (i - lo) + q]
                u_rec[i, s, 0], u_rec[i, s, 1] = delta[i - lo], vx
                if nu > 2:
                    u_rec[i, s, 2] = ax
        if k + 1 < N:
            dt = t[k + 1] - t[k]
            hs[0] = hs[1] = 0.5 * dt
            hs[2] = dt
            _step_runs(hi - lo, W, hs, delta, vx, ax, dt, P, lag, rate, relax, compliant)
    for i in range(lo, hi):
        for q in range(nx):
            x[i, q] = X[N_STATE * (i - lo) + q]


_F1, _F2, _F3 = nbtypes.float64[::1], nbtypes.float64[:, ::1], nbtypes.float64[:, :, ::1]
_I1 = nbtypes.int64[::1]
_R1, _R2 = nbtypes.Array(nbtypes.float64, 1, "C", readonly=True), nbtypes.Array(nbtypes.float64, 2, "C", readonly=True)
_RI1 = nbtypes.Array(nbtypes.int64, 1, "C", readonly=True)
#: the one signature of the entry points (:mod:`vehicle_models.kernel` compiles or loads it on first use and
#: then disables compiling: other argument types are refused, not compiled again; ``t``, ``speed``, ``cmd``
#: and ``slot`` may be read-only)
SIGNATURE = nbtypes.void(_F2, nbtypes.boolean[::1], _F1, _I1, _F2, _R1, _R1, _R1, _F2, _R2, _I1, _RI1, _F3, _F3, _F2,
                         _F1, _F2, _F1, _F1, _F2, _F2, _F1, _F2)


@numba.njit(**_OPTS)
def advance_serial(P, lag, rate, flags, x, t, speed, accel, steer, cmd, ks, slot, x_rec, u_rec, W, delta,
                   abuf, angle, aprm, pbuf, pz, palpha, angle_out):
    """Record and RK4-step runs ``ks[4] .. ks[5]-1`` from step ``ks[0]`` to ``ks[1]`` (exclusive), no compliance.

    Runs the GIL released: :mod:`vehicle_models.kernel` calls it from several
    threads on disjoint blocks of runs (each run's numbers are its own: the same
    as in one call).

    Parameters
    ----------
    P : ndarray (fields, m)
        The block's parameters, one column per run (fields of :data:`~vehicle_models.kernel.params.KernelParams`).
    lag, rate : ndarray (m,)
        Relaxation mask and ``1/sigma`` per run of the block.
    flags : ndarray (3,) of int64
        ``relax, compliant, actuated``: the plant has lag states (/ steering
        compliance: the entry point says); the steer comes from the actuator and the steer path.
    x : ndarray (n, nx)
        State at step ``ks[0]``, updated in place.
    t, speed, accel : ndarray (N,)
        Time grid, speed and its time derivative ``a_x`` (held over each step, as the speed).
    steer : ndarray (n, N)
        The angle at the tyres: read (not ``actuated``) or written (``actuated``).
    cmd : ndarray (n, N)
        The actuator's command (``actuated``).
    ks : ndarray (6,) of int64
        ``k0, k1``, the actuator's and the steer path's dead-time counts at ``k0``, and the
        block of runs ``lo, hi`` to step (the other runs are not touched).
    slot : ndarray (N,) of int64
        Record slot of each step (``-1``: not recorded).
    x_rec, u_rec : ndarray (n, R, nx), (n, R, 2 or 3)
        Recorded states and inputs (``steer, speed`` and, with a third column, ``a_x``).
    W, delta : ndarray (6, 9 m), (m,)
        The block's work space: the runs' states, the RK4 stage state and rates; the steer of the step.
    abuf, angle, pbuf, pz, palpha, angle_out
        The actuator's dead time and angle, the steer path's dead time, lags
        and their coefficients, the actuator's angle per step (as
        :func:`~vehicle_models.kernel.steer.actuator_step` and
        :func:`~vehicle_models.kernel.steer.steer_path_step`).
    aprm : ndarray (8,)
        ``whole, frac, max_angle, alpha, max_step`` of the actuator, ``whole, frac`` of the path's dead time
        and the steer sensor's offset (subtracted from the actuator's angle before the path).
    """
    _advance_runs(ks[4], ks[5], False, P, lag, rate, flags, x, t, speed, accel, steer, cmd, ks, slot, x_rec, u_rec, W,
                  delta, abuf, angle, aprm, pbuf, pz, palpha, angle_out)


@numba.njit(**_OPTS)
def advance_serial_compliant(P, lag, rate, flags, x, t, speed, accel, steer, cmd, ks, slot, x_rec, u_rec, W, delta,
                             abuf, angle, aprm, pbuf, pz, palpha, angle_out):
    """:func:`advance_serial` for a plant with steering compliance (three times the tyre evaluations)."""
    _advance_runs(ks[4], ks[5], True, P, lag, rate, flags, x, t, speed, accel, steer, cmd, ks, slot, x_rec, u_rec, W,
                  delta, abuf, angle, aprm, pbuf, pz, palpha, angle_out)


#: the entry points by ``compliant``: each compiled (or loaded from the cache) on first use only
ENTRY_POINTS = {False: advance_serial, True: advance_serial_compliant}


numba.config.CACHE_DIR = _saved_cache_dir
