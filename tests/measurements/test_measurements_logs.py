"""Measurement loader on logs as they come off a test track: gaps and stray samples, held CAN channels,
error codes, spikes, NaN runs, cuts, unit mix-ups and VBOX unit sections.

Every log is synthetic, written to tmp_path like a logger would (units in the header, fixed
decimals), from a known smooth truth that the assertions compare against."""
import json
import re

import numpy as np
import pytest
from scipy.signal import butter, lfilter, sosfiltfilt

from diagbench.core.errors import ConfigError, DataError
from diagbench.measurements import LIMITS, detect_held, load_measurement, read_vbo_table
from diagbench.measurements.mapping import ColumnMapping

G0 = 9.80665
RATIO = 15.5
FS = 100.0
MAP = {"steering_ratio": RATIO}


# ----------------------------------------------------------------------------- synthetic logs
def truth(duration=40.0, fs=FS, seed=0):
    """Smooth random steering at 20-25 m/s through a first-order yaw response (ISO 8855 signs)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration * fs)) + 1) / fs
    d = sosfiltfilt(butter(4, 0.8, fs=fs, output="sos"), rng.standard_normal(t.size))
    steer = 0.04 * d / np.max(np.abs(d)) * np.clip(t / 2.0, 0, 1)  # road wheel [rad], 2.3 deg peak
    v = 22.0 + 3.0 * np.sin(2 * np.pi * t / duration)
    a = np.exp(-1.0 / (fs * 0.12))
    r = lfilter([1 - a], [1, -a], v * steer / (2.7 + 0.003 * v ** 2))
    roll = 0.006 * lfilter([1 - a], [1, -a], v * r)
    return {"time": t, "speed": v, "steer": steer, "steering_wheel": steer * RATIO, "ay": v * r, "yaw_rate": r,
            "roll_rate": np.gradient(roll, t)}


def noisy(tr, seed=1):
    rng = np.random.default_rng(seed)
    out = dict(tr)
    for k, s in {"speed": 0.02, "ay": 0.03, "yaw_rate": 0.002, "roll_rate": 0.003}.items():
        out[k] = tr[k] + s * rng.standard_normal(tr[k].size)
    return out


def hold(t, x, rate, drift=0.0, jitter=0.0, seed=2):
    """A CAN signal at ``rate`` Hz (clock off by ``drift``, arrival jitter [s]) sampled by the logger."""
    rng = np.random.default_rng(seed)
    tu = np.arange(0.0, t[-1] + 1.0, 1.0 / (rate * (1.0 + drift)))
    tu = np.maximum.accumulate(tu + jitter * rng.uniform(-1, 1, tu.size) * (tu > 0))
    return np.interp(tu, t, x)[np.searchsorted(tu, t + 1e-9, side="right") - 1]


HEADER = ["time [s]", "speed [km/h]", "steering_wheel [deg]", "ay [g]", "yaw_rate [deg/s]", "roll_rate [deg/s]"]
FMT = ["{:.2f}", "{:.2f}", "{:.1f}", "{:.4f}", "{:.3f}", "{:.3f}"]


def write_log(path, sig, roll=False):
    """A logger CSV: header units, fixed decimals (steering wheel at the CAN resolution of 0.1 deg)."""
    cols = [sig["time"], sig["speed"] * 3.6, np.rad2deg(sig["steering_wheel"]), sig["ay"] / G0,
            np.rad2deg(sig["yaw_rate"]), np.rad2deg(sig["roll_rate"])]
    header, fmt = list(HEADER), list(FMT)
    if roll:
        cols.append(np.rad2deg(sig["roll"]))
        header.append("roll [deg]")
        fmt.append("{:.3f}")
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for row in zip(*cols):
            f.write(",".join("nan" if not np.isfinite(v) else s.format(v) for s, v in zip(fmt, row)) + "\n")
    return path


def write_vbo(path, sig, units=("deg/s", "g", "deg/s", "deg"), t0=12 * 3600 + 30 * 60):
    """A VBOX 3i .vbo at 100 Hz: IMU yaw rate SAE (clockwise +), lat acc in g, CAN steering angle in deg."""
    lines = ["File created on 14/03/2026 at 12:31:00", "", "[header]", "satellites", "time", "latitude",
             "longitude", "velocity kmh", "heading", "height", "vertical velocity kmh", "Yaw_Rate", "Lat_Acc",
             "Roll_Rate", "Steering_Angle", "", "[channel units]", *units, "", "[comments]",
             "VBOX 3i Dual Antenna (c) Racelogic", "Log Rate (Hz) : 100.00", "", "[column names]",
             "sats time lat long velocity heading height vert-vel Yaw_Rate Lat_Acc Roll_Rate Steering_Angle", "",
             "[data]"]
    for i in range(sig["time"].size):
        tt = t0 + sig["time"][i]
        hh, mm = int(tt // 3600), int(tt % 3600 // 60)
        lines.append(" ".join([
            "011", f"{hh:02d}{mm:02d}{tt - hh * 3600 - mm * 60:05.2f}", "+03123.50000", "+00072.00000",
            f"{sig['speed'][i] * 3.6:07.3f}", "090.00", "+00112.34", "+000.000",
            f"{-np.rad2deg(sig['yaw_rate'][i]):+.4E}", f"{sig['ay'][i] / G0:+.5E}",
            f"{np.rad2deg(sig['roll_rate'][i]):+.4E}", f"{np.rad2deg(sig['steering_wheel'][i]):+.4E}"]))
    path.write_text("\r\n".join(lines) + "\r\n")
    return path


VBO_MAP = {"format": "vbo", "time": {"column": "time", "unit": "hhmmss"}, "steering_ratio": RATIO,
           "columns": {"speed": "velocity", "yaw_rate": {"column": "Yaw_Rate", "sign": -1}, "ay": "Lat_Acc",
                       "roll_rate": "Roll_Rate", "steering_wheel": "Steering_Angle"}}


def texts(m, kind=None):
    return [str(f) for f in m.findings if kind is None or f.kind == kind]


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


@pytest.fixture(scope="module")
def tr():
    return truth()


@pytest.fixture(scope="module")
def sig(tr):
    return noisy(tr)


# ----------------------------------------------------------------------------- gaps and segments
def test_stray_sample_after_a_gap_is_dropped_and_said(tmp_path, sig):
    """The user's VBOX+CAN log: one last sample 5 s after the end. The main segment stays, uniform."""
    s = {k: np.append(v, v[-1]) for k, v in sig.items()}
    s["time"][-1] = sig["time"][-1] + 5.0
    m = load_measurement(write_log(tmp_path / "stray.csv", s), MAP)
    assert len(m.segments) == 1 and (m.segments[0].start, m.segments[0].stop) == (0, 4001)
    assert m.segments[0].t0 == 0.0 and m.segments[0].t1 == pytest.approx(40.0)
    np.testing.assert_allclose(np.diff(m.time), 0.01, atol=1e-9)  # what compare/fit need: one uniform grid
    assert m.raw["time"].size == 4002 and m.raw["time"][-1] == pytest.approx(45.0)
    [d] = m.dropped
    assert (d.start, d.stop, d.t0) == (4001, 4002, pytest.approx(45.0)) and "shorter than min_segment" in d.reason
    assert any("gap of 5 s (median step 0.01 s) before t = 45.000 s (line 4003)" in f for f in texts(m, "gap"))
    assert any("left out 1 sample(s) from t = 45.000 s (line 4003)" in f for f in texts(m, "dropped"))
    assert any("kept 1 segment(s)" in f and "0.000-40.000 s (4001 samples)" in f for f in texts(m, "segments"))


