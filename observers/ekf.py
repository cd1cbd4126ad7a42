"""The robust method's observers: one extended Kalman filter per sensor on the nonlinear model.

The paper's observers rest on the linear 3-DOF model, so at the tyre limit
their estimates drift from what the sensors read and the residuals fire
without a fault.  :class:`EKFBank` keeps the paper's *structure* (observer
``i`` is driven by the steer, the speed and sensor ``i`` only, and estimates
all three outputs) but its model is the nonlinear plant of
:mod:`vehicle_models.plant` (load-sensitive Magic Formula tyres, load
transfer, the same code the simulation steps), and each filter carries its
own covariance, so every estimate comes with its standard deviation: the
adaptive thresholds of :mod:`diagbench.diagnosis.adaptive` are built from it.

Filter, batched over runs and the three observers, at ECU step ``k``
(current-estimator form, like the paper's bank)::

    z-[k] = RK4(z[k-1], u[k-1], dt)                     body state [v_y, r, p, phi]
    P-[k] = Ad P[k-1] Ad^T + Q                          Ad: 4th-order series of exp(A dt),
                                                        A = df/dz at z[k-1] (finite differences)
    z[k]  = z-[k] + K (y_i[k] - h_i(z-[k], u[k]))       K = P- H_i^T / (H_i P- H_i^T + R_i)
    P[k]  = (I - K H_i) P-[k]  (Joseph form)
    y_hat[k] = h(z[k], u[k]),  std[k] = sqrt(diag(H P[k] H^T) + R)   (of the residual y - y_hat)

with ``h = [dv_y/dt + v_x r, r, p]`` (a_y from the model's own lateral
force balance) and ``H`` its Jacobian.  ``R_i`` is the sensor's noise
(:func:`observers.lowspeed.design_noise`), ``Q`` the model's uncertainty
(:data:`PROCESS_NOISE`).  The kinematic states ``psi, X, Y`` of the plant
do not enter ``h`` and are not estimated.  The vehicle's model effects enter
as in the simulation: parameter effects through the plant, the steer path
(dead time, lags) on the steer input, the measurement chain on ``h``
(offsets, accelerometer height, roll gravity) and the sensor latencies by
time alignment: filter ``i`` runs on inputs delayed by sensor ``i``'s latency,
and its estimate of sensor ``j`` is shifted by the difference of the two
latencies.  ``H`` differentiates the whole output map, chain included.  With
tyre relaxation the two lagged slips are filter states too.  Inputs must be
finite and at least the model's minimum speed (gaps are the caller's: diagnose
gap-free pieces).
"""
from __future__ import annotations

import numpy as np

from diagbench.core.errors import ConfigError, DataError
from diagbench.core.signals import SENSORS
from vehicle_models.plant import NonlinearPlant

from observers.lowspeed import design_noise
from observers.real_driving import (
    AX_FILTER, BIAS_DEFAULTS, BIAS_OBSERVERS, BIAS_STATES, CALIBRATED_OFFSET_STD, DIVERGED_SLIP, HUBER, NIS_GATE,
    NIS_HOLD, NIS_WINDOW,
)

__all__ = ["PROCESS_NOISE", "EKFBank"]

#: Continuous process-noise densities of the body states [SI / sqrt(s)]: v_y, r, p, phi.
PROCESS_NOISE = (0.05, 0.01, 0.02, 0.0005)
#: Process-noise density of the lagged tyre slips [rad / sqrt(s)] (tyre relaxation).
LAG_NOISE = 1e-3
#: Relative 1-sigma uncertainty of the model's parameters the filters account for.
UNCERTAINTY = {"cornering_stiffness_front": 0.03, "cornering_stiffness_rear": 0.03, "friction": 0.03, "izz": 0.03}
#: Correlation time [s] of the model error those uncertainties cause (it is not white).
MODEL_ERROR_TIME = 0.1
#: Relative finite-difference step of the Jacobian.
FD_STEP = 1e-6
N_BODY = 4


