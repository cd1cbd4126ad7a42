"""Measurement import: readers, mapping, unit handling, quality report, errors."""
import math
import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from diagbench.core.errors import ConfigError, DataError, UnitError
from diagbench.measurements import (
    ColumnMapping, find_spikes, load_measurement, mapping_from_dict, parse_hhmmss, quality_report,
    read_mapping_file, split_header,
)
from vehicle_models.component_params import SteeringParams
from vehicle_models.params import load_vehicle
from tests.paths import DATA, ROOT

CANON = DATA / "canonical.csv"
NAMES = ["time", "speed", "steer", "ay", "yaw_rate", "roll_rate", "roll"]
G0 = 9.80665


@pytest.fixture(scope="module")
def ref():
    """canonical.csv read independently with numpy."""
    a = np.loadtxt(CANON, delimiter=",", skiprows=2)
    return {n: a[:, i] for i, n in enumerate(NAMES)}


def write_csv(path, header, cols, fmt="{:.9g}", delim=","):
    with open(path, "w") as f:
        f.write(delim.join(header) + "\n")
        for row in zip(*cols):
            f.write(delim.join("" if np.isnan(v) else fmt.format(v) for v in row) + "\n")
    return path


def canon_csv(tmp_path, ref, name="m.csv", **changes):
    cols = {n: np.array(ref[n], dtype=float) for n in NAMES}
    cols.update(changes)
    header = list(cols)
    return write_csv(tmp_path / name, header, [cols[h] for h in header])


# ----------------------------------------------------------------------------- readers
def test_canonical_csv_matches_file_and_physics(ref):
    m = load_measurement(CANON)
    np.testing.assert_array_equal(m.time, ref["time"])
    for n in NAMES[1:]:
        np.testing.assert_array_equal(m[n], ref[n])
    assert m.source == str(CANON)
    assert m.quality.ok and m.quality.n_samples == 201
    assert m.quality.median_dt == pytest.approx(0.02) and m.quality.rate_hz == pytest.approx(50.0)
    # steady-cornering kinematics ay = v*r + vy' : the ratio to v*r is close to 1
    k = m.quality.consistency["ay_over_speed_yaw_rate"]
    assert 0.8 < k < 1.1


@pytest.mark.parametrize("text, name, unit", [
    ("yaw_rate [deg/s]", "yaw_rate", "deg/s"), ("speed (km/h)", "speed", "km/h"),
    (" ay[m/s^2] ", "ay", "m/s^2"), ('"roll"', "roll", None), ("time", "time", None),
])
def test_split_header(text, name, unit):
    assert split_header(text) == (name, unit)


def test_header_units_are_converted(tmp_path, ref):
    header = ["time [ms]", "speed [km/h]", "steer [deg]", "ay [g]", "yaw_rate [deg/s]", "roll_rate (deg/s)",
              "roll [mrad]"]
    cols = [ref["time"] * 1e3, ref["speed"] * 3.6, np.rad2deg(ref["steer"]), ref["ay"] / G0,
            np.rad2deg(ref["yaw_rate"]), np.rad2deg(ref["roll_rate"]), ref["roll"] * 1e3]
    m = load_measurement(write_csv(tmp_path / "u.csv", header, cols, "{:.15g}"))
    np.testing.assert_allclose(m.time, ref["time"], rtol=0, atol=1e-12)
    for n in NAMES[1:]:
        np.testing.assert_allclose(m[n], ref[n], rtol=1e-12, atol=1e-15)
    assert m.origin["yaw_rate"]["unit"] == "deg/s"


