"""The nonlinear plant's right-hand side: one source for numpy batches and the compiled kernel.

:func:`make_nonlinear_rhs` holds the physics of :mod:`vehicle_models.plant`
(its module docstring gives the equations) as one function of numpy ufuncs:
:class:`~vehicle_models.plant.NonlinearPlant` evaluates it on arrays of any
shape (:data:`nonlinear_rhs`), :mod:`vehicle_models.kernel` compiles the same
function with numba for one run's scalars.  Only three helpers differ: how a
per-run choice is made (``numpy.where`` or ``a if c else b``), how the four
wheels are batched (one tyre call along a last axis, or four scalar calls of
:func:`~vehicle_models.tyres.tyre_force`), and where ``arctan``, ``sin`` and
``cos`` come from (numpy, or the compiled kernel's own, which vectorise across
runs: :data:`vehicle_models.kernel.compiled.KERNEL_NP`).
"""
from __future__ import annotations

import numpy as np

from vehicle_models.tyres import wheel_force

__all__ = ["make_nonlinear_rhs", "nonlinear_rhs", "wheel_loads"]


#: the docstring of the function :func:`make_nonlinear_rhs` returns (:data:`nonlinear_rhs`)
_RHS_DOC = """State rates and tyre quantities of the nonlinear plant (ISO 8855, SI).

Parameters
----------
vy, r, pr, phi, psi : float or ndarray
    Lateral velocity, yaw rate, roll rate, roll angle, yaw angle.
lag_f, lag_r : float or ndarray
    The lagged slips (used only with ``relax``).
delta, vx : float or ndarray
    Road-wheel angle [rad] and forward speed [m/s].
p : PlantParams or KernelParams
    Parameters, broadcastable against the states.
lag : bool or ndarray of bool
    Runs whose tyres see the lagged slips.
rate : float or ndarray
    ``1 / sigma`` [1/m] of those runs.
relax, compliant : bool
    The plant has relaxation states / steering compliance.
ax : float or ndarray
    The speed's time derivative ``a_x`` [m/s^2] (the longitudinal load
    transfer, ``p.long_transfer``).

Returns
-------
rates : tuple of 9
    ``vy', r', p', phi', psi', X', Y'`` and the two lagged slips' rates.
aux : tuple of 9
    ``alpha_f, alpha_r, F_yf, F_yr, kin_f, kin_r, dfz_f, dfz_r, dz``
    (``dz``: the load each front wheel gives to each rear wheel under ``a_x``).
"""


