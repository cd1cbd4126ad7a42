"""Issue 15 item 8: logs whose channels have their own time bases (a folder of per-channel arrays, MDF4
channel groups on different rasters) load onto one uniform grid, with what was done said as notes.

The synthetic folder has four channels at 50, 100 (held at 20 Hz), 89 (quantised, jittered) and 200 Hz,
starting at different times, one with a gap; the grid and every value are checked against np.interp
computed here.  The real comma2k19 example (shared/data) loads through the CLI with the shipped mapping.
"""
from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from diagbench.cli.main import main
from diagbench.core.errors import DataError
from diagbench.measurements import load_measurement
from diagbench.measurements.mapping import ColumnMapping
from diagbench.measurements.multirate import resample
from diagbench.measurements.binary_formats import read_npy_dir
from tests.paths import ROOT

COMMA = ROOT.parent / "shared" / "data" / "comma2k19-example"
MAPPING = ROOT / "examples" / "mappings" / "comma2k19.yaml"

T0 = 1000.0                      # a monotonic clock, as comma2k19's
GAP = (T0 + 6.0, T0 + 6.4)       # the speed channel has no sample in between


def smooth(t, f=0.3, a=1.0, phase=0.0):
    return a * np.sin(2 * np.pi * f * (t - T0) + phase)


def yaw(t):
    """The yaw rate the channels agree on [rad/s] (speed about 20 m/s, wheelbase 2.7 m, ratio 15)."""
    return smooth(t, 0.05, 0.1)


@pytest.fixture(scope="module")
def chans():
    """name -> (t, x): what the folder holds, and the truth the test interpolates itself."""
    rng = np.random.default_rng(5)
    out = {}
    # CAN speed at 50 Hz with arrival jitter, from T0 + 0.013, with a 0.4 s hole
    t = T0 + 0.013 + np.arange(0, 12.0, 0.02) + rng.uniform(-0.002, 0.002, 600)
    t = t[(t < GAP[0]) | (t > GAP[1])]
    out["speed"] = (t, 20.0 + smooth(t, 0.1, 0.5))
    # a CAN steering-wheel angle [deg] at 89 Hz, jittered, with sensor noise, quantised to 0.1 deg
    t = T0 + 0.005 + np.cumsum(np.full(1100, 1 / 89.0) + rng.uniform(-0.003, 0.003, 1100))
    swa = np.rad2deg(15 * 2.7 * yaw(t) / 20.0) + 0.02 * rng.standard_normal(t.size)
    out["swa"] = (t, np.round(swa * 10.0) / 10.0)
    # the yaw rate logged at 100 Hz but updated at 20 Hz (sample-and-hold), from T0
    t = T0 + np.arange(1250) * 0.01
    upd = t[::5]
    out["held"] = (t, np.repeat(yaw(upd) + 1e-4 * np.arange(upd.size), 5)[:t.size])
    # an IMU at 200 Hz, uniform, 3 axes (device frame: x forward, y right, z down), T0 + 0.1 to T0 + 11.5
    t = T0 + 0.1 + np.arange(int(11.4 * 200) + 1) / 200.0
    out["imu"] = (t, np.column_stack([0.01 * yaw(t), -20.0 * yaw(t), -9.81 + 0.01 * smooth(t, 2)]))
    return out


@pytest.fixture(scope="module")
def folder(chans, tmp_path_factory):
    d = tmp_path_factory.mktemp("multirate")
    for n, (t, x) in chans.items():
        np.save(d / f"{n}.npy", x)
        np.save(d / f"{n}_t.npy", t)
    (d / "README.txt").write_text("not an array\n")
    np.save(d / "orphan.npy", np.zeros(3))  # no time base: not a channel
    np.save(d / "image.npy", np.zeros((3, 2, 2)))  # 3-D: not a channel, said
    np.save(d / "image_t.npy", np.arange(3.0))
    return d


