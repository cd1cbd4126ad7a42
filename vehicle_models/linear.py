"""Linear 3-DOF handling model (lateral, yaw, roll), paper eq. 1-4, in ISO 8855.

State ``x = [v_y, r, p, phi]`` (lateral velocity, yaw rate, roll rate, roll
angle), input ``u = delta`` (front road-wheel angle), outputs
``y = [a_y, yaw_rate, roll_rate]`` with ``a_y = v_y' + v_x r`` (lateral
acceleration of the vehicle CG).

ISO form of the equations (derived, not copied; see ``docs`` in the README)::

    M (v_y' + v_x r) - M_s h_s p'            = Y_v v_y + Y_r r + Y_phi phi + Y_delta delta
    I_zz r' - I_xz p'                         = N_v v_y + N_r r + N_phi phi + N_delta delta
    I_xx p' - I_xz r' - M_s h_s (v_y' + v_x r) = (M_s g h_s - k_s) phi - c_s p

with the stability derivatives of :func:`stability_derivatives`.  The paper
writes the same equations in SAE axes (y right, z down): v_y, r, delta and
a_y change sign, roll does not; :func:`paper_matrices` builds the paper's
``P, Q, R`` literally so that the conversion is tested.  The paper's printed
``N_r`` has a sign error; the correct one is ``-(l_f^2 C_af + l_r^2 C_ar)/v_x``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.signals import G, SENSORS
from vehicle_models.statespace import StateSpaceModel

if TYPE_CHECKING:  # pragma: no cover
    from vehicle_models.params import VehicleParams

__all__ = [
    "STATES",
    "OUTPUTS",
    "MIN_SPEED",
    "stability_derivatives",
    "mass_matrix",
    "body_matrices",
    "output_rows",
    "linear_matrices",
    "LinearModel",
    "linear_model",
    "to_statespace",
    "paper_matrices",
    "SAE_TO_ISO",
    "steady_state_yaw_gain",
]

STATES = ("vy", "yaw_rate", "roll_rate", "roll")
OUTPUTS = SENSORS
#: Below this speed the 1/v_x terms make the model meaningless.
MIN_SPEED = 1.0
#: x_iso = T x_sae for x = [v_y, r, p, phi]; delta_iso = -delta_sae, a_y,iso = -a_y,sae.
SAE_TO_ISO = np.diag([-1.0, -1.0, 1.0, 1.0])


def _check_speed(vx) -> np.ndarray:
    vx = np.asarray(vx, dtype=float)
    if np.any(~np.isfinite(vx)) or np.any(vx < MIN_SPEED):
        bad = float(np.min(vx)) if vx.size else float("nan")
        raise ConfigError(
            f"speed {bad:.3g} m/s is below {MIN_SPEED:g} m/s: the 3-DOF model divides by v_x and is not "
            "defined near standstill"
        )
    return vx


def stability_derivatives(v: VehicleParams, vx) -> dict[str, np.ndarray]:
    """Y_*, N_*, L_* of the paper (ISO signs) for speed(s) ``vx`` [m/s].

    Parameters
    ----------
    v : VehicleParams
        The vehicle.
    vx : float or array_like
        Speed(s) [m/s], at least :data:`MIN_SPEED`.

    Returns
    -------
    dict name -> ndarray
        ``Y_v, Y_r, Y_phi, Y_delta`` [N s/m, N s/rad, N/rad, N/rad],
        ``N_v, N_r, N_phi, N_delta`` (the same times a length: [N s], [N m s/rad],
        [N m/rad], [N m/rad]) and ``L_phi`` [N m/rad], ``L_p`` [N m s/rad],
        each of the shape of ``vx``.

    Raises
    ------
    ConfigError
        For a speed below :data:`MIN_SPEED` or not finite.
    """
    vx = _check_speed(vx)
    cf, cr = v.cornering_stiffness_front, v.cornering_stiffness_rear
    lf, lr = v.lf, v.lr
    cgam = v.camber_thrust_front * v.camber_per_roll_front  # front lateral force per roll angle
    crs = cr * v.roll_steer_rear  # rear lateral force per roll angle
    return {
        "Y_v": -(cf + cr) / vx,
        "Y_r": (lr * cr - lf * cf) / vx,
        "Y_phi": np.broadcast_to(crs + cgam, vx.shape).astype(float),
        "Y_delta": np.broadcast_to(cf, vx.shape).astype(float),
        "N_v": (lr * cr - lf * cf) / vx,
        "N_r": -(lf**2 * cf + lr**2 * cr) / vx,
        "N_phi": np.broadcast_to(lf * cgam - lr * crs, vx.shape).astype(float),
        "N_delta": np.broadcast_to(lf * cf, vx.shape).astype(float),
        "L_phi": np.broadcast_to(v.sprung_mass * v.roll_arm * G - v.roll_stiffness, vx.shape).astype(float),
        "L_p": np.broadcast_to(-v.roll_damping, vx.shape).astype(float),
    }


def mass_matrix(v: VehicleParams) -> np.ndarray:
    """Inertia matrix P of ``P x' = F x + E delta`` (ISO, symmetric positive definite).

    Rows and columns in :data:`STATES` order; the last row is the kinematic
    ``phi' = p``.

    Parameters
    ----------
    v : VehicleParams
        Uses ``mass``, ``sprung_mass``, ``roll_arm``, ``izz``, ``ixx``, ``ixz``.

    Returns
    -------
    ndarray (4, 4)
        ``[[M, 0, -M_s h_s, 0], [0, I_zz, -I_xz, 0], [-M_s h_s, -I_xz, I_xx, 0],
        [0, 0, 0, 1]]`` (SI).
    """
    mh = v.sprung_mass * v.roll_arm
    return np.array(
        [
            [v.mass, 0.0, -mh, 0.0],
            [0.0, v.izz, -v.ixz, 0.0],
            [-mh, -v.ixz, v.ixx, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def body_matrices(v: VehicleParams, vx, relaxation_length: float | None = None):
    """The one builder of the body's state matrices: ``x' = A x + B delta``.

    Written in axle forces, so that the plain and the relaxed tyre forms share
    every term::

        P x' = F0 x + Gf Fy,      Fy = [F_yf, F_yr]
        alpha = S x + s_delta delta           (kinematic slips, camber slip included)

    with linear tyres ``Fy = diag(C_af, C_ar) alpha``, or, with a relaxation
    length ``sigma``, two lagged slips ``a`` appended to the state,
    ``a' = (v_x / sigma) (alpha - a)`` and ``Fy = diag(C_af, C_ar) a``.
    The plain form equals the paper's stability derivatives
    (:func:`stability_derivatives`; tested).  Steering compliance ``k_c``
    (``steering.compliance``): the front tyre sees ``delta - k_c F_yf``, so
    ``F_yf = C_af / (1 + k_c C_af) alpha_f`` (relaxed: ``a_f' = (v_x/sigma)
    (alpha_f - (1 + k_c C_af) a_f)``) — why a fitted front stiffness comes out
    low on a real car.

    Parameters
    ----------
    v : VehicleParams
        The vehicle.
    vx : float or array
        Speed(s) [m/s]; a leading batch axis if an array.
    relaxation_length : float, optional
        Tyre relaxation length ``sigma`` [m]; ``None`` or ``<= 1e-6`` for none.

    Returns
    -------
    A : (..., n, n) array
    B : (..., n, 1) array
    states : tuple of str
        :data:`STATES`, then ``slip_front_lag, slip_rear_lag`` with relaxation.

    Raises
    ------
    ConfigError
        For a speed below :data:`MIN_SPEED`.
    """
    vx = _check_speed(vx)
    shape = vx.shape
    M, mh = v.mass, v.sprung_mass * v.roll_arm
    cf, cr, lf, lr = v.cornering_stiffness_front, v.cornering_stiffness_rear, v.lf, v.lr
    cs = v.camber_thrust_front * v.camber_per_roll_front / cf  # camber thrust as an equivalent front slip
    F0 = np.zeros(shape + (4, 4))
    F0[..., 0, 1] = -M * vx
    F0[..., 2, 1] = mh * vx
    F0[..., 2, 2] = -v.roll_damping
    F0[..., 2, 3] = v.sprung_mass * v.roll_arm * G - v.roll_stiffness
    F0[..., 3, 2] = 1.0
    kc = float(getattr(v.steering, "compliance", 0.0) or 0.0)
    # steering compliance: the tyre sees delta - kc F_yf; with F_yf = C_af alpha_f that is C_af / (1 + kc C_af)
    cfe = cf / (1.0 + kc * cf)
    Gf = np.array([[cf, cr], [lf * cf, -lr * cr], [0.0, 0.0], [0.0, 0.0]])  # force rows times stiffness
    S = np.zeros(shape + (2, 4))
    S[..., 0, 0], S[..., 0, 1], S[..., 0, 3] = -1.0 / vx, -lf / vx, cs
    S[..., 1, 0], S[..., 1, 1], S[..., 1, 3] = -1.0 / vx, lr / vx, v.roll_steer_rear
    s_delta = np.array([[1.0], [0.0]])
    Pinv = np.linalg.inv(mass_matrix(v))
    sigma = 0.0 if relaxation_length is None else float(relaxation_length)
    if sigma <= 1e-6:
        Gf = Gf * np.array([cfe / cf, 1.0])
        return Pinv @ (F0 + Gf @ S), np.broadcast_to(Pinv @ Gf @ s_delta, shape + (4, 1)).copy(), STATES
    k = (vx / sigma)[..., None, None]
    A = np.zeros(shape + (6, 6))
    B = np.zeros(shape + (6, 1))
    A[..., :4, :4] = Pinv @ F0
    A[..., :4, 4:] = Pinv @ Gf
    A[..., 4:, :4] = k * S
    A[..., 4:, 4:] = -k * np.eye(2)
    A[..., 4, 4] -= k[..., 0, 0] * kc * cf  # the lagged front force takes its steer loss with it
    B[..., 4:, :] = k * s_delta
    return A, B, STATES + ("slip_front_lag", "slip_rear_lag")


def output_rows(A, B, vx):
    """Output rows of ``y = [a_y, yaw_rate, roll_rate] = C x + D delta`` for a body model ``(A, B)``.

    ``a_y = v_y' + v_x r`` (row 0 of ``A`` plus ``v_x`` on the yaw rate); the
    rates are states 1 and 2.  Extra states (lagged slips) get zero columns
    except through ``v_y'``.

    Parameters
    ----------
    A : (..., n, n) array
    B : (..., n, 1) array
    vx : float or array
        Speed(s) [m/s], the batch shape of ``A``.

    Returns
    -------
    C : (..., 3, n) array
    D : (..., 3, 1) array
    """
    vx = np.asarray(vx, dtype=float)
    n = A.shape[-1]
    C = np.zeros(vx.shape + (3, n))
    D = np.zeros(vx.shape + (3, 1))
    C[..., 0, :] = A[..., 0, :]
    C[..., 0, 1] += vx
    D[..., 0, :] = B[..., 0, :]
    C[..., 1, 1] = 1.0
    C[..., 2, 2] = 1.0
    return C, D


def linear_matrices(v: VehicleParams, vx):
    """``A, B, C, D`` of the 3-DOF model for speed(s) ``vx`` (:func:`body_matrices`, :func:`output_rows`).

    Parameters
    ----------
    v : VehicleParams
        The vehicle.
    vx : float or array
        Speed(s) [m/s]; a leading batch axis if an array.

    Returns
    -------
    A, B, C, D : arrays of shapes ``(..., 4, 4)``, ``(..., 4, 1)``, ``(..., 3, 4)``, ``(..., 3, 1)``
    """
    A, B, _ = body_matrices(v, vx)
    C, D = output_rows(A, B, vx)
    return A, B, C, D


@dataclass(frozen=True)
class LinearModel(StateSpaceModel):
    """The 3-DOF model at one speed: ``x' = A x + B delta``, ``y = C x + D delta``.

    States :data:`STATES`, input the front road-wheel angle ``delta`` [rad],
    outputs :data:`OUTPUTS`, all SI.  The interface of the linear models
    (:class:`~vehicle_models.statespace.StateSpaceModel`: ``discretise``,
    ``discretise_foh``, ``to_statespace``); the same model with effects is an
    :class:`~vehicle_models.statespace.AugmentedModel`.

    Parameters
    ----------
    A : ndarray (4, 4)
        State matrix.
    B : ndarray (4, 1)
        Input matrix.
    C : ndarray (3, 4)
        Output matrix.
    D : ndarray (3, 1)
        Feedthrough (the ``a_y`` row only).
    speed : float
        Longitudinal speed ``v_x`` [m/s] of the model.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    speed: float

    @property
    def states(self) -> tuple:
        """The state names, :data:`STATES`."""
        return STATES

    def output_matrix(self, sensor: str):
        """Row ``C_i`` and ``D_i`` of one output (``ay``, ``yaw_rate``, ``roll_rate``).

        Parameters
        ----------
        sensor : str
            One of :data:`OUTPUTS`.

        Returns
        -------
        C_i : ndarray (1, 4)
        D_i : ndarray (1, 1)
        """
        i = OUTPUTS.index(sensor)
        return self.C[i : i + 1], self.D[i : i + 1]

    def steady_state(self, delta: float = 1.0) -> dict[str, float]:
        """Steady-state states and outputs for a constant steer ``delta``.

        Parameters
        ----------
        delta : float
            Front road-wheel angle [rad]; default 1 rad, i.e. the gains.

        Returns
        -------
        dict
            Each state of :data:`STATES` (``vy`` [m/s], ``yaw_rate``,
            ``roll_rate`` [rad/s], ``roll`` [rad]) and ``out_<sensor>`` for
            each of :data:`OUTPUTS` (``out_ay`` [m/s^2], rates [rad/s]).
        """
        x = -np.linalg.solve(self.A, self.B[:, 0] * delta)
        y = self.C @ x + self.D[:, 0] * delta
        return {**dict(zip(STATES, x)), **{f"out_{k}": val for k, val in zip(OUTPUTS, y)}}


