"""``load_measurement``: read table -> columns to SI -> time base -> cut -> units -> segments -> held
-> invalid values -> clean -> assemble.  Each step is one short function on a :class:`_Log`."""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from diagbench.core.errors import ArgumentError, DataError, closest
from diagbench.measurements.cleaning import BRIDGE_MAX_S, INVALID_KINDS, LIMIT_TEXT, bridge_linear, invalid_masks, invalid_runs
from diagbench.measurements.columns import check_time, columns_to_si, read_table, resolve_columns
from diagbench.measurements.held import HELD_CHOICES, detect_held, reconstruct_held
from diagbench.measurements.mapping import REQUIRED, SIGNALS
from diagbench.measurements.measurement import Measurement
from diagbench.measurements.plausibility import check_channel_unit, check_kinematics, check_time_unit
from diagbench.measurements.quality import find_spikes, quality_report
from diagbench.measurements.raw_table import RawTable
from diagbench.measurements.records import FINDING_KINDS, Finding, HeldChannel
from diagbench.measurements.segments import MAX_REPORTED, Removal, assemble, keep_pieces, split_pieces, time_pieces, trim_pieces

__all__ = ["load_measurement"]

_KIND_TEXT = {"nonfinite": "not a number", "limit": "beyond the physical limit", "spike": "spike"}
_KIND_PLURAL = {"nonfinite": "not a number", "limit": "beyond the physical limit", "spike": "spikes"}


@dataclass
class _Log:
    """Working state of one load (whole-file arrays; ``window`` marks the samples after the cut)."""

    path: Path
    mapping: object
    check: bool
    table: RawTable
    use: dict = field(default_factory=dict)
    raw: dict = field(default_factory=dict)        # "time" and signals, SI, whole file
    origin: dict = field(default_factory=dict)
    gains: dict = field(default_factory=dict)      # name -> (SI per file value, SI offset, unit, SI per unit)
    ratio: float | None = None                     # steer = steering_wheel / ratio when derived
    window: np.ndarray | None = None
    dt: float = float("nan")
    nolimits: set = field(default_factory=set)
    held: dict = field(default_factory=dict)
    bad: dict = field(default_factory=dict)        # name -> {kind: mask}
    left: dict = field(default_factory=dict)       # name -> mask of invalid samples left NaN
    removal: Removal | None = None
    findings: list = field(default_factory=list)
    cut: dict = field(default_factory=lambda: {"start": None, "end": None})
    rows: np.ndarray | None = None                 # file row of each sample (None: every row of the file)
    file_raw: dict | None = None                   # the whole file in SI when repeated rows were dropped
    repeated: dict = field(default_factory=lambda: {"duplicate_rows": 0, "repeated_times": 0})
    spikes: dict = field(default_factory=dict)     # name -> find_spikes(raw[k]) (the quality report's)

    @property
    def t(self) -> np.ndarray:
        return self.raw["time"]

    @property
    def t_file(self) -> np.ndarray:
        return self.raw["time"] if self.file_raw is None else self.file_raw["time"]

    @property
    def channels(self) -> list:
        """Signals judged on their own (a derived steer follows its steering_wheel)."""
        return [k for k in SIGNALS if k in self.raw and not (k == "steer" and self.ratio is not None)]

    @property
    def required(self) -> list:
        return [k for k in self.channels if k in REQUIRED or (k == "steering_wheel" and self.ratio is not None)]

    def at(self, i: int) -> str:
        """Where sample ``i`` is: log time and file line."""
        return self.at_file(i if self.rows is None else int(self.rows[i]))

    def at_file(self, i: int) -> str:
        """Where row ``i`` of the file is (an index into the whole file's arrays)."""
        lines, t = self.table.lines, self.t_file
        line = f" (line {lines[i]})" if lines is not None and len(lines) == len(t) else ""
        return f"t = {t[i] - t[0]:.3f} s{line}"

    def note(self, kind: str, message: str, signal: str | None = None) -> None:
        self.findings.append(Finding(kind, message, signal))


#: share of a load's time done at the end of each step (measured on a 2-million-row CSV): progress's fraction
_ENDS = {"read": 0.35, "time": 0.4, "held": 0.45, "invalid": 0.75, "clean": 0.8, "assemble": 1.0}