def test_grid_and_values_are_np_interp_on_the_common_span(chans, folder):
    table = read_npy_dir(folder, ColumnMapping())
    assert sorted(table.columns) == ["held", "imu.0", "imu.1", "imu.2", "speed", "swa", "time"]
    assert table.aliases["imu.z"] == "imu.2"
    got = table.load(["time", "speed", "held", "imu.0", "imu.1", "imu.2", "swa"])
    # the grid: the IMU's own time stamps (the fastest channel, uniform) on the span all four cover ...
    lo = max(t[0] for t, _ in chans.values())
    hi = min(t[-1] for t, _ in chans.values())
    ti = chans["imu"][0]
    grid = ti[(ti >= lo) & (ti <= hi)]
    # ... without the points inside the speed channel's hole
    ts = chans["speed"][0]
    j = np.searchsorted(ts, GAP[0])
    grid = grid[~((grid > ts[j - 1]) & (grid < ts[j]))]
    np.testing.assert_array_equal(got["time"], grid)
    assert lo == pytest.approx(T0 + 0.1) and hi == pytest.approx(T0 + 11.5)  # the IMU starts last, ends first
    # continuous channels: linear interpolation; the IMU as recorded
    np.testing.assert_allclose(got["speed"], np.interp(grid, *chans["speed"]), rtol=0, atol=1e-12)
    for i in range(3):
        np.testing.assert_array_equal(got[f"imu.{i}"], chans["imu"][1][(ti >= lo) & (ti <= hi), i][
            np.isin(ti[(ti >= lo) & (ti <= hi)], grid)])
    # the held channel: rebuilt between its updates (each placed where it changed), not its staircase
    th, xh = chans["held"]
    np.testing.assert_allclose(got["held"], np.interp(grid, th[::5], xh[::5]), rtol=0, atol=1e-12)
    # the quantised steering angle: the nearest sample in time, so its values stay on its 0.1 steps
    tq, xq = chans["swa"]
    k = np.abs(grid[:, None] - tq[None, :]).argmin(axis=1)
    np.testing.assert_array_equal(got["swa"], xq[k])
    notes = table.notes
    assert "not read (only 1-D and 2-D arrays are channels): image.npy (shape (3, 2, 2))" in notes
    assert any(n.startswith(f"channel 'speed': {ts.size} samples at 49.97 Hz") and "linearly interpolated" in n
               for n in notes)
    assert any(n.startswith("channel 'held'") and "sample-and-hold" in n and "rebuilt" in n for n in notes)
    assert any(n.startswith("channel 'swa'") and "coarsely quantised (steps of 0.1" in n and "nearest sample" in n
               for n in notes)
    assert any(n.startswith("channel 'imu'") and "its own time stamps are the grid" in n for n in notes)
    [g] = [n for n in notes if n.startswith("grid:")]
    assert "at 200 Hz" in g and "the time stamps of imu, the fastest channel" in g
    assert "speed has no sample for 0.4" in g and "grid points there are left out" in g, g


def test_a_jittered_fastest_channel_gives_a_uniform_grid(chans):
    rng = np.random.default_rng(1)
    t = T0 + np.arange(1000) * 0.01 + rng.uniform(-0.003, 0.003, 1000)
    slow = T0 + 0.05 + np.arange(200) * 0.045
    g = resample({"fast": (t, smooth(t)), "slow": (slow, smooth(slow, 0.2))}, "x")
    step = float(np.median(np.diff(t)))
    lo, hi = slow[0], min(t[-1], slow[-1])
    expect = lo + step * np.arange(int(np.floor((hi - lo) / step + 1e-9)) + 1)
    np.testing.assert_allclose(g.time, expect, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diff(g.time), step, rtol=1e-9)
    np.testing.assert_allclose(g.values["fast"], np.interp(expect, t, smooth(t)), atol=1e-12)
    np.testing.assert_allclose(g.values["slow"], np.interp(expect, slow, smooth(slow, 0.2)), atol=1e-12)
    assert "a uniform step of" in g.notes[-1] and "median step of fast" in g.notes[-1]


