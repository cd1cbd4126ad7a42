"""diagbench: testbench for model-based diagnostics of vehicle inertial sensors.

The public API for scripts (``import diagbench as db``); every name is
documented where it is defined::

    sc = db.load_scenario("fault_scenarios/dlc_100kmh_no_fault.yaml")
    res = db.simulate(sc.replace(speed="90 km/h"), n_runs=500)    # a BatchResult
    strict = res.reevaluate(thresholds={"yaw_rate": "5 deg/s"})   # residuals only, no new simulation
    rows = strict.table()                                          # one row per run

    v = db.load_vehicle("sedan")
    m = db.load_measurement("examples/track_log.csv")
    db.compare(v, m).fit_percent(); db.fit(v, m, ["izz"]); db.explain(v, m).verdict

Names are imported on first use (PEP 562), so ``import diagbench.errors`` from
the physics packages stays cheap and free of import cycles.
"""
from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> module that defines it
_API = {
    "load_scenario": "diagbench.scenario",
    "Scenario": "diagbench.scenario",
    "load_vehicle": "vehicle_models.params",
    "VehicleParams": "vehicle_models.params",
    "simulate": "diagbench.batch",
    "BatchResult": "diagbench.batch",
    "load_measurement": "diagbench.measurements",
    "Measurement": "diagbench.measurements",
    "compare": "diagbench.validation.loop",
    "CompareResult": "diagbench.validation.loop",
    "fit": "diagbench.validation.loop",
    "FitResult": "diagbench.validation.fit",
    "explain": "diagbench.validation.loop",
    "ExplainResult": "diagbench.validation.explain",
    "EffectChain": "vehicle_models.effects",
    "EFFECTS": "vehicle_models.effects",
    "EVALUATORS": "diagbench.residuals",
    "SENSORS": "diagbench.signals",
    "DiagbenchError": "diagbench.errors",
    "ConfigError": "diagbench.errors",
    "DataError": "diagbench.errors",
    "ArgumentError": "diagbench.errors",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str):
    if name in _API:
        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'diagbench' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
