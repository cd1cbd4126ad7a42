"""Mapping files: which file column gives each canonical signal, in which unit and sign.

The schema is described in the :mod:`diagbench.measurements` package docstring.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from diagbench.core.errors import ConfigError, closest
from diagbench.core.errors import UnitError
from diagbench.core.schema import check_keys, load_yaml, quantity
from diagbench.core.units import convert_to_si

__all__ = ["CANONICAL", "REQUIRED", "SIGNALS", "FORMATS", "ColumnSpec", "ColumnMapping",
           "mapping_from_dict", "read_mapping_file", "unit_factor", "as_mapping"]

#: canonical signal -> (dimension, SI unit label)
CANONICAL: dict[str, tuple[str, str]] = {
    "time": ("time", "s"),
    "speed": ("speed", "m/s"),
    "steer": ("angle", "rad"),
    "ay": ("acceleration", "m/s^2"),
    "yaw_rate": ("angular_rate", "rad/s"),
    "roll_rate": ("angular_rate", "rad/s"),
    "roll": ("angle", "rad"),
    "steering_wheel": ("angle", "rad"),
}
REQUIRED = ("speed", "steer", "ay", "yaw_rate", "roll_rate")
SIGNALS = tuple(k for k in CANONICAL if k != "time")
FORMATS = ("csv", "vbo", "mdf", "mat", "npy")


@dataclass(frozen=True)
class ColumnSpec:
    """Where one canonical signal comes from: ``sign * scale * raw [unit] + offset``.

    Parameters
    ----------
    column : str
        Column name in the file.
    unit : str, optional
        Unit of the raw values (else the file's unit, else SI).
    sign : float
        1 or -1.
    scale : float
        Factor applied to the raw values (counts -> unit).
    offset : float or str
        A number in ``unit`` or a quantity such as ``"0.2 deg/s"``.
    """

    column: str
    unit: str | None = None
    sign: float = 1.0
    scale: float = 1.0
    offset: float | str = 0.0

    def to_dict(self) -> dict:
        """Plain data as in a mapping file.

        Returns
        -------
        dict
        """
        out: dict[str, Any] = {"column": self.column}
        if self.unit is not None:
            out["unit"] = self.unit
        out.update(sign=self.sign, scale=self.scale, offset=self.offset)
        return out


@dataclass(frozen=True)
class ColumnMapping:
    """A validated mapping file (schema: the :mod:`diagbench.measurements` docstring).

    Parameters
    ----------
    format : str, optional
        One of :data:`FORMATS`; default from the file suffix.
    time : ColumnSpec, optional
        The time column (unit may be ``hhmmss``).
    columns : dict
        Canonical name -> ColumnSpec.
    steering_ratio : float, optional
        ``steer = steering_wheel / steering_ratio``.
    check_units : bool
        Plausibility checks of units.
    delimiter : str, optional
        CSV delimiter (default: sniffed).
    decimal : str, optional
        CSV decimal mark, ``"."`` or ``","``; None (not given): ``"."``, or ``","`` in a
        ``;``-separated file whose numbers all have a decimal comma (read so, with a finding).
    source : str
        Where the mapping came from, for messages.
    """

    format: str | None = None
    time: ColumnSpec | None = None
    columns: dict = field(default_factory=dict)
    steering_ratio: float | None = None
    check_units: bool = True
    delimiter: str | None = None
    decimal: str | None = None
    source: str = ""

    def to_dict(self) -> dict:
        """Plain data as in a mapping file (round trip with :func:`mapping_from_dict`).

        Returns
        -------
        dict
        """
        out: dict[str, Any] = {}
        if self.format:
            out["format"] = self.format
        if self.steering_ratio is not None:
            out["steering_ratio"] = self.steering_ratio
        out["check_units"] = self.check_units
        if self.delimiter is not None:
            out["delimiter"] = self.delimiter
        if self.decimal is not None:
            out["decimal"] = self.decimal
        if self.time is not None:
            out["time"] = {k: v for k, v in self.time.to_dict().items() if k in _TIME_KEYS}
        out["columns"] = {k: s.to_dict() for k, s in self.columns.items()}
        return out


_TOP_KEYS = ("format", "time", "columns", "steering_ratio", "check_units", "delimiter", "decimal")
_COLUMN_KEYS = ("column", "unit", "sign", "scale", "offset")
_TIME_KEYS = ("column", "unit", "offset")


def _finite(x) -> bool:
    try:
        return math.isfinite(x)
    except OverflowError:  # an integer too large for a float
        return False


def unit_factor(unit: str, dimension: str, where: str) -> float:
    """SI factor of ``unit``, which must be of ``dimension``; errors start with ``where``.

    Parameters
    ----------
    unit : str
        A unit such as ``"deg/s"``.
    dimension : str
        One of :data:`diagbench.core.units.DIMENSIONS`.
    where : str
        Where the unit was given, for the message.

    Returns
    -------
    float
        ``value_SI = factor * value``.

    Raises
    ------
    UnitError
        Unknown unit or a unit of another dimension.
    """
    try:
        return convert_to_si(1.0, unit, dimension, where)
    except UnitError as err:
        msg = str(err)
        raise UnitError(msg if msg.startswith(where) else f"{where}: {msg}") from None


def _spec(raw, name: str, where: str, keys) -> ColumnSpec:
    if isinstance(raw, str):
        raw = {"column": raw}
    check_keys(raw, keys, where)
    col = raw.get("column")
    if not isinstance(col, str) or not col.strip():
        raise ConfigError(f"{where}.column: missing required key (the column name in the file)")
    if not col.isprintable():
        raise ConfigError(f"{where}.column: {col!r} holds a control character or line break; give the column "
                          "name as in the file's header")
    unit = raw.get("unit")
    if unit is not None:
        if isinstance(unit, bool) or not isinstance(unit, (str, int, float)):
            raise ConfigError(f"{where}.unit: expected a unit such as 'deg/s', got {unit!r}")
        unit = str(unit).strip()
        if not unit.isprintable():
            raise ConfigError(f"{where}.unit: unknown unit {unit!r} (it holds a control character or line break)")
        if not (name == "time" and unit.lower() == "hhmmss"):
            unit_factor(unit, CANONICAL[name][0], f"{where}.unit")
    sign = raw.get("sign", 1)
    if isinstance(sign, bool) or sign not in (1, -1):
        raise ConfigError(f"{where}.sign: must be 1 or -1, got {sign!r}")
    scale = raw.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not _finite(scale) or scale == 0:
        raise ConfigError(f"{where}.scale: must be a finite non-zero number, got {scale!r}")
    offset = raw.get("offset", 0.0)
    if isinstance(offset, str):
        quantity(offset, CANONICAL[name][0], f"{where}.offset")
    elif isinstance(offset, bool) or not isinstance(offset, (int, float)) or not _finite(offset):
        raise ConfigError(f"{where}.offset: expected a number or a quantity such as '0.1 deg/s', got {offset!r}")
    return ColumnSpec(col.strip(), unit, float(sign), float(scale), offset)


def mapping_from_dict(data, where: str = "mapping") -> ColumnMapping:
    """Validate a mapping given as a dict (strict keys, closest-name suggestions).

    Parameters
    ----------
    data : dict
        As read from a mapping YAML file.
    where : str
        Prefix of error messages (the file name).

    Returns
    -------
    ColumnMapping

    Raises
    ------
    ConfigError
        Unknown key (with the closest one), bad value or unit.
    """
    check_keys(data, _TOP_KEYS, where)
    fmt = data.get("format")
    if fmt is not None and fmt not in FORMATS:
        raise ConfigError(f"{where}.format: unknown format {fmt!r}, expected one of {list(FORMATS)}"
                          f"{closest(fmt, FORMATS)}")
    cols = data.get("columns") or {}
    check_keys(cols, [k for k in CANONICAL if k != "time"] + ["time"], f"{where}.columns")
    if "time" in cols:
        raise ConfigError(f"{where}.columns.time: give the time column at the top level ('time:'), not under columns")
    columns = {k: _spec(v, k, f"{where}.columns.{k}", _COLUMN_KEYS) for k, v in cols.items()}
    time = _spec(data["time"], "time", f"{where}.time", _TIME_KEYS) if data.get("time") is not None else None
    ratio = data.get("steering_ratio")
    if ratio is not None:
        ratio = quantity(ratio, "dimensionless", f"{where}.steering_ratio")
        if ratio <= 0:
            raise ConfigError(f"{where}.steering_ratio: must be > 0, got {ratio!r}")
    check = data.get("check_units", True)
    if not isinstance(check, bool):
        raise ConfigError(f"{where}.check_units: expected true or false, got {check!r}")
    delim = data.get("delimiter")
    if delim is not None and (not isinstance(delim, str) or len(delim) != 1):
        raise ConfigError(f"{where}.delimiter: expected one character such as ',' ';' or '\\t', got {delim!r}")
    dec = data.get("decimal")
    if dec is not None and dec not in (".", ","):
        raise ConfigError(f"{where}.decimal: expected '.' or ',', got {dec!r}")
    return ColumnMapping(fmt, time, columns, ratio, check, delim, dec, where)


def read_mapping_file(path) -> ColumnMapping:
    """Read and validate a mapping YAML file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ColumnMapping

    Raises
    ------
    ConfigError
        Missing file or bad content.
    """
    return mapping_from_dict(load_yaml(path, "mapping file"), str(path))


def as_mapping(mapping) -> ColumnMapping:
    """A :class:`ColumnMapping` from what a caller gives: none, a mapping, a dict or a YAML file.

    Parameters
    ----------
    mapping : None, ColumnMapping, dict, str or Path

    Returns
    -------
    ColumnMapping
        The empty mapping for None.

    Raises
    ------
    ConfigError
        Another type, or what :func:`mapping_from_dict` / :func:`read_mapping_file` refuse.
    """
    if mapping is None:
        return ColumnMapping()
    if isinstance(mapping, ColumnMapping):
        return mapping
    if isinstance(mapping, dict):
        return mapping_from_dict(mapping)
    if isinstance(mapping, (str, Path)):
        return read_mapping_file(mapping)
    raise ConfigError(f"mapping: expected None, a path or a dict, got {type(mapping).__name__}")