def load_measurement(path, mapping=None, vehicle=None, *, check_units: bool | None = None, start=None, end=None,
                     held: str = "reconstruct", min_segment: float = 2.0, progress=None) -> Measurement:
    """Read a measurement file into canonical SI signals, as it comes off a test track.

    Parameters
    ----------
    path : str or Path
        CSV, VBOX ``.vbo``, MDF4 (``.mf4``, needs asammdf) or ``.mat`` file.
    mapping : None, path, dict or ColumnMapping
        Column names, units, signs and offsets (see the package docstring).
    vehicle : VehicleParams, name or path, optional
        Gives the steering ratio when only ``steering_wheel`` is present.
    check_units : bool, optional
        Override the mapping's ``check_units`` (plausibility checks of units).
    start, end : float, optional
        Keep only log time ``start <= t - t_first <= end`` [s since the file's first
        sample]; cut before anything else is judged.
    held : {"reconstruct", "keep"}
        Sample-and-hold channels: rebuild them by interpolation between their updates,
        or keep the held values (they are reported either way).
    min_segment : float
        Shortest segment of uniform sampling kept [s].
    progress : callable, optional
        ``progress(fraction)`` with the fraction of the load done (0 to 1): as the file is read
        (its bytes, or an MDF file's channels), then after each step.

    Returns
    -------
    Measurement
        Cleaned signals on the kept segments; ``findings`` say what was done.

    Raises
    ------
    ArgumentError
        A bad ``start``, ``end``, ``held`` or ``min_segment`` (a ConfigError; its
        ``argument`` names it, for the CLI to report its option).
    DataError
        Missing file, missing columns, missing time values, implausible units, a cut
        outside the log, no segment at least ``min_segment`` long.
    """
    _check_options(start, end, held, min_segment)
    on_read = None if progress is None else (lambda d, n: progress(_ENDS["read"] * (d / n if n else 1.0)))
    step = (lambda name: None) if progress is None else (lambda name: progress(_ENDS[name]))
    log = _read_table(path, mapping, check_units, on_read)
    _map_columns(log, vehicle)
    _time_base(log)
    log.table = replace(log.table, columns={})  # the file's values are in log.raw now (a long log's memory)
    step("time")
    _cut(log, start, end)
    _check_channels(log)
    pieces = _segment_time(log)
    _detect_held(log, pieces, held)
    step("held")
    _mark_invalid(log)
    step("invalid")
    pieces = _keep(log, _cut_invalid(log, pieces), min_segment)
    cleaned = _clean(log, pieces)
    step("clean")
    m = _assemble(log, pieces, cleaned)
    return step("assemble") or m


def _number(value, name: str) -> float:
    try:
        finite = math.isfinite(value)
    except (TypeError, OverflowError):  # not a number, or an integer too large for a float
        finite = False
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not finite:
        raise ArgumentError(name, f"expected a finite number of seconds, got {value!r}")
    return float(value)


def _check_options(start, end, held, min_segment) -> None:
    if held not in HELD_CHOICES:
        raise ArgumentError("held", f"expected one of {list(HELD_CHOICES)}, got {held!r}"
                                    f"{closest(str(held), HELD_CHOICES)}")
    if _number(min_segment, "min_segment") < 0:
        raise ArgumentError("min_segment", f"must be >= 0 s, got {min_segment!r}")
    s = None if start is None else _number(start, "start")
    e = None if end is None else _number(end, "end")
    if s is not None and s < 0:
        raise ArgumentError("start", f"must be >= 0 s of log time (seconds since the first sample), got {start!r}")
    if e is not None and e <= 0:
        raise ArgumentError("end", f"must be > 0 s of log time (seconds since the first sample), got {end!r}")
    if s is not None and e is not None and s >= e:
        raise ArgumentError("start", f"must be less than end, got start = {start!r} s and end = {end!r} s")


# ----------------------------------------------------------------------------- read and map
def _read_table(path, mapping, check_units, progress=None) -> _Log:
    path, m, table = read_table(path, mapping, progress)
    return _Log(path, m, m.check_units if check_units is None else bool(check_units), table)


