"""Nonlinear plant: single-track (bicycle) + roll with Magic Formula tyres, and its linear twin.

State ``x`` (shape ``(n, 7)``, :data:`STATES`): lateral velocity, yaw rate,
roll rate, roll angle (the 3-DOF body of :mod:`vehicle_models.linear`), then
yaw angle and global position ``X, Y`` for a path-following driver.  Input
``u`` (shape ``(n, 2)``, :data:`INPUTS`): front road-wheel angle [rad] and
forward speed ``v_x`` [m/s] (a time-varying input, not a state).  ISO 8855
signs throughout.

Body dynamics, with ``P`` exactly :func:`vehicle_models.linear.mass_matrix`::

    M (v_y' + v_x r) - M_s h_s p'             = F_yf cos(delta) + F_yr
    I_zz r' - I_xz p'                          = l_f F_yf cos(delta) - l_r F_yr
    I_xx p' - I_xz r' - M_s h_s (v_y' + v_x r) = (M_s g h_s - k_s) phi - c_s p

Slip angles (camber thrust enters as an equivalent front slip)::

    alpha_f = delta - atan((v_y + l_f r)/v_x) + (C_gf dgamma_f/dphi / C_af) phi
    alpha_r = (d delta_r/d phi) phi - atan((v_y - l_r r)/v_x)

Steering compliance ``k_c`` (``steering.compliance``, rad/N): the front tyres
see ``alpha_f - k_c F_yf`` (the road-wheel angle the steering elasticity
loses), solved per evaluation from the linear solution by two fixed-point
steps; linearised, this is the front stiffness ``C_af / (1 + k_c C_af)`` of
:func:`vehicle_models.linear.body_matrices`.

Wheel loads: static split by ``l_f/l_r``; lateral load transfer per axle
``dFz = (share (k_s phi + c_s p) + m_axle ay~ (h - h_s)) / track`` (outer =
right wheel gains ``dFz`` in a left turn), with ``ay~ = v_x r``.  Using
``v_x r`` instead of ``v_y' + v_x r`` avoids an algebraic loop (the force
would depend on the acceleration it causes); the two agree in steady state
and the difference ``v_y'`` is small in normal driving.  Loads are clipped at
zero (a lifted wheel carries no force).

Roll bump stop (``roll_bump_stop``, zero by default): beyond ``|phi| >
phi_0`` the suspension adds the roll moment ``K_b (|phi| - phi_0) sign(phi)``,
in the roll equation and in the lateral load transfer like ``k_s phi``.
Longitudinal load transfer (``longitudinal_load_transfer``, zero by default):
the third input ``a_x`` moves ``dz = gain M a_x h_cg / (2 L)`` from each front
wheel to each rear wheel (braking, ``a_x < 0``, loads the front), so the
load-sensitive tyres change their stiffness and grip with it; the axle masses
of the lateral transfer keep their static values.
Linear tyres (``VehicleParams.linear_tyres``, off by default): each axle's
force is ``C alpha`` with the tyre law's stiffness at the axle load
(``C r (1 - eps_c (r - 1))``, ``r`` moved only by the longitudinal transfer),
the validation model of a chain with a nonlinear effect but without
``tire_saturation``.

With linear tyres and small angles this is exactly the linear model: the
Jacobian at straight running equals ``linear_matrices(v, v_x)`` (tested).

Tyre relaxation (optional, ``NonlinearPlant(..., relaxation_length=sigma)``):
two states :data:`RELAXATION_STATES` are appended after the seven above; the
tyres see the lagged slips ``a_f, a_r`` (Magic Formula of the lagged slip)
with ``a' = (v_x / sigma)(alpha - a)``, ``alpha`` the kinematic slip above
(camber slip included).  Linearised, this is
the relaxed form of :func:`vehicle_models.linear.body_matrices` (tested).  A run with
``sigma <= MIN_RELAXATION`` has no lag: its tyres see the kinematic slip and
its two lag states have zero derivative (they are ignored).
The model divides by ``v_x``; keep the speed above
:data:`vehicle_models.linear.MIN_SPEED`.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from diagbench.core.errors import ConfigError
from vehicle_models.linear import linear_matrices
from vehicle_models.params import VehicleParams
from vehicle_models.kernel.rhs import nonlinear_rhs, wheel_loads
from vehicle_models.plant_params import PlantParams

__all__ = ["STATES", "RELAXATION_STATES", "MIN_RELAXATION", "INPUTS", "NonlinearPlant", "LinearPlant"]

STATES = ("vy", "yaw_rate", "roll_rate", "roll", "yaw", "X", "Y")
RELAXATION_STATES = ("slip_front_lag", "slip_rear_lag")
INPUTS = ("steer", "speed")
#: relaxation lengths at or below this [m] mean "no lag" (same threshold as the linear effect)
MIN_RELAXATION = 1e-6


def _vehicles(vehicles) -> tuple[list[VehicleParams], int | None]:
    if isinstance(vehicles, VehicleParams):
        return [vehicles], None
    vs = list(vehicles)
    if not vs or not all(isinstance(v, VehicleParams) for v in vs):
        raise ConfigError("plant: expected a VehicleParams or a non-empty list of VehicleParams")
    return vs, len(vs)


class PlantBase:
    """Shared interface of the plants: batch bookkeeping and the kinematic states.

    Parameters
    ----------
    vehicles : VehicleParams or sequence of VehicleParams
        One vehicle for any batch size, or one vehicle per run.
    """

    state_names = STATES
    input_names = INPUTS
    n_states = len(STATES)
    #: the plant reads a third input column, a_x [m/s^2] (:func:`~vehicle_models.integrate.run_plant` passes it)
    accel_input = False

    def __init__(self, vehicles: VehicleParams | Sequence[VehicleParams]):
        self.vehicles, self.n = _vehicles(vehicles)
        self.params = PlantParams.from_vehicles(self.vehicles if self.n is not None else self.vehicles[0])
        self._expanded = {0: self.params}
        #: some run has steering compliance (the front slip is then solved, see ``_evaluate``)
        self.compliant = bool(np.any(self.params.compliance > 0))

    def x0(self, n: int | None = None) -> np.ndarray:
        """Zero initial state (rest), shape ``(n, n_states)``.

        Parameters
        ----------
        n : int, optional
            Number of runs; default the number of vehicles, or 1 for a single vehicle.

        Returns
        -------
        ndarray (n, n_states)

        Raises
        ------
        ConfigError
            ``n`` differs from the number of vehicles the plant was built for.
        """
        n = (self.n or 1) if n is None else int(n)
        if self.n is not None and n != self.n:
            raise ConfigError(f"plant: built for {self.n} runs, asked for an initial state of {n}")
        return np.zeros((n, self.n_states))

    def _prm(self, x: np.ndarray, params) -> PlantParams:
        if params is not None:
            return params
        if self.n is not None and x.shape[0] != self.n:
            raise ConfigError(f"plant: built for {self.n} runs, got a state with leading size {x.shape[0]}")
        extra = x.ndim - 2
        if extra not in self._expanded:
            self._expanded[extra] = self.params.expand(extra)
        return self._expanded[extra]

    @staticmethod
    def _stack(body, x, vx, extra=()) -> np.ndarray:
        vy, r, psi = x[..., 0], x[..., 1], x[..., 4]
        c, s = np.cos(psi), np.sin(psi)
        cols = body + (x[..., 2], r, vx * c - vy * s, vx * s + vy * c) + tuple(extra)
        out = np.empty(x.shape[:-1] + (len(cols),))
        for i, a in enumerate(cols):  # column assignment: same values as np.stack, less overhead
            out[..., i] = a
        return out

    def derivatives(self, t, x, u, params=None) -> np.ndarray:
        """``xdot = f(t, x, u)``.

        Parameters
        ----------
        t : float
            Time [s] (unused: the plant is time-invariant).
        x : array_like (n, n_states) or (n, T, n_states)
            State, order :attr:`state_names`, SI.
        u : array_like (n, 2 or 3) or (n, T, 2 or 3)
            Input ``[steer [rad], speed [m/s]]``, leading axes as ``x``; a third
            column is ``a_x`` [m/s^2] (the nonlinear plant's longitudinal load
            transfer; 0 without it).
        params : PlantParams, optional
            Parameters to use instead of the plant's, shaped for ``x``.

        Returns
        -------
        ndarray
            ``xdot``, shape of ``x``.
        """
        return self._evaluate(np.asarray(x, dtype=float), np.asarray(u, dtype=float), params)[0]

    __call__ = derivatives

    def outputs(self, t, x, u, params=None) -> dict[str, np.ndarray]:
        """True signals: ``ay`` (= ``v_y' + v_x r``), rates, yaw acceleration, roll, slips, sideslip, axle forces.

        Parameters
        ----------
        t, x, u, params
            As for :meth:`derivatives`.

        Returns
        -------
        dict name -> ndarray
            Shape ``x.shape[:-1]``, SI: ``ay`` [m/s^2], ``yaw_rate``,
            ``roll_rate`` [rad/s], ``roll`` [rad], ``vy`` [m/s], ``beta``
            (sideslip ``atan(v_y / v_x)``) [rad], ``yaw_acc`` [rad/s^2],
            ``slip_front``, ``slip_rear`` [rad], ``force_front``,
            ``force_rear`` and their linear ``C alpha`` counterparts
            ``force_*_linear`` [N]; the nonlinear plant adds the wheel loads
            ``fz_front_left`` ... ``fz_rear_right`` [N] (and, with
            relaxation, ``slip_*_kinematic``).
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        xdot, aux = self._evaluate(x, u, params)
        vy, r, vx = x[..., 0], x[..., 1], u[..., 1]
        return {
            "ay": xdot[..., 0] + vx * r,
            "yaw_rate": r.copy(),
            "roll_rate": x[..., 2].copy(),
            "roll": x[..., 3].copy(),
            "vy": vy.copy(),
            "beta": np.arctan(vy / vx),
            "yaw_acc": xdot[..., 1],
            "roll_acc": xdot[..., 2],
            **aux,
        }


class NonlinearPlant(PlantBase):
    """Bicycle + roll plant with load-sensitive Magic Formula tyres (see module docstring).

    Parameters
    ----------
    vehicles : VehicleParams or sequence of VehicleParams
        One vehicle for any batch size, or one vehicle per run (batch size ``len``).
    relaxation_length : None, float or array_like (n,), optional
        Tyre relaxation length ``sigma`` [m], one value for all runs or one per
        run (an array with a single vehicle repeats that vehicle ``n`` times).
        ``None`` (default): no relaxation states, 7 states.  Otherwise the state
        has 9 entries (``state_names`` ends with :data:`RELAXATION_STATES`),
        ``slip_front``/``slip_rear`` in the outputs are the lagged slips the tyres
        see, and ``slip_front_kinematic``/``slip_rear_kinematic`` are added.
        ``sigma <= MIN_RELAXATION`` (e.g. 0) means no lag for that run.
    """

    accel_input = True

    def __init__(self, vehicles, relaxation_length=None):
        self.relaxation_length = None
        if relaxation_length is None:
            super().__init__(vehicles)
            return
        try:
            sigma = np.array(relaxation_length, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"plant: relaxation_length must be a number or an array of numbers [m], "
                              f"got {relaxation_length!r}") from None
        if sigma.ndim > 1 or sigma.size == 0 or not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            raise ConfigError(f"plant: relaxation_length must be a finite length >= 0 [m] or an array (n,) of "
                              f"them, got {relaxation_length!r}")
        if sigma.ndim == 1:
            if isinstance(vehicles, VehicleParams):
                vehicles = [vehicles] * sigma.size
            else:
                vehicles = list(vehicles)
                if len(vehicles) != sigma.size:
                    raise ConfigError(f"plant: relaxation_length has {sigma.size} values for {len(vehicles)} "
                                      f"vehicles; give one per vehicle or a single number")
        super().__init__(vehicles)
        if sigma.ndim == 0 and self.n is not None:
            sigma = np.full(self.n, float(sigma))
        lag = sigma > MIN_RELAXATION
        self.relaxation_length = sigma
        self._relax = {0: (lag, np.where(lag, 1.0 / np.where(lag, sigma, 1.0), 0.0))}
        self.state_names = STATES + RELAXATION_STATES
        self.n_states = len(self.state_names)

    def _relaxation(self, x):
        """Per-run (lag mask, 1/sigma) broadcast to the state's extra axes."""
        if x.shape[-1] != self.n_states:
            raise ConfigError(f"plant: with tyre relaxation the state has {self.n_states} entries "
                              f"{self.state_names}, got {x.shape[-1]}")
        extra = x.ndim - 2
        if extra not in self._relax:
            lag, rate = self._relax[0]
            if lag.ndim:
                idx = (slice(None),) + (None,) * extra
                lag, rate = lag[idx], rate[idx]
            self._relax[extra] = (lag, rate)
        return self._relax[extra]

    def _evaluate(self, x, u, params):
        p = self._prm(x, params)
        relax = self.relaxation_length is not None
        lag, rate, lag_f, lag_r = False, 0.0, 0.0, 0.0
        if relax:
            lag, rate = self._relaxation(x)
            lag_f, lag_r = x[..., 7], x[..., 8]
        ax = u[..., 2] if u.shape[-1] > 2 else 0.0
        rates, (alpha_f, alpha_r, fyf, fyr, kin_f, kin_r, dfz_f, dfz_r, dz) = nonlinear_rhs(
            x[..., 0], x[..., 1], x[..., 2], x[..., 3], x[..., 4], lag_f, lag_r, u[..., 0], u[..., 1],
            p, lag, rate, relax, self.compliant, ax)
        fz = wheel_loads(dfz_f, dfz_r, p, dz)
        aux = {
            "slip_front": alpha_f, "slip_rear": alpha_r,
            "force_front": fyf, "force_rear": fyr,
            "force_front_linear": p.cf * alpha_f, "force_rear_linear": p.cr * alpha_r,
            "fz_front_left": fz[..., 0], "fz_front_right": fz[..., 1],
            "fz_rear_left": fz[..., 2], "fz_rear_right": fz[..., 3],
        }
        if relax:
            aux.update(slip_front_kinematic=kin_f, slip_rear_kinematic=kin_r)
        return self._stack(rates[:3], x, u[..., 1], rates[7:] if relax else ()), aux


class LinearPlant(PlantBase):
    """The linear 3-DOF model ``linear_matrices(v, v_x)`` at the current speed, same interface.

    ``A(v_x) = A0 + A1 / v_x + A2 v_x`` (the form of the stability derivatives);
    the three terms are recovered from :func:`linear_matrices` at three speeds at
    construction, and ``A`` is checked against it at two other speeds.  Slips and forces in the outputs
    are the linearised ones.

    Parameters
    ----------
    vehicles : VehicleParams or sequence of VehicleParams
        One vehicle for any batch size, or one vehicle per run.
    """

    _SPEEDS = np.array([5.0, 20.0, 60.0])

    def __init__(self, vehicles):
        super().__init__(vehicles)
        basis = np.stack([np.ones(3), 1.0 / self._SPEEDS, self._SPEEDS], axis=1)  # (3 speeds, 3 terms)
        a_terms, b_terms = [], []
        for v in self.vehicles:
            A, B, _, _ = linear_matrices(v, self._SPEEDS)
            ca = np.linalg.solve(basis, A.reshape(3, -1)).reshape(3, 4, 4)
            cb = np.linalg.solve(basis, B[..., 0])
            for vx in (13.0, 37.0):
                A_chk, B_chk, _, _ = linear_matrices(v, vx)
                A_rec = ca[0] + ca[1] / vx + ca[2] * vx
                if not np.allclose(A_rec, A_chk, rtol=1e-9, atol=1e-9 * np.abs(A_chk).max()):
                    raise AssertionError("linear_matrices is not of the form A0 + A1/vx + A2 vx")  # pragma: no cover
            a_terms.append(ca)
            b_terms.append(cb)
        if self.n is None:
            self._a, self._b = a_terms[0], b_terms[0]  # (3, 4, 4), (3, 4)
        else:
            self._a = np.stack(a_terms, axis=1)  # (3, n, 4, 4)
            self._b = np.stack(b_terms, axis=1)  # (3, n, 4)

    def matrices(self, vx):
        """``A, B`` (shapes ``(..., 4, 4)``, ``(..., 4)``) at speed(s) ``vx``.

        Parameters
        ----------
        vx : float or array_like
            Speed(s) [m/s]; with one vehicle per run the last axis of ``vx``
            is the run axis ``(n,)``.

        Returns
        -------
        A : ndarray (..., 4, 4)
        B : ndarray (..., 4)
            The steer column of the input matrix.
        """
        vx = np.asarray(vx, dtype=float)[..., None]
        b = self._b[0] + self._b[1] / vx + self._b[2] * vx
        vx = vx[..., None]
        return self._a[0] + self._a[1] / vx + self._a[2] * vx, b

    def _evaluate(self, x, u, params):
        p = self._prm(x, params)
        a, b = self._a, self._b
        extra = x.ndim - 2
        if self.n is not None and extra > 0:
            idx = (slice(None), slice(None)) + (None,) * extra
            a, b = a[idx], b[idx]
        xb = x[..., :4]
        delta, vx = u[..., 0], u[..., 1]
        inv = (1.0 / vx)[..., None]
        vxe = vx[..., None]

        def mv(m):
            return np.einsum("...ij,...j->...i", m, xb)

        xdot_b = (mv(a[0]) + mv(a[1]) * inv + mv(a[2]) * vxe
                  + (b[0] + b[1] * inv + b[2] * vxe) * delta[..., None])
        vy, r, phi = x[..., 0], x[..., 1], x[..., 3]
        alpha_f = delta - (vy + p.lf * r) / vx + p.camber_slip * phi
        alpha_r = p.roll_steer_rear * phi - (vy - p.lr * r) / vx
        aux = {
            "slip_front": alpha_f, "slip_rear": alpha_r,
            "force_front": p.cf * alpha_f, "force_rear": p.cr * alpha_r,
            "force_front_linear": p.cf * alpha_f, "force_rear_linear": p.cr * alpha_r,
        }
        body = tuple(xdot_b[..., i] for i in range(4))
        return self._stack(body[:3], x, vx), aux

