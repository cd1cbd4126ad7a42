"""Strict reading of YAML mappings: unknown keys, missing keys, units, ranges.

A schema is a mapping ``key -> Field``.  :func:`read_mapping` returns plain SI
values and raises :class:`~diagbench.errors.ConfigError` naming the file, the
key and what was expected (and the closest valid key for a typo).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import yaml

from .errors import ConfigError, closest
from .units import parse_quantity

__all__ = ["Field", "read_mapping", "load_yaml", "check_keys", "choice", "REQUIRED"]

REQUIRED = object()


@dataclass(frozen=True)
class Field:
    """One key of a schema.

    Parameters
    ----------
    dimension : str or None
        Unit dimension (see :data:`diagbench.units.DIMENSIONS`); ``None`` for
        non-numeric values, which are passed through ``convert``.
    default : Any
        Default value, or :data:`REQUIRED`.
    minimum, maximum : float, optional
        Inclusive bounds on the SI value.
    positive : bool
        Require a value > 0.
    convert : callable, optional
        For non-numeric values: ``convert(value, where) -> value``.
    doc : str
        One line for the README schema.
    """

    dimension: str | None = "dimensionless"
    default: Any = REQUIRED
    minimum: float | None = None
    maximum: float | None = None
    positive: bool = False
    convert: Callable[[Any, str], Any] | None = None
    doc: str = ""


def load_yaml(path: str | Path, what: str = "file") -> dict:
    """Read a YAML mapping, with one-line errors for missing or malformed files.

    Parameters
    ----------
    path : str or Path
        The YAML file (UTF-8).
    what : str
        What the file is, for the "not found" message (``"scenario"``, ...).

    Returns
    -------
    dict
        The top-level mapping; ``{}`` for an empty file.

    Raises
    ------
    ConfigError
        The file does not exist, is not UTF-8 text or not valid YAML, or its
        top level is not a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: {what} not found")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}:{line} is not valid YAML ({getattr(err, 'problem', err)})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text (UTF-8) YAML file") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of keys at the top level, got {type(data).__name__}")
    return data


def choice(value, options, at: str):
    """``value`` if it is one of ``options``, else a one-line error with the closest option.

    Parameters
    ----------
    value : object
        The value given by the user.
    options : sequence of str
        The allowed values.
    at : str
        Where the value was given (``file.key``), for the message.

    Returns
    -------
    object
        ``value``.

    Raises
    ------
    ConfigError
        If ``value`` is not one of ``options``.
    """
    if value not in options:
        raise ConfigError(f"{at}: expected one of {list(options)}, got {value!r}{closest(value, options)}")
    return value


def check_keys(data: Mapping, valid, where: str) -> None:
    """Raise on the first key of ``data`` that is not in ``valid``.

    Parameters
    ----------
    data : mapping
        The mapping given by the user.
    valid : collection of str
        The allowed keys (a schema mapping works).
    where : str
        Location for error messages, e.g. ``"scenario.yaml.maneuver"``.

    Raises
    ------
    ConfigError
        ``data`` is not a mapping, or has a key not in ``valid`` (the message
        suggests the closest valid key).
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    for key in data:
        if key not in valid:
            raise ConfigError(f"{where}: unknown key '{key}'{closest(key, valid)}")


def read_mapping(data: Mapping | None, fields: Mapping[str, Field], where: str) -> dict:
    """Validate ``data`` against ``fields`` and return SI values for every field.

    A key that is absent or ``None`` takes the field's default (not checked
    against the bounds).  Numeric values may carry units (``"80 km/h"``) and
    are converted to SI before the bounds are checked.

    Parameters
    ----------
    data : mapping or None
        The mapping given by the user; ``None`` = empty.
    fields : mapping name -> Field
        The schema.
    where : str
        Location for error messages; keys are appended as ``where.key`` (or
        ``where key`` if ``where`` ends with ``":"``).

    Returns
    -------
    dict
        Every key of ``fields`` -> its SI value (or converted value, or default).

    Raises
    ------
    ConfigError
        Unknown key, missing required key, bad unit, or a value out of bounds.

    Examples
    --------
    >>> read_mapping({"speed": "72 km/h"}, {"speed": Field("speed"), "n": Field(default=3)}, "cfg")
    {'speed': 20.0, 'n': 3}
    """
    data = {} if data is None else data
    check_keys(data, fields, where)
    out = {}
    for key, f in fields.items():
        at = f"{where}.{key}" if where and not where.endswith(":") else f"{where} {key}"
        if key not in data or data[key] is None:
            if f.default is REQUIRED:
                raise ConfigError(f"{at}: missing required key" + (f" ({f.doc})" if f.doc else ""))
            out[key] = f.default
            continue
        raw = data[key]
        if f.dimension is None:
            out[key] = f.convert(raw, at) if f.convert else raw
            continue
        val = parse_quantity(raw, f.dimension, at)
        if f.positive and not val > 0:
            raise ConfigError(f"{at}: must be > 0, got {raw!r}")
        if f.minimum is not None and val < f.minimum:
            raise ConfigError(f"{at}: must be >= {f.minimum:g} (SI), got {raw!r}")
        if f.maximum is not None and val > f.maximum:
            raise ConfigError(f"{at}: must be <= {f.maximum:g} (SI), got {raw!r}")
        out[key] = val
    return out
