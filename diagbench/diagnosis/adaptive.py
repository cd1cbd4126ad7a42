"""The robust method's residual evaluation: adaptive thresholds from the model's own uncertainty.

Each residual of the paper (``Y1 = |r - r_hat(a_y observer)|`` ...) is kept,
with the same signature table, but it is compared with a threshold that
follows the estimate's uncertainty instead of a fixed number::

    limit_ij[k] = k_sigma_j * std_ij[k] + floor_j

``std_ij`` is the standard deviation of the residual ``y_j - y_hat_ij``
from observer ``i``'s extended Kalman filter (:class:`observers.ekf.EKFBank`):
its estimate's uncertainty plus sensor ``j``'s noise.  It grows where the
model is uncertain (at the tyre limit, in transients, where the pair is
weakly observable) because the filter propagates the uncertainty of the tyre
and inertia parameters.  ``floor_j`` is a small fixed margin (default a tenth
of the paper's threshold) for what neither covers (quantisation, latency).  A bit
is set after ``persistence`` consecutive samples above the limit.  ``k_sigma_j``
is sensor ``j``'s own value (``k_sigma_<sensor>``) when given, else ``k_sigma``.

Equivalently, a bit is set when the *score* ``z_ij = (|r_ij| - floor_j) / std_ij``
(:meth:`AdaptiveEvaluator.scores`) stays above ``k_sigma_j``: the score does
not depend on ``k_sigma``, so ``diagbench tune`` recommends ``k_sigma_<sensor>``
from a sweep's scores exactly as it recommends the paper's fixed thresholds.

Settings (``diagnosis: {method: robust, robust: {...}}``, units allowed):
:data:`ROBUST_FIELDS`.
"""
from __future__ import annotations

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.diagnosis.residuals import RESIDUALS, ResidualResult, residuals_against
from diagbench.core.schema import Field, read_mapping
from diagbench.core.signals import SENSORS

__all__ = ["ROBUST_FIELDS", "read_robust", "AdaptiveEvaluator"]


def _uncertainty(raw, where: str) -> dict:
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping vehicle parameter -> relative uncertainty, "
                          "e.g. {friction: 0.1}")
    out = {}
    for k, v in raw.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or not 0 <= v <= 1:
            raise ConfigError(f"{where}.{k}: expected a relative uncertainty between 0 and 1, got {v!r}")
        out[str(k)] = float(v)
    return out


def _densities(raw, where: str) -> list:
    try:
        q = [float(x) for x in raw]
    except (TypeError, ValueError):
        q = []
    if len(q) != 4 or not all(np.isfinite(x) and x >= 0 for x in q):
        raise ConfigError(f"{where}: expected 4 process-noise densities >= 0 (v_y, r, p, phi; SI per sqrt(s)), "
                          f"got {raw!r}")
    return q


def _count(raw, where: str) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int) or not 1 <= raw <= 1000:
        raise ConfigError(f"{where}: expected an integer between 1 and 1000 (ECU steps), got {raw!r}")
    return raw


def _flag(raw, where: str) -> bool:
    if not isinstance(raw, bool):
        raise ConfigError(f"{where}: expected true or false, got {raw!r}")
    return raw


def _policy(raw, where: str) -> str:
    if raw not in ("widen", "suspend", "extrapolate"):
        raise ConfigError(f"{where}: expected widen, suspend or extrapolate, got {raw!r}")
    return raw


