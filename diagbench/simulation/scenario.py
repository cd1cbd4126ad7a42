"""Scenario files: one YAML describes one runnable, reproducible experiment.

Top-level keys (see the annotated example in the README)::

    name, description, vehicle, maneuver, duration, seed, driver, plant, sensors, faults, diagnosis

``vehicle`` is a path relative to the scenario file or the name of a shipped
vehicle.  Values may carry units (``"85 km/h"``, ``"12 deg/s"``).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from diagbench.core.errors import ConfigError, shown
from diagbench.core.schema import Field, check_keys, choice, load_yaml, read_mapping
from diagbench.core.signals import SENSORS
from diagbench.core.units import parse_quantity

__all__ = ["Scenario", "load_scenario", "scenario_from_dict", "is_study_mapping", "SCENARIO_KEYS",
           "DEFAULT_THRESHOLDS"]

SCENARIO_KEYS = (
    "name", "description", "vehicle", "maneuver", "duration", "seed", "driver", "plant", "sensors", "faults",
    "diagnosis",
)

PLANT_FIELDS = {
    "rate": Field("frequency", default=1000.0, minimum=500.0, maximum=20000.0, doc="plant integration rate [Hz]"),
    "model": Field(None, default="nonlinear",
                   convert=lambda v, at: choice(v, ("nonlinear", "linear"), at),
                   doc="'nonlinear' (bicycle + roll with Magic Formula tyres) or 'linear' (the 3-DOF model)"),
}

#: default thresholds, SI (see the README for how they were chosen)
DEFAULT_THRESHOLDS = {"ay": 1.2, "yaw_rate": 0.07, "roll_rate": 0.07}

_DIAG_KEYS = ("ecu_rate", "thresholds", "poles", "persistence", "evaluator", "method", "robust")
_THRESH_FIELDS = {
    "ay": Field("acceleration", default=DEFAULT_THRESHOLDS["ay"], positive=True),
    "yaw_rate": Field("angular_rate", default=DEFAULT_THRESHOLDS["yaw_rate"], positive=True),
    "roll_rate": Field("angular_rate", default=DEFAULT_THRESHOLDS["roll_rate"], positive=True),
}


@dataclass(frozen=True)
class Diagnosis:
    """ECU rate, thresholds, observer poles, evaluator settings (SI)."""

    ecu_rate: float = 100.0
    thresholds: dict = field(default_factory=lambda: dict(DEFAULT_THRESHOLDS))
    poles: dict | None = None  # sensor -> list of continuous poles; None = bank defaults
    persistence: int = 1
    evaluator: str = "threshold"
    method: str = "paper"  # 'paper' or 'robust' (diagbench.diagnosis.methods.METHODS)
    robust: dict = field(default_factory=dict)  # the robust method's settings (diagbench.diagnosis.adaptive.ROBUST_FIELDS), SI

    def to_dict(self) -> dict:
        out = {"ecu_rate": self.ecu_rate, "thresholds": dict(self.thresholds), "persistence": self.persistence,
               "evaluator": self.evaluator}
        if self.method != "paper":
            out["method"] = self.method
            out["robust"] = {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.robust.items()}
        if self.poles is not None:
            out["poles"] = {s: [_pole_out(p) for p in ps] for s, ps in self.poles.items()}
        return out


def _pole_out(p):
    p = complex(p)
    return p.real if p.imag == 0 else f"{p.real:g}{p.imag:+g}j"


def read_diagnosis(data, where: str) -> Diagnosis:
    data = data or {}
    check_keys(data, _DIAG_KEYS, where)
    rate = read_mapping({"ecu_rate": data.get("ecu_rate")},
                        {"ecu_rate": Field("frequency", default=100.0, minimum=10.0, maximum=2000.0)}, where)
    thr = read_mapping(data.get("thresholds"), _THRESH_FIELDS, f"{where}.thresholds")
    poles = None
    if data.get("poles") is not None:
        from observers.poles import parse_poles  # here: importing the observers loads scipy.linalg

        raw = data["poles"]
        check_keys(raw, SENSORS, f"{where}.poles")
        poles = {s: parse_poles(ps, f"{where}.poles.{s}") for s, ps in raw.items()}
    pers = data.get("persistence", 1)
    if isinstance(pers, bool) or not isinstance(pers, int) or pers < 1:
        raise ConfigError(f"{where}.persistence: expected an integer >= 1 (ECU steps), got {pers!r}")
    from diagbench.diagnosis.methods import METHODS, NAMED_EVALUATORS

    ev = choice(data.get("evaluator", "threshold"), NAMED_EVALUATORS, f"{where}.evaluator")
    from diagbench.diagnosis.adaptive import read_robust

    method = choice(data.get("method", "paper"), tuple(METHODS), f"{where}.method")
    if data.get("robust") is not None and method != "robust":
        raise ConfigError(f"{where}.robust: settings of the robust method, but method is '{method}'; "
                          "add 'method: robust' or remove them")
    robust = read_robust(data.get("robust"), f"{where}.robust") if method == "robust" else {}
    if method == "robust" and "persistence" not in data:
        pers = robust["persistence"]
    return Diagnosis(ecu_rate=rate["ecu_rate"], thresholds=thr, poles=poles, persistence=pers, evaluator=ev,
                     method=method, robust=robust)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (SI values, resolved vehicle).

    Parameters
    ----------
    name : str
    vehicle : VehicleParams
    maneuver : Maneuver
    duration : float
        Run length [s].
    seed : int
        Seed of the batch's random generators.
    driver : DriverParams
    plant_rate : float
        Plant integration rate [Hz].
    plant_model : {'nonlinear', 'linear'}
    faults : tuple of Fault
    diagnosis : Diagnosis
    description : str
    source : str
        Where it was read from (for messages).
    vehicle_ref : str
        The ``vehicle:`` entry as written.
    raw : dict
        The mapping it was validated from (used by :meth:`replace`).
    base_dir : Path or None
        Folder relative paths are resolved against.
    """

    name: str
    vehicle: Any  # VehicleParams
    maneuver: Any  # Maneuver
    duration: float
    seed: int
    driver: Any  # DriverParams
    plant_rate: float
    plant_model: str
    faults: tuple
    diagnosis: Diagnosis
    description: str = ""
    source: str = ""
    vehicle_ref: str = ""
    raw: dict = field(default_factory=dict, repr=False, compare=False)
    base_dir: Path | None = field(default=None, repr=False, compare=False)

    def replace(self, *, thresholds=None, speed=None, faults=None, seed=None, duration=None, poles=None,
                persistence=None, evaluator=None, vehicle=None, maneuver=None, name=None,
                method=None) -> "Scenario":
        """A variant of this scenario, validated exactly as a file would be.

        Every argument left at ``None`` keeps the scenario's value.  Values may
        carry units as in YAML (``speed="100 km/h"``, ``thresholds={"yaw_rate":
        "3 deg/s"}``).

        Parameters
        ----------
        thresholds : mapping, optional
            Sensor -> threshold; merged into ``diagnosis.thresholds``.
        speed : float or str, optional
            The maneuver's ``speed`` (SI number or quantity).
        faults : list, optional
            Fault mappings as in the ``faults:`` list, or Fault objects; ``[]`` for none.
        seed : int, optional
        duration : float or str, optional
        poles : mapping, optional
            Sensor -> observer poles, merged into ``diagnosis.poles``.
        persistence : int, optional
        evaluator : str, optional
        vehicle : VehicleParams or str, optional
            A vehicle object, a path or a shipped vehicle name.
        method : str, optional
            The diagnosis method, ``"paper"`` or ``"robust"`` (:data:`diagbench.diagnosis.methods.METHODS`).
        maneuver : mapping, optional
            Keys merged into the ``maneuver:`` mapping (``{"kind": ...}`` replaces the kind).
        name : str, optional

        Returns
        -------
        Scenario

        Raises
        ------
        ConfigError
            As for a scenario file (unknown keys, bad units, values out of range).
        ArgumentError
            ``thresholds``, ``poles`` or ``maneuver`` not a mapping, ``faults`` not a list.

        Examples
        --------
        >>> sc = load_scenario("fault_scenarios/paper_dlc_85kmh.yaml")   # doctest: +SKIP
        >>> fast = sc.replace(speed="100 km/h", thresholds={"yaw_rate": "5 deg/s"})  # doctest: +SKIP
        """
        from diagbench.core.errors import ArgumentError

        _mapping_argument(thresholds, "thresholds", "sensor -> threshold, e.g. {'yaw_rate': '5 deg/s'}")
        _mapping_argument(poles, "poles", "sensor -> observer poles")
        _mapping_argument(maneuver, "maneuver", "maneuver keys, e.g. {'kind': 'step_steer'}")
        if faults is not None and (isinstance(faults, (str, bytes)) or not isinstance(faults, (list, tuple))):
            raise ArgumentError("faults", f"expected a list of faults (mappings as in the faults: list, or Fault "
                                          f"objects; [] for none), got {shown(faults)}")
        data = copy.deepcopy(self.raw)
        diag = data.setdefault("diagnosis", {}) or {}
        data["diagnosis"] = diag
        if thresholds is not None:
            diag["thresholds"] = {**(diag.get("thresholds") or {}), **dict(thresholds)}
        if poles is not None:
            diag["poles"] = {**(diag.get("poles") or {}), **dict(poles)}
        for key, val in (("persistence", persistence), ("evaluator", evaluator), ("method", method)):
            if val is not None:
                diag[key] = val
        if method is not None and method != "robust":
            diag.pop("robust", None)
        if maneuver is not None:
            data["maneuver"] = {**data["maneuver"], **dict(maneuver)}
        if speed is not None:
            data["maneuver"] = {**data["maneuver"], "speed": speed}
        if faults is not None:
            data["faults"] = [f.to_dict() if hasattr(f, "to_dict") else f for f in faults]
        for key, val in (("seed", seed), ("duration", duration), ("name", name)):
            if val is not None:
                data[key] = val
        veh = None
        if vehicle is not None and not isinstance(vehicle, (str, Path)):
            veh = vehicle
            data["vehicle"] = vehicle.name
        elif vehicle is not None:
            data["vehicle"] = str(vehicle)
        elif self.vehicle_ref == data.get("vehicle"):
            veh = self.vehicle  # keep scenario-level sensor overrides and any object given before
            data.pop("sensors", None)
        return scenario_from_dict(data, self.source or "scenario", self.base_dir, vehicle=veh)

    def to_dict(self) -> dict:
        """The resolved scenario in SI, for ``summary.json``."""
        return {
            "name": self.name,
            "description": self.description,
            "vehicle": self.vehicle.name,
            "vehicle_ref": self.vehicle_ref,
            "maneuver": self.maneuver.to_dict(),
            "duration": self.duration,
            "seed": self.seed,
            "driver": self.driver.to_dict(),
            "plant": {"rate": self.plant_rate, "model": self.plant_model},
            "diagnosis": self.diagnosis.to_dict(),
        }


