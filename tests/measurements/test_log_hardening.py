"""Issue 17 "Hardening II": logs that used to load wrong or fail with a misleading message.

Repeated rows and repeated time stamps (logger exports), a time column in milliseconds without a
unit, a binary file or a directory given as the log, a European Excel export.  Every case goes
through the CLI (``diagbench compare``) and checks what the user sees (``note:`` lines, the one-line
error, exit code) and gets (``compare.json``), against a synthetic log whose truth is known.
"""
from __future__ import annotations

import json
import re

import numpy as np
import pytest
from scipy.signal import butter, lfilter, sosfiltfilt

from diagbench.cli.main import main
from diagbench.core.errors import DataError
from diagbench.measurements import load_measurement

G0 = 9.80665
RATIO = 15.5
HEADER = ["time [s]", "speed [km/h]", "steering_wheel [deg]", "ay [g]", "yaw_rate [deg/s]", "roll_rate [deg/s]"]
FMT = ["{:.2f}", "{:.2f}", "{:.1f}", "{:.4f}", "{:.3f}", "{:.3f}"]


# ----------------------------------------------------------------------------- synthetic logs
def truth(duration=24.0, fs=100.0, seed=0):
    """Smooth random steering at 20-25 m/s through a first-order yaw response (ISO 8855 signs)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration * fs)) + 1) / fs
    d = sosfiltfilt(butter(4, 0.8, fs=fs, output="sos"), rng.standard_normal(t.size))
    steer = 0.04 * d / np.max(np.abs(d)) * np.clip(t / 2.0, 0, 1)
    v = 22.0 + 3.0 * np.sin(2 * np.pi * t / duration)
    a = np.exp(-1.0 / (fs * 0.12))
    r = lfilter([1 - a], [1, -a], v * steer / (2.7 + 0.003 * v ** 2))
    roll = 0.006 * lfilter([1 - a], [1, -a], v * r)
    noise = np.random.default_rng(seed + 1)
    return {"time": t, "speed": v + 0.02 * noise.standard_normal(t.size), "steering_wheel": steer * RATIO,
            "ay": v * r + 0.03 * noise.standard_normal(t.size),
            "yaw_rate": r + 0.002 * noise.standard_normal(t.size),
            "roll_rate": np.gradient(roll, t) + 0.003 * noise.standard_normal(t.size)}


def rows(sig, time_scale=1.0):
    """The log's data lines (logger style: fixed decimals, units in the header)."""
    cols = [sig["time"] * time_scale, sig["speed"] * 3.6, np.rad2deg(sig["steering_wheel"]), sig["ay"] / G0,
            np.rad2deg(sig["yaw_rate"]), np.rad2deg(sig["roll_rate"])]
    fmt = list(FMT)
    if time_scale != 1.0:
        fmt[0] = "{:.0f}"
    return [",".join(f.format(v) for f, v in zip(fmt, row)) for row in zip(*cols)]


def write(path, lines, header=None):
    path.write_text("\n".join([",".join(header or HEADER)] + list(lines)) + "\n")
    return path


@pytest.fixture(scope="module")
def sig():
    return truth()


@pytest.fixture(scope="module")
def lines(sig):
    return rows(sig)


def cli(args, capsys):
    code = main([str(a) for a in args])
    o = capsys.readouterr()
    return code, o.out, o.err


def compare(tmp_path, capsys, data, *extra, out="c"):
    code, so, se = cli(["compare", "--vehicle", "sedan", "--data", data, "--out", tmp_path / out, *extra], capsys)
    assert code == 0, se
    return json.loads((tmp_path / out / "compare.json").read_text()), so


def notes(out):
    return [ln[len("note: "):] for ln in out.splitlines() if ln.startswith("note: ")]


def error_line(tmp_path, capsys, data, *extra):
    code, so, se = cli(["compare", "--vehicle", "sedan", "--data", data, "--out", tmp_path / "err", *extra], capsys)
    assert code == 2, (so, se)
    got = se.strip().splitlines()
    assert len(got) == 1 and got[0].startswith("diagbench: error: "), se
    assert not (tmp_path / "err").exists()
    return got[0][len("diagbench: error: "):]


