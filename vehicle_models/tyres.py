"""Simplified, load-sensitive Magic Formula tyre (lateral force per wheel).

Per wheel, with ``r = Fz / Fz0`` (``Fz0`` = the wheel's static load)::

    mu(Fz) = friction (1 - eps_mu (r - 1))
    Cw(Fz) = (C_axle / 2) r (1 - eps_c (r - 1))        wheel cornering stiffness
    D = mu(Fz) Fz,   B = Cw / (C D)
    Fy = D sin(C atan(B a - E (B a - atan(B a))))

so ``dFy/da = Cw`` at ``a = 0`` and the two wheels of an axle at loads
``Fz0 (1 +- d)`` sum to ``C_axle (1 - eps_c d^2)`` in the linear limit: load
transfer softens the axle.  ``B`` is evaluated as ``Cw/(C D)`` with the common
factor ``Fz`` cancelled, so a lifted wheel (``Fz = 0``) simply gives zero
force.  The load factors ``1 - eps (r - 1)`` are clipped at zero.

All functions are vectorised numpy and broadcast over any shapes.  The
``tyre`` argument is a :class:`~vehicle_models.component_params.TyreParams` or any object
with the same attributes (scalars or arrays, e.g. per-run values).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehicle_models.params import G, VehicleParams

__all__ = [
    "wheel_friction",
    "wheel_cornering_stiffness",
    "wheel_force",
    "tyre_force",
    "axle_force",
    "static_wheel_loads",
    "load_transfer_per_ay",
    "axle_linear_limit",
    "LinearLimit",
    "linear_limit",
]


def _factor(r, eps):
    return np.maximum(1.0 - eps * (r - 1.0), 0.0)


def wheel_friction(fz, fz0, friction, tyre):
    """Load-dependent friction coefficient ``mu(Fz)`` of one wheel.

    Parameters
    ----------
    fz : array_like
        Vertical wheel load [N].
    fz0 : array_like
        Static wheel load [N], the reference of the load sensitivity.
    friction : array_like
        Road friction coefficient at ``fz0`` [-].
    tyre : TyreParams-like
        Uses ``friction_load_sensitivity``.

    Returns
    -------
    ndarray
        ``friction (1 - eps_mu (Fz/Fz0 - 1))``, clipped at zero [-].
    """
    return friction * _factor(np.asarray(fz, dtype=float) / fz0, tyre.friction_load_sensitivity)


def wheel_cornering_stiffness(fz, fz0, c_axle, tyre):
    """Cornering stiffness ``Cw(Fz)`` of one wheel [N/rad] (``C_axle/2`` at ``Fz0``).

    Parameters
    ----------
    fz : array_like
        Vertical wheel load [N].
    fz0 : array_like
        Static wheel load [N].
    c_axle : array_like
        Axle cornering stiffness at static load (both wheels) [N/rad].
    tyre : TyreParams-like
        Uses ``stiffness_load_sensitivity``.

    Returns
    -------
    ndarray
        ``(C_axle / 2) r (1 - eps_c (r - 1))`` with ``r = Fz / Fz0`` [N/rad].
    """
    r = np.asarray(fz, dtype=float) / fz0
    return 0.5 * c_axle * r * _factor(r, tyre.stiffness_load_sensitivity)


def wheel_force(alpha, fz, fz0, c_axle, friction, tyre):
    """Lateral force of one wheel [N] at slip angle ``alpha`` [rad] and load ``fz`` [N].

    Parameters
    ----------
    alpha, fz : array_like
        Slip angle [rad] (positive left = force positive left) and vertical
        load [N] (negative loads count as 0).
    fz0 : array_like
        Static wheel load [N], the reference of the load sensitivity.
    c_axle : array_like
        Axle cornering stiffness [N/rad] at static load (both wheels).
    friction : array_like
        Road friction coefficient at the reference load [-].
    tyre : TyreParams-like
        ``shape`` (C), ``curvature`` (E) and the two load sensitivities.

    Returns
    -------
    ndarray
        Lateral force [N], broadcast shape of the inputs.
    """
    alpha = np.asarray(alpha, dtype=float)
    fz = np.asarray(fz, dtype=float)
    return tyre_force(alpha, fz, fz0, c_axle, friction, tyre.shape, tyre.curvature,
                      tyre.stiffness_load_sensitivity, tyre.friction_load_sensitivity)


def tyre_force(alpha, fz, fz0, c_axle, friction, shape, curvature, eps_c, eps_mu):
    """:func:`wheel_force` with the tyre parameters as numbers: the one source of the tyre law.

    Written with numpy ufuncs only, so it runs on arrays (broadcast) and on
    scalars alike; :mod:`vehicle_models.kernel` compiles this same function.

    Parameters
    ----------
    alpha, fz, fz0, c_axle, friction : float or ndarray
        As for :func:`wheel_force`.
    shape, curvature : float or ndarray
        Magic Formula ``C`` and ``E`` [-].
    eps_c, eps_mu : float or ndarray
        Stiffness and friction load sensitivities [-].

    Returns
    -------
    float or ndarray
        Lateral force [N].
    """
    fz = np.maximum(fz, 0.0)
    r = fz / fz0
    mu = friction * np.maximum(1.0 - eps_mu * (r - 1.0), 0.0)
    # B = Cw/(C D) with Fz cancelled: finite for a lifted wheel (and D = 0 if mu = 0)
    b = 0.5 * c_axle * np.maximum(1.0 - eps_c * (r - 1.0), 0.0) / (shape * np.maximum(mu, 1e-12) * fz0)
    ba = b * alpha
    return mu * fz * np.sin(shape * np.arctan(ba - curvature * (ba - np.arctan(ba))))


def axle_force(alpha, fz_left, fz_right, fz0, c_axle, friction, tyre):
    """Sum of the left and right wheel forces of one axle at a common slip angle.

    Parameters
    ----------
    alpha : array_like
        Axle slip angle [rad].
    fz_left, fz_right : array_like
        Vertical loads of the two wheels [N].
    fz0 : array_like
        Static load of one wheel [N].
    c_axle : array_like
        Axle cornering stiffness at static load (both wheels) [N/rad].
    friction : array_like
        Road friction coefficient at the reference load [-].
    tyre : TyreParams-like
        As for :func:`wheel_force`.

    Returns
    -------
    ndarray
        Axle lateral force [N].
    """
    return wheel_force(alpha, fz_left, fz0, c_axle, friction, tyre) + wheel_force(
        alpha, fz_right, fz0, c_axle, friction, tyre
    )


def static_wheel_loads(v: VehicleParams) -> tuple[float, float]:
    """Static load of one front and one rear wheel [N] (split by ``lf``/``lr``).

    Parameters
    ----------
    v : VehicleParams
        Uses ``mass``, ``wheelbase``, ``lf``, ``lr``.

    Returns
    -------
    front, rear : float
        Load of one wheel of each axle [N].
    """
    w = v.mass * G / (2.0 * v.wheelbase)
    return w * v.lr, w * v.lf


def load_transfer_per_ay(v: VehicleParams) -> tuple[float, float]:
    """Steady-state lateral load transfer per axle per unit ``ay`` [N/(m/s^2)].

    Same law as the plant, ``dFz = (share k_s phi + m_axle ay (h - h_s)) / track``,
    with the steady roll angle ``phi = M_s h_s ay / (k_s - M_s g h_s)``.

    Parameters
    ----------
    v : VehicleParams
        Uses the masses, ``roll_arm``, ``roll_stiffness``, ``cg_height``,
        ``track`` and ``tyres.roll_stiffness_front_share``.

    Returns
    -------
    front, rear : float
        Load moved from the inner to the outer wheel per unit ``ay`` [N/(m/s^2)].
    """
    mh = v.sprung_mass * v.roll_arm
    phi_per_ay = mh / (v.roll_stiffness - mh * G)
    fz0f, fz0r = static_wheel_loads(v)
    share = v.tyres.roll_stiffness_front_share
    out = []
    for sh, fz0 in ((share, fz0f), (1.0 - share, fz0r)):
        m_axle = 2.0 * fz0 / G
        out.append((sh * v.roll_stiffness * phi_per_ay + m_axle * (v.cg_height - v.roll_arm)) / v.track)
    return out[0], out[1]


def axle_linear_limit(c_axle, fz0, friction, tyre, fraction=0.1, transfer_per_ay=0.0):
    """Slip angle where an axle's force falls ``fraction`` below ``C_axle * alpha``.

    In a steady turn the axle carries ``m_axle ay`` with ``m_axle = 2 Fz0/g``,
    and the load transfer ``transfer_per_ay * ay`` moves load from the inner to
    the outer wheel; the slip angle solves
    ``F(alpha, Fz0 -+ dFz) = (1 - fraction) C_axle alpha`` with ``ay`` from that force.

    Parameters
    ----------
    c_axle : float
        Axle cornering stiffness at static load [N/rad].
    fz0 : float
        Static load of one wheel [N].
    friction : float
        Road friction coefficient [-].
    tyre : TyreParams-like
        As for :func:`wheel_force`.
    fraction : float
        Allowed shortfall below linear (0.1 = 10 %), in (0, 1).
    transfer_per_ay : float
        Lateral load transfer of the axle per unit ``ay`` [N/(m/s^2)]
        (:func:`load_transfer_per_ay`).

    Returns
    -------
    alpha : float
        Slip angle [rad].
    ay : float
        Corresponding lateral acceleration ``(1 - fraction) C alpha / m_axle`` [m/s^2] (approximate:
        the axle's static mass share and steady load transfer).

    Raises
    ------
    ValueError
        The force never falls below the line (an unphysical tyre).
    """
    m_axle = 2.0 * fz0 / G
    k = (1.0 - fraction) * c_axle

    def gap(a):
        ay = k * a / m_axle
        d = transfer_per_ay * ay
        return float(axle_force(a, fz0 - d, fz0 + d, fz0, c_axle, friction, tyre)) - k * a

    lo, hi = 1e-7, 1e-3
    while gap(hi) > 0.0:
        hi *= 2.0
        if hi > 10.0:  # pragma: no cover - would need an unphysical tyre
            raise ValueError("tyre force never falls below the linear line")
    from scipy.optimize import brentq  # here, not at import: scipy.optimize takes ~0.2 s to import

    alpha = brentq(gap, lo, hi, xtol=1e-12, rtol=1e-12)
    return alpha, k * alpha / m_axle


@dataclass(frozen=True)
class LinearLimit:
    """Where the linear tyre model stops being valid (per axle and for the vehicle).

    Parameters
    ----------
    fraction : float
        Shortfall below linear that defines the limit (0.1 = 10 %).
    slip_front, slip_rear : float
        Slip angle of each axle at its limit [rad].
    ay_front, ay_rear : float
        Lateral acceleration at each axle's limit [m/s^2].
    """

    fraction: float
    slip_front: float
    slip_rear: float
    ay_front: float
    ay_rear: float

    @property
    def ay(self) -> float:
        """Lateral acceleration at which the first axle leaves the linear range [m/s^2]."""
        return min(self.ay_front, self.ay_rear)


def linear_limit(v: VehicleParams, fraction: float = 0.1) -> LinearLimit:
    """Slip angles and ``ay`` at which each axle is ``fraction`` (e.g. 10 %) below linear.

    Parameters
    ----------
    v : VehicleParams
        The vehicle (static loads, load transfer, friction, tyres).
    fraction : float
        Allowed shortfall below ``C_alpha * alpha`` (0.1 = 10 %).

    Returns
    -------
    LinearLimit
        Per axle, from :func:`axle_linear_limit`.
    """
    fz0f, fz0r = static_wheel_loads(v)
    tf, tr = load_transfer_per_ay(v)
    af, ayf = axle_linear_limit(v.cornering_stiffness_front, fz0f, v.friction, v.tyres, fraction, tf)
    ar, ayr = axle_linear_limit(v.cornering_stiffness_rear, fz0r, v.friction, v.tyres, fraction, tr)
    return LinearLimit(float(fraction), af, ar, ayf, ayr)
