"""Parameter estimation by simulation-error minimisation (``diagbench fit``).

The model (vehicle + effects) is driven by the measured steer and speed; the
cost is the sum over ``ay, yaw_rate, roll_rate`` of the squared error divided
by the signal's variance (so each signal weighs as its NRMSE^2).  scipy's
``least_squares`` (trust region, bounds) does the search; the Jacobian comes
from one *batched* simulation of all forward-difference variants.

Standard errors come from the Gauss-Newton covariance ``(J^T W J)^-1`` with
each signal's residual variance estimated from its own samples (``W``).  They assume white errors; real simulation errors
are coloured, so treat them as a lower bound.  Pairs with |correlation| > 0.9
are reported: the data cannot tell them apart.

Parameter names: a vehicle key (``cornering_stiffness_front``, ``izz``, ...)
or ``effect.param`` (``steering_dead_time.dead_time``) of an effect the model
already has.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from diagbench.core.errors import ArgumentError, closest
from vehicle_models.effects import EFFECTS, effects_of

from vehicle_models.response import OUT, simulate_models

__all__ = ["FITTABLE", "FitResult", "Parameterisation", "fit_parameters"]

#: vehicle keys that may be fitted, with relative search bounds around the file's value
FITTABLE = {
    "cornering_stiffness_front": (0.2, 5.0), "cornering_stiffness_rear": (0.2, 5.0),
    "roll_stiffness": (0.3, 3.0), "roll_damping": (0.05, 20.0), "izz": (0.3, 3.0), "ixx": (0.3, 3.0),
    "ixz": None, "roll_arm": (0.2, 2.0), "camber_thrust_front": None, "camber_per_roll_front": None,
    "roll_steer_rear": None, "mass": (0.5, 2.0), "sprung_mass": (0.5, 2.0), "lf": (0.7, 1.3), "lr": (0.7, 1.3),
}


class Parameterisation:
    """Map a parameter vector to (vehicle, effects) variants.

    Search bounds: an effect parameter uses its :class:`~vehicle_models.effects.ParamSpec`
    bounds; a vehicle key the relative bounds of :data:`FITTABLE` around the
    vehicle's value, or (``None`` there) +-3 spans around it, with span
    ``max(|value|, 1)`` for the roll-camber / roll-steer derivatives and
    ``max(|value|, 1000)`` otherwise.

    Parameters
    ----------
    vehicle : VehicleParams
        The model's vehicle; the start values of its keys.
    effects : dict name -> params
        The model's effects (``{param: SI value}``); those named in ``names`` are varied.
    names : list of str
        Parameters to vary: keys of :data:`FITTABLE` or ``effect.param`` of an
        effect in ``effects``, each once.

    Attributes
    ----------
    x0 : (p,) ndarray
        Start values [SI].
    lower, upper : (p,) ndarray
        Search bounds [SI].
    scale : (p,) ndarray
        Typical magnitude of each parameter [SI]; the search runs on ``x / scale``.

    Raises
    ------
    ArgumentError
        For no, duplicate, unknown or non-fittable names, or an effect the
        model does not have (argument ``names``).
    """

    def __init__(self, vehicle, effects: dict, names):
        self.vehicle, self.effects = vehicle, {k: dict(v) for k, v in effects.items()}
        self.names = list(names)
        if not self.names:
            raise ArgumentError("names", "give at least one parameter name")
        dup = sorted({n for n in self.names if self.names.count(n) > 1})
        if dup:
            raise ArgumentError("names", f"{', '.join(dup)} given more than once; name each parameter once")
        x0, lo, hi, scale = [], [], [], []
        for n in self.names:
            if "." in n:
                eff, par = n.split(".", 1)
                if eff not in EFFECTS:
                    raise ArgumentError("names", f"unknown effect '{eff}' in '{n}'{closest(eff, EFFECTS)}")
                if eff not in self.effects:
                    raise ArgumentError("names", f"'{n}': the model has no effect '{eff}'; add it to the vehicle "
                                      f"file's effects first (it has {sorted(self.effects) or 'none'})")
                spec = EFFECTS[eff].params.get(par)
                if spec is None:
                    raise ArgumentError("names", f"effect '{eff}' has no parameter '{par}'"
                                      f"{closest(par, EFFECTS[eff].params)}; it has {sorted(EFFECTS[eff].params)}")
                val = self.effects[eff].get(par, spec.default)
                x0.append(val)
                lo.append(spec.lower)
                hi.append(spec.upper)
                scale.append(max(abs(spec.upper - spec.lower) / 10.0, 1e-6))
            else:
                if n not in FITTABLE:
                    raise ArgumentError("names", f"'{n}' is not a fittable vehicle parameter{closest(n, FITTABLE)}; "
                                      f"fittable: {sorted(FITTABLE)} or effect.param")
                val = float(getattr(vehicle, n))
                rel = FITTABLE[n]
                if rel is None:
                    span = max(abs(val), 1.0 if "per_roll" in n or "steer" in n else 1000.0)
                    lo.append(val - 3 * span)
                    hi.append(val + 3 * span)
                else:
                    lo.append(val * rel[0])
                    hi.append(val * rel[1])
                x0.append(val)
                scale.append(max(abs(val), 1e-3))
        self.x0, self.lower, self.upper = np.array(x0), np.array(lo), np.array(hi)
        self.scale = np.array(scale)

    def at_bound(self, x, share: float = 0.005) -> list:
        """Names whose value lies within ``share`` of its search range from a bound.

        Parameters
        ----------
        x : sequence of float
            Parameter values (SI).
        share : float
            Fraction of the range that counts as "on the bound".

        Returns
        -------
        list of str
        """
        span = self.upper - self.lower
        x = np.asarray(x, float)
        hit = (x - self.lower <= share * span) | (self.upper - x <= share * span)
        return [n for n, h in zip(self.names, hit) if h]

    def variant(self, x):
        """The model at parameter values ``x``.

        Vehicle values are set with :func:`dataclasses.replace` (not re-validated).

        Parameters
        ----------
        x : sequence of float
            One value per name [SI].

        Returns
        -------
        vehicle : VehicleParams
            With the vehicle keys changed (its ``effects`` are left as they were).
        effects : list of Effect
            The effect objects, with the effect parameters changed.
        params : dict
            The same effects as ``name -> {param: SI value}``.
        """
        v_changes, effs = {}, {k: dict(p) for k, p in self.effects.items()}
        for n, val in zip(self.names, x):
            if "." in n:
                eff, par = n.split(".", 1)
                effs[eff][par] = float(val)
            else:
                v_changes[n] = float(val)
        v = dataclasses.replace(self.vehicle, **v_changes) if v_changes else self.vehicle
        return v, effects_of(effs), effs


@dataclass
class FitResult:
    """Outcome of :func:`fit_parameters` (learned values end with ``_`` as in scikit-learn).

    All arrays are ordered as ``names``; values are in SI.

    Parameters
    ----------
    names : list of str
        The fitted parameters (vehicle keys or ``effect.param``).
    initial : (p,) ndarray
        Start values of the search (clipped into the bounds).
    values_ : (p,) ndarray
        Fitted values.
    std_errors_ : (p,) ndarray
        Gauss-Newton standard errors (white-error assumption: a lower bound);
        NaN if the Jacobian is singular.
    correlation_ : (p, p) ndarray
        Correlation matrix of the estimates [-].
    nrmse_before, nrmse_after : dict of str to float
        NRMSE of ``ay, yaw_rate, roll_rate`` at the start / fitted values, on
        the samples of the cost [-].
    vehicle_ : VehicleParams
        The vehicle with the fitted vehicle keys (not re-validated); its
        ``effects`` are the input vehicle's (the fitted ones are ``effects_``).
    effects_ : dict
        Effect name -> ``{param: SI value}`` with the fitted effect parameters.
    n_evaluations : int
        Number of model simulations, Jacobian variants included.
    warnings : list of str
        Singular or ill-conditioned problem, strongly correlated pairs
        (|correlation| > 0.9), parameters on a bound.
    success : bool
        ``least_squares`` reports convergence.
    message : str
        ``least_squares``' termination message.
    at_bound : list of str
        Names whose value ended within 0.5 % of the search range from a bound
        (:meth:`Parameterisation.at_bound`).
    """

    names: list
    initial: np.ndarray
    values_: np.ndarray
    std_errors_: np.ndarray
    correlation_: np.ndarray
    nrmse_before: dict
    nrmse_after: dict
    vehicle_: object
    effects_: dict
    n_evaluations: int
    warnings: list = field(default_factory=list)
    success: bool = True
    message: str = ""
    at_bound: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """Plain-type summary (JSON): per-parameter values, correlation, NRMSE, diagnostics.

        Returns
        -------
        dict
            ``parameters`` (``initial, value, std_error, relative_std_error``
            per name), ``correlation``, ``nrmse_before``, ``nrmse_after``, their
            means ``overall_nrmse_before/after``, ``n_evaluations``, ``success``,
            ``message``, ``warnings``, ``at_bound``; non-finite numbers become None.
        """

        def f(x):
            return None if x is None or not np.isfinite(x) else float(x)

        return {
            "parameters": {
                n: {"initial": f(i), "value": f(v), "std_error": f(s),
                    "relative_std_error": f(s / abs(v)) if v else None}
                for n, i, v, s in zip(self.names, self.initial, self.values_, self.std_errors_)
            },
            "correlation": {"names": list(self.names),
                            "matrix": [[f(c) for c in row] for row in self.correlation_]},
            "nrmse_before": {k: f(v) for k, v in self.nrmse_before.items()},
            "nrmse_after": {k: f(v) for k, v in self.nrmse_after.items()},
            "overall_nrmse_before": f(np.mean(list(self.nrmse_before.values()))),
            "overall_nrmse_after": f(np.mean(list(self.nrmse_after.values()))),
            "n_evaluations": self.n_evaluations,
            "success": bool(self.success),
            "message": self.message,
            "warnings": list(self.warnings),
            "at_bound": list(self.at_bound),
        }


def nrmse_per_signal(y, yhat, mask=None) -> dict:
    """NRMSE of each output column on the samples in ``mask``.

    ``NRMSE = ||y - yhat|| / ||y - mean(y)||`` over the samples where both are
    finite.

    Parameters
    ----------
    y, yhat : (T, 3) array
        Measured and modelled ``ay, yaw_rate, roll_rate``.
    mask : (T,) bool array, optional
        Samples to use (default all).

    Returns
    -------
    dict of str to float
        Signal name -> NRMSE [-] (NaN for a signal without spread).
    """
    out = {}
    for i, k in enumerate(OUT):
        a, b = y[:, i], yhat[:, i]
        if mask is not None:
            a, b = a[mask], b[mask]
        ok = np.isfinite(a) & np.isfinite(b)
        den = np.linalg.norm(a[ok] - a[ok].mean())
        out[k] = float(np.linalg.norm(a[ok] - b[ok]) / den) if den > 0 else float("nan")
    return out


class _Objective:
    def __init__(self, par: Parameterisation, t, steer, speed, y, mask, segments=None, initial="estimate",
                 intersample="foh"):
        self.par, self.t, self.steer, self.speed, self.initial = par, t, steer, speed, initial
        self.intersample = intersample
        self.segments, self.y_meas = segments, y
        self.mask = np.ones(t.size, bool) if mask is None else mask
        ok = np.isfinite(y) & self.mask[:, None]
        self.ok = ok
        self.y = np.where(ok, y, 0.0)
        sd = np.array([np.std(y[ok[:, i], i]) for i in range(3)])
        self.w = 1.0 / np.where(sd > 0, sd, 1.0) / np.sqrt(max(ok.sum() / 3, 1))
        self.n_eval = 0
        self._cache = {}

    def sim(self, X):
        variants = [self.par.variant(x)[:2] for x in X]
        self.n_eval += len(X)
        return simulate_models(variants, self.t, self.steer, self.speed, segments=self.segments, y=self.y_meas,
                               initial=self.initial, intersample=self.intersample)

    def resid_of(self, yhat):
        r = np.nan_to_num(self.y - yhat) * self.w
        return np.where(self.ok, r, 0.0).ravel()

    def fun(self, z):
        x = z * self.par.scale
        key = tuple(np.round(z, 14))
        if key not in self._cache:
            self._cache.clear()
            self._cache[key] = self.resid_of(self.sim([x])[0])
        return self._cache[key]

    def jac(self, z):
        x = z * self.par.scale
        h = 1e-4 * np.maximum(np.abs(z), 1.0)
        # step into the feasible side at a bound
        zu = self.par.upper / self.par.scale
        h = np.where(z + h > zu, -h, h)
        X = [x] + [(z + h[i] * np.eye(z.size)[i]) * self.par.scale for i in range(z.size)]
        Y = self.sim(X)
        r0 = self.resid_of(Y[0])
        return np.stack([(self.resid_of(Y[i + 1]) - r0) / h[i] for i in range(z.size)], axis=1)


def _covariance(r: np.ndarray, J: np.ndarray, ok: np.ndarray, p: int):
    """Standard errors and correlations from the Gauss-Newton covariance.

    The weighted residuals of the three signals have different noise levels (the
    weights are 1/std(signal), not 1/std(noise)), so each signal's residual
    variance is estimated from its own valid samples and its rows are
    re-weighted before ``cov = (J^T J)^-1``.  Degrees of freedom count only the
    samples that enter the cost.
    """
    T = ok.shape[0]
    r = r.reshape(T, 3)
    J = J.reshape(T, 3, p)
    n_valid = ok.sum(axis=0)
    dof_share = max(1.0 - p / max(int(n_valid.sum()), p + 1), 1e-3)
    Jw = np.zeros_like(J)
    for i in range(3):
        if n_valid[i] == 0:
            continue
        s2 = float(np.sum(r[ok[:, i], i] ** 2)) / (n_valid[i] * dof_share)
        if s2 > 0:
            Jw[:, i, :] = J[:, i, :] / np.sqrt(s2)
    Jw = Jw.reshape(T * 3, p)
    H = Jw.T @ Jw
    try:
        cov = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        nan = np.full(p, np.nan)
        return nan, np.full((p, p), np.nan), np.inf
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    d = np.where(se > 0, se, 1.0)
    return se, cov / np.outer(d, d), float(np.linalg.cond(H))


def fit_parameters(vehicle, effects: dict, names, t, steer, speed, y, mask=None, max_nfev: int = 60,
                   x0=None, segments=None, initial: str = "estimate", intersample: str = "foh") -> FitResult:
    """Estimate ``names`` by simulation-error minimisation.

    Parameters
    ----------
    vehicle : VehicleParams
        The model's vehicle (start values of its keys).
    effects : dict
        Name -> params of the model's effects.
    names : list of str
        Parameter names (vehicle keys or ``effect.param``).
    t, steer, speed : (T,) arrays
        Measured inputs (SI).
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate``.
    mask : (T,) bool array, optional
        Samples used in the cost (default all).
    max_nfev : int
        Most function evaluations of the search.
    x0 : sequence of float, optional
        Start values (default the model's).
    segments : list of (start, stop), optional
        Pieces simulated separately from matched initial states
        (:func:`vehicle_models.response.simulate_models`).
    initial : {"estimate", "steady", "zero"}
        How each piece's initial state is chosen (re-estimated for every
        variant the search tries; :func:`vehicle_models.response.simulate_models`).
    intersample : {"foh", "zoh"}
        How the inputs vary between samples (:func:`vehicle_models.response.simulate_models`).

    Returns
    -------
    FitResult

    Raises
    ------
    ArgumentError
        For a bad parameter name (argument ``names``).
    """
    par = Parameterisation(vehicle, effects, names)
    start = par.x0 if x0 is None else np.clip(np.asarray(x0, float), par.lower, par.upper)
    start = np.clip(start, par.lower + 1e-12, par.upper - 1e-12)
    obj = _Objective(par, np.asarray(t, float), np.asarray(steer, float), np.asarray(speed, float),
                     np.asarray(y, float), mask, segments, initial, intersample)
    y0 = obj.sim([start])[0]
    before = nrmse_per_signal(obj.y_meas, y0, obj.mask)
    res = least_squares(obj.fun, start / par.scale, jac=obj.jac,
                        bounds=(par.lower / par.scale, par.upper / par.scale), method="trf", max_nfev=max_nfev,
                        x_scale="jac")
    x = res.x * par.scale
    warnings = []
    se, corr, cond = _covariance(res.fun, res.jac / par.scale[None, :], obj.ok, x.size)
    if not np.all(np.isfinite(se)):
        warnings.append("the Jacobian is singular: at least one parameter has no effect on the outputs")
    elif cond > 1e12:
        warnings.append(f"the problem is ill-conditioned (condition number {cond:.1e}): the standard errors are "
                        "unreliable and some parameters are not identifiable from these data")
    for i in range(x.size):
        for j in range(i + 1, x.size):
            if np.isfinite(corr[i, j]) and abs(corr[i, j]) > 0.9:
                warnings.append(f"{par.names[i]} and {par.names[j]} are strongly correlated "
                                f"({corr[i, j]:+.2f}): the data hardly tell them apart")
    at_bound = par.at_bound(x)
    for n in at_bound:
        i = par.names.index(n)
        warnings.append(f"{n} ended on its search bound ({x[i]:g}, range {par.lower[i]:g} to {par.upper[i]:g}): "
                        "it is not a fitted value; the model may lack something else")
    yhat = obj.sim([x])[0]
    after = nrmse_per_signal(obj.y_meas, yhat, obj.mask)
    v_fit, _, effs = par.variant(x)
    return FitResult(names=par.names, initial=start, values_=x, std_errors_=se, correlation_=corr,
                     nrmse_before=before, nrmse_after=after, vehicle_=v_fit, effects_=effs,
                     n_evaluations=obj.n_eval, warnings=warnings, success=bool(res.success), message=str(res.message),
                     at_bound=at_bound)