def test_a_dropout_in_the_middle_leaves_two_segments(tmp_path, sig):
    keep = np.r_[0:1500, 1700:4001]  # the logger lost 2 s
    s = {k: v[keep] for k, v in sig.items()}
    m = load_measurement(write_log(tmp_path / "dropout.csv", s), MAP)
    assert [(g.start, g.stop) for g in m.segments] == [(0, 1500), (1500, 3801)]
    assert [(g.t0, g.t1) for g in m.segments] == [(0.0, pytest.approx(14.99)), (pytest.approx(17.0), 40.0)]
    assert not m.dropped and m.index.tolist() == list(range(keep.size))
    parts = m.split()
    assert [p.time.size for p in parts] == [1500, 2301] and parts[1].segments[0].start == 0
    for p in parts:
        np.testing.assert_allclose(np.diff(p.time), 0.01, atol=1e-9)
    assert m.longest().time[0] == pytest.approx(17.0)
    doc = json.loads(json.dumps(m.report_dict()))
    assert doc["segments"][1] == {"start": 1500, "stop": 3801, "t0": pytest.approx(17.0), "t1": 40.0}
    with pytest.raises(ConfigError, match="segment: expected an index below 2"):
        m.select(2)


def test_start_end_cut_before_anything_is_judged(tmp_path, sig):
    """A stray sample after the end and a NaN run before the start are never judged."""
    s = {k: np.append(v, v[-1]) for k, v in sig.items()}
    s["time"][-1] = sig["time"][-1] + 5.0
    s["ay"] = s["ay"].copy()
    s["ay"][100:200] = np.nan
    m = load_measurement(write_log(tmp_path / "cut.csv", s), MAP, start=5, end=30.0)
    assert m.log_time[0] == pytest.approx(5.0) and m.log_time[-1] == pytest.approx(30.0)
    assert m.time.size == 2501 and m.cut == {"start": 5.0, "end": 30.0}
    assert not texts(m, "gap") and not texts(m, "invalid") and "ay" not in m.invalid
    assert not m.quality.nans and not m.quality.gaps  # the quality report covers the cut log only
    assert any("start = 5 s, end = 30 s (log time; the log lasts 45 s): 2501 of 4002 samples kept" in f
               for f in texts(m, "cut"))
    assert [d.reason for d in m.dropped] == ["before start = 5 s", "after end = 30 s"]