def linear_model(v: VehicleParams, vx: float) -> LinearModel:
    """The linear 3-DOF model at speed ``vx`` [m/s].

    Parameters
    ----------
    v : VehicleParams
        The vehicle.
    vx : float
        Speed [m/s], at least :data:`MIN_SPEED`.

    Returns
    -------
    LinearModel

    Raises
    ------
    ConfigError
        For a speed below :data:`MIN_SPEED`.
    """
    A, B, C, D = linear_matrices(v, float(vx))
    return LinearModel(A, B, C, D, float(vx))


def to_statespace(v: VehicleParams, vx: float):
    """The model as a labelled :class:`control.StateSpace`.

    Needs the optional ``control`` package (python-control).

    Parameters
    ----------
    v : VehicleParams
        The vehicle.
    vx : float
        Speed [m/s], at least :data:`MIN_SPEED`.

    Returns
    -------
    control.StateSpace
        Input ``steer``, outputs :data:`OUTPUTS`, states :data:`STATES`; named
        ``<vehicle>_3dof_<vx>mps`` (``.`` replaced by ``p``).
    """
    return linear_model(v, vx).to_statespace(name=f"{v.name}_3dof_{vx:g}mps".replace(".", "p"))


def paper_matrices(v: VehicleParams, vx: float):
    """``P, Q, R`` of paper eq. 4 in the paper's (SAE) axes, literally as printed.

    The state is ``[v_y, r, p, phi]`` in SAE axes; the roll-coupling
    derivatives are converted to SAE (both change sign) and N_r is the
    corrected one.  ``A = -P^-1 Q``, ``B = P^-1 R``.

    Parameters
    ----------
    v : VehicleParams
        The vehicle.
    vx : float
        Speed [m/s], at least :data:`MIN_SPEED`.

    Returns
    -------
    P, Q : ndarray (4, 4)
        Inertia and stiffness/damping matrices of ``P x' + Q x = R delta``.
    R : ndarray (4, 1)
        Input matrix (``delta`` in SAE axes, positive right).
    """
    vx = float(_check_speed(vx))
    cf, cr, lf, lr = v.cornering_stiffness_front, v.cornering_stiffness_rear, v.lf, v.lr
    ddr = -v.roll_steer_rear  # SAE: rear steer positive right
    dgf = -v.camber_per_roll_front  # SAE: camber positive leaning right
    Y_v = -(cf + cr) / vx
    Y_r = (lr * cr - lf * cf) / vx
    Y_phi = cr * ddr + v.camber_thrust_front * dgf
    Y_d = cf
    N_v = (lr * cr - lf * cf) / vx
    N_r = -(lf**2 * cf + lr**2 * cr) / vx
    N_phi = lf * v.camber_thrust_front * dgf - lr * cr * ddr
    N_d = lf * cf
    L_phi = v.sprung_mass * v.roll_arm * G - v.roll_stiffness
    L_p = -v.roll_damping
    M, mh = v.mass, v.sprung_mass * v.roll_arm
    P = np.array([[M, 0, mh, 0], [0, v.izz, v.ixz, 0], [mh, v.ixz, v.ixx, 0], [0, 0, 0, 1.0]])
    Q = np.array([[-Y_v, M * vx - Y_r, 0, -Y_phi], [-N_v, -N_r, 0, -N_phi], [0, mh * vx, -L_p, -L_phi], [0, 0, -1.0, 0]])
    R = np.array([[Y_d], [N_d], [0.0], [0.0]])
    return P, Q, R


def steady_state_yaw_gain(v: VehicleParams, vx: float) -> float:
    """Textbook steady-state yaw-rate gain r/delta = v_x / (L + K v_x^2) (no roll steer).

    ``L`` is the wheelbase and ``K`` the understeer gradient
    (:attr:`VehicleParams.understeer_gradient`); roll steer and camber are
    ignored, so this differs from :meth:`LinearModel.steady_state` when they
    are not zero.

    Parameters
    ----------
    v : VehicleParams
        The vehicle.
    vx : float
        Speed [m/s].

    Returns
    -------
    float
        Yaw-rate gain [1/s] (rad/s of yaw rate per rad of road-wheel angle).
    """
    return vx / (v.wheelbase + v.understeer_gradient * vx**2)
