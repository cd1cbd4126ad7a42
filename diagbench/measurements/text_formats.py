"""Text logs: CSV (one header line, units in it) and Racelogic VBOX ``.vbo`` -> :class:`~.raw_table.RawTable`.

Also what they share: the header units (:func:`split_header`), the refusal of a binary file
(:func:`check_text`) and the VBOX time of day (:func:`parse_hhmmss`).
"""
from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from diagbench.core.errors import DataError
from diagbench.measurements.mapping import ColumnMapping
from diagbench.measurements.raw_table import RawTable, check_size

__all__ = ["split_header", "check_text", "read_csv_table", "read_vbo_table", "parse_hhmmss"]


_HEADER_UNIT = re.compile(r"^(.*?)\s*(?:\[([^\]]*)\]|\(([^)]*)\))\s*$")


def split_header(text: str) -> tuple[str, str | None]:
    """``'yaw_rate [deg/s]' -> ('yaw_rate', 'deg/s')``; also ``(unit)``.

    Parameters
    ----------
    text : str
        One header cell.

    Returns
    -------
    (str, str or None)
        Name and unit.
    """
    text = text.strip().strip('"').strip()
    m = _HEADER_UNIT.match(text)
    if m and m.group(1):
        unit = m.group(2) if m.group(2) is not None else m.group(3)
        return m.group(1).strip(), unit.strip()
    return text, None


#: start of a file -> what it is, for a binary file given as a text log
_MAGIC = [(b"MDF     ", "an MDF file: set 'format: mdf' in the mapping or name it .mf4"),
          (b"MATLAB 5.0 MAT-file", "a MAT file: set 'format: mat' in the mapping or name it .mat"),
          (b"\x89HDF", "an HDF5 file (MAT v7.3?): save it with '-v7' or export CSV"),
          (b"PK\x03\x04", "a ZIP archive (an Excel .xlsx workbook?): export the sheet as CSV"),
          (b"\xd0\xcf\x11\xe0", "an Office file (an Excel .xls workbook?): export the sheet as CSV"),
          (b"\x93NUMPY", "a NumPy .npy array: give the folder of per-channel arrays (NAME.npy + NAME_t.npy)"),
          (b"\x1f\x8b", "a gzip archive: unpack it first")]
_TEXT_CONTROLS = set(b"\t\n\r\x0c\x1a")


def check_text(path: Path, raw: bytes) -> None:
    """Refuse a binary file given as a text log (a NUL byte or many control characters at its start).

    Parameters
    ----------
    path : Path
    raw : bytes
        The file (its first 8 kB are judged).

    Raises
    ------
    DataError
        The file is binary; the message says what it looks like when its start tells.
    """
    head = raw[:8192]
    controls = sum(1 for b in head if b < 32 and b not in _TEXT_CONTROLS)
    if b"\x00" not in head and controls <= 0.01 * len(head):
        return
    what = next((text for magic, text in _MAGIC if raw.startswith(magic)), None)
    hint = what or "export the log as text (CSV), or give its format (mdf, mat) in the mapping ('format:')"
    raise DataError(f"{path}: is a binary file, not a text log (CSV or VBO){'; it looks like ' if what else '; '}"
                    f"{hint}")


def _read_text(path: Path) -> list[str]:
    check_size(path)
    raw = path.read_bytes()
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):  # UTF-16 with its byte-order mark ("Unicode text" exports)
        try:
            return raw.decode("utf-16").splitlines()
        except UnicodeDecodeError:
            pass
    check_text(path, raw)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return text.splitlines()


def _to_float(rows: list[list[str]], names, lines, path) -> np.ndarray:
    try:
        cells = [[c if c.strip() else "nan" for c in r] for r in rows]
        return np.array(cells, dtype=float).reshape(len(rows), len(names))
    except ValueError:
        for r, line in zip(rows, lines):
            for c, name in zip(r, names):
                try:
                    float(c) if c.strip() else None
                except ValueError:
                    err = DataError(f"{path}: line {line}, column '{name}': cannot read {c.strip()!r} "
                                    "as a number")
                    err.cell = c
                    raise err from None
        raise  # pragma: no cover


def _table(path, names, units, rows, lines, aliases=None) -> RawTable:
    dup = [n for n in names if names.count(n) > 1]
    if dup:
        raise DataError(f"{path}: column '{dup[0]}' appears more than once in the header")
    data = _to_float(rows, names, lines, path) if rows else np.empty((0, len(names)))
    cols = {n: data[:, i] for i, n in enumerate(names)}
    return RawTable(cols, {n: u for n, u in zip(names, units) if u}, aliases or {}, np.asarray(lines, dtype=int))