def test_start_end_are_log_time_on_a_vbox_file(tmp_path, sig):
    m = load_measurement(write_vbo(tmp_path / "cut.vbo", sig), VBO_MAP, start=10, end=20)
    assert m.t0_file == pytest.approx(45000.0) and m.time[0] == pytest.approx(45010.0)
    assert m.log_time[-1] == pytest.approx(20.0) and m.segments[0].n == 1001


# ----------------------------------------------------------------------------- held channels
@pytest.mark.parametrize("rate", [10, 20, 25, 50])
def test_held_steer_is_detected_and_rebuilt(tmp_path, tr, sig, rate):
    s = dict(sig, steering_wheel=hold(tr["time"], tr["steering_wheel"], rate))
    m = load_measurement(write_log(tmp_path / f"held{rate}.csv", s), MAP)
    h = m.held["steering_wheel"]
    assert h.rate_hz == pytest.approx(rate, rel=0.01) and h.log_rate_hz == pytest.approx(100.0)
    assert h.period == pytest.approx(100.0 / rate, rel=0.01) and h.reconstructed
    assert m.held["steer"].rate_hz == h.rate_hz and set(m.held) == {"steering_wheel", "steer"}
    [msg] = texts(m, "held")
    assert f"steering_wheel: sample-and-hold, changes every {100 / rate:.3g} samples: {rate:.3g} Hz updates " \
           "in a 100 Hz log" in msg and "rebuilt by linear interpolation" in msg
    err_held = rms(m.raw["steer"] - tr["steer"])
    err_rebuilt = rms(m["steer"] - tr["steer"])
    assert err_rebuilt < 0.2 * err_held, (err_rebuilt, err_held)
    assert err_rebuilt < np.deg2rad(0.2) / RATIO  # twice the 0.1 deg CAN resolution of the steering wheel
    np.testing.assert_allclose(m["steer"], m["steering_wheel"] / RATIO, rtol=1e-12)


