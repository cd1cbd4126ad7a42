"""refsim: an independent reference vehicle simulator that makes test logs for diagbench.

It shares no code with the project (nothing here imports ``vehicle_models``,
``observers`` or ``diagbench``; ``test_refsim.py`` checks it): a two-track
four-tyre + roll model (:mod:`.model`) and the logs built on it (:mod:`.logs`).

Public API::

    make_log(car="sedan", excitation="random", start="step", hidden=None, duration=30.0, dt=0.01,
             noise="low", seed=0, ay_peak=3.0, speed=None, brake_decel=4.0) -> dict of arrays
    write_csv(log, path, comment=None, include_roll=False) -> Path
    linear_equivalent_yaml(car, noise="low") -> str        # the diagbench vehicle file of the car
    linear_gains(car, speed) -> dict                       # classic steady-state formulas
    steady_state(car, steer, speed, opts=Options()) -> dict
    tyre_shortfall(car="sedan", ay=3.0, speed=None) -> dict
    SEDAN, SUV, CARS, RefCar, Options, Inputs, Simulation, simulate
"""
from tests.refsim.model import (CARS, G, SEDAN, SUV, Inputs, Options, RefCar, Simulation, linear_equivalent_yaml,
                    linear_gains, simulate, steady_state, tyre_force)
from tests.refsim.logs import EXCITATIONS, HIDDEN, NOISE, STARTS, make_log, tyre_shortfall, write_csv

__all__ = ["CARS", "G", "SEDAN", "SUV", "Inputs", "Options", "RefCar", "Simulation", "linear_equivalent_yaml",
           "linear_gains", "simulate", "steady_state", "tyre_force", "EXCITATIONS", "HIDDEN", "NOISE", "STARTS",
           "make_log", "tyre_shortfall", "write_csv"]
