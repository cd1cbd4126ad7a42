"""What a simulated batch produced (:class:`BatchResult`): its signals, residuals and metrics, and the views of them.

:func:`~diagbench.simulation.pipeline.simulate` builds one; :meth:`BatchResult.reevaluate`
re-runs only the residual evaluation on it.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from diagbench.diagnosis.methods import evaluate
from diagbench.diagnosis.metrics import run_metrics
from diagbench.diagnosis.residuals import ResidualResult
from diagbench.core.signals import SENSORS

__all__ = ["BatchResult", "batch_metrics"]


@dataclass
class BatchResult:
    """Everything one batch produced; arrays are (n_runs, n_ecu_steps, ...).

    Parameters
    ----------
    scenario : Scenario
        The scenario that was run (its ``diagnosis`` is the one evaluated).
    t : (T,) array
        ECU times [s].
    steer, speed : (n, T) arrays
        Measured road-wheel angle [rad] and speed [m/s] the observers used.
    true : dict
        Plant signals at the CG (:data:`~diagbench.simulation.pipeline.TRUE_SIGNALS`), (n, T) each.
    measured : dict
        Sensor readings with noise and faults, ``ay, yaw_rate, roll_rate`` (n, T).
    estimates : (n, T, 3, 3) array
        ``[run, step, observer, output]`` (both in :data:`~diagbench.core.signals.SENSORS` order).
    residuals : ResidualResult
        Residual values, bits, sums and decisions.
    fault_active : (n, T) bool array
        True where an injected fault acts.
    faults : list of Fault
        The injected faults.
    metrics : list of dict
        One per run (:func:`diagbench.diagnosis.metrics.run_metrics`).
    position : dict
        ``X, Y, yaw`` of the plant (n, T).
    linear : dict or None
        The observers' linear model replayed on the same inputs (``with_linear=True``).
    observers : dict
        The observer bank that ran: ``speed_range`` [m/s] and, per sensor,
        ``poles`` and ``low_speed_kalman_below`` (the speed [m/s] below which
        its gain is the steady-state Kalman gain, None if never); for the
        robust method the EKF bank's ``kind`` and noise settings.
    std : (n, T, 3, 3) array or None
        The estimates' standard deviation (robust method), None for the paper's.

    Examples
    --------
    >>> import diagbench as db                                     # doctest: +SKIP
    >>> res = db.simulate(db.load_scenario("fault_scenarios/paper_dlc_100kmh.yaml"), n_runs=20)  # doctest: +SKIP
    >>> strict = res.reevaluate(thresholds={"yaw_rate": "6 deg/s"})  # doctest: +SKIP
    >>> sum(row["false_alarm"] for row in strict.table())           # doctest: +SKIP
    """

    scenario: object
    t: np.ndarray
    steer: np.ndarray
    speed: np.ndarray
    true: dict
    measured: dict
    estimates: np.ndarray
    residuals: ResidualResult
    fault_active: np.ndarray
    faults: list
    metrics: list
    position: dict = field(default_factory=dict)
    linear: dict | None = None
    observers: dict = field(default_factory=dict)
    std: np.ndarray | None = None

    @property
    def n_runs(self) -> int:
        """Number of runs in the batch."""
        return self.steer.shape[0]

    def measured_array(self) -> np.ndarray:
        """The sensor readings as one (n, T, 3) array in :data:`~diagbench.core.signals.SENSORS` order."""
        return np.stack([self.measured[s] for s in SENSORS], axis=-1)

    def reevaluate(self, thresholds=None, evaluator=None, persistence=None) -> "BatchResult":
        """Re-run only the residual evaluation on the stored estimates (no simulation).

        Parameters
        ----------
        thresholds : mapping, optional
            Sensor -> threshold, SI numbers or quantities (``"6 deg/s"``); sensors
            not named keep the scenario's value.
        evaluator : str or object, optional
            A registered evaluator name (:data:`diagbench.diagnosis.methods.NAMED_EVALUATORS`)
            or an object with ``evaluate(measured, estimates) -> ResidualResult``;
            default the scenario's.
        persistence : int, optional
            ECU steps a residual must hold before its bit is set (named evaluators).

        Returns
        -------
        BatchResult
            A new result with the new residuals, metrics and ``scenario.diagnosis``;
            the simulated signals are shared with this one.

        Raises
        ------
        ArgumentError
            For an unknown sensor, a bad threshold or persistence.
        """
        sc = self.scenario.replace(thresholds=thresholds, persistence=persistence,
                                   evaluator=evaluator if isinstance(evaluator, str) else None)
        if evaluator is not None and not isinstance(evaluator, str):
            res = evaluator.evaluate(self.measured_array(), self.estimates)
        else:
            res = evaluate(sc.diagnosis, self.measured_array(), self.estimates, self.std)
        return dataclasses.replace(self, scenario=sc, residuals=res,
                                   metrics=batch_metrics(self.t, res, self.faults, self.fault_active, self.true))

    def table(self):
        """One row per run: its inputs and its metrics.

        Returns
        -------
        list of dict, or pandas.DataFrame if pandas is installed
            Keys: ``run, scenario, maneuver, speed`` [m/s], ``seed`` (of the
            batch; run ``i`` draws from its ``i``-th spawned generator),
            ``faults`` (text, SI), ``fault_sensor, fault_kind, fault_magnitude,
            fault_start`` (the first fault; None without), ``threshold_ay, threshold_yaw_rate,
            threshold_roll_rate`` (SI), ``n_alarms, first_alarm_time,
            detection_delay`` [s], ``isolated_sensor, isolation_correct,
            false_alarm, max_lateral_accel`` [m/s^2] and ``peak_margin_<residual>``
            (peak residual / threshold) for L1, L2, Y1, Y2, R1, R2.
        """
        sc = self.scenario
        margins = self.residuals.margin()
        faults = "; ".join(_fault_text(f) for f in self.faults) or "none"
        first = self.faults[0] if self.faults else None
        rows = []
        for i, m in enumerate(self.metrics):
            row = {"run": i, "scenario": sc.name, "maneuver": sc.maneuver.kind,
                   "speed": float(self.speed[i, 0]), "seed": sc.seed, "faults": faults,
                   "fault_sensor": first.sensor if first else None, "fault_kind": first.kind if first else None,
                   "fault_magnitude": first.magnitude if first else None,
                   "fault_start": first.start if first else None}
            row.update({f"threshold_{s}": float(sc.diagnosis.thresholds[s]) for s in SENSORS})
            row.update({"n_alarms": len(m["alarms"]), "first_alarm_time": m["first_alarm_time"],
                        "detection_delay": m["detection_delay"], "isolated_sensor": m["isolated_sensor"],
                        "isolation_correct": m["isolation_correct"], "false_alarm": m["false_alarm"],
                        "max_lateral_accel": m["max_lateral_accel"]})
            row.update({f"peak_margin_{k}": float(np.max(v[i])) for k, v in margins.items()})
            rows.append(row)
        try:
            import pandas as pd
        except ImportError:
            return rows
        return pd.DataFrame(rows)

    def run_signals(self, i: int = 0) -> dict:
        """All time series of run ``i`` as a flat mapping name -> (T,) (for CSV).

        Parameters
        ----------
        i : int
            The run, ``0 <= i < n_runs`` (negative counts from the end).

        Returns
        -------
        dict

        Raises
        ------
        ArgumentError
            ``i`` is not an integer index of a run.
        """
        from diagbench.core.errors import ArgumentError

        n = self.n_runs
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)) or not -n <= i < n:
            raise ArgumentError("i", f"expected the index of a run, 0 to {n - 1}, got {i!r:.60}")
        out = {"time": self.t, "steer": self.steer[i], "speed": self.speed[i]}
        for k in ("X", "Y", "yaw"):
            if k in self.position:
                out[k] = self.position[k][i]
        for k, v in self.true.items():
            out[f"true_{k}"] = v[i]
        if self.linear is not None:
            for k, v in self.linear.items():
                out[f"linear_{k}"] = v[i]
        for s in SENSORS:
            out[f"meas_{s}"] = self.measured[s][i]
        for a, obs in enumerate(SENSORS):
            for b, s in enumerate(SENSORS):
                if a != b:
                    out[f"est_{s}_by_{obs}"] = self.estimates[i, :, a, b]
        for k, v in self.residuals.values.items():
            out[f"res_{k}"] = v[i]
        for k, v in self.residuals.bits.items():
            out[f"bit_{k}"] = v[i]
        for k, v in self.residuals.sums.items():
            out[f"sum_{k}"] = v[i]
        out["decision"] = self.residuals.decision[i]
        out["fault_active"] = self.fault_active[i].astype(int)
        return out


def _fault_text(f) -> str:
    mag = "" if f.magnitude is None else f" {f.magnitude:.4g}"
    end = "" if f.end is None else f" to {f.end:g} s"
    return f"{f.kind}{mag} on {f.sensor} from {f.start:g} s{end}"


def batch_metrics(t, res: ResidualResult, faults, active, true) -> list:
    """The metrics of every run of a batch (:func:`~diagbench.diagnosis.metrics.run_metrics`).

    Parameters
    ----------
    t : (T,) array
        ECU times [s].
    res : ResidualResult
        The batch's residuals (decisions and sums (n, T)).
    faults : list of Fault
        The injected faults.
    active : (n, T) bool array
        True where an injected fault acts.
    true : dict
        Plant signals at the CG, (n, T) each (``ay`` gives the peak lateral acceleration).

    Returns
    -------
    list of dict
        One per run.
    """
    return [run_metrics(t, res.decision[i], {s: res.sums[s][i] for s in SENSORS}, faults, active[i],
                        float(np.max(np.abs(true["ay"][i])))) for i in range(res.decision.shape[0])]
