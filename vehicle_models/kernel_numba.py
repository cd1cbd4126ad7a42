"""The numba-compiled functions of :mod:`vehicle_models.kernel` (imported only where numba is).

Everything here is module-level so that numba's on-disk cache (``cache=True``,
in ``__pycache__`` beside this file) finds it again in the next process.  The
physics comes from :func:`vehicle_models.kernel_rhs.make_nonlinear_rhs` and
:func:`vehicle_models.tyres.tyre_force`, inlined into :func:`deriv`; this
module adds the scalar helpers, the RK4 step of one run and the loops over the
runs (serial, and threaded with ``prange``: the same per-run code, so the same
numbers); the ``advance_steer_*`` loops also step the steering actuator and the
steer path of :mod:`vehicle_models.kernel_steer` before each plant step.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

import numba
import numpy as np

from .kernel import KernelParams
from .kernel_rhs import make_nonlinear_rhs
from .kernel_steer import delay_step, make_steer_steps
from .tyres import tyre_force

__all__ = ["advance_serial", "advance_threaded", "advance_steer_serial", "advance_steer_threaded", "N_STATE",
           "CACHE_DIR"]

_HERE = Path(__file__).resolve().parent
# numba checks only this file's time stamp: the compiled physics also comes from these files, so the
# cache lives in a folder named after their contents (an edit of the physics cannot load stale code)
_SOURCES = ("kernel_numba.py", "kernel_rhs.py", "kernel_steer.py", "tyres.py", "plant.py", "kernel.py")
_STAMP = hashlib.blake2b(b"".join((_HERE / f).read_bytes() for f in _SOURCES), digest_size=8).hexdigest()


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
_force = numba.njit(inline="always", **_OPTS)(tyre_force)


@numba.njit(inline="always", **_OPTS)
def _where(cond, a, b):
    return a if cond else b


@numba.njit(inline="always", **_OPTS)
def _axle_forces(alpha_f, alpha_r, dfz_f, dfz_r, p):  # FL, FR, RL, RR at the loads fz0 -+ dfz
    fl = _force(alpha_f, p.fz0f - dfz_f, p.fz0f, p.cf, p.friction, p.shape, p.curvature,
                p.stiffness_load_sensitivity, p.friction_load_sensitivity)
    fr = _force(alpha_f, p.fz0f + dfz_f, p.fz0f, p.cf, p.friction, p.shape, p.curvature,
                p.stiffness_load_sensitivity, p.friction_load_sensitivity)
    rl = _force(alpha_r, p.fz0r - dfz_r, p.fz0r, p.cr, p.friction, p.shape, p.curvature,
                p.stiffness_load_sensitivity, p.friction_load_sensitivity)
    rr = _force(alpha_r, p.fz0r + dfz_r, p.fz0r, p.cr, p.friction, p.shape, p.curvature,
                p.stiffness_load_sensitivity, p.friction_load_sensitivity)
    return fl + fr, rl + rr


# inlined into deriv (whose cache entry then holds it): no cache entry of its own
_rhs = numba.njit(inline="always", nogil=True, error_model="numpy")(make_nonlinear_rhs(_where, _axle_forces))

# params_row(row) -> KernelParams(row[0], row[1], ...): numba cannot star-unpack an array row
exec(compile("def params_row(row):\n    return KernelParams("  # noqa: S102 - fixed, generated source
             + ", ".join(f"row[{i}]" for i in range(len(KernelParams._fields))) + ")\n", __file__, "exec"))
params_row = numba.njit(**_OPTS)(params_row)  # noqa: F821 - defined by the exec above


@numba.njit(**_OPTS)
def deriv(xv, out, delta, vx, p, lag, rate, relax, compliant):
    """``out = f(xv, [delta, vx])`` for one run (``xv``, ``out``: (9,))."""
    rates, _aux = _rhs(xv[0], xv[1], xv[2], xv[3], xv[4], xv[7], xv[8], delta, vx, p, lag, rate, relax,
                       compliant)
    out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7], out[8] = rates


# the steer between a command and the tyres (vehicle_models.kernel_steer), inlined into run_one_steer
_delay_step = numba.njit(inline="always", **_OPTS)(delay_step)
_actuator_step, _steer_path_step = (numba.njit(inline="always", **_OPTS)(f) for f in make_steer_steps(_delay_step))


@numba.njit(inline="always", **_OPTS)
def _rk4(xi, xt, d1, d2, d3, d4, delta, vx, dt, p, lg, rt, relax, compliant):
    """One RK4 step of ``dt`` of ``xi`` (in place), the input held (as :func:`~vehicle_models.integrate.rk4_step`)."""
    h = 0.5 * dt
    deriv(xi, d1, delta, vx, p, lg, rt, relax, compliant)
    for q in range(N_STATE):
        xt[q] = xi[q] + h * d1[q]
    deriv(xt, d2, delta, vx, p, lg, rt, relax, compliant)
    for q in range(N_STATE):
        xt[q] = xi[q] + h * d2[q]
    deriv(xt, d3, delta, vx, p, lg, rt, relax, compliant)
    for q in range(N_STATE):
        xt[q] = xi[q] + dt * d3[q]
    deriv(xt, d4, delta, vx, p, lg, rt, relax, compliant)
    for q in range(N_STATE):
        xi[q] = xi[q] + (dt / 6.0) * (d1[q] + 2.0 * (d2[q] + d3[q]) + d4[q])


@numba.njit(**_OPTS)
def run_one(i, P, lag, rate, relax, compliant, x, t, speed, steer, k0, k1, slot, x_rec, u_rec, work):
    """Record and RK4-step run ``i`` over steps ``k0 .. k1-1`` (as :func:`~vehicle_models.integrate.rk4_step`)."""
    nx = x.shape[1]
    N = t.size
    xi, xt, d1, d2, d3, d4 = work[i, 0], work[i, 1], work[i, 2], work[i, 3], work[i, 4], work[i, 5]
    j = min(np.int64(i), P.shape[0] - 1)  # one parameter row for all runs, or one per run
    p = params_row(P[j])
    lg, rt = lag[j], rate[j]
    xi[:] = 0.0
    for q in range(nx):
        xi[q] = x[i, q]
    for k in range(k0, k1):
        delta, vx = steer[i, k], speed[k]
        s = slot[k]
        if s >= 0:
            for q in range(nx):
                x_rec[i, s, q] = xi[q]
            u_rec[i, s, 0], u_rec[i, s, 1] = delta, vx
        if k + 1 < N:
            _rk4(xi, xt, d1, d2, d3, d4, delta, vx, t[k + 1] - t[k], p, lg, rt, relax, compliant)
    for q in range(nx):
        x[i, q] = xi[q]


@numba.njit(**_OPTS)
def run_one_steer(i, P, lag, rate, relax, compliant, x, t, speed, cmd, k0, k1, slot, x_rec, u_rec, work,
                  abuf, angle, ka, aprm, pbuf, pz, kp, pprm, palpha, steer, angle_out):
    """:func:`run_one` with the actuator and the steer path of :mod:`vehicle_models.kernel_steer` in the loop.

    ``cmd[i, k]`` is the actuator's command at step ``k``; the actuator's angle is
    written to ``angle_out[i, k]``, the angle at the tyres to ``steer[i, k]``.
    ``aprm = (whole, frac, max_angle, alpha, max_step)``, ``pprm = (whole, frac)``.
    """
    nx = x.shape[1]
    N = t.size
    xi, xt, d1, d2, d3, d4 = work[i, 0], work[i, 1], work[i, 2], work[i, 3], work[i, 4], work[i, 5]
    j = min(np.int64(i), P.shape[0] - 1)
    p = params_row(P[j])
    lg, rt = lag[j], rate[j]
    ab, pb, z = abuf[:, i], pbuf[:, i], pz[:, i]
    a_whole, a_frac, max_angle, a_alpha, max_step = np.int64(aprm[0]), aprm[1], aprm[2], aprm[3], aprm[4]
    p_whole, p_frac = np.int64(pprm[0]), pprm[1]
    ang = angle[i]
    xi[:] = 0.0
    for q in range(nx):
        xi[q] = x[i, q]
    for k in range(k0, k1):
        ang = _actuator_step(ab, ang, ka + (k - k0), a_whole, a_frac, max_angle, a_alpha, max_step, cmd[i, k])
        angle_out[i, k] = ang
        delta = _steer_path_step(pb, z, kp + (k - k0), p_whole, p_frac, palpha, ang)
        steer[i, k] = delta
        vx = speed[k]
        s = slot[k]
        if s >= 0:
            for q in range(nx):
                x_rec[i, s, q] = xi[q]
            u_rec[i, s, 0], u_rec[i, s, 1] = delta, vx
        if k + 1 < N:
            _rk4(xi, xt, d1, d2, d3, d4, delta, vx, t[k + 1] - t[k], p, lg, rt, relax, compliant)
    angle[i] = ang
    for q in range(nx):
        x[i, q] = xi[q]


@numba.njit(**_OPTS)
def advance_serial(P, lag, rate, relax, compliant, x, t, speed, steer, k0, k1, slot, x_rec, u_rec, work):
    """:func:`run_one` for every run, one after the other."""
    for i in range(x.shape[0]):
        run_one(i, P, lag, rate, relax, compliant, x, t, speed, steer, k0, k1, slot, x_rec, u_rec, work)


@numba.njit(parallel=True, **_OPTS)
def advance_threaded(P, lag, rate, relax, compliant, x, t, speed, steer, k0, k1, slot, x_rec, u_rec, work):
    """:func:`run_one` for every run, the runs spread over numba's threads."""
    for i in numba.prange(x.shape[0]):
        run_one(i, P, lag, rate, relax, compliant, x, t, speed, steer, k0, k1, slot, x_rec, u_rec, work)