def test_held_keep_reports_but_leaves_the_values(tmp_path, tr, sig):
    s = dict(sig, steering_wheel=hold(tr["time"], tr["steering_wheel"], 20))
    m = load_measurement(write_log(tmp_path / "keep.csv", s), MAP, held="keep")
    assert m.held["steering_wheel"].rate_hz == pytest.approx(20.0) and not m.held["steering_wheel"].reconstructed
    np.testing.assert_array_equal(m["steer"], m.raw["steer"])
    assert "kept as held (held='keep')" in texts(m, "held")[0]


def test_held_with_clock_drift_and_jitter_and_a_held_gps_speed(tmp_path, tr, sig):
    """Real CAN: the bus clock drifts against the logger and frames jitter by 2 ms; GPS speed at 10 Hz."""
    s = dict(sig, steering_wheel=hold(tr["time"], tr["steering_wheel"], 20, drift=3e-4, jitter=0.002),
             speed=hold(tr["time"], tr["speed"], 10, seed=5))
    m = load_measurement(write_log(tmp_path / "drift.csv", s), MAP)
    assert m.held["steering_wheel"].rate_hz == pytest.approx(20.0, rel=0.01)
    assert m.held["speed"].rate_hz == pytest.approx(10.0, rel=0.01)
    assert set(m.held) == {"steering_wheel", "steer", "speed"}  # ay, yaw_rate, roll_rate are not held
    assert rms(m["steer"] - tr["steer"]) < 0.3 * rms(m.raw["steer"] - tr["steer"])
    assert rms(m["speed"] - tr["speed"]) < 0.1 * rms(m.raw["speed"] - tr["speed"])


def test_signals_that_repeat_now_and_then_are_not_held(tmp_path, tr, sig):
    """A 0.1 deg steering wheel at 100 Hz, a 0.01 km/h speed with noise and a constant roll repeat values."""
    s = dict(sig, roll=np.zeros_like(tr["time"]))
    m = load_measurement(write_log(tmp_path / "plain.csv", s, roll=True), MAP)
    sw = np.round(np.rad2deg(tr["steering_wheel"]), 1)
    assert (np.diff(sw) == 0).mean() > 0.1  # it does repeat values, often
    assert m.held == {} and not texts(m, "held")
    assert detect_held(sw, [(0, sw.size)]) is None


def test_a_wrong_held_value_is_one_spike_of_one_update(tmp_path, tr, sig):
    """A bus glitch held for one 20 Hz update (5 samples, 20 deg off, within the limits) is one spike."""
    sw = hold(tr["time"], tr["steering_wheel"], 20)
    sw[2000:2005] += np.deg2rad(20.0)
    m = load_measurement(write_log(tmp_path / "glitch.csv", dict(sig, steering_wheel=sw)), MAP)
    assert m.invalid["steering_wheel"]["spike"] == 5 and m.invalid["steering_wheel"]["bridged"] == 5
    assert np.flatnonzero(~m.valid["steer"]).tolist() == list(range(2000, 2005))
    assert np.max(np.abs(m["steer"] - tr["steer"])) < 5e-4


