"""Text logs: CSV (one header line, units in it) and Racelogic VBOX ``.vbo`` -> :class:`~.raw_table.RawTable`.

Also what they share: the header units (:func:`split_header`), the refusal of a binary file
(:func:`check_text`) and the VBOX time of day (:func:`parse_hhmmss`).
"""
from __future__ import annotations

import csv
import itertools
import re
from pathlib import Path

import numpy as np

from diagbench.core.errors import DataError
from diagbench.measurements.mapping import ColumnMapping
from diagbench.measurements.raw_table import RawTable, check_size
from diagbench.measurements.text_blocks import Columns, NotUtf8, cell_error, content_lines, drain, parse_block, text_blocks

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
                    raise cell_error(path, line, name, c) from None
        raise  # pragma: no cover


def _with_encoding(read, path: Path):
    """``read(encoding)`` as UTF-8, or as Latin-1 when the file is not UTF-8 (a whole read decides so too)."""
    check_size(path)
    try:
        return read("utf-8")
    except NotUtf8:
        return read("latin-1")


def read_csv_table(path: Path, m: ColumnMapping, progress=None) -> RawTable:
    """CSV with one header line (``#`` comment lines and blank lines are skipped), read a block at a time.

    Parameters
    ----------
    path : Path
    m : ColumnMapping
        Gives ``delimiter`` and ``decimal``.
    progress : callable, optional
        ``progress(bytes_read, file_size)`` as the file is read.

    Returns
    -------
    RawTable

    Raises
    ------
    DataError
        Empty file, ragged rows, a cell that is not a number, a duplicate column.
    """
    return _with_encoding(lambda enc: _read_csv(path, m, enc, progress), path)


def _csv_header(blocks) -> tuple:
    """The header line (its number and text) and the blocks after it (the rest of its block first)."""
    for start, lines, _ in blocks:
        for i, s in enumerate(lines):
            if s.strip() and not s.lstrip().startswith("#"):
                return start + i, s, itertools.chain([(start + i + 1, lines[i + 1:], None)], blocks)
    return None, None, blocks


def _read_csv(path: Path, m: ColumnMapping, enc: str, progress) -> RawTable:
    blocks = text_blocks(path, check_text, enc, progress)
    head_line, head, blocks = _csv_header(blocks)
    if head is None:
        raise DataError(f"{path}: empty file (no header line)")
    delim = m.delimiter or max([",", ";", "\t"], key=head.count)
    header = next(csv.reader([head], delimiter=delim))
    names, units = (list(x) for x in zip(*(split_header(h) for h in header)))
    notes, comma = [], m.decimal == ","
    if m.decimal is None and delim in (";", "\t"):
        first = _decimal_commas(path, enc, delim, len(names))
        if first:
            sep = "';'" if delim == ";" else "tab"
            notes.append(f"numbers with a decimal comma (like {first!r}) in a {sep}-separated file (a European "
                         "spreadsheet export): read with decimal ',' (set decimal: \",\" in the mapping to say so)")
            comma = True
    cols, failed = Columns(len(names)), None
    try:
        for start, lines, _ in blocks:
            failed = _csv_block(path, names, delim, comma, start, lines, cols, failed)
    except DataError:
        if enc == "utf-8":
            drain(blocks)  # a whole read would have taken a file that is not UTF-8 as Latin-1
        raise
    dup = [n for n in names if names.count(n) > 1]
    if dup:
        raise DataError(f"{path}: column '{dup[0]}' appears more than once in the header")
    if failed is not None:
        if m.decimal != "," and _COMMA_NUMBER.match(str(getattr(failed, "cell", ""))):
            raise DataError(f"{failed} (a decimal comma? set decimal: \",\" in the mapping, and delimiter: \";\" "
                            "if the fields are separated by ';')") from None
        raise failed
    values, rows = cols.finish()
    aliases = {h.strip().strip('"').strip(): n for h, n in zip(header, names)}
    return RawTable(dict(zip(names, values)), {n: u for n, u in zip(names, units) if u}, aliases, rows, notes)


def _csv_block(path, names, delim, comma, start, lines, cols: Columns, failed):
    """Read one block's rows into ``cols``: numpy's reader when every line is a row of numbers, else row by row
    (a ragged row raises at once; the first cell that is not a number is returned, and raised once no row
    is ragged: a whole read checks every row's length first)."""
    fast = [s.replace(",", ".") for s in lines] if comma and delim != "," else lines
    values = parse_block(fast, len(names), delim) if failed is None else None
    if values is not None:
        cols.add(values, np.arange(start, start + len(lines)))
        return failed
    content, numbers = content_lines(start, lines)
    rows = list(csv.reader(content, delimiter=delim))
    for r, ln in zip(rows, numbers):
        if len(r) != len(names):
            raise DataError(f"{path}: line {ln}: expected {len(names)} fields like the header, got {len(r)}")
    if failed is not None or not rows:
        return failed
    if comma:
        rows = [[c.replace(",", ".") for c in r] for r in rows]
    try:
        cols.add(_to_float(rows, names, numbers, path), numbers)
    except DataError as err:
        return err
    return None


_COMMA_NUMBER = re.compile(r"^\s*[+-]?(\d+,\d*|,\d+)([eE][+-]?\d+)?\s*$")
_DOT_NUMBER = re.compile(r"^\s*[+-]?(\d+\.\d*|\.\d+)([eE][+-]?\d+)?\s*$")


