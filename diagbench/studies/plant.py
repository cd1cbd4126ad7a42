"""The plant of a batch of study runs: one simulation per distinct plant, shared by its runs.

The plant, driver and actuator are deterministic (noise enters at the
sensors), so every run of one design and one plant vehicle has the same true
signals: they are simulated once (:func:`diagbench.simulation.pipeline.simulate_plant` with
one run).  Runs whose plant vehicle differs (``vehicle.*`` axes) are stepped
together, one row per distinct vehicle, on a plant built from the list of
vehicles; the driver, the actuator and the observers keep the nominal vehicle.
"""
from __future__ import annotations

from diagbench.simulation.pipeline import simulate_plant
from diagbench.core.errors import ConfigError, DiagbenchError

__all__ = ["plant_signals", "plant_vehicle"]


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
    t, rec, _, _ = simulate_plant(scenario, 1, ratio, vehicles=list(vehicles) if vehicles else None)
    return t, rec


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