# ----------------------------------------------------------------------------- invalid values
def test_error_codes_spikes_and_nan_are_marked_bridged_and_counted(tmp_path, tr, sig):
    sw = hold(tr["time"], tr["steering_wheel"], 20)
    sw[1000:1005] = np.deg2rad(27900.0)  # the logger's error code for one CAN update
    sw[2500] = np.deg2rad(27900.0)
    ay = sig["ay"].copy()
    ay[[700, 1800]] += [0.45 * G0, -0.4 * G0]  # isolated spikes
    yaw = sig["yaw_rate"].copy()
    yaw[3000:3003] = np.nan
    m = load_measurement(write_log(tmp_path / "codes.csv", dict(sig, steering_wheel=sw, ay=ay, yaw_rate=yaw)), MAP)
    assert m.invalid["steering_wheel"] == {"nonfinite": 0, "limit": 6, "spike": 0, "bridged": 6, "removed": 0,
                                           "left": 0}
    assert m.invalid["ay"]["spike"] == 2 and m.invalid["ay"]["bridged"] == 2
    assert m.invalid["yaw_rate"]["nonfinite"] == 3 and m.invalid["yaw_rate"]["bridged"] == 3
    assert set(m.invalid) == {"steering_wheel", "ay", "yaw_rate"}
    assert len(m.segments) == 1 and m.time.size == 4001  # all bridged, nothing cut
    msg = next(f for f in texts(m, "invalid") if f.startswith("steering_wheel"))
    assert "6 beyond the physical limit |steering_wheel| <= 3 turns" in msg and "2.79e+04 deg in the file" in msg
    assert "t = 10.000 s (line 1002)" in msg and "6 rebuilt with the held channel" in msg
    assert any(f.startswith("ay: 2 invalid samples (2 spikes, the first at t = 7.000 s") for f in texts(m, "invalid"))
    assert np.flatnonzero(~m.valid["steer"]).tolist() == [1000, 1001, 1002, 1003, 1004, 2500]
    assert np.flatnonzero(~m.valid["ay"]).tolist() == [700, 1800]
    assert np.max(np.abs(m["steer"] - tr["steer"])) < 5e-4  # bridged close to the truth
    assert np.max(np.abs(m["ay"][[700, 1800]] - tr["ay"][[700, 1800]])) < 0.15
    assert np.all(np.isfinite(m["yaw_rate"]))
    assert m.raw["steering_wheel"][1000] == pytest.approx(np.deg2rad(27900.0), rel=1e-6)  # nothing lost
    assert np.all(np.abs(m["ay"]) <= LIMITS["ay"][1])
    assert not [f for f in texts(m) if "is it" in f]


def test_a_long_nan_run_cuts_the_segment(tmp_path, tr, sig):
    ay = sig["ay"].copy()
    ay[2000:2040] = np.nan  # 0.4 s
    roll = 0.006 * tr["ay"]
    roll[500:900] = np.nan  # optional channel: left NaN, never cuts
    s = dict(sig, ay=ay, roll=roll)
    m = load_measurement(write_log(tmp_path / "nan.csv", s, roll=True), MAP)
    assert [(g.t0, g.t1) for g in m.segments] == [(0.0, pytest.approx(19.99)), (pytest.approx(20.4), 40.0)]
    assert m.time.size == 4001 - 40
    [d] = m.dropped
    assert (d.start, d.stop, d.reason) == (2000, 2040, "invalid ay")
    assert any("ay: 40 invalid sample(s) (not a number) from t = 20.000 s (line 2002) to t = 20.390 s (line 2041): "
               "0.4 s, longer than the 0.05 s that are bridged; the log is cut there" in f for f in texts(m, "invalid"))
    assert m.invalid["ay"]["removed"] == 40 and m.invalid["roll"]["left"] == 400
    assert np.isnan(m["roll"]).sum() == 400 and not m.valid["roll"][500:900].any()
    assert any("400 left NaN (optional channel" in f for f in texts(m, "invalid"))


def test_no_segment_long_enough_is_one_clear_error(tmp_path, sig):
    s = {k: v[:150] for k, v in sig.items()}  # 1.49 s
    with pytest.raises(DataError, match=r"no segment of uniform sampling and valid values is at least "
                                        r"min_segment = 2 s long \(the longest is 1.49 s") as e:
        load_measurement(write_log(tmp_path / "short.csv", s), MAP)
    assert "\n" not in str(e.value)
    assert load_measurement(tmp_path / "short.csv", MAP, min_segment=1.0).time.size == 150