def read_csv_table(path: Path, m: ColumnMapping) -> RawTable:
    """CSV with one header line (``#`` comment lines and blank lines are skipped).

    Parameters
    ----------
    path : Path
    m : ColumnMapping
        Gives ``delimiter`` and ``decimal``.

    Returns
    -------
    RawTable

    Raises
    ------
    DataError
        Empty file, ragged rows, a cell that is not a number, a duplicate column.
    """
    content = [(i + 1, s) for i, s in enumerate(_read_text(path)) if s.strip() and not s.lstrip().startswith("#")]
    if not content:
        raise DataError(f"{path}: empty file (no header line)")
    head_line, head = content[0]
    delim = m.delimiter or max([",", ";", "\t"], key=head.count)
    reader = csv.reader([s for _, s in content], delimiter=delim)
    rows = list(reader)
    header, rows = rows[0], rows[1:]
    names, units = zip(*(split_header(h) for h in header))
    names, lines = list(names), [ln for ln, _ in content[1:]]
    for r, ln in zip(rows, lines):
        if len(r) != len(names):
            raise DataError(f"{path}: line {ln}: expected {len(names)} fields like the header, got {len(r)}")
    notes = []
    if m.decimal is None and delim in (";", "\t") and _decimal_commas(rows):
        sep = "';'" if delim == ";" else "tab"
        notes.append(f"numbers with a decimal comma (like {_decimal_commas(rows)!r}) in a {sep}-separated file (a "
                     "European spreadsheet export): read with decimal ',' (set decimal: \",\" in the mapping to "
                     "say so)")
        rows = [[c.replace(",", ".") for c in r] for r in rows]
    elif m.decimal == ",":
        rows = [[c.replace(",", ".") for c in r] for r in rows]
    aliases = {h.strip().strip('"').strip(): n for h, n in zip(header, names)}
    try:
        table = _table(path, names, list(units), rows, lines, aliases)
    except DataError as err:
        if m.decimal != "," and _COMMA_NUMBER.match(str(getattr(err, "cell", ""))):
            raise DataError(f"{err} (a decimal comma? set decimal: \",\" in the mapping, and delimiter: \";\" if "
                            "the fields are separated by ';')") from None
        raise
    table.notes.extend(notes)
    return table


_COMMA_NUMBER = re.compile(r"^\s*[+-]?(\d+,\d*|,\d+)([eE][+-]?\d+)?\s*$")
_DOT_NUMBER = re.compile(r"^\s*[+-]?(\d+\.\d*|\.\d+)([eE][+-]?\d+)?\s*$")


def _decimal_commas(rows: list) -> str | None:
    """The first cell with a decimal comma when the numbers of ``rows`` use decimal commas, and none uses a
    decimal point (so reading ',' as the decimal mark is unambiguous); else None."""
    first = None
    for r in rows:
        for c in r:
            if "," in c:
                if not _COMMA_NUMBER.match(c):
                    return None
                first = first or c.strip()
            elif _DOT_NUMBER.match(c):
                return None
    return first


#: units of VBOX standard channels (by short column name); time is UTC HHMMSS.SS
_VBO_UNITS = {"time": "hhmmss", "lat": "deg", "long": "deg", "velocity": "km/h", "heading": "deg", "height": "m",
              "vert-vel": "km/h", "vertvel": "km/h", "vertical-velocity": "km/h"}
_VBO_STANDARD = set(_VBO_UNITS) | {"sats", "satellites", "event-1", "event1", "event-2", "event2", "solution_type",
                                   "avifileindex", "avisynctime"}


