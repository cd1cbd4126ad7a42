"""The comma2k19 example (one real highway minute, shared/data beside the repo) through compare and explain.

What a user gets from docs/real_log_comma2k19.md, checked on facts of the log that do not depend on
tuning: the folder loads through the shipped mapping onto one ~104 Hz grid for ~60 s; the minute holds
little lateral excitation (|a_y| well below 2 m/s^2, 1st-99th percentile); explain either names nothing
or names an effect whose parameters carry standard deviations, and a phone-mount angle it reports has
the sign that gravity on the phone's axes gives (mean specific force (-0.57, -0.13, -9.66) m/s^2 in the
device frame x forward, y right, z down: about 3.4 deg nose down, 0.8 deg right side down).
Skipped when the data folder is not there.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import diagbench
from diagbench.measurements import load_measurement
from tests.paths import ROOT

DATA = ROOT.parent / "shared" / "data" / "comma2k19-example"
MAPPING = ROOT / "examples" / "mappings" / "comma2k19.yaml"
VEHICLE = "suv"  # the closest shipped vehicle to the logged Toyota RAV4 (not the RAV4's own data)
REQUIRED = ("speed", "steer", "ay", "yaw_rate", "roll_rate")

pytestmark = pytest.mark.skipif(not (DATA / "imu_accelerometer.npy").is_file(),
                                reason=f"comma2k19 example data not found at {DATA} (shared/data beside the repo)")


@pytest.fixture(scope="module")
def meas():
    return load_measurement(DATA, MAPPING)


@pytest.fixture(scope="module")
def gravity_mount():
    """Mount pitch (nose down +) and roll (right side down +) [rad] from the mean specific force on the phone."""
    f = np.load(DATA / "imu_accelerometer.npy").mean(axis=0)  # device frame: x forward, y right, z down
    g = float(np.linalg.norm(f))
    # an accelerometer reads +g along the upward vertical: nose down turns x below it (reads -g sin pitch),
    # right side down turns y (right) below it (reads -g sin roll)
    return float(np.arcsin(-f[0] / g)), float(np.arcsin(-f[1] / g))


def test_gravity_gives_the_documented_mount(gravity_mount):
    pitch, roll = np.degrees(gravity_mount)
    assert 2.5 < pitch < 4.5 and 0.3 < roll < 1.3, (pitch, roll)


def test_loads_through_the_mapping_on_one_grid(meas):
    t = meas.time
    assert 5500 < t.size < 6600
    assert 55.0 < meas.duration < 62.0
    step = np.diff(t)
    assert np.all(step > 0)
    assert np.ptp(step) < 0.02 * np.median(step)  # one uniform grid (the IMU's stamps)
    assert 95.0 < meas.quality.rate_hz < 110.0 and abs(1.0 / np.median(step) - meas.quality.rate_hz) < 1.0
    for k in REQUIRED:
        x = meas.signals[k]
        assert x.shape == t.shape, k
        assert np.all(np.isfinite(x)), k
    v = meas.signals["speed"]
    assert 5.0 < v.min() and v.max() < 25.0  # a highway minute in traffic, m/s
    # the CAN steering-wheel angle keeps its 0.1 deg steps on the grid (nearest sample, not a ramp)
    swa = np.degrees(meas.signals["steering_wheel"])
    assert np.allclose(swa * 10.0, np.round(swa * 10.0), atol=1e-6)


def test_compare_sees_a_minute_with_little_lateral_excitation(meas):
    r = diagbench.compare(VEHICLE, meas)
    exc = r.summary["excitation"]
    lo, hi = exc["ay_range"]  # 1st-99th percentile
    assert max(abs(lo), abs(hi)) < 1.5
    assert exc["speed_range"][0] > 5.0 and exc["speed_range"][1] < 25.0
    assert 55.0 < exc["duration_s"] < 62.0
    # the model follows the yaw rate somewhat and cannot follow the phone's vibration on a_y and roll rate
    assert 0.0 < r.summary["signals"]["yaw_rate"]["fit_percent"] < 80.0
    assert r.summary["overall_nrmse"] > 0.5


def _pitch_roll(row):
    """The mount (pitch, roll) a ranking row reports, with their keys, or None without imu_misalignment."""
    if "imu_misalignment" not in row["effects"]:
        return None
    pre = "" if len(row["effects"]) == 1 else "imu_misalignment."
    return {k: row["params"][pre + k] for k in ("pitch", "roll")}, {k: pre + k for k in ("pitch", "roll")}


def test_explain_names_nothing_or_something_it_pins(meas, gravity_mount):
    # the two sensor effects a phone on a windshield brings, and their pair (steer_offset would add ~30 s)
    res = diagbench.explain(VEHICLE, meas, candidates=["imu_misalignment", "sensor_bias"], steps=1)
    d = res.to_dict()
    assert d["advice"]
    ranking = d["ranking"]
    assert ranking
    g = dict(zip(("pitch", "roll"), gravity_mount))
    if d["verdict"] is not None:
        row = next(r for r in ranking if r["effect"] == d["verdict"])
        assert row["significant"]
        assert row["std"], "a named effect must carry standard deviations"
        free = [n for n in row["std"] if n not in row["not_identifiable"]]
        assert free and all(row["std"][n] is not None and np.isfinite(row["std"][n]) for n in free)
    # a mount angle reported as fitted (pinned by the log, not on its search bound) has gravity's sign
    for row in ranking:
        got = _pitch_roll(row)
        if got is None:
            continue
        vals, keys = got
        for k in ("pitch", "roll"):
            std = (row["std"] or {}).get(keys[k])
            if std is None or keys[k] in row["not_identifiable"] or keys[k] in row["at_bound"]:
                continue
            if abs(vals[k]) > 0.0087:  # half a degree: below it the sign says nothing
                assert np.sign(vals[k]) == np.sign(g[k]), (row["effect"], k, vals[k], g[k])
    # the mount roll alone is pinned by the a_y offset gravity puts there (g sin roll = 0.13 m/s^2)
    alone = next(r for r in ranking if r["effect"] == "imu_misalignment")
    if "roll" not in alone["at_bound"] and "imu_misalignment.roll" not in alone["at_bound"]:
        assert np.sign(alone["params"]["roll"]) == np.sign(g["roll"])
        assert abs(alone["params"]["roll"] - g["roll"]) < np.radians(0.5)