def _map_columns(log: _Log, vehicle) -> None:
    log.use = resolve_columns(log.path, log.mapping, log.table)
    log.raw, log.origin, log.gains, log.ratio = columns_to_si(log.path, log.mapping, log.table, log.use, vehicle)
    for n in log.table.notes:
        log.note("read", n)
    for w in log.table.warnings:
        log.note("units", w)


# ----------------------------------------------------------------------------- time, cut, units
def _time_base(log: _Log) -> None:
    check_time(log.t, log.table, log.use["time"], log.path)
    log.removal = Removal(log.t.size)
    _drop_repeated(log)
    col = log.use["time"]
    stated = bool(log.table.units.get(col)) or (log.mapping.time is not None and log.mapping.time.unit is not None)
    f = check_time_unit(log.t, log.raw, stated, col, log.path, log.check)
    if f is not None:
        log.findings.append(f)


class _RowRemoval(Removal):
    """A :class:`Removal` over the file's rows, marked through the samples left after repeated rows went."""

    def __init__(self, n: int, rows: np.ndarray):
        super().__init__(n)
        self.rows = rows

    def mark(self, sel, reason: str) -> int:
        return super().mark(self.rows[np.arange(self.rows.size)[sel]], reason)

    def mark_rows(self, rows, reason: str) -> int:
        """Mark rows of the file (not samples)."""
        return super().mark(rows, reason)


#: reasons of the rows dropped by :func:`_drop_repeated` (a finding sums them up; they are not listed one by one)
_REPEATED = ("an exact duplicate of the row before it", "a repeated time stamp")


def _file_columns(log: _Log) -> tuple[list, np.ndarray]:
    """Names and values (rows x columns) that make a row of the file: every column when the table is
    read whole, else the columns loaded."""
    n = log.t.size
    cols = {k: v for k, v in log.table.columns.items() if v is not None and np.shape(v) == (n,)} \
        if log.table.loader is None else {}
    if not cols:
        cols = {log.use[k]: log.raw[k] for k in log.raw if k in log.use}
    return list(cols), np.column_stack([np.asarray(v, dtype=float) for v in cols.values()])


def _drop_repeated(log: _Log) -> None:
    """Rows with the time stamp of the row before: an exact copy (all columns equal) is a duplicate row,
    otherwise a repeated time stamp; the first row of each time stamp is kept, the others are dropped
    (with a finding, and in ``quality.repeated``).  Time going backwards is left to the segments."""
    t = log.t
    same = np.flatnonzero(np.diff(t) == 0) + 1
    if not same.size:
        return
    starts = np.concatenate([[0], np.flatnonzero(np.diff(t) != 0) + 1])
    first = starts[np.searchsorted(starts, same, side="right") - 1]
    names, x = _file_columns(log)
    a, b = x[same], x[first]
    differ = ~((a == b) | (np.isnan(a) & np.isnan(b)))
    exact = ~differ.any(axis=1)
    rows = np.setdiff1d(np.arange(t.size), same)
    removal = _RowRemoval(t.size, rows)
    removal.mark_rows(same[exact], _REPEATED[0])
    removal.mark_rows(same[~exact], f"{_REPEATED[1]}: the first row with this time is kept")
    log.removal, log.rows, log.file_raw = removal, rows, log.raw
    log.raw = {k: v[rows] for k, v in log.raw.items()}
    n_exact, n_other = int(exact.sum()), int((~exact).sum())
    log.repeated = {"duplicate_rows": n_exact, "repeated_times": n_other}
    if n_exact:
        i = int(same[exact][0])
        log.note("repeated", f"time: {n_exact} exact duplicate row{'s' if n_exact > 1 else ''} dropped (a row "
                             f"repeated whole, as logger exports do), the first at {log.at_file(i)}")
    if n_other:
        j = int(np.argmax(~exact))
        i, i0 = int(same[j]), int(first[j])
        cols = [names[c] for c in np.flatnonzero(differ[j])]
        shown = ", ".join(f"{c} {x[i0, names.index(c)]:.6g} then {x[i, names.index(c)]:.6g}" for c in cols[:3])
        log.note("repeated", f"time: {n_other} repeated time stamp{'s' if n_other > 1 else ''} with other values "
                             f"(the first at {log.at_file(i)}: {shown}{', ...' if len(cols) > 3 else ''}): the "
                             f"first row of each time stamp is kept, the other {n_other} row"
                             f"{'s are' if n_other > 1 else ' is'} dropped")