def test_bad_folders_say_what_is_wrong(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    np.save(d / "a.npy", np.zeros(5))
    np.save(d / "a_t.npy", np.array([0.0, 0.1, 0.1, 0.2, 0.3]))
    with pytest.raises(DataError, match=r"channel 'a': its time does not increase at sample 2 \(0.1 then 0.1\)"):
        read_npy_dir(d, ColumnMapping()).load(["time", "a"])
    np.save(d / "a_t.npy", np.arange(4.0))
    with pytest.raises(DataError, match=r"channel 'a': 5 values for 4 time stamps"):
        read_npy_dir(d, ColumnMapping()).load(["time", "a"])
    np.save(d / "a_t.npy", np.arange(5.0))
    np.save(d / "b.npy", np.zeros(5))
    np.save(d / "b_t.npy", np.arange(5.0) + 10)
    with pytest.raises(DataError, match=r"the channels do not overlap in time \(a 0-4 s, b 10-14 s\)"):
        read_npy_dir(d, ColumnMapping()).load(["time", "a", "b"])


def test_folder_loads_through_the_loader_and_the_cli(folder, tmp_path, capsys):
    mp = tmp_path / "m.yaml"
    mp.write_text("steering_ratio: 15\ncolumns:\n  speed: speed\n  steering_wheel: {column: swa, unit: deg}\n"
                  "  yaw_rate: held\n  ay: {column: imu.y, sign: -1}\n  roll_rate: {column: imu.x}\n")
    m = load_measurement(folder, mp)
    assert [round(s.t1 - s.t0, 2) for s in m.segments] == pytest.approx([5.9, 5.1], abs=0.03)
    assert any("gap of 0.4" in str(f) for f in m.findings if f.kind == "gap")
    assert any("channel 'swa'" in str(f) for f in m.findings if f.kind == "read")
    code = main(["compare", "--vehicle", "sedan", "--data", str(folder), "--mapping", str(mp),
                 "--out", str(tmp_path / "c")])
    out = capsys.readouterr().out
    assert code == 0
    assert "note: grid: " in out and "note: channel 'imu'" in out
    doc = json.loads((tmp_path / "c" / "compare.json").read_text())
    assert len(doc["data"]["segments"]) == 2


def test_mdf_channel_groups_on_different_rasters(tmp_path, monkeypatch, chans):
    """MDF4: channel groups at 50 and 200 Hz, starting at different times, go on the same uniform grid."""
    sig = {"Speed": (*chans["speed"], "km/h"), "IMU_y": (chans["imu"][0], chans["imu"][1][:, 1], "m/s^2")}

    class MDF:
        def __init__(self, path):
            self.channels_db = {k: [] for k in sig}

        def get(self, name):
            t, x, u = sig[name]
            return types.SimpleNamespace(timestamps=t, samples=x, unit=u)

    monkeypatch.setitem(sys.modules, "asammdf", types.SimpleNamespace(MDF=MDF))
    (tmp_path / "x.mf4").write_bytes(b"")
    from diagbench.measurements.binary_formats import read_mdf_table

    table = read_mdf_table(tmp_path / "x.mf4", ColumnMapping())
    got = table.load(["time", "Speed", "IMU_y"])
    ref = resample({"Speed": chans["speed"], "IMU_y": (chans["imu"][0], chans["imu"][1][:, 1])}, "x")
    np.testing.assert_array_equal(got["time"], ref.time)
    np.testing.assert_allclose(got["Speed"], np.interp(ref.time, *chans["speed"]), atol=1e-12)
    assert table.units["Speed"] == "km/h" and any(n.startswith("grid:") for n in table.notes)


@pytest.mark.skipif(not COMMA.is_dir(), reason="shared/data/comma2k19-example is not here")
def test_comma2k19_example_loads_as_it_comes(tmp_path, capsys):
    code = main(["compare", "--vehicle", "sedan", "--data", str(COMMA), "--mapping", str(MAPPING),
                 "--out", str(tmp_path / "c")])
    out, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads((tmp_path / "c" / "compare.json").read_text())
    [seg] = doc["data"]["segments"]
    assert seg["duration"] == pytest.approx(60.0, abs=0.1) and seg["samples"] > 6000
    assert doc["data_quality"]["median_dt"] == pytest.approx(1 / 104.4, rel=0.01)
    assert "note: channel 'can_steering_angle'" in out and "coarsely quantised (steps of 0.1" in out
    assert "note: grid: 6255 samples at 104.4 Hz" in out
    from scipy.signal import butter, sosfiltfilt

    m = load_measurement(COMMA, MAPPING)
    lp = lambda x: sosfiltfilt(butter(2, 0.5, fs=104.4, output="sos"), x)  # noqa: E731 - below the vibration
    # ISO 8855 signs as the mapping states them: ay follows speed x yaw rate, the yaw rate speed x steer
    v, r, ay = lp(m["speed"]), lp(m["yaw_rate"]), lp(m["ay"])
    assert np.corrcoef(ay, v * r)[0, 1] > 0.7
    assert np.corrcoef(r, v * lp(m["steer"]))[0, 1] > 0.8
    k = np.dot(ay - ay.mean(), v * r - np.mean(v * r)) / np.sum((v * r - np.mean(v * r)) ** 2)
    assert 0.8 < k < 1.3, k  # ay = k * speed * yaw_rate: the units are right


@pytest.mark.skipif(not COMMA.is_dir(), reason="shared/data/comma2k19-example is not here")
def test_comma2k19_to_csv_example_writes_the_canonical_log(tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("comma2k19_to_csv", ROOT / "examples" / "comma2k19_to_csv.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main([str(COMMA), str(tmp_path / "c.csv")]) == 0
    assert "wrote" in capsys.readouterr().out
    back, m = load_measurement(tmp_path / "c.csv"), load_measurement(COMMA, MAPPING)
    np.testing.assert_array_equal(back.time, m.time)
    for k in ("speed", "steer", "ay", "yaw_rate", "roll_rate"):
        np.testing.assert_array_equal(back[k], m[k])
    assert mod.main([str(tmp_path / "nope"), str(tmp_path / "d.csv")]) == 2
    assert "measurement file not found" in capsys.readouterr().err
