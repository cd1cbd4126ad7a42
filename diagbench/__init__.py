"""diagbench: testbench for model-based diagnostics of vehicle inertial sensors.

The public API for scripts (``import diagbench as db``); every name is
documented where it is defined.  From the repository root:

>>> import diagbench as db
>>> sc = db.load_scenario("fault_scenarios/paper_yaw_rate_fault.yaml")
>>> res = db.simulate(sc.replace(duration="5 s"), n_runs=2)           # a BatchResult
>>> [m["isolated_sensor"] for m in res.metrics]
['yaw_rate', 'yaw_rate']
>>> strict = res.reevaluate(thresholds={"yaw_rate": "20 deg/s"})      # residuals only, no new simulation
>>> [m["isolated_sensor"] for m in strict.metrics]                    # a 12 deg/s bias is below 20 deg/s
[None, None]

Measurements (``db.load_measurement``, ``db.compare``, ``db.fit``, ``db.explain``),
the diagnosis of recorded logs (``db.diagnose``) and studies (``db.load_study``,
``db.sweep``, ``db.load_sweep``, ``db.tune``) work the same way; the
documentation's Python API page has an example of each.

Names are imported on first use (PEP 562), so ``import diagbench.core.errors`` from
the physics packages stays cheap and free of import cycles; the ``TYPE_CHECKING``
block below names them for IDEs and type checkers.  Every function here checks
its arguments first: a wrong type or value raises
:class:`~diagbench.core.errors.ArgumentError` naming the argument and what was
expected.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

#: public name -> module that defines it
_API = {
    "load_scenario": "diagbench.simulation.scenario",
    "Scenario": "diagbench.simulation.scenario",
    "load_vehicle": "vehicle_models.params",
    "VehicleParams": "vehicle_models.params",
    "simulate": "diagbench.simulation.pipeline",
    "BatchResult": "diagbench.simulation.batch_result",
    "load_measurement": "diagbench.measurements",
    "Measurement": "diagbench.measurements",
    "compare": "diagbench.validation.loop",
    "CompareResult": "diagbench.validation.loop",
    "fit": "diagbench.validation.loop",
    "FitResult": "diagbench.validation.fit",
    "explain": "diagbench.validation.loop",
    "ExplainResult": "diagbench.validation.explain",
    "diagnose": "diagbench.diagnosis.logs",
    "LogDiagnosis": "diagbench.diagnosis.logs",
    "load_study": "diagbench.studies.studyfile",
    "Study": "diagbench.studies.study",
    "sweep": "diagbench.studies.runner",
    "load_sweep": "diagbench.studies.runner",
    "SweepData": "diagbench.studies.runner",
    "tune": "diagbench.studies.tune",
    "EffectChain": "vehicle_models.effects",
    "EFFECTS": "vehicle_models.effects",
    "EVALUATORS": "diagbench.diagnosis.methods",
    "SENSORS": "diagbench.core.signals",
    "DiagbenchError": "diagbench.core.errors",
    "ConfigError": "diagbench.core.errors",
    "DataError": "diagbench.core.errors",
    "ArgumentError": "diagbench.core.errors",
}

__all__ = sorted(_API) + ["__version__"]

if TYPE_CHECKING:  # what IDEs and type checkers see; at run time each name is imported on first use
    from diagbench.core.errors import ArgumentError, ConfigError, DataError, DiagbenchError
    from diagbench.core.signals import SENSORS
    from diagbench.diagnosis.logs import LogDiagnosis, diagnose
    from diagbench.diagnosis.methods import EVALUATORS
    from diagbench.measurements import Measurement, load_measurement
    from diagbench.simulation.batch_result import BatchResult
    from diagbench.simulation.pipeline import simulate
    from diagbench.simulation.scenario import Scenario, load_scenario
    from diagbench.studies.runner import SweepData, load_sweep, sweep
    from diagbench.studies.study import Study
    from diagbench.studies.studyfile import load_study
    from diagbench.studies.tune import tune
    from diagbench.validation.explain import ExplainResult
    from diagbench.validation.fit import FitResult
    from diagbench.validation.loop import CompareResult, compare, explain, fit
    from vehicle_models.effects import EFFECTS, EffectChain
    from vehicle_models.params import VehicleParams, load_vehicle


# --------------------------------------------------------------------------- arguments checked at the boundary
# simulate and load_scenario check their own arguments; the functions below live in modules that take any
# object, so their arguments are checked here (an ArgumentError naming the argument, instead of an
# AttributeError or a pathlib TypeError from deep inside).
def _fail(argument: str, expected: str, value):
    from diagbench.core.errors import ArgumentError
    from diagbench.core.errors import shown

    raise ArgumentError(argument, f"expected {expected}, got {shown(value)}")


def _is_path(value) -> bool:
    import os

    return isinstance(value, (str, os.PathLike)) and not isinstance(value, bytes) and bool(str(value).strip())


def _vehicle_arg(args: dict, key: str, optional: bool = False) -> None:
    from vehicle_models.params import VehicleParams

    v = args.get(key)
    if (v is None and optional) or isinstance(v, VehicleParams) or _is_path(v):
        return
    _fail(key, "a VehicleParams (diagbench.load_vehicle), a vehicle YAML file or a shipped vehicle name", v)


def _measurement_arg(args: dict, key: str = "measurement") -> None:
    from pathlib import Path

    from diagbench.measurements import Measurement
    from diagbench.measurements.inputs import ModelInputs

    v = args.get(key)
    items = list(v) if isinstance(v, (list, tuple)) else [v]
    for item in items:
        ok = isinstance(item, (Measurement, ModelInputs, str, Path)) and (not isinstance(item, str) or item.strip())
        if not ok:
            _fail(key, "a Measurement (diagbench.load_measurement), a log file path or a list of them", item)


def _names_arg(args: dict, key: str, optional: bool = False) -> None:
    v = args.get(key)
    if v is None and optional:
        return
    if isinstance(v, str):
        _fail(key, f"a list of names, e.g. [{v!r}] (a str is not split)", v)
    if not isinstance(v, (list, tuple)) or not all(isinstance(n, str) for n in v):
        _fail(key, "a list of names (str)", v)


def _check_load_vehicle(a):
    if not _is_path(a.get("path_or_name")):
        _fail("path_or_name", "a vehicle YAML file or a shipped vehicle name (a str or pathlib.Path)",
              a.get("path_or_name"))
    if a.get("base") is not None and not _is_path(a["base"]):
        _fail("base", "a folder (a str or pathlib.Path) or None", a["base"])


def _check_load_measurement(a):
    from collections.abc import Mapping

    if not _is_path(a.get("path")):
        _fail("path", "the path of a measurement file (a str or pathlib.Path)", a.get("path"))
    m = a.get("mapping")
    if m is not None and not (_is_path(m) or isinstance(m, Mapping) or type(m).__name__ == "ColumnMapping"):
        _fail("mapping", "a mapping file, a dict or a ColumnMapping", m)
    _vehicle_arg(a, "vehicle", optional=True)


def _check_compare(a):
    _vehicle_arg(a, "vehicle")
    _measurement_arg(a)
    _vehicle_arg(a, "baseline", optional=True)


def _check_fit(a):
    _vehicle_arg(a, "vehicle")
    _measurement_arg(a)
    _names_arg(a, "params")


def _check_explain(a):
    from diagbench.core.errors import ArgumentError

    _vehicle_arg(a, "vehicle")
    _measurement_arg(a)
    _names_arg(a, "candidates", optional=True)
    _names_arg(a, "fit", optional=True)
    steps = a.get("steps", 1)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ArgumentError("steps", f"expected an integer >= 1, got {steps!r:.60}")


def _instance_arg(args: dict, key: str, module: str, cls: str, made_by: str) -> None:
    kind = getattr(importlib.import_module(module), cls)
    if not isinstance(args.get(key), kind):
        _fail(key, f"a {cls} ({made_by})", args.get(key))


def _check_diagnose(a):
    _vehicle_arg(a, "vehicle")
    _measurement_arg(a, "data")


def _check_load_study(a):
    if not _is_path(a.get("path")):
        _fail("path", "the path of a study YAML file (a str or pathlib.Path)", a.get("path"))


def _check_sweep(a):
    _instance_arg(a, "study", "diagbench.studies.study", "Study", "diagbench.load_study")
    if not _is_path(a.get("out")):
        _fail("out", "the sweep folder (a str or pathlib.Path)", a.get("out"))


def _check_load_sweep(a):
    if not _is_path(a.get("out")):
        _fail("out", "a sweep folder written by diagbench.sweep (a str or pathlib.Path)", a.get("out"))


def _check_tune(a):
    _instance_arg(a, "data", "diagbench.studies.runner", "SweepData", "diagbench.load_sweep")
    _instance_arg(a, "study", "diagbench.studies.study", "Study", "diagbench.load_study")


_CHECKS = {"load_vehicle": _check_load_vehicle, "load_measurement": _check_load_measurement,
           "compare": _check_compare, "fit": _check_fit, "explain": _check_explain,
           "diagnose": _check_diagnose, "load_study": _check_load_study, "sweep": _check_sweep, "load_sweep": _check_load_sweep,
           "tune": _check_tune}


def _checked(func, check):
    """``func`` with its arguments checked by ``check(bound arguments)`` first (same name, doc, signature)."""
    import functools
    import inspect

    sig = inspect.signature(func)

    @functools.wraps(func)
    def call(*args, **kwargs):
        try:
            bound = sig.bind(*args, **kwargs)
        except TypeError:
            return func(*args, **kwargs)  # Python's own message (a missing or unknown argument)
        check(bound.arguments)
        return func(*args, **kwargs)

    return call


def __getattr__(name: str):
    if name in _API:
        value = getattr(importlib.import_module(_API[name]), name)
        if name in _CHECKS:
            value = _checked(value, _CHECKS[name])
        globals()[name] = value
        return value
    raise AttributeError(f"module 'diagbench' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
