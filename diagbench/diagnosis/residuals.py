"""Residuals, the fault signature table (paper Table 2) and the isolation decision.

Residual bits, exactly as in the paper (threshold ``thr_s`` of sensor ``s``)::

    Y1 = |yaw_rate - yaw_rate_hat(ay observer)|        > thr_yaw_rate
    Y2 = |yaw_rate - yaw_rate_hat(roll_rate observer)| > thr_yaw_rate
    L1 = |ay - ay_hat(yaw_rate observer)|              > thr_ay
    L2 = |ay - ay_hat(roll_rate observer)|             > thr_ay
    R1 = |roll_rate - roll_rate_hat(ay observer)|      > thr_roll_rate
    R2 = |roll_rate - roll_rate_hat(yaw_rate observer)|> thr_roll_rate

The signature table is plain data (:data:`SIGNATURE_TABLE`): a row names the
faulty sensor and the residual sum each sensor must show (``2`` or ``"X"`` =
0 or 1).  The decision at each ECU step is ``none`` when no residual fires,
the sensor of the single matching row, or ``unknown`` when residuals fire and
no row (or more than one) matches.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.signals import SENSORS

__all__ = [
    "SENSORS",
    "RESIDUALS",
    "SIGNATURE_TABLE",
    "DECISIONS",
    "ThresholdEvaluator",
    "ResidualResult",
    "signature_matches",
    "residual_values",
    "residuals_against",
    "persistent",
]

#: residual name -> (measured sensor, observer whose estimate it is compared with)
RESIDUALS = {
    "L1": ("ay", "yaw_rate"),
    "L2": ("ay", "roll_rate"),
    "Y1": ("yaw_rate", "ay"),
    "Y2": ("yaw_rate", "roll_rate"),
    "R1": ("roll_rate", "ay"),
    "R2": ("roll_rate", "yaw_rate"),
}
#: the sum of each sensor's residual pair
SUMS = {"ay": ("L1", "L2"), "yaw_rate": ("Y1", "Y2"), "roll_rate": ("R1", "R2")}
#: paper Table 2 as data: 'X' is "0 or 1"
SIGNATURE_TABLE = (
    {"faulty_sensor": "yaw_rate", "sums": {"yaw_rate": 2, "roll_rate": "X", "ay": "X"}},
    {"faulty_sensor": "roll_rate", "sums": {"yaw_rate": "X", "roll_rate": 2, "ay": "X"}},
    {"faulty_sensor": "ay", "sums": {"yaw_rate": "X", "roll_rate": "X", "ay": 2}},
)
#: decision codes
DECISIONS = ("none", "ay", "yaw_rate", "roll_rate", "unknown")


def _row_matches(row: dict, sums: dict) -> np.ndarray:
    ok = None
    for s, want in row["sums"].items():
        got = sums[s]
        m = (got <= 1) if want == "X" else (got == want)
        ok = m if ok is None else ok & m
    return ok


def signature_matches(sums: dict, table=SIGNATURE_TABLE) -> np.ndarray:
    """Decision codes (indices into :data:`DECISIONS`) for residual sums.

    Parameters
    ----------
    sums : dict sensor -> array_like of int
        Residual sum (0, 1 or 2) of each sensor of the table, arrays of one
        shape (any), e.g. :attr:`ResidualResult.sums`.
    table : sequence of dict
        Signature rows ``{"faulty_sensor": s, "sums": {sensor: 2 or "X"}}``
        (``"X"`` = 0 or 1); default :data:`SIGNATURE_TABLE`.

    Returns
    -------
    ndarray of int
        Same shape as the sums: 0 (``none``) where no residual fired, the
        index of the faulty sensor of the single matching row, else the index
        of ``unknown``.

    Examples
    --------
    >>> codes = signature_matches({"ay": np.array([0, 1, 0]), "yaw_rate": np.array([0, 2, 2]),
    ...                            "roll_rate": np.array([0, 1, 2])})
    >>> [DECISIONS[c] for c in codes]
    ['none', 'yaw_rate', 'unknown']
    """
    any_fired = sum(np.asarray(v) for v in sums.values()) > 0
    n_match = np.zeros(np.shape(any_fired), dtype=int)
    code = np.zeros(np.shape(any_fired), dtype=int)
    for row in table:
        m = _row_matches(row, sums)
        n_match += m
        code = np.where(m, DECISIONS.index(row["faulty_sensor"]), code)
    return np.where(~any_fired, 0, np.where(n_match == 1, code, DECISIONS.index("unknown")))


@dataclass
class ResidualResult:
    """Residual values, bits, sums and decisions for a batch of ``n`` runs of ``T`` ECU steps.

    Parameters
    ----------
    values : dict name -> ndarray (n, T)
        Absolute residual of each name of :data:`RESIDUALS`, in the measured
        sensor's SI unit (m/s^2 or rad/s).
    bits : dict name -> ndarray (n, T) of int
        Residual bit 0/1 (after persistence).
    sums : dict sensor -> ndarray (n, T) of int
        Sum 0..2 of each sensor's residual pair (:data:`SUMS`).
    decision : ndarray (n, T) of int
        Decision codes, indices into :data:`DECISIONS`.
    thresholds : dict sensor -> float
        Thresholds used, in SI; needed by :meth:`margin`.
    limits : dict name -> ndarray (n, T), optional
        Time-varying limit of each residual [SI] (the robust method's adaptive
        thresholds); None for fixed thresholds.
    """

    values: dict  # name -> (n, T) absolute residual
    bits: dict  # name -> (n, T) int 0/1
    sums: dict  # sensor -> (n, T) int 0..2
    decision: np.ndarray  # (n, T) codes into DECISIONS
    thresholds: dict = field(default_factory=dict)
    limits: dict | None = None

    def margin(self) -> dict:
        """Residual / its limit, per residual (1.0 = on the threshold or adaptive limit).

        Returns
        -------
        dict name -> ndarray (n, T)
            Dimensionless; needs :attr:`thresholds` for every sensor, or :attr:`limits`.
        """
        if self.limits is not None:
            return {k: v / self.limits[k] for k, v in self.values.items()}
        return {k: v / self.thresholds[RESIDUALS[k][0]] for k, v in self.values.items()}


class ThresholdEvaluator:
    """The paper's evaluator: fixed thresholds, optional persistence.

    Parameters
    ----------
    thresholds : dict
        sensor -> threshold in SI (m/s^2 or rad/s).
    persistence : int
        A residual bit is set only after the raw comparison held for this
        many consecutive ECU steps (1 = the paper: no debouncing).
    """

    name = "threshold"

    def __init__(self, thresholds: dict, persistence: int = 1):
        missing = [s for s in SENSORS if s not in thresholds]
        if missing:
            raise ConfigError(f"diagnosis.thresholds: missing {missing}")
        if int(persistence) < 1:
            raise ConfigError("diagnosis.persistence: must be an integer >= 1")
        self.thresholds = {s: float(thresholds[s]) for s in SENSORS}
        self.persistence = int(persistence)

    def to_dict(self) -> dict:
        """The evaluator as a plain mapping.

        Returns
        -------
        dict
            ``{kind, thresholds, persistence}``, thresholds in SI.
        """
        return {"kind": self.name, "thresholds": dict(self.thresholds), "persistence": self.persistence}

    def evaluate(self, measured: np.ndarray, estimates: np.ndarray, std: np.ndarray | None = None) -> ResidualResult:
        """Evaluate residuals.

        Parameters
        ----------
        measured : (n, T, 3) array
            Sensor values in :data:`SENSORS` order.
        estimates : (n, T, 3, 3) array
            ``estimates[..., i, j]``: observer driven by sensor i, estimate of output j.
        std : (n, T, 3, 3) array, optional
            Unused (fixed thresholds need no standard deviation).

        Returns
        -------
        ResidualResult
            Values, bits, sums and decisions, each (n, T).
        """
        limits = {name: self.thresholds[sensor] for name, (sensor, _) in RESIDUALS.items()}
        return residuals_against(measured, estimates, limits, self.persistence, self.thresholds)

    def scores(self, values: dict, std: np.ndarray | None = None) -> dict:
        """Each residual's score: its value ``|r|``, above a sensor's threshold exactly when the raw bit is set.

        Parameters
        ----------
        values : dict name -> ndarray (n, T)
            Residual values [SI] (:func:`residual_values`).
        std : ndarray, optional
            Unused.

        Returns
        -------
        dict name -> ndarray (n, T)
            ``values`` (the same arrays).
        """
        return dict(values)


def residuals_against(measured: np.ndarray, estimates: np.ndarray, limits: dict, persistence: int,
                      thresholds: dict, time_varying: bool = False) -> ResidualResult:
    """Residual values, bits (after persistence), sums and decisions against given limits.

    Parameters
    ----------
    measured : (n, T, 3) array
        Sensor values in :data:`SENSORS` order.
    estimates : (n, T, 3, 3) array
        ``estimates[..., i, j]``: observer driven by sensor i, estimate of output j.
    limits : dict name -> float or (n, T) array
        The limit of each residual of :data:`RESIDUALS` [SI].
    persistence : int
        Consecutive samples above the limit before a bit is set.
    thresholds : dict sensor -> float
        The thresholds to record in the result.
    time_varying : bool
        Record ``limits`` in :attr:`ResidualResult.limits` (adaptive limits).

    Returns
    -------
    ResidualResult
    """
    values = residual_values(measured, estimates)
    bits = {name: persistent((r > limits[name]).astype(np.int32), persistence, fill=0) for name, r in values.items()}
    sums = {s: bits[a] + bits[b] for s, (a, b) in SUMS.items()}
    return ResidualResult(values, bits, sums, signature_matches(sums), dict(thresholds),
                          limits=dict(limits) if time_varying else None)


def residual_values(measured: np.ndarray, estimates: np.ndarray) -> dict:
    """The absolute residual of each name of :data:`RESIDUALS`.

    Parameters
    ----------
    measured : (n, T, 3) array
        Sensor values in :data:`SENSORS` order.
    estimates : (n, T, 3, 3) array
        ``estimates[..., i, j]``: observer driven by sensor i, estimate of output j.

    Returns
    -------
    dict name -> ndarray (n, T)
        ``|measured sensor - its estimate by the other observer|`` [SI].
    """
    idx = {s: i for i, s in enumerate(SENSORS)}
    return {name: np.abs(measured[..., idx[sensor]] - estimates[..., idx[observer], idx[sensor]])
            for name, (sensor, observer) in RESIDUALS.items()}


def persistent(x: np.ndarray, k: int, fill=-np.inf) -> np.ndarray:
    """Persistence over ``k`` ECU steps: the smallest of the last ``k`` samples along axis 1.

    A residual bit with persistence ``k`` is set where the raw bits (0/1) were 1
    for ``k`` consecutive steps, ``persistent(raw, k, fill=0)``; it is set at a
    fixed threshold exactly where ``persistent(values, k)`` exceeds the threshold
    (what a sweep keeps to answer every threshold, :mod:`~diagbench.studies.batches`).

    Parameters
    ----------
    x : (n, T) array
    k : int
        Consecutive samples (1 = no persistence: ``x`` itself).
    fill : scalar
        The value of the first ``k - 1`` samples, which have fewer than ``k`` behind them.

    Returns
    -------
    (n, T) array
        Of the dtype of ``x``.
    """
    if k <= 1:
        return x
    w = np.full_like(x, fill)
    if k <= x.shape[1]:
        w[:, k - 1:] = np.lib.stride_tricks.sliding_window_view(x, k, axis=1).min(axis=-1)
    return w