def _density(raw, where: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not np.isfinite(raw) or raw < 0:
        raise ConfigError(f"{where}: expected a random-walk density >= 0 (SI per sqrt(s), e.g. 3.5e-4), got {raw!r}")
    return float(raw)


#: the robust method's settings
ROBUST_FIELDS = {
    "k_sigma": Field(default=4.0, minimum=1.0, maximum=20.0, doc="limit in standard deviations of residual"),
    "k_sigma_ay": Field(default=None, minimum=1.0, maximum=1000.0,
                        doc="k_sigma of the a_y residuals L1, L2 (default k_sigma; what `tune` recommends)"),
    "k_sigma_yaw_rate": Field(default=None, minimum=1.0, maximum=1000.0,
                              doc="k_sigma of the yaw-rate residuals Y1, Y2 (default k_sigma)"),
    "k_sigma_roll_rate": Field(default=None, minimum=1.0, maximum=1000.0,
                               doc="k_sigma of the roll-rate residuals R1, R2 (default k_sigma)"),
    "persistence": Field(None, default=3, convert=_count, doc="ECU samples a residual must stay above its limit"),
    "floor_ay": Field("acceleration", default=0.12, minimum=0.0, doc="fixed margin of the a_y residuals"),
    "floor_yaw_rate": Field("angular_rate", default=0.007, minimum=0.0, doc="fixed margin of the yaw-rate residuals"),
    "floor_roll_rate": Field("angular_rate", default=0.007, minimum=0.0,
                             doc="fixed margin of the roll-rate residuals"),
    "uncertainty": Field(None, default=None, convert=_uncertainty,
                         doc="vehicle parameter -> relative 1-sigma uncertainty the filters carry"),
    "model_error_time": Field("time", default=0.1, positive=True, doc="correlation time of the model error"),
    "process_noise": Field(None, default=None, convert=_densities, doc="white process-noise densities"),
    "use_model_error": Field(None, default=None, convert=_flag,
                             doc="limits from the vehicle's measured model_error when it has one (default true)"),
    "beyond_calibration": Field(None, default=None, convert=_policy,
                                doc="beyond the |a_y| the model error covers: add the default parameter uncertainty "
                                    "(widen, default), take no decision on logs (suspend), or use the nearest "
                                    "band's error alone (extrapolate)"),
    "real_driving": Field(None, default=None, convert=_flag,
                          doc="estimate a steer zero offset and the road's bank online, a_x from the speed "
                              "(default: true in `diagnose` on logs, false in simulation)"),
    "steer_offset_std": Field("angle", default=None, minimum=0.0, doc="prior 1-sigma of the steer zero offset"),
    "steer_offset_drift": Field(None, default=None, convert=_density,
                                doc="random walk of the steer offset [rad/sqrt(s)]"),
    "bank_std": Field("acceleration", default=None, minimum=0.0,
                      doc="prior 1-sigma of the road's lateral gravity component g sin(bank)"),
    "bank_drift": Field(None, default=None, convert=_density,
                        doc="random walk of the road's lateral gravity [m/s^2/sqrt(s)]"),
}


def read_robust(data, where: str = "diagnosis.robust") -> dict:
    """Validated robust-method settings (SI) from a scenario's ``diagnosis.robust`` mapping.

    Parameters
    ----------
    data : mapping or None
        Keys of :data:`ROBUST_FIELDS`; ``None`` = all defaults.
    where : str
        Location for error messages.

    Returns
    -------
    dict
        Every key of :data:`ROBUST_FIELDS`; ``uncertainty`` and
        ``process_noise`` are dropped when not given (the filter's defaults).

    Raises
    ------
    ConfigError
        Unknown key, bad unit or value.
    """
    cfg = read_mapping(data, ROBUST_FIELDS, where)
    return {k: v for k, v in cfg.items() if v is not None}


class AdaptiveEvaluator:
    """Residuals against limits from each estimate's standard deviation (module docstring).

    Parameters
    ----------
    thresholds : dict
        sensor -> the paper's threshold [SI] (kept for :meth:`ResidualResult.margin`
        and the report; the bits use the adaptive limits).
    persistence : int
        Consecutive samples above the limit before a bit is set.
    settings : dict
        :func:`read_robust` output (``k_sigma``, ``floor_*``).
    """

    name = "adaptive"

    def __init__(self, thresholds: dict, persistence: int, settings: dict):
        self.thresholds = {s: float(thresholds[s]) for s in SENSORS}
        self.persistence = int(persistence)
        cfg = {**read_robust(None), **dict(settings or {})}
        self.k_sigma = float(cfg["k_sigma"])
        self.k = {s: float(cfg[f"k_sigma_{s}"]) if cfg.get(f"k_sigma_{s}") is not None else self.k_sigma
                  for s in SENSORS}
        self.floor = {s: float(cfg[f"floor_{s}"]) for s in SENSORS}

    def limits(self, std: np.ndarray) -> dict:
        """Adaptive limit of each residual, name -> (n, T) [SI].

        Parameters
        ----------
        std : ndarray (n, T, 3, 3)
            Standard deviation of each residual ``[run, step, observer, output]``.

        Returns
        -------
        dict name -> ndarray (n, T)
        """
        idx = {s: i for i, s in enumerate(SENSORS)}
        out = {}
        for name, (sensor, observer) in RESIDUALS.items():
            j, i = idx[sensor], idx[observer]
            out[name] = self.k[sensor] * std[..., i, j] + self.floor[sensor]
        return out

    def scores(self, values: dict, std: np.ndarray) -> dict:
        """Each residual in standard deviations above its floor: ``(|r| - floor) / std``.

        A residual is above its adaptive limit exactly when its score is above
        its sensor's ``k_sigma`` (``std > 0``), so the scores answer every
        ``k_sigma`` at once (``diagbench tune``).

        Parameters
        ----------
        values : dict name -> ndarray (n, T)
            Residual values ``|r|`` [SI] (:attr:`ResidualResult.values`).
        std : ndarray (n, T, 3, 3)
            Standard deviation of each residual ``[run, step, observer, output]``.

        Returns
        -------
        dict name -> ndarray (n, T)
            Dimensionless scores.
        """
        idx = {s: i for i, s in enumerate(SENSORS)}
        out = {}
        tiny = np.finfo(float).tiny
        for name, (sensor, observer) in RESIDUALS.items():
            j, i = idx[sensor], idx[observer]
            out[name] = (values[name] - self.floor[sensor]) / np.maximum(std[..., i, j], tiny)
        return out

    def evaluate(self, measured: np.ndarray, estimates: np.ndarray, std: np.ndarray | None = None) -> ResidualResult:
        """Evaluate residuals against the adaptive limits.

        Parameters
        ----------
        measured : (n, T, 3) array
            Sensor values in :data:`SENSORS` order.
        estimates : (n, T, 3, 3) array
            ``estimates[..., i, j]``: observer driven by sensor i, estimate of output j.
        std : (n, T, 3, 3) array
            The residuals' standard deviation (required; :meth:`observers.ekf.EKFBank.run`).

        Returns
        -------
        ResidualResult
            With ``limits`` (name -> (n, T)) set.

        Raises
        ------
        ConfigError
            Without ``std`` (the paper's observers give none).
        """
        if std is None:
            raise ConfigError("diagnosis.method robust: the adaptive evaluator needs the estimates' standard "
                              "deviation (the EKF bank); the paper's observers give none")
        return residuals_against(measured, estimates, self.limits(std), self.persistence, self.thresholds,
                                 time_varying=True)