def test_logger_csv_with_mapping(ref):
    """Rounding: canonical.csv has 7 significant digits (rtol 5e-7), logger.csv fixed decimals (atol).

    ';' + decimal comma, ms, km/h, g, SAE yaw sign with a 0.5 deg/s offset, steering wheel."""
    m = load_measurement(DATA / "logger.csv", DATA / "logger_mapping.yaml")
    np.testing.assert_allclose(m.time, ref["time"], atol=1e-12)
    np.testing.assert_allclose(m["speed"], ref["speed"], atol=0.0005 / 3.6 + 2e-5, rtol=5e-7)
    np.testing.assert_allclose(m["steer"], ref["steer"], atol=np.deg2rad(0.00005) / 15.5 + 1e-9, rtol=5e-7)
    np.testing.assert_allclose(m["steering_wheel"], ref["steer"] * 15.5, atol=np.deg2rad(0.00005) + 1e-8, rtol=5e-7)
    np.testing.assert_allclose(m["ay"], ref["ay"], atol=0.0000005 * G0 + 1e-7, rtol=5e-7)
    np.testing.assert_allclose(m["yaw_rate"], ref["yaw_rate"], atol=np.deg2rad(0.000005) + 1e-9, rtol=5e-7)
    np.testing.assert_allclose(m["roll_rate"], ref["roll_rate"], atol=np.deg2rad(0.000005) + 1e-9, rtol=5e-7)
    assert any("15.5" in n for n in m.quality.notes)