def _cut(log: _Log, start, end) -> None:
    tl = log.t - log.t[0]
    span = f"the log lasts {tl.max():.6g} s"
    if start is not None and start > tl.max():
        raise DataError(f"{log.path}: start = {start:g} s is beyond the end of the log ({span})")
    lo = -np.inf if start is None else start
    hi = np.inf if end is None else end
    log.window = (tl >= lo) & (tl <= hi)
    n = int(log.window.sum())
    given = ", ".join(f"{k} = {v:g} s" for k, v in (("start", start), ("end", end)) if v is not None)
    if n < 2:
        raise DataError(f"{log.path}: {given} leave {n} sample(s) of the log ({span})")
    log.cut = {"start": None if start is None else float(start), "end": None if end is None else float(end)}
    if start is not None:
        log.removal.mark(~log.window & (tl < lo), f"before start = {start:g} s")
    if end is not None:
        log.removal.mark(~log.window, f"after end = {end:g} s")
    if given:
        log.note("cut", f"{given} (log time; {span}): {n} of {tl.size} samples kept, {tl.size - n} left out")


def _check_channels(log: _Log) -> None:
    for k in log.channels:
        if not np.isfinite(log.raw[k][log.window]).any():
            msg = f"column '{log.use[k]}' ({k}) has no numeric value in the {int(log.window.sum())} samples read"
            if k in log.required:
                raise DataError(f"{log.path}: {msg}")
            log.note("invalid", f"{msg}: left NaN (optional channel)", k)
            continue
        _, _, unit, factor = log.gains[k]
        f = check_channel_unit(k, log.raw[k][log.window], unit, factor, log.use[k],
                               k in log.mapping.columns, log.path, log.check)
        if f is not None:
            log.nolimits.add(k)
            log.findings.append(f)


# ----------------------------------------------------------------------------- segments, held, invalid
def _segment_time(log: _Log) -> list:
    idx = np.flatnonzero(log.window)
    pieces, found, log.dt = time_pieces(log.t, int(idx[0]), int(idx[-1]) + 1, log.at)
    if not math.isfinite(log.dt):
        raise DataError(f"{log.path}: column '{log.use['time']}' (time) never increases "
                        f"(from {log.t[idx[0]]:.6g} s over {idx.size} samples)")
    log.findings.extend(found)
    return split_pieces(pieces, ~log.window)


def _detect_held(log: _Log, pieces: list, mode: str) -> None:
    rate = 1.0 / log.dt
    for k in log.channels:
        res = detect_held(log.raw[k] if log.window.all() else np.where(log.window, log.raw[k], np.nan), pieces)
        if res is None:
            continue
        period, updates = res
        h = HeldChannel(k, period, rate / period, rate, updates, mode == "reconstruct")
        log.held[k] = h
        what = ("rebuilt by linear interpolation between the updates, each placed where it changed "
                "(held='keep' leaves it)" if h.reconstructed else "kept as held (held='keep')")
        log.note("held", f"{k}: sample-and-hold, changes every {period:.3g} samples: {h.rate_hz:.3g} Hz updates "
                         f"in a {rate:.4g} Hz log ({updates} updates); {what}", k)


def _mark_invalid(log: _Log) -> None:
    whole = bool(log.window.all())
    for k in log.channels:  # below: when every sample is in the window, the quality report's spikes too
        x = log.raw[k] if whole else np.where(log.window, log.raw[k], np.nan)
        masks = invalid_masks(k, x, limits=k not in log.nolimits, held=k in log.held)
        masks["nonfinite"] &= log.window
        log.bad[k] = masks
        if whole:  # found now while fewer arrays are alive; those of invalid_masks when the values are the same
            same = k not in log.held and not masks["limit"].any() and not np.isinf(x).any()
            log.spikes[k] = np.flatnonzero(masks["spike"]) if same else find_spikes(x)


