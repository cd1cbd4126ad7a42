"""Big logs: a text log read in blocks gives bit-identical results to one read, and the progress display.

The block size is forced small (a few lines a block, blocks cut anywhere) and compared with one block for
the whole file, on logs with the cases the hardening tests use (comments, blank and white-space lines,
empty cells, quoted cells, repeated rows, a gap, a held channel, spikes, an error code, CRLF, a BOM, a
decimal comma, a Latin-1 file) and on the errors (the same message, whatever block holds the fault).
The values are also checked against the csv module and ``float``.
"""
from __future__ import annotations

import csv
import io
import re

import numpy as np
import pytest

from diagbench.cli.progress import Progress
from diagbench.core.errors import DataError
from diagbench.measurements import load_measurement, text_blocks
from diagbench.measurements.logs import load_logs
from diagbench.measurements.mapping import ColumnMapping
from diagbench.measurements.text_formats import read_csv_table, read_vbo_table

HEADER = "time [s],speed [km/h],steer [deg],ay [m/s^2],yaw_rate [deg/s],roll_rate [deg/s]"


def _rows(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    steer = 2.0 * np.sin(2 * np.pi * 0.4 * t)
    held = np.repeat(steer[::5], 5)[:n]                        # a 20 Hz held steer
    v = 20.0 + 0.02 * rng.standard_normal(n)
    yaw = np.rad2deg(v * np.deg2rad(held) / 15.5 / 2.8) + 0.05 * rng.standard_normal(n)
    ay = v * np.deg2rad(yaw) + 0.03 * rng.standard_normal(n)
    roll = 0.1 * yaw + 0.05 * rng.standard_normal(n)
    out = [[f"{a:.2f}", f"{b * 3.6:.3f}", f"{c:.2f}", f"{d:.4f}", f"{e:.4f}", f"{f:.4f}"]
           for a, b, c, d, e, f in zip(t, v, held, ay, yaw, roll)]
    out[700][3] = f"{float(out[700][3]) + 40:.4f}"              # a spike
    out[1200][2] = "27900.0"                                    # an error code
    out[1500][5] = ""                                           # an empty cell
    return out


def _tricky(rows, sep=","):
    lines = ["# exported by a logger", "", HEADER.replace(",", sep)]
    for i, r in enumerate(rows):
        if i in (100, 2500):
            lines.append("   ")                                  # a white-space line
        if i == 900:
            lines.append("# a comment in the data")
        if 2000 <= i < 2200:                                     # a 2 s gap
            continue
        line = sep.join(r)
        if i == 400:
            line = sep.join(f'"{c}"' for c in r)                 # quoted cells
        lines.append(line)
        if i in (1700, 1800):
            lines.append(line)                                   # an exact duplicate row
    return lines


def _one_and_blocks(monkeypatch, read, sizes=(1, 7, 61, 1000)):
    monkeypatch.setattr(text_blocks, "CHUNK_BYTES", 1 << 40)
    whole = read()
    out = []
    for size in sizes:
        monkeypatch.setattr(text_blocks, "CHUNK_BYTES", size)
        out.append(read())
    return whole, out


def _same_table(a, b):
    assert list(a.columns) == list(b.columns)
    for k in a.columns:
        assert a.columns[k].dtype == b.columns[k].dtype and a.columns[k].tobytes() == b.columns[k].tobytes(), k
    assert (a.units, a.aliases, a.notes, a.warnings) == (b.units, b.aliases, b.notes, b.warnings)
    np.testing.assert_array_equal(a.lines, b.lines)


def _same_measurement(a, b):
    assert [str(f) for f in a.findings] == [str(f) for f in b.findings]
    assert a.time.tobytes() == b.time.tobytes()
    for k in a.signals:
        assert a.signals[k].tobytes() == b.signals[k].tobytes(), k
    for k in a.raw:
        assert a.raw[k].tobytes() == b.raw[k].tobytes(), k
    assert a.index.tobytes() == b.index.tobytes()


@pytest.mark.parametrize("variant", ["plain", "crlf", "bom", "latin1", "semicolon_comma"])
def test_blocks_equal_one_read(tmp_path, monkeypatch, variant):
    rows = _rows()
    sep, enc, end, head = ",", "utf-8", "\n", ""
    if variant == "semicolon_comma":
        sep, rows = ";", [[c.replace(".", ",") for c in r] for r in rows]
    lines = _tricky(rows, sep)
    if variant == "crlf":
        end = "\r\n"
    if variant == "bom":
        head = "\ufeff"
    if variant == "latin1":
        enc = "latin-1"
        lines[2] = lines[2].replace("yaw_rate [deg/s]", "yaw_rate [°/s]")
        lines.append("# rémarque")
    path = tmp_path / "log.csv"
    path.write_bytes((head + end.join(lines) + end).encode(enc))
    mp = {"columns": {"yaw_rate": {"column": "yaw_rate", "unit": "deg/s"}}} if variant == "latin1" else None
    whole, parts = _one_and_blocks(monkeypatch, lambda: read_csv_table(path, ColumnMapping()))
    for p in parts:
        _same_table(whole, p)
    assert whole.columns["time"].size == 3000 - 200 + 2
    if variant == "semicolon_comma":
        assert "decimal comma" in whole.notes[0]
    # against the csv module and float, cell by cell
    text = path.read_bytes().decode("utf-8-sig" if enc == "utf-8" else enc)
    data = [r for r in csv.reader(io.StringIO(text), delimiter=sep)
            if r and "".join(r).strip() and not r[0].lstrip().startswith("#")][1:]
    want = np.array([[float(c.replace(",", ".")) if c.strip() else np.nan for c in r] for r in data])
    got = np.column_stack(list(whole.columns.values()))
    assert got.tobytes() == want.tobytes()
    m_whole, m_parts = _one_and_blocks(monkeypatch, lambda: load_measurement(path, mp), sizes=(13, 4096))
    for m in m_parts:
        _same_measurement(m_whole, m)
    kinds = {f.kind for f in m_whole.findings}
    assert {"repeated", "held", "invalid", "gap"} <= kinds or {"repeated", "held", "invalid"} <= kinds


@pytest.mark.parametrize("fault", ["ragged_late", "bad_cell", "bad_then_ragged", "not_utf8_late"])
def test_errors_are_the_same_in_blocks(tmp_path, monkeypatch, fault):
    rows = _rows()
    lines = _tricky(rows)
    if fault in ("bad_cell", "bad_then_ragged"):
        lines[50] = lines[50].replace(",", ",x", 1)              # a cell that is not a number, early
    if fault in ("ragged_late", "bad_then_ragged"):
        lines[-10] += ",1.0"                                     # a ragged row, late: a whole read finds it first
    raw = ("\n".join(lines) + "\n").encode()
    if fault == "not_utf8_late":
        lines[2] = lines[2].replace("roll_rate [deg/s]", "roll_rate [deg/s] ±")
        lines[50] += "x"                                         # a bad cell early, in that column
        raw = ("\n".join(lines) + "\n").encode("utf-8") + "# fin \xe9\n".encode("latin-1")
    path = tmp_path / "bad.csv"
    path.write_bytes(raw)

    def message():
        with pytest.raises(DataError) as e:
            read_csv_table(path, ColumnMapping())
        return str(e.value)

    whole, parts = _one_and_blocks(monkeypatch, message)
    assert all(p == whole for p in parts)
    if fault == "not_utf8_late":  # the file is Latin-1 as a whole read decides: its header too
        assert "column 'roll_rate [deg/s] Â±'" in whole
    assert ("fields like the header" in whole) == (fault != "bad_cell" and fault != "not_utf8_late")


def test_vbo_blocks_equal_one_read(tmp_path, monkeypatch):
    from diagbench.validation.tracklog import make_track_log

    log = make_track_log("sedan", "random_steer", duration=20.0, seed=3, held_steer_hz=20, error_codes=2, spikes=2)
    path, mp = log.write(tmp_path / "run.vbo")
    whole, parts = _one_and_blocks(monkeypatch, lambda: read_vbo_table(path, ColumnMapping()))
    for p in parts:
        _same_table(whole, p)
    m_whole, m_parts = _one_and_blocks(monkeypatch, lambda: load_measurement(path, mp), sizes=(29,))
    _same_measurement(m_whole, m_parts[0])


class _Stream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


def test_progress_goes_from_0_to_100_percent_on_a_terminal(tmp_path, monkeypatch):
    path = tmp_path / "log.csv"
    path.write_text("\n".join(_tricky(_rows())) + "\n")
    monkeypatch.setattr(text_blocks, "CHUNK_BYTES", 4096)
    clock = iter(np.arange(0.0, 1e4, 0.25))                      # a fake clock: a line each time (0.25 s apart)
    monkeypatch.setattr("diagbench.cli.progress.time.monotonic", lambda: float(next(clock)))
    stream = _Stream(True)
    load_logs("sedan", [path], progress=Progress(stream=stream, stage="compare"))
    shown = [int(p) for p in re.findall(r"loading log\.csv +(\d+)% \(", stream.getvalue())]
    assert shown[0] == 0 and shown[-1] == 100
    assert shown == sorted(shown) and len(set(shown)) > 10
    assert re.search(r"\d+:\d\d left\)", stream.getvalue())


def test_progress_shows_at_most_ten_lines_a_second(monkeypatch):
    t = [0.0]
    monkeypatch.setattr("diagbench.cli.progress.time.monotonic", lambda: t[0])
    stream = _Stream(True)
    p = Progress(stream=stream, stage="x")
    for i in range(101):                                         # 101 calls within 1 s
        t[0] = i * 0.01
        p.fraction(i / 100, "job")
    lines = re.findall(r"job +(\d+)%", stream.getvalue())
    assert lines[0] == "0" and lines[-1] == "100" and len(lines) <= 12


def test_progress_writes_nothing_when_not_a_terminal(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("\n".join(_tricky(_rows())) + "\n")
    stream = _Stream(False)
    load_logs("sedan", [path], progress=Progress(stream=stream, stage="compare"))
    assert stream.getvalue() == ""