# ----------------------------------------------------------------------------- 1. repeated rows
def test_one_exact_duplicate_row_is_dropped_and_the_whole_log_kept(tmp_path, capsys, lines):
    """A logger export repeats one line in the middle: it used to cut the log there (exit 0, half the log)."""
    path = write(tmp_path / "dup.csv", lines[:1200] + [lines[1199]] + lines[1200:])
    doc, out = compare(tmp_path, capsys, path)
    [seg] = doc["data"]["segments"]
    assert seg["t0"] == pytest.approx(0.0) and seg["t1"] == pytest.approx(24.0)
    assert seg["samples"] == len(lines)
    found = [n for n in notes(out) if "duplicate" in n]
    assert len(found) == 1, notes(out)
    assert "1 exact duplicate row dropped" in found[0] and "line 1202" in found[0], found
    assert not any("went backwards" in n or "goes nowhere" in n for n in notes(out)), notes(out)
    [d] = doc["data"]["dropped"]
    assert (d["start"], d["stop"]) == (1200, 1201) and "exact duplicate" in d["reason"]
    assert doc["data_quality"]["repeated"] == {"duplicate_rows": 1, "repeated_times": 0}


def test_repeated_time_stamps_with_other_values_keep_the_first_row(tmp_path, capsys, sig, lines):
    """A time stamp written twice every second (other values): a finding, the first row of each is kept."""
    out_lines, extra = [], []
    for i, ln in enumerate(lines):
        out_lines.append(ln)
        if i % 100 == 50:
            c = ln.split(",")
            c[1] = f"{float(c[1]) + 0.05:.2f}"  # the speed differs in the repeated row
            out_lines.append(",".join(c))
            extra.append(i)
    path = write(tmp_path / "rep.csv", out_lines)
    doc, out = compare(tmp_path, capsys, path)
    [seg] = doc["data"]["segments"]
    assert seg["samples"] == len(lines) and seg["t1"] == pytest.approx(24.0)
    found = [n for n in notes(out) if "repeated time stamp" in n]
    assert len(found) == 1, notes(out)
    assert f"{len(extra)} repeated time stamps with other values" in found[0], found
    assert "the first row of each time stamp is kept" in found[0] and "speed" in found[0], found
    assert doc["data_quality"]["repeated"] == {"duplicate_rows": 0, "repeated_times": len(extra)}
    # the first row was kept: the measurement equals the log without the repeated rows
    m = load_measurement(path, vehicle="sedan")
    np.testing.assert_allclose(m["speed"], np.round(sig["speed"] * 3.6, 2) / 3.6, atol=1e-9)


def test_time_going_back_cuts_only_the_overlap_with_a_clear_reason(tmp_path, capsys, lines):
    """Time that really goes back (a logger clock stepped 3 s back) is a cut: only the repeated span goes."""
    t = np.array([float(ln.split(",", 1)[0]) for ln in lines])
    back = [f"{t[i] - 3.0 if i >= 1500 else t[i]:.2f},{ln.split(',', 1)[1]}" for i, ln in enumerate(lines)]
    path = write(tmp_path / "back.csv", back)
    doc, out = compare(tmp_path, capsys, path)
    segs = doc["data"]["segments"]
    assert [(round(s["t0"], 2), round(s["t1"], 2), s["samples"]) for s in segs] == [
        (0.0, 14.99, 1500), (15.0, 21.0, len(lines) - 1800)], segs
    ns = notes(out)
    assert any("goes back by 2.99 s" in n and "line 1502" in n for n in ns), ns
    assert any("left out 300 sample(s)" in n and "repeats time already kept" in n for n in ns), ns


# ----------------------------------------------------------------------------- 2. time in milliseconds
def ms_lines(sig):
    return rows(sig, time_scale=1000.0)


def test_time_in_ms_without_a_unit_is_refused_with_the_fix(tmp_path, capsys, sig):
    """A 24-s log at 100 Hz with its time in ms and no unit used to load as a 0.1 Hz, 24,000-s log (exit 0)."""
    path = write(tmp_path / "ms.csv", ms_lines(sig), ["time"] + HEADER[1:])
    msg = error_line(tmp_path, capsys, path)
    assert msg.startswith(f"{path}: column 'time' (time) has no unit and time looks like milliseconds: give the "
                          "unit in the header (`time [ms]`) or the mapping (`time: {column: time, unit: ms}`)"), msg
    assert "sampled at 0.1 Hz" in msg and "read as ms, 100 Hz for 24 s" in msg, msg
    assert "if it really is in seconds, write `time [s]`" in msg


@pytest.mark.parametrize("how", ["header", "mapping"])
def test_time_in_ms_with_its_unit_is_read_right(tmp_path, capsys, sig, how):
    header = ["time [ms]" if how == "header" else "time"] + HEADER[1:]
    path = write(tmp_path / "ms.csv", ms_lines(sig), header)
    extra = []
    if how == "mapping":
        (tmp_path / "map.yaml").write_text("time: {column: time, unit: ms}\n")
        extra = ["--mapping", tmp_path / "map.yaml"]
    doc, out = compare(tmp_path, capsys, path, *extra)
    [seg] = doc["data"]["segments"]
    assert seg["t1"] == pytest.approx(24.0) and seg["samples"] == sig["time"].size
    assert doc["data_quality"]["median_dt"] == pytest.approx(0.01)