def _bad(log: _Log, k: str) -> np.ndarray:
    return np.logical_or.reduce([log.bad[k][c] for c in INVALID_KINDS])


def _max_run(log: _Log, k: str) -> int:
    one = int(round(log.held[k].period)) if k in log.held else 1
    return max(one, int(math.floor(BRIDGE_MAX_S / log.dt + 1e-9)))


def _run_text(log: _Log, k: str, a: int, b: int, pieces: list) -> str:
    kinds = [_KIND_TEXT[c] for c in INVALID_KINDS if log.bad[k][c][a:b].any()]
    edge = any(a == p0 or b == p1 for p0, p1 in pieces)
    whole = any(a == p0 and b == p1 for p0, p1 in pieces)
    why = "the whole segment" if whole else "at the edge of a segment (nothing to bridge from)" if edge else \
        f"{(b - a) * log.dt:.3g} s, longer than the {_max_run(log, k) * log.dt:.3g} s that are bridged"
    span = f"at {log.at(a)}" if b - a == 1 else f"from {log.at(a)} to {log.at(b - 1)}"
    return f"{k}: {b - a} invalid sample(s) ({', '.join(kinds)}) {span}: {why}"


def _runs_of(mask: np.ndarray) -> list:
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _cut_invalid(log: _Log, pieces: list) -> list:
    cut_all = np.zeros(log.t.size, dtype=bool)
    for k in log.channels:
        _, cut = invalid_runs(_bad(log, k), pieces, _max_run(log, k))
        if k not in log.required:
            log.left[k] = cut
            continue
        for j, (a, b) in enumerate(_runs_of(cut)):
            log.removal.mark(slice(a, b), f"invalid {k}")
            if j < MAX_REPORTED:
                log.note("invalid", f"{_run_text(log, k, a, b, pieces)}; the log is cut there", k)
        cut_all |= cut
    pieces = split_pieces(pieces, cut_all)
    bad_any = np.logical_or.reduce([_bad(log, k) for k in log.required])
    trimmed = trim_pieces(pieces, bad_any)
    inside = np.zeros(log.t.size, dtype=bool)
    for a, b in trimmed:
        inside[a:b] = True
    for a, b in pieces:
        log.removal.mark(np.arange(a, b)[~inside[a:b]], "invalid values at a segment edge")
    return trimmed


def _keep(log: _Log, pieces: list, min_segment: float) -> list:
    kept = keep_pieces(pieces, log.t, min_segment, log.removal)
    if not kept:
        longest = max(((log.t[b - 1] - log.t[a], a, b) for a, b in pieces), default=None)
        where = (f"the longest is {longest[0]:.3g} s, from {log.at(longest[1])} to {log.at(longest[2] - 1)}"
                 if longest else "every sample is cut")
        why = [str(f) for f in log.findings if f.kind in ("cut", "gap", "invalid")]
        raise DataError(f"{log.path}: no segment of uniform sampling and valid values is at least min_segment = "
                        f"{min_segment:g} s long ({where}" + (f"; {len(why)} finding(s): {'; '.join(why[:3])}" if why
                                                              else "") + ")")
    return kept


# ----------------------------------------------------------------------------- clean and assemble
def _clean(log: _Log, kept: list) -> dict:
    out = {}
    for k in log.channels:
        good, x = ~_bad(log, k), log.raw[k]
        if k in log.held and log.held[k].reconstructed:
            y = reconstruct_held(log.t, x, good, kept, log.held[k].period)
        else:
            y = bridge_linear(log.t, x, good, kept)
        if k in log.left:
            y = np.where(log.left[k], np.nan, y)
        out[k] = y
    if log.ratio is not None:
        out["steer"] = out["steering_wheel"] / log.ratio
    return out