def read_vbo_table(path: Path, m: ColumnMapping) -> RawTable:
    """Racelogic VBOX ``.vbo`` text file.

    ``lat`` and ``long`` are converted from minutes to degrees (VBOX longitude is
    positive West; the table's ``long`` is positive East).  The ``time`` column
    keeps its HHMMSS.SS values (unit ``hhmmss``, converted by the loader).  Units of the
    non-standard channels come from ``[channel units]`` when its lines can be matched to
    the columns (a note says which); otherwise ``warnings`` says so.

    Parameters
    ----------
    path : Path
    m : ColumnMapping

    Returns
    -------
    RawTable

    Raises
    ------
    DataError
        No ``[column names]`` or ``[data]`` section, ragged rows, a value that is not a number.
    """
    sections: dict[str, list[tuple[int, str]]] = {}
    current = None
    for i, s in enumerate(_read_text(path)):
        t = s.strip()
        if t.startswith("[") and t.endswith("]"):
            current = t[1:-1].strip().lower()
            sections[current] = []
        elif current is not None:
            sections[current].append((i + 1, t))
    for need in ("column names", "data"):
        if need not in sections:
            raise DataError(f"{path}: not a VBOX .vbo file: no [{need}] section")
    names = " ".join(t for _, t in sections["column names"]).split()
    header = [t for _, t in sections.get("header", []) if t]
    units = [_VBO_UNITS.get(n.lower()) for n in names]
    notes, warnings = _vbo_units(names, units, sections)
    rows, lines = [], []
    for ln, t in sections["data"]:
        if t:
            rows.append(t.split())
            lines.append(ln)
            if len(rows[-1]) != len(names):
                raise DataError(f"{path}: line {ln}: expected {len(names)} values like [column names], "
                                f"got {len(rows[-1])}")
    aliases = dict(zip(header, names)) if len(header) == len(names) else {}
    table = _table(path, names, units, rows, lines, aliases)
    table.notes.extend(notes)
    table.warnings.extend(warnings)
    for n in names:
        if n.lower() == "lat":
            table.columns[n] = table.columns[n] / 60.0
        elif n.lower() == "long":
            table.columns[n] = -table.columns[n] / 60.0
    return table


def _vbo_units(names: list, units: list, sections: dict) -> tuple[list, list]:
    """Fill ``units`` from ``[channel units]``: one line per non-standard channel (blank = no unit).

    Blank lines are units too: the last blank line is the section separator, and further
    trailing blank lines are tried as units of the last channels; the list must match the
    non-standard columns, or all columns.  Returns (notes, warnings).
    """
    if "channel units" not in sections:
        return [], []
    lines = [t for _, t in sections["channel units"]]
    nonstd = [i for i, n in enumerate(names) if n.lower() not in _VBO_STANDARD]
    blanks = next((j for j in range(len(lines)) if lines[len(lines) - 1 - j]), len(lines))  # trailing
    for j in range(1, blanks + 1) if blanks else [0]:
        cand = lines[:len(lines) - j]
        for pairs in (nonstd, list(range(len(names)))):
            if cand and len(cand) == len(pairs):
                for i, u in zip(pairs, cand):
                    if u and names[i].lower() not in _VBO_UNITS:
                        units[i] = u
                used = [f"{names[i]} {u}" for i, u in zip(pairs, cand) if u and names[i].lower() not in _VBO_UNITS]
                return [f"units from [channel units]: {', '.join(used) or 'none given'}"], []
    listed = [t for t in lines if t]
    if not listed and not nonstd:
        return [], []
    return [], [f"[channel units] lists {len(lines) - blanks} line(s) ({', '.join(listed) or 'all blank'}) for "
                f"{len(nonstd)} non-standard column(s) ({', '.join(names[i] for i in nonstd)}) of {len(names)}: "
                "they cannot be matched and are not used; give the units in the mapping or the header"]


def parse_hhmmss(values, where: str = "time") -> np.ndarray:
    """UTC ``HHMMSS.SS`` -> seconds, continuing past midnight (``235959.9 -> 000000.0``).

    Parameters
    ----------
    values : array_like
        HHMMSS.SS numbers.
    where : str
        Prefix of the error message.

    Returns
    -------
    ndarray
        Seconds since the first day's midnight.

    Raises
    ------
    DataError
        A value that is not a time of day.
    """
    v = np.asarray(values, dtype=float)
    hh = np.floor(v / 10000.0)
    mm = np.floor((v - hh * 10000.0) / 100.0)
    ss = v - hh * 10000.0 - mm * 100.0
    bad = ~((hh >= 0) & (hh < 24) & (mm < 60) & (ss >= 0) & (ss < 60.0 + 1e-6))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise DataError(f"{where}: value {v[i]!r} (sample {i}) is not a UTC time HHMMSS.SS")
    t = hh * 3600.0 + mm * 60.0 + ss
    wraps = np.concatenate([[0], np.cumsum(np.diff(t) < -43200.0)])
    return t + 86400.0 * wraps
