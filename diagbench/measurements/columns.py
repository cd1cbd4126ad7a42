"""Read the table and turn its columns into canonical SI signals (mapping, units, signs, offsets)."""
from __future__ import annotations

import difflib
import re
from pathlib import Path

import numpy as np

from diagbench.core.errors import DataError, UnitError, closest
from diagbench.core.units import convert_to_si, parse_quantity
from diagbench.measurements.binary_formats import npy_channels
from diagbench.measurements.mapping import CANONICAL, FORMATS, REQUIRED, SIGNALS, ColumnMapping, ColumnSpec, as_mapping
from diagbench.measurements.raw_table import RawTable
from diagbench.measurements.readers import READERS
from diagbench.measurements.text_formats import parse_hhmmss

__all__ = ["SUFFIX_FORMATS", "read_table", "resolve_columns", "columns_to_si", "check_time"]

#: file suffix -> format, when the mapping gives none
SUFFIX_FORMATS = {".csv": "csv", ".txt": "csv", ".tsv": "csv", ".vbo": "vbo", ".mf4": "mdf", ".mdf": "mdf",
                  ".mat": "mat"}
#: words that hint at a canonical signal in a foreign column name (for "closest present" hints)
_SYNONYMS = {
    "time": ("time", "timestamp", "utc"), "speed": ("velocity", "speed", "vx", "kmh"),
    "steer": ("steer", "delta", "wheel_angle"), "ay": ("lat_acc", "latacc", "y_accel", "accel_y", "acc_y", "ay"),
    "yaw_rate": ("yaw", "gyro_z"), "roll_rate": ("roll_rate", "rollrate", "gyro_x"), "roll": ("roll",),
    "steering_wheel": ("steer", "swa", "handwheel"),
}


def read_table(path, mapping, progress=None) -> tuple[Path, ColumnMapping, RawTable]:
    """Read a measurement file into a :class:`RawTable` (file units).

    Parameters
    ----------
    path : str or Path
    mapping : None, path, dict or ColumnMapping
    progress : callable, optional
        ``progress(done, total)`` as the file is read (bytes of a text log, channels of an MDF file).

    Returns
    -------
    (Path, ColumnMapping, RawTable)

    Raises
    ------
    DataError
        Missing file, unknown format, unreadable file.
    """
    path = Path(path)
    if path.is_dir():
        m = as_mapping(mapping)
        if m.format in (None, "npy") and npy_channels(path):
            return path, m, READERS["npy"](path, m, progress=progress)
        raise DataError(f"{path}: is a directory, not a measurement file; give a file in it{_listing(path)}, or a "
                        "folder of per-channel arrays (NAME.npy with its time base NAME_t.npy)")
    if not path.is_file():
        raise DataError(f"{path}: measurement file not found")
    m = as_mapping(mapping)
    if m.format == "npy":
        raise DataError(f"{path}: format npy is a folder of per-channel arrays (NAME.npy with NAME_t.npy); give "
                        "the folder, not a file")
    fmt = m.format or SUFFIX_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise DataError(f"{path}: cannot tell the file format from '{path.suffix}'; set 'format:' "
                        f"({'|'.join(FORMATS)}) in the mapping")
    return path, m, READERS[fmt](path, m, progress=progress)


def _listing(path: Path) -> str:
    """`` (it holds a.csv, b.csv, ...)`` for a directory given as a log."""
    try:
        names = sorted(p.name for p in path.iterdir() if p.is_file())
    except OSError:
        return ""
    if not names:
        return " (it holds no file)"
    return f" (it holds {', '.join(names[:5])}{', ...' if len(names) > 5 else ''})"


def _find(name: str, table: RawTable) -> str | None:
    if name in table.columns:
        return name
    if name in table.aliases:
        return table.aliases[name]
    low = [c for c in list(table.columns) + list(table.aliases) if c.lower() == name.lower()]
    if len(low) == 1:
        return table.aliases.get(low[0], low[0])
    return None


def _hint(name: str, present) -> str:
    norm = {c: re.sub(r"[^a-z0-9]+", "_", c.lower()) for c in present}
    for syn in _SYNONYMS.get(name, ()):
        for c, n in norm.items():
            if syn in n:
                return f"'{name}' (closest present: '{c}')"
    m = difflib.get_close_matches(name, list(present), n=1, cutoff=0.4)
    return f"'{name}' (closest present: '{m[0]}')" if m else f"'{name}' (no similar column)"


def _specs(m: ColumnMapping) -> dict:
    specs = {"time": m.time or ColumnSpec("time")}
    specs.update({k: m.columns.get(k) or ColumnSpec(k) for k in SIGNALS})
    return specs


