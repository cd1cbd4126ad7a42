"""Batch-first simulation of a scenario: plant -> sensors -> faults -> ECU diagnosis.

``simulate(scenario, n_runs)`` steps ``n_runs`` independent runs at once (a
leading batch axis everywhere); a single run is a batch of one.  Run ``i``
draws its noise from ``SeedSequence(seed).spawn(n)[i]``, so its result does not
depend on the batch size.

The diagnosis never acts on the vehicle, so the pipeline is one-directional:
the plant (with driver and steering actuator, at ``plant.rate``) runs first;
its true signals are sampled at the ECU rate, passed through the sensor models
and the injected faults, and then the observer bank and the residual evaluator
run over the ECU steps.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from vehicle_models.actuators import SteeringActuator
from vehicle_models.effects import EffectChain
from vehicle_models.integrate import run_plant
from vehicle_models.plant import LinearPlant, NonlinearPlant
from vehicle_models.response import CG_SIGNALS, simulate_models
from observers.bank import ObserverBank

from diagbench.diagnosis.methods import evaluate, run_diagnosis
from diagbench.simulation.driver import PathFollower
from diagbench.core.errors import ConfigError
from diagbench.simulation.faults import fault_active_mask
from diagbench.diagnosis.metrics import run_metrics
from diagbench.diagnosis.residuals import RESIDUALS, ResidualResult
from diagbench.core.signals import SENSORS
from diagbench.simulation.sensors import SensorBank, run_generators

__all__ = ["BatchResult", "simulate", "simulate_plant", "preflight", "TRUE_SIGNALS"]

#: plant signals recorded at the ECU rate (all SI)
TRUE_SIGNALS = ("ay", "yaw_rate", "roll_rate", "roll", "vy", "beta", "slip_front", "slip_rear",
                "force_front", "force_rear", "force_front_linear", "force_rear_linear")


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
        Plant signals at the CG (:data:`TRUE_SIGNALS`), (n, T) each.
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
                                   metrics=_metrics(self.t, res, self.faults, self.fault_active, self.true))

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


def _make_plant(model: str, vehicle, chain: EffectChain):
    sigma = chain.relaxation_length
    if model == "nonlinear":
        return NonlinearPlant(vehicle, relaxation_length=sigma if sigma > 0 else None)
    if sigma > 0:
        raise ConfigError("effects.tire_relaxation: needs plant.model 'nonlinear' in a scenario")
    return LinearPlant(vehicle)


def simulate_plant(scenario, n_runs: int = 1, record_every: int | None = None, model: str | None = None,
                   vehicles=None):
    """Closed-loop plant + driver + steering actuator + the vehicle's steer-path effects.

    Parameters
    ----------
    scenario : Scenario
    n_runs : int
        Batch size (the plant is deterministic: the runs are identical).
    record_every : int, optional
        Record every this many plant steps; default the ECU period.
    model : {'nonlinear', 'linear'}, optional
        Plant model; default the scenario's ``plant.model``.
    vehicles : sequence of VehicleParams, optional
        One plant vehicle per run (a study's parameter spread; ``n_runs`` is
        then their number); the driver and the actuator keep the scenario's
        vehicle.  Default: the scenario's vehicle for every run.

    Returns
    -------
    t_rec : (R,) array
        Recorded times [s].
    rec : dict
        Recorded signals (n, R): the plant outputs, ``X, Y, yaw``, ``steer``
        (the actuator's road-wheel angle, what a steer sensor reads) and ``speed``.
    steer_plant : (n, N) array
        The actuator's road-wheel angle at every plant step.
    speed_plant : (N,) array
        The speed at every plant step (to replay a linear model with the same inputs).
    """
    v, man = scenario.vehicle, scenario.maneuver
    chain = EffectChain.of(v)
    dt = 1.0 / scenario.plant_rate
    ratio = record_every or int(round(scenario.plant_rate / scenario.diagnosis.ecu_rate))
    n_steps = int(round(scenario.duration / dt))
    t_plant = np.arange(n_steps + 1) * dt
    speed = np.broadcast_to(np.asarray(man.speed(t_plant), dtype=float), (n_steps + 1,))
    if vehicles:
        n_runs = len(vehicles)
    plant_vehicle = [chain.vehicle(x) for x in vehicles] if vehicles else chain.vehicle(v)
    plant = _make_plant(model or scenario.plant_model, plant_vehicle, chain)
    act = SteeringActuator(v.steering, dt, n_runs)
    act.reset(0.0)
    path = chain.steer_stream(dt, n_runs)
    x = plant.x0(n_runs)
    steer_plant = np.empty((n_runs, n_steps + 1))
    si = plant.state_names
    iX, iY, iyaw = si.index("X"), si.index("Y"), si.index("yaw")
    rec_idx = np.arange(0, n_steps + 1, ratio)
    signals = TRUE_SIGNALS + ("X", "Y", "yaw", "yaw_acc", "roll_acc")
    if man.closed_loop:
        driver_every = max(1, int(round(scenario.plant_rate / scenario.driver.rate)))
        driver = PathFollower(man.path, scenario.driver, v.wheelbase, v.understeer_gradient, dt * driver_every,
                              n_runs)
        driver.reset()
        x[:, iX], x[:, iY], x[:, iyaw] = man.path.X[0], man.path.Y[0], man.path.heading[0]

        def command(k, t, xk):  # called every driver_every plant steps; the command is held in between
            return driver.command(t, xk[:, iX], xk[:, iY], xk[:, iyaw], np.full(n_runs, speed[k]))
    else:
        driver_every = 1
        command = np.broadcast_to(np.asarray(man.steer(t_plant), dtype=float), (n_runs, n_steps + 1))
    # the actuator and the steer path run inside the plant loop (compiled with numba: Python is called
    # only by the driver)
    t_rec, rec = run_plant(plant, t_plant, speed, command, x0=x, record=rec_idx, signals=signals, actuator=act,
                           steer_path=path, every=driver_every, actuator_angle=steer_plant)
    rec["steer"] = steer_plant[:, rec_idx]
    rec["speed"] = np.broadcast_to(speed[rec_idx], (n_runs, rec_idx.size)).copy()
    return t_rec, rec, steer_plant, speed


def replay_linear(scenario, steer_plant: np.ndarray, speed_plant: np.ndarray, record_every: int) -> dict:
    """The linear model the observers use, driven open loop by the plant's measured steer and speed.

    Parameters
    ----------
    scenario : Scenario
    steer_plant : (n, N) array
        The actuator's road-wheel angle at every plant step.
    speed_plant : (N,) array
        Speed at every plant step [m/s].
    record_every : int
        Plant steps per recorded sample.

    Returns
    -------
    dict
        ``ay, yaw_rate, roll_rate`` -> (n, R) arrays: the vehicle's linear
        *vehicle* effects (dead time, lag, relaxation, parameter changes) but
        not its measurement chain, so that it compares with ``result.true``.
    """
    chain = EffectChain.of(scenario.vehicle).vehicle_part().linear_part()
    n, N = steer_plant.shape
    t = np.arange(N) / scenario.plant_rate
    idx = np.arange(0, N, record_every)
    rec = {k: np.empty((n, idx.size)) for k in SENSORS}
    for i in range(n):
        # the plant loop holds each step's input: so does the linear model beside it
        y = simulate_models([(scenario.vehicle, chain)], t, steer_plant[i], speed_plant, intersample="zoh")[0]
        for j, k in enumerate(SENSORS):
            rec[k][i] = y[idx, j]
    return rec


def sensor_frame_signals(vehicle, rec: dict, dt: float | None = None) -> dict:
    """What the sensors see: the CG signals plus the vehicle's measurement-chain effects.

    Parameters
    ----------
    vehicle : VehicleParams
    rec : dict
        Recorded ``ay, yaw_rate, roll_rate, roll, yaw_acc, roll_acc`` (n, R).
    dt : float, optional
        Recording step [s] (needed for sensor latencies, ``sensor_delay``).

    Returns
    -------
    dict
        ``ay, yaw_rate, roll_rate`` -> (n, R) (the true CG signals without such effects).
    """
    from vehicle_models.effects.chain import input_signals  # steer, speed, ax: the inputs the effects may use
    sig = EffectChain.of(vehicle).sensor_signals({**{k: rec[k] for k in CG_SIGNALS},
                                                  **input_signals(rec.get("steer"), rec.get("speed"), dt)},
                                                 dt=dt, causal=True)
    return {s: sig[s] for s in SENSORS}


def _fault_text(f) -> str:
    mag = "" if f.magnitude is None else f" {f.magnitude:.4g}"
    end = "" if f.end is None else f" to {f.end:g} s"
    return f"{f.kind}{mag} on {f.sensor} from {f.start:g} s{end}"


def _metrics(t, res: ResidualResult, faults, active, true) -> list:
    return [run_metrics(t, res.decision[i], {s: res.sums[s][i] for s in SENSORS}, faults, active[i],
                        float(np.max(np.abs(true["ay"][i])))) for i in range(res.decision.shape[0])]


def preflight(scenario) -> ObserverBank:
    """Everything :func:`simulate` would refuse, checked without simulating (``diagbench check``).

    The steer-path and sensor effects must be causal, the plant model must
    carry the effects, the speed must stay above the model's minimum, and the
    observer bank is designed over exactly the speed range the manoeuvre will
    reach (observability at every grid speed, stable interpolation between).

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    ObserverBank
        The bank the run will use.

    Raises
    ------
    ConfigError, ObservabilityError
        What the run would raise, before any simulation.
    """
    from vehicle_models.linear import MIN_SPEED

    v = scenario.vehicle
    chain = EffectChain.of(v)
    dt = 1.0 / scenario.plant_rate
    chain.steer_stream(dt, 1)  # a negative dead time is refused here
    for k, d in chain.sensor_delays.items():
        if d < 0:
            raise ConfigError(f"effects.sensor_delay.{k}: a negative latency ({d:g} s) describes a logging artefact "
                              "of a measurement; it cannot be simulated in a scenario")
    _make_plant(scenario.plant_model, chain.vehicle(v), chain)
    t = np.arange(int(round(scenario.duration * scenario.diagnosis.ecu_rate)) + 1) / scenario.diagnosis.ecu_rate
    speed = np.broadcast_to(np.asarray(scenario.maneuver.speed(t), dtype=float), t.shape)
    lo, hi = float(np.min(speed)), float(np.max(speed))
    if lo < MIN_SPEED:
        i = int(np.argmax(speed < MIN_SPEED))
        raise ConfigError(f"{scenario.source}: the speed falls to {lo:.2f} m/s (below {MIN_SPEED:g} m/s from "
                          f"t = {t[i]:.1f} s): the model is not defined near standstill; shorten the duration")
    from diagbench.diagnosis.methods import make_bank

    return make_bank(v, scenario.diagnosis, (lo, hi))


def noise_warnings(scenario, bank: ObserverBank, sigmas: float = 5.0) -> list:
    """Residuals whose threshold the sensor noise alone would cross (for ``diagbench check``).

    For each residual, its fault-free steady-state noise at the bank's grid
    speeds (:func:`observers.lowspeed.residual_noise`: white noise and
    quantisation of the sensors through the observer gains; model error not
    included) against the scenario's threshold.  A threshold below ``sigmas``
    standard deviations gets a warning with the expected number of false
    alarms per hour of driving at the worst speed (Gaussian noise, one ECU
    sample, raised to the persistence).

    Parameters
    ----------
    scenario : Scenario
    bank : ObserverBank
        From :func:`preflight`.
    sigmas : float
        Threshold margin below which to warn.

    Returns
    -------
    list of str
        One line per residual at risk; empty if none.
    """
    from scipy.stats import norm

    from observers.lowspeed import residual_noise

    d = scenario.diagnosis
    out = []
    for name, std in residual_noise(bank, RESIDUALS).items():
        sensor = RESIDUALS[name][0]
        g = int(np.argmax(std))
        k = d.thresholds[sensor] / std[g]
        if k < sigmas:
            per_hour = d.ecu_rate * 3600.0 * (2.0 * norm.sf(k)) ** d.persistence
            out.append(f"residual {name}: the sensor noise alone gives it a standard deviation of {std[g]:.3g} "
                       f"(SI) at {bank.grid[g]:.1f} m/s; the {sensor} threshold {d.thresholds[sensor]:.3g} is only "
                       f"{k:.1f} of them: expect about {per_hour:.3g} false alarms per hour of driving there")
    return out


def _check_simulate(scenario, n_runs, with_linear) -> int:
    """:func:`simulate`'s arguments checked at the boundary; returns ``n_runs`` as an int."""
    import os

    from diagbench.core.errors import ArgumentError
    from diagbench.simulation.scenario import Scenario, _shown

    if not isinstance(scenario, Scenario):
        if isinstance(scenario, (str, os.PathLike)):
            raise ArgumentError("scenario", f"expected a Scenario, got the path {str(scenario)!r}; load it first: "
                                            f"simulate(load_scenario({str(scenario)!r}), n_runs)")
        raise ArgumentError("scenario", f"expected a Scenario (from diagbench.load_scenario), got {_shown(scenario)}")
    if isinstance(n_runs, (bool, np.bool_)) or not isinstance(n_runs, (int, np.integer)) or n_runs < 1:
        raise ArgumentError("n_runs", f"expected an integer >= 1 (the number of runs), got {_shown(n_runs)}")
    if not isinstance(with_linear, (bool, np.bool_)):
        raise ArgumentError("with_linear", f"expected True or False, got {_shown(with_linear)}")
    return int(n_runs)


def simulate(scenario, n_runs: int = 1, with_linear: bool = False) -> BatchResult:
    """Run ``n_runs`` independent runs of ``scenario`` (seeded per run).

    Parameters
    ----------
    scenario : Scenario
        From :func:`diagbench.load_scenario` (variants: :meth:`Scenario.replace`).
    n_runs : int
        Batch size; run ``i`` draws its noise from ``SeedSequence(seed).spawn(n_runs)[i]``.
    with_linear : bool
        Also replay the observers' linear model on the same inputs (``result.linear``).

    Returns
    -------
    BatchResult

    Raises
    ------
    ArgumentError
        ``scenario`` is not a :class:`~diagbench.simulation.scenario.Scenario` (a path is refused with a hint: load
        it once with :func:`~diagbench.simulation.scenario.load_scenario`, then vary it), ``n_runs`` is not an
        integer >= 1, ``with_linear`` not a bool.
    ConfigError, ObservabilityError
        If the scenario cannot be simulated (e.g. an observer unobservable at a speed it reaches).
    """
    n_runs = _check_simulate(scenario, n_runs, with_linear)
    bank = preflight(scenario)  # refuse before simulating what the run would refuse after it
    ratio = int(round(scenario.plant_rate / scenario.diagnosis.ecu_rate))
    t, rec, steer_plant, speed_plant = simulate_plant(scenario, n_runs, ratio)
    true = {k: rec[k] for k in TRUE_SIGNALS}
    rngs = run_generators(scenario.seed, n_runs)
    sensors = SensorBank(scenario.vehicle.sensors)
    faults = list(scenario.faults)
    measured = sensors.measure(sensor_frame_signals(scenario.vehicle, rec, 1.0 / scenario.diagnosis.ecu_rate), rngs,
                               faults=faults, t=t)
    active = np.broadcast_to(fault_active_mask(faults, t), (n_runs, t.size))
    y = np.stack([measured[s] for s in SENSORS], axis=-1)
    diag = run_diagnosis(scenario.vehicle, scenario.diagnosis, rec["steer"], rec["speed"], y, bank=bank)
    est, res = diag.estimates, diag.residuals
    metrics = _metrics(t, res, faults, active, true)
    linear = replay_linear(scenario, steer_plant, speed_plant, ratio) if with_linear else None
    return BatchResult(scenario=scenario, t=t, steer=rec["steer"], speed=rec["speed"], true=true,
                       measured=measured, estimates=est, residuals=res, fault_active=np.asarray(active),
                       faults=faults, metrics=metrics, position={k: rec[k] for k in ("X", "Y", "yaw")},
                       linear=linear, observers=observer_info(bank), std=diag.std)


def observer_info(bank) -> dict:
    """What :attr:`BatchResult.observers` records of the bank that ran."""
    if not isinstance(bank, ObserverBank):  # the robust method's EKF bank
        return {"speed_range": list(bank.speed_range) if bank.speed_range else None, **bank.to_dict()}
    d = bank.to_dict()
    return {"speed_range": list(bank.speed_range) if bank.speed_range else None,
            **{s: {"poles": d["poles"][s], "low_speed_kalman_below": bank.observers[s].switch_speed}
               for s in SENSORS}}
