"""The plant of a batch of study runs: one simulation per distinct plant, shared by its runs.

The plant, driver and actuator are deterministic (noise enters at the
sensors), so every run of one design and one plant vehicle has the same true
signals: they are simulated once (:func:`diagbench.batch.simulate_plant` with
one run).  Runs whose plant vehicle differs (``vehicle.*`` axes) are stepped
together, one row per distinct vehicle, on a plant built from the list of
vehicles; the driver, the actuator and the observers keep the nominal vehicle.

TODO(batch.py owner): :func:`_simulate_vehicles` repeats the set-up of
``simulate_plant`` with a list of plant vehicles; a ``vehicles=`` argument of
``simulate_plant`` would make it a one-line call.
"""
from __future__ import annotations

import numpy as np

from vehicle_models.actuators import SteeringActuator
from vehicle_models.effects import EffectChain
from vehicle_models.integrate import run_plant
from vehicle_models.plant import LinearPlant, NonlinearPlant

from ..batch import TRUE_SIGNALS, simulate_plant
from ..driver import PathFollower
from ..errors import ConfigError, DiagbenchError

__all__ = ["plant_signals", "plant_vehicle"]

_SIGNALS = TRUE_SIGNALS + ("X", "Y", "yaw", "yaw_acc", "roll_acc")


def plant_signals(scenario, vehicles=None):
    """True signals at the ECU rate for one nominal plant or a list of plant vehicles.

    Parameters
    ----------
    scenario : Scenario
        The design scenario (maneuver, driver, rates, nominal vehicle).
    vehicles : list of VehicleParams, optional
        One plant per entry; ``None`` = the scenario's vehicle (one row).

    Returns
    -------
    t : (T,) array
        ECU times [s].
    rec : dict name -> (m, T) array
        Plant signals, ``steer`` and ``speed``; ``m`` = number of plants.
    """
    ratio = int(round(scenario.plant_rate / scenario.diagnosis.ecu_rate))
    if not vehicles:
        t, rec, _, _ = simulate_plant(scenario, 1, ratio)
        return t, rec
    return _simulate_vehicles(scenario, list(vehicles), ratio)


def _simulate_vehicles(scenario, vehicles, ratio):
    v, man = scenario.vehicle, scenario.maneuver
    chain = EffectChain.of(v)
    n = len(vehicles)
    dt = 1.0 / scenario.plant_rate
    n_steps = int(round(scenario.duration / dt))
    t_plant = np.arange(n_steps + 1) * dt
    speed = np.broadcast_to(np.asarray(man.speed(t_plant), dtype=float), (n_steps + 1,))
    plants = [chain.vehicle(x) for x in vehicles]
    sigma = chain.relaxation_length
    if scenario.plant_model == "nonlinear":
        plant = NonlinearPlant(plants, relaxation_length=sigma if sigma > 0 else None)
    elif sigma > 0:
        raise ConfigError("effects.tire_relaxation: needs plant.model 'nonlinear' in a scenario")
    else:
        plant = LinearPlant(plants)
    act = SteeringActuator(v.steering, dt, n)
    act.reset(0.0)
    path = chain.steer_stream(dt, n)
    x = plant.x0(n)
    si = plant.state_names
    iX, iY, iyaw = si.index("X"), si.index("Y"), si.index("yaw")
    steer_plant = np.empty((n, n_steps + 1))
    if man.closed_loop:
        every = max(1, int(round(scenario.plant_rate / scenario.driver.rate)))
        driver = PathFollower(man.path, scenario.driver, v.wheelbase, v.understeer_gradient, dt * every, n)
        driver.reset()
        x[:, iX], x[:, iY], x[:, iyaw] = man.path.X[0], man.path.Y[0], man.path.heading[0]
        cmd = np.zeros(n)

        def command(k, tk, xk):
            nonlocal cmd
            if k % every == 0:
                cmd = driver.command(tk, xk[:, iX], xk[:, iY], xk[:, iyaw], np.full(n, speed[k]))
            return cmd
    else:
        cmd_ol = np.asarray(man.steer(t_plant), dtype=float)

        def command(k, tk, xk):
            return np.full(n, cmd_ol[k])

    def steer_at_tyres(k, tk, xk):
        steer_plant[:, k] = act.step(command(k, tk, xk))
        return path.step(steer_plant[:, k])

    idx = np.arange(0, n_steps + 1, ratio)
    t_rec, rec = run_plant(plant, t_plant, speed, steer_at_tyres, x0=x, record=idx, signals=_SIGNALS)
    rec["steer"] = steer_plant[:, idx]
    rec["speed"] = np.broadcast_to(speed[idx], (n, idx.size)).copy()
    return t_rec, rec


def plant_vehicle(vehicle, deviations, where: str = "vehicle"):
    """The plant's vehicle: each named parameter times ``1 + deviation``.

    Parameters
    ----------
    vehicle : VehicleParams
        The nominal vehicle (the observers' model).
    deviations : sequence of (str, float)
        Parameter name -> relative deviation (0.05 = +5 %).
    where : str
        Location for messages.

    Returns
    -------
    VehicleParams

    Raises
    ------
    ConfigError
        A deviation that makes the vehicle inconsistent.
    """
    if not deviations:
        return vehicle
    changes = {k: getattr(vehicle, k) * (1.0 + d) for k, d in deviations}
    try:
        return vehicle.replace(**changes)
    except DiagbenchError as err:
        text = ", ".join(f"{k} {d:+.1%}" for k, d in deviations)
        raise ConfigError(f"{where}: the vehicle with {text} is invalid: {err}") from None