def make_nonlinear_rhs(where, axle_forces, xp=np):
    """The nonlinear plant's right-hand side, written once for numpy arrays and compiled scalars.

    The returned function uses numpy ufuncs only, so it evaluates a whole
    batch of any shape (numpy, :meth:`NonlinearPlant.derivatives`) and one
    run's scalars (:mod:`vehicle_models.kernel` compiles it with numba).  The
    two differ only in the helpers given here.

    Parameters
    ----------
    where : callable
        ``where(cond, a, b)``: ``numpy.where``, or a scalar ``a if cond else b``.
    axle_forces : callable
        ``axle_forces(alpha_f, alpha_r, dfz_f, dfz_r, dz, p) -> (F_yf, F_yr)``: the
        four wheels of :func:`~vehicle_models.tyres.tyre_force` at the loads
        ``fz0f - dz -+ dfz_f`` and ``fz0r + dz -+ dfz_r`` (left, right), summed per axle.
    xp : module, optional
        Where ``arctan``, ``cos`` and ``sin`` come from: numpy (default), or a
        namespace with the same functions (the compiled kernel's).

    Returns
    -------
    callable
        ``rhs(vy, r, p_roll, phi, psi, lag_f, lag_r, delta, vx, p, lag, rate, relax, compliant, ax=0)``
        returning ``(rates, aux)``: the nine state rates (the last two, the
        lagged slips', are 0 without ``relax``) and ``(alpha_f, alpha_r, F_yf,
        F_yr, kin_f, kin_r, dfz_f, dfz_r, dz)``.  ``p`` has the attributes of
        :class:`PlantParams`; ``lag``/``rate`` are the relaxation mask and
        ``1/sigma``; ``relax``/``compliant`` say whether the plant has lag
        states / steering compliance.
    """

    def rhs(vy, r, pr, phi, psi, lag_f, lag_r, delta, vx, p, lag, rate, relax, compliant, ax=0.0):
        kin_f = delta - xp.arctan((vy + p.lf * r) / vx) + p.camber_slip * phi
        kin_r = p.roll_steer_rear * phi - xp.arctan((vy - p.lr * r) / vx)
        alpha_f, alpha_r = kin_f, kin_r
        if relax:  # the tyres see the lagged slips (runs with sigma <= MIN_RELAXATION: the kinematic ones)
            alpha_f, alpha_r = where(lag, lag_f, kin_f), where(lag, lag_r, kin_r)
        # roll bump stop: an extra stiffness beyond +-stop_angle (0 without the effect)
        stop = p.stop_stiffness * (where(phi > p.stop_angle, phi - p.stop_angle, 0.0)
                                   + where(phi < -p.stop_angle, phi + p.stop_angle, 0.0))
        roll_moment = p.roll_stiffness * phi + p.roll_damping * pr + stop
        dz = p.long_transfer * ax  # longitudinal load transfer per wheel, front -> rear when accelerating
        # linear tyres (``linear_tyres``: the validation model of a chain with a nonlinear effect but without
        # tire_saturation): F = C(F_z) alpha per axle, the tyre law's stiffness at the axle load moved by dz
        lin = p.linear_tyres > 0.5
        d_f, d_r = -dz / p.fz0f, dz / p.fz0r
        eps = p.stiffness_load_sensitivity
        c_f = p.cf * where(d_f > -1.0, 1.0 + d_f, 0.0) * where(1.0 - eps * d_f > 0.0, 1.0 - eps * d_f, 0.0)
        c_r = p.cr * where(d_r > -1.0, 1.0 + d_r, 0.0) * where(1.0 - eps * d_r > 0.0, 1.0 - eps * d_r, 0.0)
        ay_approx = vx * r
        dfz_f = (p.share_front * roll_moment + p.m_front * ay_approx * p.transfer_arm) / p.track
        dfz_r = ((1.0 - p.share_front) * roll_moment + p.m_rear * ay_approx * p.transfer_arm) / p.track
        if compliant:
            # the front tyre sees delta - k_c F_yf: solve a = kin - k_c F(a) from the linear solution
            # (exact for linear tyres) with two fixed-point steps (contraction k_c dF/da << 1)
            a_f = where(lag, alpha_f, kin_f / (1.0 + p.compliance * where(lin, c_f, p.cf)))
            for _ in range(2):
                fyf, _fyr = axle_forces(a_f, alpha_r, dfz_f, dfz_r, dz, p)
                fyf = where(lin, c_f * a_f, fyf)
                a_f = where(lag, a_f, kin_f - p.compliance * fyf)
            alpha_f = a_f
        fyf, fyr = axle_forces(alpha_f, alpha_r, dfz_f, dfz_r, dz, p)
        fyf, fyr = where(lin, c_f * alpha_f, fyf), where(lin, c_r * alpha_r, fyr)
        lag_rate_f = lag_rate_r = 0.0 * vx
        if relax:
            if compliant:
                kin_f = kin_f - p.compliance * fyf
            lag_rate_f, lag_rate_r = rate * vx * (kin_f - lag_f), rate * vx * (kin_r - lag_r)
        fyf_c = fyf * xp.cos(delta)
        f1 = fyf_c + fyr - p.mass * vx * r
        f2 = p.lf * fyf_c - p.lr * fyr
        f3 = p.mh * vx * r + (p.roll_gravity - p.roll_stiffness) * phi - p.roll_damping * pr - stop
        c, s = xp.cos(psi), xp.sin(psi)
        rates = (p.q00 * f1 + p.q01 * f2 + p.q02 * f3,
                 p.q01 * f1 + p.q11 * f2 + p.q12 * f3,
                 p.q02 * f1 + p.q12 * f2 + p.q22 * f3,
                 pr, r, vx * c - vy * s, vx * s + vy * c, lag_rate_f, lag_rate_r)
        return rates, (alpha_f, alpha_r, fyf, fyr, kin_f, kin_r, dfz_f, dfz_r, dz)

    rhs.__doc__ = _RHS_DOC
    return rhs


def wheel_loads(dfz_f, dfz_r, p, dz=0.0) -> np.ndarray:
    """Wheel loads FL, FR, RL, RR from the per-axle load transfer, clipped at zero.

    Parameters
    ----------
    dfz_f, dfz_r : ndarray
        Load moved to the right (outer in a left turn) wheel of each axle [N].
    p : PlantParams
        Uses ``wheel_fz0``.
    dz : float or ndarray
        Load moved from each front wheel to each rear wheel (longitudinal
        transfer under acceleration) [N].

    Returns
    -------
    ndarray (..., 4)
        Loads [N] (outer = right in a left turn).
    """
    shape = np.broadcast_shapes(np.shape(dfz_f), np.shape(dz))
    dfz = np.empty(shape + (4,))
    # the same sums as the compiled kernel's (fz0 + (dz -+ dfz)): the same bits
    dfz[..., 0], dfz[..., 1], dfz[..., 2], dfz[..., 3] = -(dz + dfz_f), dfz_f - dz, dz - dfz_r, dz + dfz_r
    return np.maximum(p.wheel_fz0 + dfz, 0.0)


def _axle_forces_numpy(alpha_f, alpha_r, dfz_f, dfz_r, dz, p):
    """The four wheels in one tyre call along a last axis (numpy batches)."""
    alpha = np.empty(np.broadcast_shapes(np.shape(dfz_f), np.shape(dz)) + (4,))
    alpha[..., 0] = alpha[..., 1] = alpha_f
    alpha[..., 2] = alpha[..., 3] = alpha_r
    fy = wheel_force(alpha, wheel_loads(dfz_f, dfz_r, p, dz), p.wheel_fz0, p.wheel_c, p.tyre.friction, p.tyre)
    return fy[..., 0] + fy[..., 1], fy[..., 2] + fy[..., 3]


#: the right-hand side on numpy arrays (what :meth:`NonlinearPlant.derivatives` evaluates)
nonlinear_rhs = make_nonlinear_rhs(np.where, _axle_forces_numpy)