def _decimal_commas(path: Path, enc: str, delim: str, ncols: int) -> str | None:
    """The first cell with a decimal comma when the numbers of the file use decimal commas, and none uses a
    decimal point (so reading ',' as the decimal mark is unambiguous); else None.  A pass over the file
    before it is read (it stops at the first cell with a decimal point)."""
    first = None
    _, _, blocks = _csv_header(text_blocks(path, check_text, enc))
    for start, lines, _ in blocks:
        fast = "." not in "".join(lines) and parse_block([s.replace(",", ".") for s in lines], ncols, delim)
        if fast is not None and fast is not False:  # no decimal point; every cell a number once ',' is '.'
            if first is None:
                first = next((c.strip() for s in lines if "," in s for c in s.split(delim) if "," in c), None)
            continue
        for r in csv.reader(content_lines(start, lines)[0], delimiter=delim):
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


def read_vbo_table(path: Path, m: ColumnMapping, progress=None) -> RawTable:
    """Racelogic VBOX ``.vbo`` text file, read a block at a time.

    ``lat`` and ``long`` are converted from minutes to degrees (VBOX longitude is
    positive West; the table's ``long`` is positive East).  The ``time`` column
    keeps its HHMMSS.SS values (unit ``hhmmss``, converted by the loader).  Units of the
    non-standard channels come from ``[channel units]`` when its lines can be matched to
    the columns (a note says which); otherwise ``warnings`` says so.

    Parameters
    ----------
    path : Path
    m : ColumnMapping
    progress : callable, optional
        ``progress(bytes_read, file_size)`` as the file is read.

    Returns
    -------
    RawTable

    Raises
    ------
    DataError
        No ``[column names]`` or ``[data]`` section, ragged rows, a value that is not a number.
    """
    return _with_encoding(lambda enc: _read_vbo(path, enc, progress), path)


class _VboData:
    """The ``[data]`` rows of a .vbo as they come (held back until ``[column names]`` is known)."""

    def __init__(self, path):
        self.path, self.names, self.cols, self.failed, self.held = path, None, None, None, []

    def start(self, names) -> None:
        """A ``[data]`` section starts (a second one replaces the first, as a whole read does)."""
        self.names, self.failed, self.held = names, None, []
        self.cols = None if names is None else Columns(len(names))

    def add(self, items: list) -> None:
        """(line, stripped text) of data lines, in order."""
        if self.names is None:
            self.held += items
            return
        items = [(ln, t) for ln, t in items if t]
        texts = [t for _, t in items]
        values = parse_block(texts, len(self.names), None) if self.failed is None else None
        if values is not None:
            self.cols.add(values, np.asarray([ln for ln, _ in items], dtype=int))
            return
        rows = [t.split() for t in texts]
        for r, (ln, _) in zip(rows, items):
            if len(r) != len(self.names):
                raise DataError(f"{self.path}: line {ln}: expected {len(self.names)} values like [column names], "
                                f"got {len(r)}")
        if self.failed is None and rows:
            try:
                self.cols.add(_to_float(rows, self.names, [ln for ln, _ in items], self.path),
                              np.asarray([ln for ln, _ in items], dtype=int))
            except DataError as err:
                self.failed = err


def _vbo_sections(blocks, data: _VboData) -> dict:
    """The sections of a .vbo other than ``[data]`` (line, stripped text); the data rows go to ``data``."""
    sections: dict[str, list[tuple[int, str]]] = {}
    current = None
    for start, lines, text in blocks:
        if current == "data" and "[" not in text:  # a block of data rows only
            values = parse_block(lines, len(data.names), None) if data.names and data.failed is None else None
            if values is not None:
                data.cols.add(values, np.arange(start, start + len(lines)))
            else:
                data.add([(start + i, s.strip()) for i, s in enumerate(lines)])
            continue
        rows = []
        for i, s in enumerate(lines):
            t = s.strip()
            if t.startswith("[") and t.endswith("]"):
                data.add(rows)
                rows, current = [], t[1:-1].strip().lower()
                sections[current] = []
                if current == "data":
                    cn = sections.get("column names")
                    data.start(None if cn is None else " ".join(x for _, x in cn).split())
            elif current == "data":
                rows.append((start + i, t))
            elif current is not None:
                sections[current].append((start + i, t))
        data.add(rows)
    return sections


def _read_vbo(path: Path, enc: str, progress) -> RawTable:
    blocks = text_blocks(path, check_text, enc, progress)
    data = _VboData(path)
    try:
        sections = _vbo_sections(blocks, data)
    except DataError:
        if enc == "utf-8":
            drain(blocks)
        raise
    for need in ("column names", "data"):
        if need not in sections:
            raise DataError(f"{path}: not a VBOX .vbo file: no [{need}] section")
    names = " ".join(t for _, t in sections["column names"]).split()
    if data.names is None:  # [column names] after [data]: read the rows held back
        held = data.held
        data.start(names)
        data.add(held)
    header = [t for _, t in sections.get("header", []) if t]
    units = [_VBO_UNITS.get(n.lower()) for n in names]
    notes, warnings = _vbo_units(names, units, sections)
    dup = [n for n in names if names.count(n) > 1]
    if dup:
        raise DataError(f"{path}: column '{dup[0]}' appears more than once in the header")
    if data.failed is not None:
        raise data.failed
    values, lines = data.cols.finish()
    aliases = dict(zip(header, names)) if len(header) == len(names) else {}
    cols = dict(zip(names, values))
    for n in names:
        if n.lower() == "lat":
            cols[n] = cols[n] / 60.0
        elif n.lower() == "long":
            cols[n] = -cols[n] / 60.0
    return RawTable(cols, {n: u for n, u in zip(names, units) if u}, aliases, lines, notes, warnings=warnings)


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