def _invalid_summary(log: _Log, kept_mask: np.ndarray) -> dict:
    out = {}
    for k in log.channels:
        bad = _bad(log, k)
        if not bad.any():
            continue
        left = log.left.get(k, np.zeros_like(bad)) & kept_mask
        c = {n: int(log.bad[k][n].sum()) for n in INVALID_KINDS}
        c.update(bridged=int((bad & kept_mask & ~left).sum()), removed=int((bad & ~kept_mask).sum()),
                 left=int(left.sum()))
        out[k] = c
        parts = []
        for n in INVALID_KINDS:
            if c[n]:
                i = int(np.argmax(log.bad[k][n]))
                gain, off, unit, _ = log.gains[k]
                val = "" if n == "nonfinite" else f": {(log.raw[k][i] - off) / gain:.4g} {unit} in the file"
                lim = f" {LIMIT_TEXT[k]}" if n == "limit" else ""
                parts.append(f"{c[n]} {(_KIND_TEXT if c[n] == 1 else _KIND_PLURAL)[n]}{lim}, the first at "
                             f"{log.at(i)}{val}")
        how = "rebuilt with the held channel" if k in log.held and log.held[k].reconstructed else \
            "bridged by linear interpolation"
        tail = f"; {c['left']} left NaN (optional channel: the log is not cut for it)" if c["left"] else ""
        log.note("invalid", f"{k}: {int(bad.sum())} invalid samples ({'; '.join(parts)}): {c['bridged']} {how}, "
                            f"{c['removed']} in left-out samples{tail}", k)
    return out


def _segment_notes(log: _Log, m: Measurement) -> None:
    for j, d in enumerate(x for x in m.dropped if not x.reason.startswith(("before start", "after end")
                                                                           + _REPEATED)):
        if j < MAX_REPORTED:
            log.note("dropped", f"left out {d.n} sample(s) from {log.at_file(d.start)} to "
                                f"{log.at_file(d.stop - 1)}: {d.reason}")
    t0 = log.t_file[0]
    spans = ", ".join(f"{s.t0 - t0:.3f}-{s.t1 - t0:.3f} s ({s.n} samples)" for s in m.segments)
    log.note("segments", f"kept {len(m.segments)} segment(s) of uniform sampling at {1 / log.dt:.4g} Hz, log time "
                         f"{spans}; {m.time.size} of {log.t_file.size} samples of the file")


def _assemble(log: _Log, kept: list, cleaned: dict) -> Measurement:
    index, segments = assemble(kept, log.t)
    kept_mask = np.zeros(log.t.size, dtype=bool)
    kept_mask[index] = True
    invalid = _invalid_summary(log, kept_mask)
    w = log.window
    whole = bool(w.all())
    quality = quality_report(log.t if whole else log.t[w], {k: v if whole else v[w] for k, v in log.raw.items()
                                                            if k != "time"}, spikes_found=log.spikes)
    quality.repeated = dict(log.repeated)
    quality.notes.extend(log.table.notes)
    quality.notes.extend(str(f) for f in log.findings if f.kind == "repeated")
    quality.warnings.extend(log.table.warnings)
    rows = index if log.rows is None else log.rows[index]
    file_kept = np.zeros(log.t_file.size, dtype=bool)
    file_kept[rows] = True
    valid = {k: ~_bad(log, k)[index] for k in log.channels}
    if log.ratio is not None:
        valid["steer"] = valid["steering_wheel"]
    held = dict(log.held)
    if log.ratio is not None and "steering_wheel" in held:
        held["steer"] = replace(held["steering_wheel"], signal="steer")
    every = index.size == log.t.size  # every sample kept: the cleaned arrays are the measurement's, not copied
    m = Measurement(log.t[index], {k: cleaned[k] if every else cleaned[k][index] for k in SIGNALS if k in cleaned},
                    str(log.path), quality,
                    log.origin, raw=log.raw if log.file_raw is None else log.file_raw, index=rows,
                    valid={k: valid[k] for k in SIGNALS if k in valid}, segments=segments,
                    dropped=log.removal.dropped(log.t_file, file_kept), held=held, invalid=invalid, cut=dict(log.cut))
    check_kinematics(m.signals, log.path, log.check, quality, log.origin, set(log.mapping.columns))
    _segment_notes(log, m)
    m.findings = _ordered(log.findings)
    return m


def _ordered(findings: list) -> list:
    return sorted(findings, key=lambda f: FINDING_KINDS.index(f.kind))