@numba.njit(**_OPTS)
def advance_steer_serial(P, lag, rate, relax, compliant, x, t, speed, cmd, k0, k1, slot, x_rec, u_rec, work,
                         abuf, angle, ka, aprm, pbuf, pz, kp, pprm, palpha, steer, angle_out):
    """:func:`run_one_steer` for every run, one after the other."""
    for i in range(x.shape[0]):
        run_one_steer(i, P, lag, rate, relax, compliant, x, t, speed, cmd, k0, k1, slot, x_rec, u_rec, work,
                      abuf, angle, ka, aprm, pbuf, pz, kp, pprm, palpha, steer, angle_out)


@numba.njit(parallel=True, **_OPTS)
def advance_steer_threaded(P, lag, rate, relax, compliant, x, t, speed, cmd, k0, k1, slot, x_rec, u_rec, work,
                           abuf, angle, ka, aprm, pbuf, pz, kp, pprm, palpha, steer, angle_out):
    """:func:`run_one_steer` for every run, the runs spread over numba's threads."""
    for i in numba.prange(x.shape[0]):
        run_one_steer(i, P, lag, rate, relax, compliant, x, t, speed, cmd, k0, k1, slot, x_rec, u_rec, work,
                      abuf, angle, ka, aprm, pbuf, pz, kp, pprm, palpha, steer, angle_out)


numba.config.CACHE_DIR = _saved_cache_dir
