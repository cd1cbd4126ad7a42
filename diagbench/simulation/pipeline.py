"""Batch-first simulation of a scenario: plant -> sensors -> faults -> ECU diagnosis.

``simulate(scenario, n_runs)`` steps ``n_runs`` independent runs at once (a
leading batch axis everywhere); a single run is a batch of one.  Run ``i``
draws its noise from ``SeedSequence(seed).spawn(n)[i]``, so its result does not
depend on the batch size.

The diagnosis never acts on the vehicle, so the pipeline is one-directional:
the plant (with driver and steering actuator, at ``plant.rate``) runs first;
its true signals are sampled at the ECU rate, passed through the sensor models
and the injected faults, and then the observer bank and the residual evaluator
run over the ECU steps.  What a batch produced is a
:class:`~diagbench.simulation.batch_result.BatchResult`.
"""
from __future__ import annotations

import numpy as np

from vehicle_models.actuators import SteeringActuator
from vehicle_models.effects import EffectChain
from vehicle_models.integrate import run_plant
from vehicle_models.plant import LinearPlant, NonlinearPlant
from vehicle_models.cg_response import CG_SIGNALS
from vehicle_models.response import simulate_models
from observers.bank import ObserverBank

from diagbench.diagnosis.methods import run_diagnosis
from diagbench.simulation.batch_result import BatchResult, batch_metrics
from diagbench.simulation.driver import PathFollower
from diagbench.core.errors import ConfigError
from diagbench.simulation.faults import fault_active_mask
from diagbench.diagnosis.residuals import RESIDUALS
from diagbench.core.signals import SENSORS
from diagbench.simulation.sensors import SensorBank, run_generators

__all__ = ["simulate", "simulate_plant", "preflight", "TRUE_SIGNALS"]

#: plant signals recorded at the ECU rate (all SI)
TRUE_SIGNALS = ("ay", "yaw_rate", "roll_rate", "roll", "vy", "beta", "slip_front", "slip_rear",
                "force_front", "force_rear", "force_front_linear", "force_rear_linear")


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

    from diagbench.core.errors import ArgumentError, shown
    from diagbench.simulation.scenario import Scenario

    if not isinstance(scenario, Scenario):
        if isinstance(scenario, (str, os.PathLike)):
            raise ArgumentError("scenario", f"expected a Scenario, got the path {str(scenario)!r}; load it first: "
                                            f"simulate(load_scenario({str(scenario)!r}), n_runs)")
        raise ArgumentError("scenario", f"expected a Scenario (from diagbench.load_scenario), got {shown(scenario)}")
    if isinstance(n_runs, (bool, np.bool_)) or not isinstance(n_runs, (int, np.integer)) or n_runs < 1:
        raise ArgumentError("n_runs", f"expected an integer >= 1 (the number of runs), got {shown(n_runs)}")
    if not isinstance(with_linear, (bool, np.bool_)):
        raise ArgumentError("with_linear", f"expected True or False, got {shown(with_linear)}")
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
    metrics = batch_metrics(t, res, faults, active, true)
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