def test_vbo_with_example_mapping(ref):
    m = load_measurement(DATA / "run.vbo", ROOT / "examples/mappings/vbox.yaml", vehicle="sedan")
    # 23:59:58.50 UTC, 20 Hz, 4 s, continuing through midnight
    assert m.time[0] == pytest.approx(23 * 3600 + 59 * 60 + 58.5)
    np.testing.assert_allclose(np.diff(m.time), 0.05, atol=1e-9)
    assert m.time[-1] == pytest.approx(86400 + 2.5)
    sub = {n: ref[n][::5][: m.time.size // 2 + 1] for n in NAMES}  # 50 Hz -> every 0.1 s
    np.testing.assert_allclose(m.time[::2] - m.time[0], sub["time"], atol=1e-9)
    tol = {"speed": 0.0006 / 3.6 + 2e-5, "ay": 1e-5 * G0, "yaw_rate": 1e-4, "roll_rate": 1e-4, "steer": 1e-5}
    for n, t in tol.items():
        np.testing.assert_allclose(m[n][::2], sub[n], atol=t, err_msg=n)
    assert load_vehicle("sedan").steering.ratio == pytest.approx(15.5)
    q = m.quality
    assert q.rate_hz == pytest.approx(20.0) and q.n_irregular == 0 and not q.gaps
    assert not q.nans and not q.spikes and not q.warnings and q.ok
    assert 0.8 < q.consistency["ay_over_speed_yaw_rate"] < 1.1
    assert m.origin["steer"] == {"from": "steering_wheel", "ratio": 15.5}


def test_vbo_lat_long_minutes_to_degrees_and_long_names(tmp_path):
    from diagbench.measurements import read_vbo_table

    t = read_vbo_table(DATA / "run.vbo", ColumnMapping())
    assert t.columns["lat"][0] == pytest.approx(52 + 3.5 / 60)
    assert t.columns["long"][0] == pytest.approx(-1.2)  # VBOX positive West -> degrees East
    assert t.units["Lat_Acc"] == "g" and t.units["velocity"] == "km/h"
    assert t.aliases["velocity kmh"] == "velocity"  # [header] long names reach the same column
    mp = read_mapping_file(ROOT / "examples/mappings/vbox.yaml").to_dict()
    mp["columns"]["speed"]["column"] = "velocity kmh"
    mp["steering_ratio"] = 15.5
    m = load_measurement(DATA / "run.vbo", mp)
    assert m["speed"][0] == pytest.approx(72.0 / 3.6)


def test_parse_hhmmss_midnight_wrap():
    t = parse_hhmmss([235959.90, 235959.95, 0.0, 0.05, 10.5])
    np.testing.assert_allclose(t, [86399.90, 86399.95, 86400.0, 86400.05, 86410.5], atol=1e-9)
    assert parse_hhmmss([123456.78])[0] == pytest.approx(12 * 3600 + 34 * 60 + 56.78)
    with pytest.raises(DataError, match="HHMMSS"):
        parse_hhmmss([126000.0])  # 60 minutes


def test_mat_round_trip(tmp_path, ref):
    scipy.io.savemat(tmp_path / "m.mat", {n: ref[n] for n in NAMES})
    m = load_measurement(tmp_path / "m.mat")
    for n in NAMES[1:]:
        np.testing.assert_array_equal(m[n], ref[n])
    # a struct with foreign names, reached through a mapping
    scipy.io.savemat(tmp_path / "s.mat", {"log": {"t": ref["time"], "v_kmh": ref["speed"] * 3.6,
                                                  "delta": ref["steer"], "acc_y": ref["ay"],
                                                  "r": ref["yaw_rate"], "p": ref["roll_rate"]}})
    mp = {"time": {"column": "log.t"}, "columns": {"speed": {"column": "v_kmh", "unit": "km/h"}, "steer": "delta",
                                                    "ay": "acc_y", "yaw_rate": "r", "roll_rate": "log.p"}}
    s = load_measurement(tmp_path / "s.mat", mp)
    np.testing.assert_allclose(s["speed"], ref["speed"], rtol=1e-14)
    np.testing.assert_array_equal(s["roll_rate"], ref["roll_rate"])


def test_to_csv_round_trip_is_exact(tmp_path, ref):
    m = load_measurement(canon_csv(tmp_path, ref, ay=np.where(np.arange(201) == 7, np.nan, ref["ay"])))
    back = load_measurement(m.to_csv(tmp_path / "out.csv"))
    np.testing.assert_array_equal(back.time, m.time)
    for n in m.signals:
        np.testing.assert_array_equal(back[n], m[n])
    assert open(tmp_path / "out.csv").read().splitlines()[1] == ",".join(NAMES)


def test_mdf_needs_asammdf(tmp_path, monkeypatch):
    (tmp_path / "x.mf4").write_bytes(b"MDF     4.10")
    monkeypatch.setitem(sys.modules, "asammdf", None)  # import raises ImportError
    with pytest.raises(DataError, match=r"install diagbench\[mdf\]") as e:
        load_measurement(tmp_path / "x.mf4")
    assert "x.mf4" in str(e.value) and "\n" not in str(e.value)


def test_mdf_reader_with_fake_asammdf(tmp_path, monkeypatch, ref):
    """The asammdf glue: units from the channels, slower channels interpolated onto the fastest."""
    t = ref["time"]
    chans = {"Speed": (t, ref["speed"] * 3.6, "km/h"), "Steer": (t, ref["steer"], "rad"),
             "AY": (t, ref["ay"], "m/s²"), "Yaw": (t, np.rad2deg(ref["yaw_rate"]), "°/s"),
             "Roll": (t[::2], ref["roll_rate"][::2], "rad/s")}

    class MDF:
        def __init__(self, path):
            self.channels_db = {k: [] for k in chans}

        def get(self, name):
            ts, x, u = chans[name]
            return types.SimpleNamespace(timestamps=ts, samples=x, unit=u)

    monkeypatch.setitem(sys.modules, "asammdf", types.SimpleNamespace(MDF=MDF))
    (tmp_path / "x.mf4").write_bytes(b"")
    mp = {"columns": {"speed": "Speed", "steer": "Steer", "ay": "AY", "yaw_rate": "Yaw", "roll_rate": "Roll"}}
    m = load_measurement(tmp_path / "x.mf4", mp)
    np.testing.assert_array_equal(m.time, t)
    np.testing.assert_allclose(m["yaw_rate"], ref["yaw_rate"], rtol=1e-13)
    np.testing.assert_allclose(m["roll_rate"], np.interp(t, t[::2], ref["roll_rate"][::2]), rtol=1e-13)
    assert any("'Roll'" in n and "interpolated" in n for n in m.quality.notes)


# ----------------------------------------------------------------------------- mapping
def test_mapping_sign_scale_offset(tmp_path, ref):
    raw = -np.rad2deg(ref["yaw_rate"]) + 0.3  # SAE sign, deg/s, 0.3 deg/s bias
    p = canon_csv(tmp_path, ref, yaw_rate=raw, ay=ref["ay"] * 100.0)  # ay in 0.01 m/s^2 counts
    mp = {"columns": {"yaw_rate": {"column": "yaw_rate", "unit": "deg/s", "sign": -1, "offset": "0.3 deg/s"},
                      "ay": {"column": "ay", "scale": 0.01}}}
    m = load_measurement(p, mp)
    np.testing.assert_allclose(m["yaw_rate"], ref["yaw_rate"], atol=1e-12)
    np.testing.assert_allclose(m["ay"], ref["ay"], atol=1e-12)
    # a number offset is in the signal's unit: 0.3 (deg/s) == "0.3 deg/s"
    mp["columns"]["yaw_rate"]["offset"] = 0.3
    np.testing.assert_allclose(load_measurement(p, mp)["yaw_rate"], ref["yaw_rate"], atol=1e-12)


def test_mapping_unit_overrides_header_unit_with_note(tmp_path, ref):
    p = write_csv(tmp_path / "h.csv", ["time", "speed", "steer", "ay", "yaw_rate [rad/s]", "roll_rate"],
                  [ref[n] if n != "yaw_rate" else np.rad2deg(ref[n]) for n in NAMES[:6]])
    m = load_measurement(p, {"columns": {"yaw_rate": {"column": "yaw_rate", "unit": "deg/s"}}})
    np.testing.assert_allclose(m["yaw_rate"], ref["yaw_rate"], rtol=1e-8)
    assert any("mapping unit 'deg/s'" in n for n in m.quality.notes)


def test_mapping_file_round_trip():
    m = read_mapping_file(DATA / "logger_mapping.yaml")
    assert m.delimiter == ";" and m.decimal == "," and m.steering_ratio == 15.5 and m.time.unit == "ms"
    assert m.columns["yaw_rate"].sign == -1.0 and m.columns["speed"].column == "VehSpd"
    again = mapping_from_dict(m.to_dict(), m.source)
    assert again == m


@pytest.mark.parametrize("data, exc, match", [
    ({"colums": {}}, ConfigError, "did you mean 'columns'"),
    ({"columns": {"yawrate": "x"}}, ConfigError, "did you mean 'yaw_rate'"),
    ({"columns": {"ay": {"column": "a", "units": "g"}}}, ConfigError, "did you mean 'unit'"),
    ({"columns": {"ay": {"unit": "g"}}}, ConfigError, "columns.ay.column: missing"),
    ({"columns": {"ay": {"column": "a", "sign": 2}}}, ConfigError, "must be 1 or -1"),
    ({"columns": {"ay": {"column": "a", "scale": 0}}}, ConfigError, "non-zero"),
    ({"columns": {"yaw_rate": {"column": "r", "unit": "m/s"}}}, UnitError, "expected an angular_rate"),
    ({"columns": {"yaw_rate": {"column": "r", "offset": "1 m"}}}, UnitError, "offset"),
    ({"columns": {"time": "t"}}, ConfigError, "top level"),
    ({"format": "vbox"}, ConfigError, "did you mean 'vbo'"),
    ({"time": {"column": "t", "sign": -1}}, ConfigError, "time: unknown key 'sign'"),
    ({"steering_ratio": -3}, ConfigError, "must be > 0"),
    ({"check_units": "no"}, ConfigError, "true or false"),
    ({"decimal": ";"}, ConfigError, "decimal"),
])
def test_mapping_errors(data, exc, match):
    with pytest.raises(exc, match=match) as e:
        mapping_from_dict(data, "m.yaml")
    assert str(e.value).startswith("m.yaml") and "\n" not in str(e.value)


def test_read_mapping_file_missing(tmp_path):
    with pytest.raises(ConfigError, match="mapping file not found"):
        read_mapping_file(tmp_path / "nope.yaml")


# ----------------------------------------------------------------------------- errors
def one_line(e):
    msg = str(e.value)
    assert "\n" not in msg
    return msg


def test_missing_file(tmp_path):
    with pytest.raises(DataError, match="measurement file not found") as e:
        load_measurement(tmp_path / "gone.csv")
    assert "gone.csv" in one_line(e)


def test_missing_columns_lists_them_with_closest_present(tmp_path, ref):
    p = write_csv(tmp_path / "f.csv", ["time", "velocity", "steer", "Lat_Acc", "yaw_rate"],
                  [ref["time"], ref["speed"], ref["steer"], ref["ay"], ref["yaw_rate"]])
    with pytest.raises(DataError) as e:
        load_measurement(p)
    msg = one_line(e)
    assert str(p) in msg
    assert "'speed' (closest present: 'velocity')" in msg and "'ay' (closest present: 'Lat_Acc')" in msg
    assert "'roll_rate' (no similar column)" in msg and "'steer'" not in msg and "'yaw_rate'" not in msg


def test_mapping_names_absent_column(tmp_path, ref):
    with pytest.raises(DataError, match=r"column 'Yaw_Rate', which is not in the file \(did you mean 'yaw_rate'") as e:
        load_measurement(canon_csv(tmp_path, ref), {"columns": {"yaw_rate": "Yaw_Rate "}})
    one_line(e)


def test_non_monotonic_time_splits_the_log_and_says_where(tmp_path, ref):
    """Time going backwards is a break like a gap (it used to be an error): the log is split there."""
    t = ref["time"].copy()
    t[50] = t[48]
    m = load_measurement(canon_csv(tmp_path, ref, time=t))  # header is line 1, sample i is line i + 2
    text = [str(f) for f in m.findings]
    assert any("goes back by 0.02 s (from 0.98 s to 0.96 s in the file) at t = 0.960 s (line 52)" in f for f in text)
    assert [(s.t0, s.t1) for s in m.segments] == [(pytest.approx(1.02), pytest.approx(4.0))]
    np.testing.assert_array_equal(m.time, t[51:])
    assert [(d.start, d.stop) for d in m.dropped] == [(0, 50), (50, 51)]
    assert all("shorter than min_segment = 2 s" in d.reason for d in m.dropped)


def test_nan_in_time(tmp_path, ref):
    t = ref["time"].copy()
    t[10] = np.nan
    with pytest.raises(DataError, match="1 missing values, first at line 12"):
        load_measurement(canon_csv(tmp_path, ref, time=t))


def test_yaw_rate_in_deg_s_labelled_rad_s(tmp_path, ref):
    r = np.rad2deg(ref["yaw_rate"])
    r = r * 40.0 / np.max(np.abs(r))
    p = canon_csv(tmp_path, ref, yaw_rate=r)
    with pytest.raises(DataError) as e:
        load_measurement(p)
    assert re.search(r"column 'yaw_rate': typical \|value\| 39\.\d \(99th percentile\) is implausible for rad/s; "
                     r"is it deg/s\? write 'yaw_rate \[deg/s\]'", one_line(e))
    with pytest.raises(DataError, match="set unit: deg/s for yaw_rate in the mapping"):
        load_measurement(p, {"columns": {"yaw_rate": "yaw_rate"}})
    m = load_measurement(p, check_units=False)  # the user insists
    assert np.max(np.abs(m["yaw_rate"])) == pytest.approx(40.0)


@pytest.mark.parametrize("header, change, match", [
    ("ay [g]", lambda r: r["ay"] * 2, r"typical \|value\| .* implausible for g; is it m/s\^2\? write 'ay \[m/s\^2\]'"),
    ("speed", lambda r: r["speed"] * 6.0, r"implausible for m/s; is it km/h\? write 'speed \[km/h\]'"),
    ("steer", lambda r: np.rad2deg(r["steer"]) * 15.5, r"implausible for rad; is it deg\?.*steering_wheel"),
    ("roll_rate", lambda r: np.rad2deg(r["roll_rate"]) * 3, r"implausible for rad/s; is it deg/s\?"),
    ("ay", lambda r: r["ay"] * 15, r"implausible for m/s\^2 \(ay\); check the unit"),
])
def test_implausible_unit_hints(tmp_path, ref, header, change, match):
    cols = {n: ref[n] for n in NAMES[:6]}
    name = header.split()[0]
    cols[name] = change(ref)
    p = write_csv(tmp_path / "x.csv", [header if n == name else n for n in cols], list(cols.values()))
    with pytest.raises(DataError, match=match) as e:
        load_measurement(p)
    one_line(e)


@pytest.mark.parametrize("col, factor, match", [
    ("ay", 1 / G0, "ay looks like it is in g"),
    ("speed", 3.6, "speed looks like it is in km/h"),  # 72 "m/s": not implausible alone
])
def test_unit_mixups_found_by_kinematics(tmp_path, ref, col, factor, match):
    """ay = v r (+ v_y'): a ratio of 1/g or 1/3.6 betrays the unit of one of them."""
    p = canon_csv(tmp_path, ref, **{col: ref[col] * factor})
    with pytest.raises(DataError, match=match) as e:
        load_measurement(p)
    one_line(e)
    assert load_measurement(p, {"check_units": False}).quality.consistency["samples"] > 100


def test_sign_mismatch_is_a_warning(tmp_path, ref):
    m = load_measurement(canon_csv(tmp_path, ref, yaw_rate=-ref["yaw_rate"]))
    assert m.quality.consistency["ay_over_speed_yaw_rate"] < 0
    assert any("opposite signs" in w for w in m.quality.warnings) and not m.quality.ok


def test_steering_wheel_needs_ratio(tmp_path, ref):
    cols = {n: ref[n] for n in NAMES[:6]}
    cols["steering_wheel [deg]"] = np.rad2deg(cols.pop("steer")) * 16.0
    p = write_csv(tmp_path / "sw.csv", list(cols), list(cols.values()))
    with pytest.raises(DataError, match="needs the steering ratio: pass vehicle=") as e:
        load_measurement(p)
    one_line(e)
    m = load_measurement(p, vehicle=load_vehicle("sedan").replace(steering=SteeringParams(ratio=16.0)))
    np.testing.assert_allclose(m["steer"], ref["steer"], atol=1e-12)
    m2 = load_measurement(p, {"steering_ratio": 16})
    np.testing.assert_allclose(m2["steer"], ref["steer"], atol=1e-12)


@pytest.mark.parametrize("name, text, match", [
    ("a.xyz", "time\n0\n", r"cannot tell the file format from '\.xyz'"),
    ("b.csv", "time,speed\n0,1\n0.1,abc\n", r"line 3, column 'speed': cannot read 'abc'"),
    ("c.csv", "time,speed\n0,1\n0.1\n", "line 3: expected 2 fields"),
    ("d.csv", "# only a comment\n", "empty file"),
    ("e.csv", "time,speed,speed\n0,1,1\n", "'speed' appears more than once"),
    ("f.vbo", "[header]\ntime\n[column names]\ntime\n", r"no \[data\] section"),
    ("g.vbo", "[column names]\ntime velocity\n[data]\n000001.00 1.0 2.0\n", "line 4: expected 2 values"),
    ("h.csv", "time,speed [m],steer,ay,yaw_rate,roll_rate\n0,1,0,0,0,0\n0.1,1,0,0,0,0\n",
     "column 'speed': unit 'm' is a length, expected a speed"),
    ("i.mat", "not a mat file", "cannot read as a MAT file"),
])
def test_file_errors(tmp_path, name, text, match):
    (tmp_path / name).write_text(text)
    with pytest.raises(DataError, match=match) as e:
        load_measurement(tmp_path / name)
    assert name in one_line(e)


# ----------------------------------------------------------------------------- quality
def test_uneven_sampling_jitter_and_irregular_intervals(tmp_path, ref):
    rng = np.random.default_rng(3)
    dt = 0.02 + rng.uniform(-0.0005, 0.0005, 200)
    dt[[40, 120]] = [0.025, 0.013]  # irregular (> 10 % off), not gaps
    t = np.concatenate([[0.0], np.cumsum(dt)])
    q = load_measurement(canon_csv(tmp_path, ref, time=t)).quality
    assert q.n_irregular == 2
    np.testing.assert_allclose([x for x, _ in q.irregular], t[[40, 120]], atol=1e-9)
    np.testing.assert_allclose([d for _, d in q.irregular], [0.025, 0.013], atol=1e-9)
    med = np.median(np.diff(np.round(t, 9)))
    assert q.median_dt == pytest.approx(med, abs=1e-9)
    assert q.jitter["std"] == pytest.approx(np.std(np.diff(np.round(t, 9))), rel=1e-6)
    assert q.jitter["max_abs"] == pytest.approx(max(0.025 - med, med - 0.013), abs=1e-9)
    assert not q.gaps and not q.ok


def test_gaps_where_and_how_long(tmp_path, ref):
    keep = np.r_[0:50, 56:150, 151:201]  # drop 6 samples, then 1 sample
    cols = {n: ref[n][keep] for n in NAMES}
    m = load_measurement(write_csv(tmp_path / "g.csv", NAMES, [cols[n] for n in NAMES]), min_segment=0.5)
    q = m.quality
    assert q.gaps == [(pytest.approx(0.98), pytest.approx(0.14)), (pytest.approx(2.98), pytest.approx(0.04))]
    assert q.n_irregular == 0
    assert len(m.time) == keep.size  # nothing filled in: the gaps split the log into segments
    assert [(s.start, s.stop) for s in m.segments] == [(0, 50), (50, 144), (144, 194)]
    assert sum("gap of" in str(f) for f in m.findings) == 2
    with pytest.raises(DataError, match=r"no segment .* at least min_segment = 2 s long \(the longest is 1.86 s"):
        load_measurement(tmp_path / "g.csv")  # the default min_segment is 2 s


def test_nan_counts_and_spans_reported_short_runs_bridged(tmp_path, ref):
    """The quality report describes the file; the loader bridges runs up to 0.05 s and cuts longer ones.

    (It used to keep the NaNs in the data; the loader now cleans, and keeps the file in ``raw``.)"""
    ay = ref["ay"].copy()
    ay[[10, 11, 12, 100]] = np.nan  # 0.06 s at 50 Hz: cut; one sample: bridged
    m = load_measurement(canon_csv(tmp_path, ref, ay=ay), min_segment=0.1)
    assert m.quality.nans == {"ay": {"count": 4, "spans": [(0.2, 0.24, 3), (2.0, 2.0, 1)]}}
    assert not np.isnan(m["ay"]).any() and m.time.size == 198
    assert [(s.t0, s.t1) for s in m.segments] == [(0.0, pytest.approx(0.18)), (pytest.approx(0.26), 4.0)]
    assert m["ay"][np.flatnonzero(m.index == 100)[0]] == pytest.approx((ref["ay"][99] + ref["ay"][101]) / 2)
    assert m.invalid["ay"] == {"nonfinite": 4, "limit": 0, "spike": 0, "bridged": 1, "removed": 3, "left": 0}
    np.testing.assert_array_equal(np.isnan(m.raw["ay"]), np.isnan(ay))


def test_spikes_found_at_their_times_bridged_and_kept_in_raw(tmp_path, ref):
    """Spikes are reported (quality), marked invalid and bridged (they used to stay in the data)."""
    r = ref["yaw_rate"].copy()
    idx = [30, 77, 160]
    r[idx] += [0.05, -0.06, 0.05]  # 25-30 x the 0.002 rad/s noise
    m = load_measurement(canon_csv(tmp_path, ref, yaw_rate=r))
    sp = m.quality.spikes
    assert list(sp) == ["yaw_rate"] and sp["yaw_rate"]["count"] == 3
    np.testing.assert_allclose(sp["yaw_rate"]["times"], ref["time"][idx])
    np.testing.assert_allclose(m.raw["yaw_rate"], r, rtol=1e-9)  # the file's values are kept
    assert np.flatnonzero(~m.valid["yaw_rate"]).tolist() == idx
    np.testing.assert_allclose(m["yaw_rate"][idx], (r[np.add(idx, -1)] + r[np.add(idx, 1)]) / 2, rtol=1e-9)
    assert any(f.signal == "yaw_rate" and "3 spikes" in str(f) for f in m.findings)


def test_no_false_spikes_on_smooth_quantized_or_noisy_signals():
    t = np.arange(2000) * 0.01
    smooth = np.sin(2 * np.pi * 0.7 * t) + 0.3 * np.sin(2 * np.pi * 2.1 * t)
    quantized = np.round(smooth / 0.01) * 0.01
    noisy = smooth + 0.01 * np.random.default_rng(1).standard_normal(t.size)
    for x in (smooth, quantized, noisy, np.zeros_like(t)):
        assert find_spikes(x).size == 0
    q = quality_report(t, {"x": noisy})
    assert q.ok and q.rate_hz == pytest.approx(100.0)
    assert "2000 samples at 100 Hz" in q.summary()
