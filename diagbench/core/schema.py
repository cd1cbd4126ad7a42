"""Strict reading of YAML mappings: unknown keys, missing keys, units, ranges.

A schema is a mapping ``key -> Field``.  :func:`read_mapping` returns plain SI
values and raises :class:`~diagbench.core.errors.ConfigError` naming the file, the
key and what was expected (and the closest valid key for a typo).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import yaml

from diagbench.core.errors import ConfigError, UnitError, closest
from diagbench.core.units import parse_quantity

__all__ = ["Field", "read_mapping", "load_yaml", "check_keys", "choice", "quantity", "REQUIRED", "MAX_YAML_BYTES",
           "MAX_YAML_DEPTH"]

REQUIRED = object()

#: largest YAML file read [bytes]; the tool's files are a few kB
MAX_YAML_BYTES = 1 << 20
#: deepest nesting of mappings and lists in a YAML file
MAX_YAML_DEPTH = 50


class _Refused(yaml.YAMLError):
    """A construct :class:`_SafeLoader` refuses (an alias, too deep a nesting), with its line."""

    def __init__(self, message: str, mark):
        super().__init__(message)
        self.message, self.mark = message, mark


class _SafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses aliases (``*name``, also ``<<: *name``), deep nesting and a key
    given twice in one mapping.

    Refusing aliases at composition means a "billion laughs" bomb fails at its first
    alias, before anything is expanded; anchors alone (``&name``) are harmless.  A key given
    twice would silently keep the last value (plain YAML loaders do): it is refused, with both lines.
    """

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if not isinstance(key_node, yaml.ScalarNode):
                    continue  # an unhashable key is refused by the constructor itself
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:
                    continue
                if first is not key_node:
                    text = key_node.value  # as written in the file (`null`, `1.0`), not as read
                    shown = f"'{text}'" if text.isprintable() else repr(text)
                    raise _Refused(f"key {shown} is given twice in the same mapping (first on line "
                                   f"{first.start_mark.line + 1}): give each key once (YAML would keep only the "
                                   "last value)", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)

    _depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise _Refused(f"YAML aliases (*{event.anchor}) are not allowed: write the value out in full",
                           event.start_mark)
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _Refused(f"nested deeper than {MAX_YAML_DEPTH} levels of mappings and lists",
                               self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _line(mark) -> str:
    return f" line {mark.line + 1}:" if mark is not None else ""


@dataclass(frozen=True)
class Field:
    """One key of a schema.

    Parameters
    ----------
    dimension : str or None
        Unit dimension (see :data:`diagbench.core.units.DIMENSIONS`); ``None`` for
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


def load_yaml(path: str | Path, what: str = "file", allow_list: bool = False) -> dict:
    """Read a YAML mapping, with one-line errors for missing or malformed files.

    Parameters
    ----------
    path : str or Path
        The YAML file (UTF-8).
    what : str
        What the file is, for the "not found" message (``"scenario"``, ...).
    allow_list : bool
        Also accept a list at the top level (e.g. a faults file).

    Returns
    -------
    dict or list
        The top-level mapping (or list, with ``allow_list``); ``{}`` for an empty file.

    Raises
    ------
    ConfigError
        The file does not exist, is larger than :data:`MAX_YAML_BYTES`, is not
        UTF-8 text or not valid YAML, uses an alias (``*name``: refused before
        anything is expanded, so a "billion laughs" bomb fails at once), nests
        deeper than :data:`MAX_YAML_DEPTH`, gives a key twice in one mapping (at any
        depth; the message names the key and both lines), or its top level is not a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: {what} not found")
    size = path.stat().st_size
    if size > MAX_YAML_BYTES:
        raise ConfigError(f"{path}: {what} is {size} bytes, larger than the {MAX_YAML_BYTES // 2**20} MiB "
                          f"({MAX_YAML_BYTES} bytes) limit for YAML files")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text (UTF-8) YAML file") from None
    try:
        data = yaml.load(text, Loader=_SafeLoader)  # noqa: S506 - a SafeLoader subclass
    except _Refused as err:
        raise ConfigError(f"{path}:{_line(err.mark)} {err.message}") from None
    except yaml.reader.ReaderError as err:
        line = text.count("\n", 0, err.position) + 1
        raise ConfigError(f"{path}: line {line} is not valid YAML (character #x{err.character:04x} is not "
                          "allowed)") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or getattr(err, "context", None) or "parse error"
        problem = " ".join(str(problem).split())
        raise ConfigError(f"{path}:{line} is not valid YAML ({problem})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict) and not (allow_list and isinstance(data, list)):
        raise ConfigError(f"{path}: expected a mapping of keys at the top level, got {type(data).__name__}")
    return data


def quantity(value, dimension: str, at: str) -> float:
    """:func:`~diagbench.core.units.parse_quantity`, also for an integer too large for a float.

    YAML reads ``1000...0`` (400 digits) as an exact integer; it is refused here as
    not finite instead of overflowing in the conversion.  A string with a control
    character or line break is refused with its ``repr``, so the message stays one line.

    Parameters
    ----------
    value : float, int or str
        As given by the user.
    dimension : str
        One of :data:`diagbench.core.units.DIMENSIONS`.
    at : str
        Where the value was given (``file.key``), for the message.

    Returns
    -------
    float
        The finite SI value.

    Raises
    ------
    UnitError
        As :func:`~diagbench.core.units.parse_quantity`.
    """
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 1e308:
        raise UnitError(f"{at}: value must be finite, got an integer of {len(str(abs(value)))} digits")
    if isinstance(value, str) and not value.isprintable():
        raise UnitError(f"{at}: cannot read {value!r} as a number with a unit (a {dimension}): "
                        "it holds a control character or line break")
    return parse_quantity(value, dimension, at)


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
            shown = f"'{key}'" if str(key).isprintable() else repr(str(key))  # one line, whatever the key
            raise ConfigError(f"{where}: unknown key {shown}{closest(key, valid)}")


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
        val = quantity(raw, f.dimension, at)
        if f.positive and not val > 0:
            raise ConfigError(f"{at}: must be > 0, got {raw!r}")
        if f.minimum is not None and val < f.minimum:
            raise ConfigError(f"{at}: must be >= {f.minimum:g} (SI), got {raw!r}")
        if f.maximum is not None and val > f.maximum:
            raise ConfigError(f"{at}: must be <= {f.maximum:g} (SI), got {raw!r}")
        out[key] = val
    return out