def scenario_from_dict(data: dict, where: str = "scenario", base_dir: Path | None = None, vehicle=None) -> Scenario:
    """Validate a scenario mapping.

    Parameters
    ----------
    data : dict
        The scenario mapping (as read from YAML).
    where : str
        Where it came from, for messages.
    base_dir : Path, optional
        Folder relative paths are resolved against.
    vehicle : VehicleParams, optional
        Use this vehicle instead of loading ``data["vehicle"]`` (sensor overrides still apply).

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        For unknown or missing keys and bad values, naming the key.
    """
    from vehicle_models.params import load_vehicle

    from diagbench.simulation.driver import DriverParams
    from diagbench.simulation.faults import parse_faults
    from diagbench.simulation.maneuvers import make_maneuver
    from diagbench.simulation.sensors import override_specs

    check_keys(data, SCENARIO_KEYS, where)
    for key in ("name", "vehicle", "maneuver"):
        if key not in data or data[key] in (None, ""):
            raise ConfigError(f"{where}.{key}: missing required key")
    if not isinstance(data["name"], str):
        raise ConfigError(f"{where}.name: expected a string")
    if not isinstance(data["vehicle"], str):
        raise ConfigError(f"{where}.vehicle: expected a path or a shipped vehicle name (a string)")
    vehicle = load_vehicle(data["vehicle"], base=base_dir) if vehicle is None else vehicle
    if data.get("sensors") is not None:
        import dataclasses

        vehicle = dataclasses.replace(vehicle, sensors=override_specs(vehicle.sensors, data["sensors"],
                                                                      f"{where}.sensors"))
    if not isinstance(data["maneuver"], dict):
        raise ConfigError(f"{where}.maneuver: expected a mapping with 'kind' and its parameters")
    maneuver = make_maneuver(data["maneuver"], f"{where}.maneuver", vehicle, base_dir)
    if "duration" in data and data["duration"] is not None:
        duration = parse_quantity(data["duration"], "time", f"{where}.duration")
    else:
        duration = float(maneuver.default_duration)
    if not 0.1 <= duration <= 3600.0:
        raise ConfigError(f"{where}.duration: expected between 0.1 s and 3600 s, got {data.get('duration')!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where}.seed: expected a non-negative integer, got {seed!r}")
    driver = DriverParams.from_config(data.get("driver"), f"{where}.driver")
    plant = read_mapping(data.get("plant"), PLANT_FIELDS, f"{where}.plant")
    faults_cfg = data.get("faults") or []
    if not isinstance(faults_cfg, list):
        raise ConfigError(f"{where}.faults: expected a list of faults")
    faults = tuple(parse_faults(faults_cfg, f"{where}.faults"))
    for f in faults:
        if f.start >= duration:
            raise ConfigError(f"{where}.faults: a {f.kind} fault on {f.sensor} starts at {f.start:g} s, "
                              f"after the end of the run ({duration:g} s)")
    diagnosis = read_diagnosis(data.get("diagnosis"), f"{where}.diagnosis")
    ratio = plant["rate"] / driver.rate
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ConfigError(f"{where}.driver.rate: the plant rate ({plant['rate']:g} Hz) must be a whole multiple of "
                          f"the driver rate ({driver.rate:g} Hz)")
    ecu_ratio = plant["rate"] / diagnosis.ecu_rate
    if abs(ecu_ratio - round(ecu_ratio)) > 1e-9 * ecu_ratio or round(ecu_ratio) < 1:
        raise ConfigError(f"{where}.plant.rate: must be a whole multiple of diagnosis.ecu_rate "
                          f"({plant['rate']:g} Hz vs {diagnosis.ecu_rate:g} Hz)")
    return Scenario(
        name=data["name"], vehicle=vehicle, maneuver=maneuver, duration=duration, seed=seed, driver=driver,
        plant_rate=plant["rate"], plant_model=plant["model"], faults=faults, diagnosis=diagnosis,
        description=str(data.get("description") or ""), source=where, vehicle_ref=data["vehicle"],
        raw=copy.deepcopy(dict(data)), base_dir=base_dir,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario YAML file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        For a missing file, bad YAML, unknown keys or bad values (one line, naming file and key), or a
        study file (:func:`is_study_mapping`).
    ArgumentError
        ``path`` is not a path (a str or :class:`os.PathLike`).
    """
    path = _path_argument(path, "path", "a scenario YAML file")
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder; expected a scenario YAML file")
    data = load_yaml(path, "scenario file")
    if is_study_mapping(data):
        raise ConfigError(f"{path} is a study file (a base scenario plus axes), not a scenario: use `diagbench "
                          "sweep` / `diagbench tune` (or diagbench.studies.load_study)")
    return scenario_from_dict(data, str(path), base_dir=path.parent)


def is_study_mapping(data) -> bool:
    """Whether a mapping read from YAML is a study file: a ``scenario`` key (its base scenario) or a ``base``
    key (its fault-free logs) and neither ``vehicle`` nor ``maneuver``, which every scenario has (a study
    with a misspelt key is still one).

    Parameters
    ----------
    data : object

    Returns
    -------
    bool
    """
    return isinstance(data, dict) and bool({"scenario", "base"} & set(data)) and not {"vehicle", "maneuver"} & set(data)


def _path_argument(value, argument: str, what: str) -> Path:
    """``value`` as a Path, or :class:`~diagbench.core.errors.ArgumentError` naming ``argument``."""
    import os

    from diagbench.core.errors import ArgumentError

    if isinstance(value, bytes) or not isinstance(value, (str, os.PathLike)):
        raise ArgumentError(argument, f"expected the path of {what} (a str or pathlib.Path), got {shown(value)}")
    if not str(value).strip():
        raise ArgumentError(argument, f"expected the path of {what}, got an empty string")
    return Path(value)


def _mapping_argument(value, argument: str, what: str):
    """``value`` if it is None or a mapping, else :class:`~diagbench.core.errors.ArgumentError` naming ``argument``."""
    from collections.abc import Mapping

    from diagbench.core.errors import ArgumentError

    if value is not None and not isinstance(value, Mapping):
        raise ArgumentError(argument, f"expected a mapping of {what}, got {shown(value)}")
    return value