class EKFBank:
    """Three extended Kalman filters (one per sensor) on the nonlinear plant, batched over runs.

    Parameters
    ----------
    vehicle : VehicleParams
        The vehicle the filters model (its tyres, mass, inertias, sensors).
    dt_ecu : float
        ECU period [s].
    speed_range : (float, float), optional
        Speeds [m/s] the signals reach (kept for the record; the model needs no schedule).
    settings : mapping, optional
        ``process_noise`` (4 densities, SI) to override :data:`PROCESS_NOISE`.
    linear : ObserverBank, optional
        The paper's bank of the same vehicle; its steady state for the first
        steer is the filters' prior.

    Attributes
    ----------
    kind : str
        ``"ekf"``.
    dt : float
        ECU period [s].
    model_error : ModelError or None
        The vehicle's measured model error the limits are widened by (``robust.use_model_error``).
    uncertainty_above : float or None
        With a measured model error: the |a_y| [m/s^2] above which the parameter uncertainty
        acts (``robust.beyond_calibration: widen``); None: it acts everywhere.
    """

    kind = "ekf"

    def __init__(self, vehicle, dt_ecu: float, speed_range=None, settings=None, linear=None):
        from vehicle_models.effects import EffectChain

        self.vehicle = vehicle
        self.dt = float(dt_ecu)
        self.speed_range = None if speed_range is None else (float(speed_range[0]), float(speed_range[1]))
        self.linear = linear
        chain = EffectChain.of(vehicle)
        self.chain = chain
        sigma = chain.relaxation_length
        relax = sigma if sigma > 0 else None  # tyre relaxation: its two lagged slips are filter states too
        self.plant = NonlinearPlant(chain.vehicle(vehicle), relaxation_length=relax)
        #: plant-state indices the filters estimate (the body, then the lagged slips)
        self.sel = np.array(list(range(N_BODY)) + ([7, 8] if relax is not None else []))
        self.nz = self.sel.size
        q = np.asarray((settings or {}).get("process_noise", PROCESS_NOISE), dtype=float)
        if q.shape != (N_BODY,) or np.any(~np.isfinite(q)) or np.any(q < 0):
            raise ConfigError(f"diagnosis.robust.process_noise: expected 4 densities >= 0 (v_y, r, p, phi), got {q!r}")
        cfg = dict(settings or {})
        self.n_plant = self.nz
        #: the input-bias states of real driving (a steer zero offset, the road's lateral gravity)
        self.biases = BIAS_STATES if cfg.get("real_driving") else ()
        self.nz = self.n_plant + len(self.biases)
        prior = dict(BIAS_DEFAULTS)
        if "steer_offset" in vehicle.effects:  # calibrated: the state follows what moved since, from a tight prior
            prior["steer_offset"] = (CALIBRATED_OFFSET_STD, prior["steer_offset"][1])
        b_std = [float(cfg.get(f"{b}_std", prior[b][0])) for b in self.biases]
        b_drift = [float(cfg.get(f"{b}_drift", BIAS_DEFAULTS[b][1])) for b in self.biases]
        q = np.concatenate([q, np.full(self.n_plant - N_BODY, LAG_NOISE), b_drift])
        # per observer (3, nz, nz): a bias state only where the observer's own sensor sees it (BIAS_OBSERVERS)
        only_ay = np.array([[1.0 if SENSORS[i] in BIAS_OBSERVERS[b] else 0.0 for b in self.biases] for i in range(3)])
        keep = np.concatenate([np.ones((3, self.n_plant)), only_ay], axis=1)
        self.Q = keep[:, :, None] * np.diag(q ** 2 * self.dt)[None]
        self._bias_prior = only_ay * np.square(b_std)
        self.R = design_noise(vehicle.sensors, SENSORS) ** 2
        #: the model's measured error (``model_error:`` of a calibrated vehicle file), if used
        self.model_error = vehicle.model_error if cfg.get("use_model_error", True) else None
        # with a measured model error the parameter uncertainty acts only beyond the |a_y| it covers
        # (robust.beyond_calibration: widen), where nothing was measured; a set uncertainty acts everywhere
        self.uncertainty_above = None
        if self.model_error is not None and "uncertainty" not in cfg:
            widen = cfg.get("beyond_calibration", "widen") == "widen"
            self.uncertainty_above = float(self.model_error.max_abs_ay)
            unc = dict(UNCERTAINTY) if widen and np.isfinite(self.uncertainty_above) else {}
        else:
            unc = dict(cfg.get("uncertainty", UNCERTAINTY))
        if self.biases or self.model_error is not None:
            # real driving: a_x (from the speed) moves load between the axles in the filters' model
            base_pt = max(chain.vehicle(vehicle).pitch_transfer, 1.0 if self.biases else 0.0)
        else:
            base_pt = None
        base = chain.vehicle(vehicle)
        if base_pt is not None and base_pt != base.pitch_transfer:
            import dataclasses

            base = dataclasses.replace(base, pitch_transfer=base_pt)
            self.plant = NonlinearPlant(base, relaxation_length=relax)
        self._perturbed = []
        for name, rel in unc.items():
            value = getattr(base, name, None)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(rel) or rel < 0:
                raise ConfigError(f"diagnosis.robust.uncertainty.{name}: expected a numeric vehicle parameter and a "
                                  f"relative uncertainty >= 0, e.g. 0.1")
            if rel > 0:
                self._perturbed.append(NonlinearPlant(base.replace(**{name: value * (1.0 + rel)}),
                                                      relaxation_length=relax))
        self.uncertainty = unc
        self._n_corr = max(float((settings or {}).get("model_error_time", MODEL_ERROR_TIME)) / self.dt, 1.0)

    # ------------------------------------------------------------------ model
    def _state(self, z):
        x = np.zeros(z.shape[:-1] + (self.plant.n_states,))
        x[..., self.sel] = z
        return x

    def _f(self, z: np.ndarray, u: np.ndarray, plant=None) -> np.ndarray:
        """Derivatives ``(..., nz)`` of the filter states ``z (..., nz)`` (plant states :attr:`sel`, then the biases)."""
        plant = self.plant if plant is None else plant
        if not self.biases:
            return plant.derivatives(0.0, self._state(z), u)[..., self.sel]
        m = self.n_plant
        u = np.array(u, dtype=float)
        u[..., 0] -= z[..., m]  # the tyres see the steer less its zero offset
        out = np.zeros(z.shape)
        out[..., :m] = plant.derivatives(0.0, self._state(z[..., :m]), u)[..., self.sel]
        out[..., 0] += z[..., m + 1]  # the road's lateral gravity drives v_y
        return out

    def _model_error(self, z, u, f0):
        """Derivative errors ``(k, ..., nz)`` of the parameter uncertainties at ``z``."""
        if not self._perturbed:
            return np.zeros((0,) + z.shape)
        return np.stack([self._f(z, u, p) - f0 for p in self._perturbed])

    def _rk4(self, z, u, f0):
        h = self.dt
        k2 = self._f(z + 0.5 * h * f0, u)
        k3 = self._f(z + 0.5 * h * k2, u)
        k4 = self._f(z + h * k3, u)
        return z + h / 6.0 * (f0 + 2.0 * k2 + 2.0 * k3 + k4)

    def _linearise(self, z, u):
        """``f(z)`` (..., nz), ``A = df/dz`` (..., nz, nz) and ``H = dh/dz`` (..., 3, nz).

        Forward differences in one plant call; ``H`` differentiates the whole
        output map :meth:`_outputs` (measurement chain included) on the same points.
        """
        nz = self.nz
        eps = FD_STEP * np.maximum(1.0, np.abs(z))  # (..., nz)
        pts = np.repeat(z[..., None, :], nz + 1, axis=-2)  # (..., nz + 1, nz)
        idx = np.arange(nz)
        pts[..., idx + 1, idx] += eps
        uu = np.broadcast_to(u[..., None, :], pts.shape[:-1] + (u.shape[-1],))
        fs = self._f(pts, uu)
        hs = self._outputs(pts, fs, uu[..., 1], uu[..., 2] if uu.shape[-1] > 2 else None)
        f0, h0 = fs[..., 0, :], hs[..., 0, :]
        A = np.swapaxes((fs[..., 1:, :] - f0[..., None, :]) / eps[..., :, None], -1, -2)
        H = np.swapaxes((hs[..., 1:, :] - h0[..., None, :]) / eps[..., :, None], -1, -2)
        return f0, A, H

    def _outputs(self, z, f0, vx, ax=None):
        """What the sensors read, ``h = [a_y, r, p]`` (..., 3), from the body state and its derivative.

        The CG signals with the vehicle's instantaneous measurement-chain
        effects (sensor offsets, accelerometer height, roll gravity: the
        effects' ``nonlinear_output``); latencies are applied to whole series in
        :meth:`run`.
        """
        ay = f0[..., 0] + vx * z[..., 1]
        if self.biases:  # the accelerometer reads the specific force: the road's gravity component is not in it
            ay = ay - z[..., self.n_plant + 1]
        sig = {"ay": ay, "yaw_rate": z[..., 1], "roll_rate": z[..., 2], "roll": z[..., 3],
               "yaw_acc": f0[..., 1], "roll_acc": f0[..., 2],
               "speed": vx, "ax": np.zeros_like(vx) if ax is None else ax}
        for e in self.chain.effects:
            e.nonlinear_output(sig)
        return np.stack([sig["ay"], sig["yaw_rate"], sig["roll_rate"]], axis=-1)

    def _discrete(self, A):
        Ah = A * self.dt
        out = np.eye(self.nz) + Ah
        term = Ah
        for k in (2, 3, 4):
            term = term @ Ah / k
            out = out + term
        return out

    # ------------------------------------------------------------------ run
    def run(self, y, steer, speed):
        """Filter whole time series.

        Parameters
        ----------
        y : array_like (n, T, 3)
            Measurements [SI], :data:`SENSORS` order.
        steer, speed : array_like (n, T)
            Front road-wheel angle [rad] and speed [m/s].

        Returns
        -------
        estimates : ndarray (n, T, 3, 3)
            ``[run, step, observer, output]`` [SI].
        std : ndarray (n, T, 3, 3)
            Standard deviation [SI] of each residual ``y_j - y_hat_ij``: the
            estimate's uncertainty (the filter's covariance and, for a_y, the
            model's own error) plus sensor ``j``'s noise.

        Raises
        ------
        DataError
            Shapes do not match, a non-finite value, or a speed below the model's minimum.
        """
        y, steer, speed = self._checked_inputs(y, steer, speed)
        n, T = steer.shape
        if self.chain.steer_delay or self.chain.steer_lags or self.chain.steer_offset:  # what the tyres see
            steer = np.stack([self.chain.steer_series(s, self.dt) for s in steer]) if T else steer
        lat, u_o = self._observer_inputs(steer, speed)
        est = np.empty((n, T, 3, 3))
        std = np.empty((n, T, 3, 3))
        if T == 0:
            return est, std
        z, P = self._prior(steer, speed)
        #: the input-bias estimates of the last run, (n, T, 3 observers, len(biases)) in :data:`~observers.real_driving.BIAS_STATES` order
        self.bias_estimates = np.zeros((n, T, 3, len(self.biases)))
        #: (run, observer, step) of every restart of a diverged filter in the last run (real driving)
        self.restarts = []
        #: each filter's normalised innovation squared (n, T, 3) of the last run (real driving; 0 otherwise)
        self.nis = np.zeros((n, T, 3))
        self._filter(y, u_o, z, P, est, std)
        if lat.any():
            self._align_latencies(est, std, lat)
        if self.model_error is not None:
            self._add_model_error(est, std, speed)
        if self.biases:
            self._distrust(std)
        return est, std

    def _distrust(self, std) -> None:
        """Unbounded std, in place, for the estimates of a filter that cannot explain its own sensor (real driving).

        Filter ``i``'s normalised innovation squared, averaged over :data:`~observers.real_driving.NIS_WINDOW` s, above
        :data:`~observers.real_driving.NIS_GATE` (its model cannot reach what its sensor reads: beyond its grip, a drift
        the model lacks) marks its estimates untrustworthy, and :data:`~observers.real_driving.NIS_HOLD` s after: their
        std is set to infinity, so no residual judges another sensor by them (the adaptive limit
        is infinite).  This cannot hide a fault on sensor ``j``: the signature table names ``j``
        from ``j``'s residuals against the *other* filters, which do not use ``j``.  The steps are
        kept in :attr:`distrusted` (n, T, 3).
        """
        n_w = max(1, int(round(NIS_WINDOW / self.dt)))
        kern = np.ones(n_w) / n_w
        mean = np.apply_along_axis(lambda x: np.convolve(x, kern)[:x.size], 1, self.nis)
        over = mean > NIS_GATE
        hold = int(round(NIS_HOLD / self.dt))
        held = np.apply_along_axis(lambda x: np.convolve(x, np.ones(hold + 1))[:x.size] > 0, 1, over.astype(float))
        self.distrusted = held
        std[np.broadcast_to(held[..., :, None], std.shape)] = np.inf

    def _add_model_error(self, est, std, speed) -> None:
        """Widen each residual's std by the model's measured error at its regime, in place.

        The error of sensor ``j``'s signal (its size :attr:`~vehicle_models.model_error.ErrorStat.sigma`) at the
        ``|a_y|`` observer ``i`` estimates and the speed
        (:meth:`vehicle_models.model_error.ModelError.lookup`), less the sensor's own noise (the
        measured error includes it and ``std`` has it already), adds in quadrature.
        """
        me = self.model_error
        abs_ay = np.abs(est[..., :, 0])  # (n, T, 3): each observer's own a_y estimate
        v = speed[..., None]
        for j, s in enumerate(SENSORS):
            sigma, _, _ = me.lookup(s, abs_ay, v)
            std[..., j] = np.sqrt(std[..., j] ** 2 + np.maximum(sigma ** 2 - self.R[j], 0.0))

    def _checked_inputs(self, y, steer, speed):
        """``y, steer, speed`` of :meth:`run` as float arrays, after checking their shapes and values."""
        y = np.asarray(y, dtype=float)
        steer = np.asarray(steer, dtype=float)
        speed = np.asarray(speed, dtype=float)
        if y.ndim != 3 or y.shape[2] != 3 or steer.shape != y.shape[:2] or speed.shape != y.shape[:2]:
            raise DataError(f"EKF bank: expected y (n, T, 3), steer and speed (n, T); got {y.shape}, "
                            f"{steer.shape}, {speed.shape}")
        T = steer.shape[1]
        from vehicle_models.linear import MIN_SPEED

        for name, a in (("measurements", y), ("steer", steer), ("speed", speed)):
            if not np.all(np.isfinite(a)):
                raise DataError(f"EKF bank: {name} hold non-finite values; diagnose gap-free pieces only")
        if T and np.min(speed) < MIN_SPEED:
            raise DataError(f"EKF bank: speed {np.min(speed):.3g} m/s is below the model's minimum {MIN_SPEED:g} m/s")
        return y, steer, speed

    def _ax(self, speed):
        """The filters' a_x (n, T) [m/s^2]: the speed's backward difference through a causal low pass."""
        d = np.diff(speed, axis=1, prepend=speed[:, :1]) / self.dt
        a = np.exp(-self.dt / AX_FILTER)
        out = np.empty_like(d)
        acc = d[:, 0] * 0.0
        for k in range(d.shape[1]):
            acc = a * acc + (1.0 - a) * d[:, k]
            out[:, k] = acc
        return out

    def _observer_inputs(self, steer, speed):
        """Sensor latencies ``(3,)`` [s] and each filter's inputs ``(n, T, 3, nu)``.

        The inputs are steer and speed, and with real driving (:data:`~observers.real_driving.BIAS_STATES`) a_x
        (:meth:`_ax`).  Filter ``i`` runs on inputs delayed by its sensor's latency, so its model
        time is the time its sensor reports; its estimate of sensor ``j`` is then
        shifted by ``latency_j - latency_i`` (:meth:`_align_latencies`).
        """
        lat = np.array([self.chain.sensor_delays.get(s, 0.0) for s in SENSORS])
        cols = [steer, speed] + ([self._ax(speed)] if self.biases and steer.shape[1] else [])
        u_o = np.repeat(np.stack(cols, axis=-1)[:, :, None, :], 3, axis=2)
        if lat.any() and steer.shape[1]:
            from vehicle_models.lti import DeadTime

            for i in np.flatnonzero(lat):
                for c, col in enumerate(cols):
                    u_o[:, :, i, c] = DeadTime.shift(col, lat[i], self.dt)
        return lat, u_o

    def _prior(self, steer, speed):
        """Prior state ``z (n, 3, nz)`` (the linear bank's steady state, if given) and covariance ``P (n, 3, nz, nz)``."""
        n, nz = steer.shape[0], self.nz
        z = np.zeros((n, 3, nz))
        if self.linear is not None:
            z[..., :N_BODY] = self.linear.steady_state(steer[:, 0], speed[:, 0])[..., :N_BODY]
        P0 = np.stack([np.diag([0.1, 0.01, 0.01, 1e-4] + [1e-4] * (self.n_plant - N_BODY) + list(b))
                       for b in self._bias_prior])  # (3, nz, nz)
        P = np.broadcast_to(P0, (n, 3, nz, nz)).copy()
        return z, P

    def _filter(self, y, u_o, z, P, est, std) -> None:
        """The filter steps of :meth:`run` from the prior ``z, P``: fills ``est`` and ``std`` (n, T, 3, 3)."""
        n, T = u_o.shape[:2]
        obs = np.arange(3)
        eye = np.eye(self.nz)
        f_post = A_post = H_post = u_prev = None
        for k in range(T):
            u = u_o[:, k]
            vx = u[..., 1]
            ax = u[..., 2] if u.shape[-1] > 2 else None
            if k:
                Ad = self._discrete(A_post)
                z = self._rk4(z, u_prev, f_post)
                Qm = np.einsum("k...i,k...j->...ij", d_post, d_post) * (self.dt ** 2 * self._n_corr) * wu[..., None, None]
                P = Ad @ P @ np.swapaxes(Ad, -1, -2) + self.Q + Qm
            f_pri = self._f(z, u)
            h_pri = self._outputs(z, f_pri, vx, ax)
            # the model's a_y is uncertain too: its error adds to the a_y observer's measurement noise
            wu = self._widen(h_pri[..., 0])
            r_ay = np.sum(self._model_error(z[:, :1], u[:, :1], f_pri[:, :1])[..., 0] ** 2, axis=0)[:, 0] * wu[:, 0]
            H_pri = H_post if k else self._linearise(z, u)[2]
            Hi = H_pri[:, obs, obs, :]  # (n, 3, nz): observer i's own sensor row
            PH = np.einsum("noij,noj->noi", P, Hi)
            Rk = np.broadcast_to(self.R, (n, 3)).copy()
            Rk[:, 0] += r_ay
            S = np.einsum("noi,noi->no", Hi, PH) + Rk
            innov = y[:, k, :] - h_pri[:, obs, obs]
            if self.biases:  # real driving: a Huber update, an innovation beyond HUBER sigmas counts as that many
                self.nis[:, k] = innov ** 2 / S
                w = np.minimum(1.0, HUBER * np.sqrt(S) / np.maximum(np.abs(innov), 1e-300))
                Rk, S = Rk + S * (1.0 / w - 1.0), S / w
            K = PH / S[..., None]
            z = z + K * innov[..., None]
            IKH = eye - K[..., :, None] * Hi[..., None, :]
            P = IKH @ P @ np.swapaxes(IKH, -1, -2) + K[..., :, None] * K[..., None, :] * Rk[..., None, None]
            if self.biases:
                self._restart_diverged(z, P, u, k)
            f_post, A_post, H_post = self._linearise(z, u)
            d_post = self._model_error(z, u, f_post)
            est[:, k] = self._outputs(z, f_post, vx, ax)
            self.bias_estimates[:, k] = z[..., self.n_plant:]
            var = np.einsum("noji,noik,nojk->noj", H_post, P, H_post)
            var[..., 0] += np.sum(d_post[..., 0] ** 2, axis=0) * self._widen(est[:, k, :, 0])  # the model's own a_y error
            std[:, k] = np.sqrt(np.maximum(var, 0.0) + self.R)  # + the compared sensor's own noise
            u_prev = u

    def _widen(self, ay_est):
        """Weight (n, 3) of the parameter uncertainty: 1, or with a measured model error 1 only beyond its |a_y|."""
        if self.uncertainty_above is None:
            return np.ones(ay_est.shape)
        return (np.abs(ay_est) > self.uncertainty_above).astype(float)

    def _restart_diverged(self, z, P, u, k) -> None:
        """Restart, in place, a filter whose body slides beyond :data:`~observers.real_driving.DIVERGED_SLIP` (real driving).

        At the tyre limit a filter whose model has less grip than the car cannot reach what its
        sensor reads; chasing it, the state can run into a spin the model then holds (both axles
        saturated) long after the car drives straight again.  No diagnosable driving has the
        body sliding at that angle, so the filter restarts from the linear bank's steady state
        for the current inputs, with the prior covariance (its input biases too: the chase has
        moved them); the restarts are counted in :attr:`restarts`.
        """
        slip = np.abs(np.arctan2(z[..., 0], np.maximum(u[..., 1], 1e-3)))
        bad = slip > DIVERGED_SLIP  # (n, 3)
        if not bad.any():
            return
        run, obs = np.nonzero(bad)
        z0, P0 = self._prior(u[run, obs, 0][:, None], u[run, obs, 1][:, None])
        z[run, obs] = z0[np.arange(run.size), obs]
        P[run, obs] = P0[np.arange(run.size), obs]
        self.restarts.extend((int(r), int(o), int(k)) for r, o in zip(run, obs))

    def _align_latencies(self, est, std, lat) -> None:
        """Shift filter ``i``'s estimate (and std) of sensor ``j`` by ``lat[j] - lat[i]``, in place."""
        from vehicle_models.lti import DeadTime

        for i in range(3):
            for j in range(3):
                d = lat[j] - lat[i]
                if abs(d) > 1e-12:
                    est[:, :, i, j] = DeadTime.shift(est[:, :, i, j], d, self.dt)
                    std[:, :, i, j] = DeadTime.shift(std[:, :, i, j], d, self.dt)

    def to_dict(self) -> dict:
        """Plain mapping of the bank's settings.

        Returns
        -------
        dict
            ``kind``, ``dt`` [s], ``process_noise`` (SI densities), ``measurement_noise`` (SI std per sensor).
        """
        return {"kind": self.kind, "dt": self.dt, "process_noise": np.sqrt(np.diag(self.Q[0])[:self.n_plant] / self.dt).tolist(),
                "measurement_noise": {s: float(np.sqrt(r)) for s, r in zip(SENSORS, self.R)}}