def resolve_columns(path, m: ColumnMapping, table: RawTable) -> dict:
    """Which file column gives each canonical signal.

    Parameters
    ----------
    path : Path
        For messages.
    m : ColumnMapping
    table : RawTable

    Returns
    -------
    dict
        Canonical name -> column name, for the signals found.

    Raises
    ------
    DataError
        A column the mapping names is absent, or required signals are missing (with the
        closest present columns).
    """
    specs = _specs(m)
    named = [k for k in specs if k in m.columns or (k == "time" and m.time)]
    found = {k: _find(specs[k].column, table) for k in named}
    for k in named:
        if found[k] is None:
            raise DataError(f"{path}: the mapping reads {k} from column '{specs[k].column}', which is not in the "
                            f"file{closest(specs[k].column, list(table.columns))}")
    for k, s in specs.items():  # signals the mapping does not name: by canonical name, unclaimed columns only
        if k not in found:
            col = _find(s.column, table)
            found[k] = col if col not in found.values() else None
    missing = [k for k in ("time",) + REQUIRED if found[k] is None
               and not (k == "steer" and found["steering_wheel"] is not None)]
    if missing:
        free = [c for c in table.columns if c not in found.values()]
        parts = [_hint(k, free) + (" (or steering_wheel with the steering ratio)" if k == "steer" else "")
                 for k in missing]
        raise DataError(f"{path}: missing required columns: {', '.join(parts)}; map them in a mapping file")
    return {k: c for k, c in found.items() if c is not None}


def _column_to_si(path, table: RawTable, k: str, spec: ColumnSpec, col: str, x: np.ndarray):
    file_unit = table.units.get(col)
    unit = spec.unit or file_unit or CANONICAL[k][1]
    if spec.unit and file_unit and spec.unit != file_unit:
        table.notes.append(f"{k}: mapping unit '{spec.unit}' used instead of the file's '{file_unit}' "
                           f"for column '{col}'")
    if k == "time" and unit.lower() == "hhmmss":
        if not np.isfinite(x).all():
            check_time(x, table, col, path)
        y, factor = parse_hhmmss(x, f"{path}: column '{col}'"), 1.0
    else:
        try:
            factor = convert_to_si(1.0, unit, CANONICAL[k][0], f"column '{col}'")
        except UnitError as err:
            raise DataError(f"{path}: {err}; set the unit in the mapping") from None
        y = spec.sign * spec.scale * factor * x
    off = parse_quantity(spec.offset, CANONICAL[k][0], f"{path}: offset") if isinstance(spec.offset, str) \
        else float(spec.offset) * factor
    origin = {"column": col, "unit": unit, "sign": spec.sign, "scale": spec.scale, "offset": spec.offset}
    return y + off, origin, (spec.sign * spec.scale * factor, off, unit, factor)


def columns_to_si(path, m: ColumnMapping, table: RawTable, use: dict, vehicle=None):
    """Load the used columns and convert them to SI; derive ``steer`` from ``steering_wheel``.

    Parameters
    ----------
    path : Path
        For messages.
    m : ColumnMapping
    table : RawTable
    use : dict
        From :func:`resolve_columns`.
    vehicle : VehicleParams, name or path, optional
        Steering ratio when ``steer`` must come from ``steering_wheel``.

    Returns
    -------
    raw : dict
        ``"time"`` and canonical names -> SI arrays (the whole file).
    origin : dict
        Canonical name -> where it came from (``Measurement.origin``).
    gains : dict
        Canonical name -> ``(SI per file value, SI offset, unit, SI per unit)``.
    ratio : float or None
        The steering ratio when ``steer`` was derived.

    Raises
    ------
    DataError
        Bad unit for a column, missing steering ratio, missing time values.
    """
    specs = _specs(m)
    data = table.load(sorted(set(use.values())))
    raw, origin, gains, ratio = {}, {}, {}, None
    for k, col in use.items():
        raw[k], origin[k], gains[k] = _column_to_si(path, table, k, specs[k], col, np.asarray(data[col], dtype=float))
    if "steer" not in raw:
        ratio = m.steering_ratio or _ratio(vehicle)
        if ratio is None:
            raise DataError(f"{path}: column '{use['steering_wheel']}' (steering_wheel) needs the steering ratio: "
                            "pass vehicle=... or set steering_ratio in the mapping")
        raw["steer"] = raw["steering_wheel"] / ratio
        table.notes.append(f"steer = steering_wheel / {ratio:g}")
        origin["steer"] = {"from": "steering_wheel", "ratio": float(ratio)}
    return {k: raw[k] for k in ("time",) + SIGNALS if k in raw}, origin, gains, ratio


def _ratio(vehicle) -> float | None:
    if vehicle is None:
        return None
    if isinstance(vehicle, (str, Path)):
        from vehicle_models.params import load_vehicle

        vehicle = load_vehicle(vehicle)
    ratio = vehicle.steering.ratio
    return None if ratio is None else float(ratio)


def check_time(t, table, col, path) -> None:
    """Time values must all be present, and there must be two of them.

    Parameters
    ----------
    t : ndarray
        Time column (file values or seconds).
    table : RawTable
        For the line numbers.
    col : str
        Column name, for the message.
    path : Path
        For the message.

    Raises
    ------
    DataError
        A missing time value (first line named) or fewer than 2 samples.
    """
    bad = ~np.isfinite(t)
    has_lines = table.lines is not None and len(table.lines) == len(t)
    if bad.any():
        i = int(np.argmax(bad))
        where = f"line {table.lines[i]}" if has_lines else f"sample {i}"
        raise DataError(f"{path}: column '{col}' (time) has {int(bad.sum())} missing values, first at {where}")
    if t.size < 2:
        raise DataError(f"{path}: column '{col}' (time): need at least 2 samples, got {t.size}")