# ----------------------------------------------------------------------------- units
def steer_csv(tmp_path, tr, sig, steer, header="steer"):
    cols = {"time": tr["time"], "speed": sig["speed"], header: steer, "ay": sig["ay"], "yaw_rate": sig["yaw_rate"],
            "roll_rate": sig["roll_rate"]}
    p = tmp_path / "steer.csv"
    with open(p, "w") as f:
        f.write(",".join(cols) + "\n")
        for row in zip(*cols.values()):
            f.write(",".join(f"{v:.7g}" for v in row) + "\n")
    return p


def test_whole_steer_in_deg_read_as_rad_asks_is_it_deg(tmp_path, tr, sig):
    p = steer_csv(tmp_path, tr, sig, np.rad2deg(tr["steer"]))
    with pytest.raises(DataError, match=r"column 'steer': typical \|value\| .* \(99th percentile\) is implausible "
                                        r"for rad; is it deg\? write 'steer \[deg\]'") as e:
        load_measurement(p)
    assert "\n" not in str(e.value)


def test_whole_steer_in_rad_mapped_as_deg_is_too_small_for_the_yaw_rate(tmp_path, tr, sig):
    """The mapping says deg, the file holds rad: steer 57x too small, found by the kinematics."""
    p = steer_csv(tmp_path, tr, sig, tr["steer"])
    mp = {"columns": {"steer": {"column": "steer", "unit": "deg"}}}
    with pytest.raises(DataError, match=r"steer / \(yaw_rate / speed\) = 0.0\d+ m .* too small for the yaw rate; "
                                        r"is it rad \(a factor of 57.3\)\? set unit: rad for steer in the mapping"):
        load_measurement(p, mp)
    m = load_measurement(p, mp, check_units=False)
    assert m.quality.consistency["steer_over_curvature"] == pytest.approx(4.0 / 57.3, rel=0.1)


def test_a_few_bad_samples_are_invalid_values_not_a_unit_problem(tmp_path, tr, sig):
    bad = [100, 500, 501, 900, 3000]
    steer = np.rad2deg(tr["steer"])
    steer[bad] = 27900.0
    m = load_measurement(steer_csv(tmp_path, tr, sig, steer, header="steer [deg]"))
    assert m.invalid["steer"]["limit"] == 5 and m.invalid["steer"]["bridged"] == 5
    assert not [f for f in texts(m) if "is it" in f or "implausible" in f]
    assert np.max(np.abs(m["steer"] - tr["steer"])) < 1e-5
    assert m.quality.consistency["steer_over_curvature"] == pytest.approx(4.0, rel=0.15)


def test_check_units_off_loads_a_whole_implausible_channel_without_limits(tmp_path, tr, sig):
    p = steer_csv(tmp_path, tr, sig, np.rad2deg(tr["steer"]) * 30)  # peaks near 70 "rad"
    m = load_measurement(p, check_units=False)
    np.testing.assert_allclose(m["steer"], np.rad2deg(tr["steer"]) * 30, rtol=1e-6)
    [msg] = texts(m, "limits")
    assert "implausible for rad; loaded anyway (check_units is off), its physical limits are not applied" in msg


# ----------------------------------------------------------------------------- VBOX [channel units]
def test_vbo_units_section_matched_is_honoured(tmp_path, tr, sig):
    s = dict(sig, steering_wheel=hold(tr["time"], tr["steering_wheel"], 20))
    p = write_vbo(tmp_path / "ok.vbo", s)
    t = read_vbo_table(p, ColumnMapping())
    assert t.units["Yaw_Rate"] == "deg/s" and t.units["Lat_Acc"] == "g" and t.units["Steering_Angle"] == "deg"
    m = load_measurement(p, VBO_MAP)
    assert any("units from [channel units]: Yaw_Rate deg/s, Lat_Acc g, Roll_Rate deg/s, Steering_Angle deg" in f
               for f in texts(m, "read"))
    assert not texts(m, "units") and not m.quality.warnings
    assert m.origin["yaw_rate"]["unit"] == "deg/s" and m.origin["ay"]["unit"] == "g"
    np.testing.assert_allclose(m["yaw_rate"], sig["yaw_rate"], atol=1e-4)
    np.testing.assert_allclose(m["ay"], sig["ay"], atol=1e-4)
    assert m.held["steering_wheel"].rate_hz == pytest.approx(20.0)


