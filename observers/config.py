"""The observers' configuration: the scenario's ``observers:`` mapping read into an observer bank.

:data:`CONFIG_FIELDS` are its keys (with their readers), :data:`OBSERVER_BANKS`
the bank kinds and :func:`bank_from_config` the bank they describe.
"""
from __future__ import annotations

from typing import Mapping

from diagbench.core.errors import ConfigError, closest
from diagbench.core.schema import Field, read_mapping
from diagbench.core.signals import SENSORS
from diagbench.core.units import parse_quantity
from vehicle_models.effects import validate_effects
from vehicle_models.params import VehicleParams

from observers.bank import DEFAULT_DT, ObserverBank
from observers.grid import DEFAULT_GRID
from observers.poles import parse_poles

__all__ = ["CONFIG_FIELDS", "OBSERVER_BANKS", "bank_from_config"]


def _read_effects(raw, where: str) -> dict:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: expected a mapping effect name -> parameters (or {{}} for none)")
    return validate_effects(raw, where)


def _read_poles(raw, where: str) -> dict:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: expected a mapping sensor -> list of 4 poles in 1/s (or one per observer state)")
    out = {}
    for key, val in raw.items():
        if key not in SENSORS:
            raise ConfigError(f"{where}: unknown sensor '{key}'{closest(key, SENSORS)}")
        out[key] = parse_poles(val, f"{where}.{key}")
    return out


def _read_range(raw, where: str):
    if not isinstance(raw, (list, tuple)) or len(raw) != 2:
        raise ConfigError(f"{where}: expected [low, high] speeds, e.g. ['10 km/h', '120 km/h']")
    return tuple(parse_quantity(x, "speed", where) for x in raw)


def _kind(raw, where: str) -> str:
    if raw not in OBSERVER_BANKS:
        raise ConfigError(f"{where}: unknown observer bank kind '{raw}'{closest(raw, OBSERVER_BANKS)}")
    return raw


CONFIG_FIELDS = {
    "kind": Field(None, default="luenberger", convert=_kind, doc="observer bank kind"),
    "poles": Field(None, default=None, convert=_read_poles, doc="sensor -> 4 body poles or one per observer state [1/s]"),
    "dt": Field("time", default=DEFAULT_DT, positive=True, doc="ECU period [s]"),
    "speed_range": Field(None, default=None, convert=_read_range, doc="[low, high] speeds the observers cover"),
    "grid_step": Field("speed", default=DEFAULT_GRID[2], positive=True, doc="scheduling grid step [m/s]"),
    "effects": Field(None, default=None, convert=_read_effects,
                     doc="model effects of the observers (default: the vehicle's effects)"),
}

#: Registry of observer-bank kinds (Kalman variants will be added here).
OBSERVER_BANKS = {"luenberger": ObserverBank}


def bank_from_config(vehicle: VehicleParams, data: Mapping | None, where: str = "observers", speed_range=None):
    """The observer bank named by ``data['kind']`` (default ``luenberger``).

    Parameters
    ----------
    vehicle : VehicleParams
        The vehicle the observers model.
    data : mapping or None
        The scenario's ``observers:`` mapping (keys of :data:`CONFIG_FIELDS`:
        ``kind``, ``poles``, ``dt``, ``speed_range``, ``grid_step``,
        ``effects``; values may carry units); ``None`` = all defaults.
    where : str
        Location for error messages, e.g. ``"scenario.yaml.observers"``.
    speed_range : (float, float), optional
        Speeds to cover [m/s] if ``data`` gives no ``speed_range``.

    Returns
    -------
    ObserverBank
        An instance of ``OBSERVER_BANKS[kind]``.

    Raises
    ------
    ConfigError
        Unknown kind, unknown key or bad value.
    ObservabilityError
        As for :class:`ObserverBank`.
    """
    kind = (data or {}).get("kind", "luenberger")
    cls = OBSERVER_BANKS.get(kind)
    if cls is None:
        raise ConfigError(f"{where}.kind: unknown observer bank kind '{kind}'{closest(kind, OBSERVER_BANKS)}")
    cfg = read_mapping(data, CONFIG_FIELDS, where)
    return cls(vehicle, cfg["poles"], cfg["dt"], cfg["speed_range"] or speed_range, cfg["grid_step"], cfg["effects"])