def test_time_in_ms_loaded_as_seconds_when_the_user_insists(tmp_path, sig):
    path = write(tmp_path / "ms.csv", ms_lines(sig), ["time"] + HEADER[1:])
    m = load_measurement(path, vehicle="sedan", check_units=False)
    assert m.duration == pytest.approx(24000.0)
    assert any("time looks like milliseconds" in str(f) and "check_units is off" in str(f) for f in m.findings)


def test_seconds_without_a_unit_still_load(tmp_path, sig, lines):
    """The check judges rate and signals: a 100 Hz log, and a 4 Hz one, in seconds without a unit, load."""
    path = write(tmp_path / "s.csv", lines, ["time"] + HEADER[1:])
    assert load_measurement(path, vehicle="sedan").duration == pytest.approx(24.0)
    slow = truth(duration=120.0, fs=4.0, seed=3)
    path = write(tmp_path / "s4.csv", rows(slow), ["time"] + HEADER[1:])
    assert load_measurement(path, vehicle="sedan").duration == pytest.approx(120.0)


# ----------------------------------------------------------------------------- 4. messages that mislead
def test_binary_file_given_as_a_log_says_so(tmp_path, capsys):
    """It said 'line 5: expected 2 fields like the header, got 1'."""
    path = tmp_path / "log.csv"
    path.write_bytes(bytes(range(256)) * 40)
    assert error_line(tmp_path, capsys, path) == (
        f"{path}: is a binary file, not a text log (CSV or VBO); export the log as text (CSV), or give its format "
        "(mdf, mat) in the mapping ('format:')")
    path.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 4)
    assert error_line(tmp_path, capsys, path).endswith(
        "is a binary file, not a text log (CSV or VBO); it looks like a ZIP archive (an Excel .xlsx workbook?): "
        "export the sheet as CSV")


def test_utf16_text_log_is_read(tmp_path, sig, lines):
    path = tmp_path / "u16.csv"
    path.write_bytes("\n".join([",".join(HEADER)] + lines).encode("utf-16"))
    assert load_measurement(path, vehicle="sedan").time.size == len(lines)


def test_directory_given_as_a_log_says_so(tmp_path, capsys, lines):
    """It said 'measurement file not found'."""
    d = tmp_path / "logs"
    d.mkdir()
    write(d / "run1.csv", lines)
    write(d / "run2.csv", lines)
    assert error_line(tmp_path, capsys, d) == (f"{d}: is a directory, not a measurement file; give a file in it "
                                               "(it holds run1.csv, run2.csv), or a folder of per-channel arrays "
                                               "(NAME.npy with its time base NAME_t.npy)")


def european(lines, header=HEADER, sep=";"):
    return [sep.join(header)] + [ln.replace(",", sep).replace(".", ",") for ln in lines]


@pytest.mark.parametrize("sep, said", [(";", "';'"), ("\t", "tab")])
def test_european_excel_export_is_read_with_a_note(tmp_path, capsys, lines, sep, said):
    """';' (or tab) separators and decimal commas: it failed with "cannot read '0,00' as a number", no hint."""
    path = tmp_path / "eu.csv"
    path.write_text("\n".join(european(lines, sep=sep)) + "\n")
    doc, out = compare(tmp_path, capsys, path)
    assert doc["data"]["segments"][0]["samples"] == len(lines)
    assert any(f"numbers with a decimal comma (like '0,00') in a {said}-separated file" in n
               and 'set decimal: "," in the mapping' in n for n in notes(out)), notes(out)
    ref, _ = compare(tmp_path, capsys, write(tmp_path / "us.csv", lines), out="ref")
    assert doc["overall_nrmse"] == ref["overall_nrmse"]


def test_european_export_the_mapping_refuses_says_how_to_map_it(tmp_path, capsys, lines):
    path = tmp_path / "eu.csv"
    path.write_text("\n".join(european(lines)) + "\n")
    (tmp_path / "m.yaml").write_text('decimal: "."\n')
    msg = error_line(tmp_path, capsys, path, "--mapping", tmp_path / "m.yaml")
    assert msg == (f"{path}: line 2, column 'time': cannot read '0,00' as a number (a decimal comma? set "
                   "decimal: \",\" in the mapping, and delimiter: \";\" if the fields are separated by ';')")
    # a thousands separator makes the decimal comma ambiguous: not guessed, the hint is given
    text = european(lines)
    text[5] = text[5].replace("79,", "1.079,", 1)
    path.write_text("\n".join(text) + "\n")
    msg = error_line(tmp_path, capsys, path)
    assert "cannot read '0,00' as a number (a decimal comma? set decimal: \",\" in the mapping" in msg, msg