def test_vbo_with_a_blank_unit_for_a_channel(tmp_path, sig):
    """Blank lines are units too: the last channel has none here (then the section's blank separator)."""
    p = write_vbo(tmp_path / "blank.vbo", sig, units=("deg/s", "g", "deg/s", ""))
    t = read_vbo_table(p, ColumnMapping())
    assert t.units["Roll_Rate"] == "deg/s" and "Steering_Angle" not in t.units and not t.warnings


def test_vbo_units_section_that_cannot_be_matched_is_said(tmp_path, sig):
    p = write_vbo(tmp_path / "bad.vbo", sig, units=("deg/s", "g", "deg/s"))  # 3 units for 4 channels
    with pytest.raises(DataError, match=r"column 'Yaw_Rate': .* implausible for rad/s; is it deg/s\?"):
        load_measurement(p, VBO_MAP)  # nothing says deg/s any more: the data betray it
    mp = json.loads(json.dumps(VBO_MAP))
    for k, u in {"yaw_rate": "deg/s", "ay": "g", "roll_rate": "deg/s", "steering_wheel": "deg"}.items():
        col = mp["columns"][k]
        mp["columns"][k] = dict(col, unit=u) if isinstance(col, dict) else {"column": col, "unit": u}
    m = load_measurement(p, mp)
    [msg] = texts(m, "units")
    assert re.search(r"\[channel units\] lists 3 line\(s\) \(deg/s, g, deg/s\) for 4 non-standard column\(s\) "
                     r"\(Yaw_Rate, Lat_Acc, Roll_Rate, Steering_Angle\) of 12: they cannot be matched", msg)
    assert msg in m.quality.warnings
    np.testing.assert_allclose(m["yaw_rate"], sig["yaw_rate"], atol=1e-4)


# ----------------------------------------------------------------------------- bad arguments
@pytest.mark.parametrize("kw, exc, match", [
    ({"start": 10, "end": 5}, ConfigError, r"^start: must be less than end, got start = 10 s and end = 5 s$"),
    ({"start": 5, "end": 5}, ConfigError, r"^start: must be less than end"),
    ({"start": -1}, ConfigError, r"^start: must be >= 0 s of log time"),
    ({"end": 0}, ConfigError, r"^end: must be > 0 s"),
    ({"start": "5 s"}, ConfigError, r"^start: expected a finite number of seconds, got '5 s'"),
    ({"end": float("nan")}, ConfigError, r"^end: expected a finite number"),
    ({"start": 100}, DataError, r"short.csv: start = 100 s is beyond the end of the log \(the log lasts 2 s\)"),
    ({"start": 1.995, "end": 1.999}, DataError, r"start = 1.995 s, end = 1.999 s leave 0 sample\(s\)"),
    ({"held": "rebuild"}, ConfigError, r"^held: expected one of \['reconstruct', 'keep'\], got 'rebuild'"),
    ({"held": "kep"}, ConfigError, r"got 'kep' \(did you mean 'keep'\?\)"),
    ({"min_segment": -1}, ConfigError, r"^min_segment: must be >= 0 s"),
    ({"min_segment": True}, ConfigError, r"^min_segment: expected a finite number"),
])
def test_bad_arguments_are_one_line_errors_naming_them(tmp_path, sig, kw, exc, match):
    p = write_log(tmp_path / "short.csv", {k: v[:201] for k, v in sig.items()})
    with pytest.raises(exc, match=match) as e:
        load_measurement(p, MAP, **kw)
    assert "\n" not in str(e.value)
    if exc is ConfigError:  # an ArgumentError: the CLI reports it as its option (--start, --held, ...)
        assert e.value.argument == next(iter(kw)) and e.value.as_option({"start": "--start"}).startswith(
            "--start: " if "start" in kw else next(iter(kw)))
