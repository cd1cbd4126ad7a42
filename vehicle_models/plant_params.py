"""The plant's parameters as numbers: :class:`PlantParams`, derived from a vehicle (or one per run).

Shared by the plants of :mod:`vehicle_models.plant`, the tyre law of
:mod:`vehicle_models.tyres` and the compiled loop of :mod:`vehicle_models.kernel`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from vehicle_models.linear import mass_matrix
from vehicle_models.params import G, VehicleParams
from vehicle_models.tyres import static_wheel_loads

__all__ = ["PlantParams"]


@dataclass(frozen=True)
class PlantParams:
    """Plant parameters as numbers (one vehicle) or arrays of shape ``(n,)`` (one per run).

    Derived from :class:`~vehicle_models.params.VehicleParams` by
    :meth:`from_vehicles` (the usual way to build one).  Also usable as the
    ``tyre`` argument of :mod:`vehicle_models.tyres`.

    Parameters
    ----------
    mass : ndarray
        Total mass ``M`` [kg].
    mh : ndarray
        ``M_s h_s``, sprung mass times roll arm [kg m].
    lf, lr : ndarray
        CG to front / rear axle [m].
    track : ndarray
        Track width [m].
    transfer_arm : ndarray
        ``cg_height - roll_arm`` [m], the lever of the axle load transfer.
    roll_stiffness, roll_damping : ndarray
        ``k_s`` [N m/rad] and ``c_s`` [N m s/rad].
    roll_gravity : ndarray
        ``M_s g h_s`` [N m/rad].
    cf, cr : ndarray
        Axle cornering stiffnesses ``C_af``, ``C_ar`` [N/rad].
    camber_slip : ndarray
        Equivalent front slip per roll angle ``C_gf (dgamma_f/dphi) / C_af`` [rad/rad].
    compliance : ndarray
        Steering compliance ``k_c``: road-wheel angle lost per front lateral force [rad/N].
    roll_steer_rear : ndarray
        ``d delta_r / d phi`` [rad/rad].
    friction : ndarray
        Tyre-road friction coefficient [-].
    fz0f, fz0r : ndarray
        Static load of one front / rear wheel [N].
    m_front, m_rear : ndarray
        Axle masses ``2 fz0 / g`` [kg].
    share_front : ndarray
        Front share of the roll stiffness (load transfer split) [-].
    shape, curvature : ndarray
        Magic Formula ``C`` and ``E`` [-].
    stiffness_load_sensitivity, friction_load_sensitivity : ndarray
        Drop of cornering stiffness / friction per unit relative load change [-].
    stop_angle, stop_stiffness : ndarray
        Roll bump stop (``roll_bump_stop``): the extra roll moment
        ``stop_stiffness (|phi| - stop_angle)`` beyond ``|phi| > stop_angle``
        [rad, N m/rad]; 0 stiffness: none.
    long_transfer : ndarray
        Load moved from each front wheel to each rear wheel per unit ``a_x``
        (``longitudinal_load_transfer``: ``gain M h_cg / (2 L)``) [N s^2/m]; 0: none.
    linear_tyres : ndarray
        1: linear tyres ``C(F_z) alpha`` per axle instead of the Magic Formula
        (:attr:`VehicleParams.linear_tyres`), 0: the Magic Formula.
    q00, q01, q02, q11, q12, q22 : ndarray
        Entries of the (symmetric) inverse of the 3x3 body block of
        :func:`~vehicle_models.linear.mass_matrix` (SI).
    wheel_fz0 : ndarray (4,) or (n, 4)
        Static load per wheel (FL, FR, RL, RR) [N].
    wheel_c : ndarray (4,) or (n, 4)
        Axle cornering stiffness [N/rad] of each wheel's axle.
    tyre : PlantParams or None
        The same parameters shaped to broadcast over the last (wheel) axis;
        set by :meth:`from_vehicles`.
    """

    mass: np.ndarray
    mh: np.ndarray  # M_s h_s
    lf: np.ndarray
    lr: np.ndarray
    track: np.ndarray
    transfer_arm: np.ndarray  # cg_height - roll_arm
    roll_stiffness: np.ndarray
    roll_damping: np.ndarray
    roll_gravity: np.ndarray  # M_s g h_s
    cf: np.ndarray
    cr: np.ndarray
    camber_slip: np.ndarray  # C_gf dgamma/dphi / C_af
    compliance: np.ndarray  # steering compliance k_c [rad/N]
    roll_steer_rear: np.ndarray
    friction: np.ndarray
    fz0f: np.ndarray
    fz0r: np.ndarray
    m_front: np.ndarray
    m_rear: np.ndarray
    share_front: np.ndarray
    shape: np.ndarray
    curvature: np.ndarray
    stiffness_load_sensitivity: np.ndarray
    friction_load_sensitivity: np.ndarray
    stop_angle: np.ndarray  # roll bump stop
    stop_stiffness: np.ndarray
    long_transfer: np.ndarray  # per-wheel load moved front -> rear per unit a_x
    linear_tyres: np.ndarray  # 1: linear tyres (validation model without tire_saturation)
    q00: np.ndarray  # inverse of the 3x3 body block of the mass matrix
    q01: np.ndarray
    q02: np.ndarray
    q11: np.ndarray
    q12: np.ndarray
    q22: np.ndarray
    wheel_fz0: np.ndarray  # per wheel (FL, FR, RL, RR): static load, axle stiffness; shape (4,) or (n, 4)
    wheel_c: np.ndarray
    tyre: "PlantParams | None" = field(default=None, repr=False, compare=False)  # shaped for (..., 4)

    @staticmethod
    def _values(v: VehicleParams) -> dict:
        pinv = np.linalg.inv(mass_matrix(v))
        fz0f, fz0r = static_wheel_loads(v)
        t = v.tyres
        return dict(
            mass=v.mass, mh=v.sprung_mass * v.roll_arm, lf=v.lf, lr=v.lr, track=v.track,
            transfer_arm=v.cg_height - v.roll_arm, roll_stiffness=v.roll_stiffness, roll_damping=v.roll_damping,
            roll_gravity=v.sprung_mass * G * v.roll_arm, cf=v.cornering_stiffness_front,
            cr=v.cornering_stiffness_rear,
            camber_slip=v.camber_thrust_front * v.camber_per_roll_front / v.cornering_stiffness_front,
            compliance=float(v.steering.compliance),
            roll_steer_rear=v.roll_steer_rear, friction=v.friction, fz0f=fz0f, fz0r=fz0r,
            m_front=2.0 * fz0f / G, m_rear=2.0 * fz0r / G, share_front=t.roll_stiffness_front_share,
            shape=t.shape, curvature=t.curvature, stiffness_load_sensitivity=t.stiffness_load_sensitivity,
            friction_load_sensitivity=t.friction_load_sensitivity,
            stop_angle=v.roll_stop_angle, stop_stiffness=v.roll_stop_stiffness,
            long_transfer=v.pitch_transfer * v.mass * v.cg_height / (2.0 * v.wheelbase),
            linear_tyres=1.0 if v.linear_tyres else 0.0,
            q00=pinv[0, 0], q01=pinv[0, 1], q02=pinv[0, 2], q11=pinv[1, 1], q12=pinv[1, 2], q22=pinv[2, 2],
            wheel_fz0=np.array([fz0f, fz0f, fz0r, fz0r]),
            wheel_c=np.array([v.cornering_stiffness_front] * 2 + [v.cornering_stiffness_rear] * 2),
        )

    @classmethod
    def from_vehicles(cls, vehicles) -> "PlantParams":
        """From one :class:`VehicleParams` (scalars) or a sequence of them (arrays ``(n,)``).

        Parameters
        ----------
        vehicles : VehicleParams or sequence of VehicleParams
            One vehicle, or one per run.

        Returns
        -------
        PlantParams
            With :attr:`tyre` set.
        """
        if isinstance(vehicles, VehicleParams):
            out = cls(**{k: np.asarray(val, dtype=float) for k, val in cls._values(vehicles).items()})
            return replace(out, tyre=out)
        vals = [cls._values(v) for v in vehicles]
        out = cls(**{k: np.array([d[k] for d in vals], dtype=float) for k in vals[0]})
        return replace(out, tyre=replace(out, **{k: getattr(out, k)[:, None] for k in _TYRE_KEYS}))

    def expand(self, extra_dims: int) -> "PlantParams":
        """Per-run arrays reshaped ``(n,) -> (n, 1, ...)`` to broadcast over trajectories.

        Parameters
        ----------
        extra_dims : int
            Number of axes to insert after the run axis.

        Returns
        -------
        PlantParams
            ``self`` for scalar parameters or ``extra_dims <= 0``.
        """
        if extra_dims <= 0 or np.ndim(self.mass) == 0:
            return self
        idx = (slice(None),) + (None,) * extra_dims
        out = replace(self, **{f.name: getattr(self, f.name)[idx] for f in fields(self) if f.name != "tyre"})
        tyre = replace(self.tyre, **{k: getattr(self.tyre, k)[idx] for k in _TYRE_KEYS})
        return replace(out, tyre=tyre)


_TYRE_KEYS = ("friction", "shape", "curvature", "stiffness_load_sensitivity", "friction_load_sensitivity")
