"""Maneuvers: ISO 3888-1 layout, path geometry, open-loop profiles, replay, config errors."""
import math

import numpy as np
import pytest

from diagbench.core.errors import ConfigError, DataError, UnitError
from diagbench.simulation.maneuvers import MANEUVERS, make_maneuver, steady_state_ay
from vehicle_models.params import load_vehicle

SEDAN = load_vehicle("sedan")  # body width 1.84 m
KMH = 1 / 3.6


def dlc(**kw):
    return make_maneuver({"kind": "double_lane_change", "speed": "85 km/h", **kw}, "s.yaml:maneuver", SEDAN)


# ---------------------------------------------------------------- double lane change geometry
def test_dlc_cone_lanes_for_a_184_m_wide_car():
    m = dlc(run_up="20 m")
    assert SEDAN.body_width == pytest.approx(1.84)
    g1, g3, g5 = m.path.gates
    # hand-computed ISO 3888-1 values for w = 1.84 m
    assert (g1["x_start"], g1["x_end"]) == pytest.approx((20.0, 35.0))
    assert (g3["x_start"], g3["x_end"]) == pytest.approx((65.0, 90.0))
    assert (g5["x_start"], g5["x_end"]) == pytest.approx((115.0, 130.0))
    assert g1["y_left"] - g1["y_right"] == pytest.approx(2.274)  # 1.1 w + 0.25
    assert g3["y_left"] - g3["y_right"] == pytest.approx(2.458)  # 1.2 w + 0.25
    assert g5["y_left"] - g5["y_right"] == pytest.approx(2.642)  # 1.3 w + 0.25
    assert (g1["y_right"], g1["y_left"]) == pytest.approx((-1.137, 1.137))  # section 1 centred on Y = 0
    assert g3["y_right"] - g1["y_right"] == pytest.approx(3.5)  # ISO offset, to the left
    assert g5["y_right"] == pytest.approx(g1["y_right"])
    assert m.centres == pytest.approx((0.0, 3.592, 0.184))
    assert m.exit_x == pytest.approx(145.0)
    # every cone sits on a lane line of its section, both lines populated
    for g in (g1, g3, g5):
        inside = (m.path.cones[:, 0] >= g["x_start"] - 1e-9) & (m.path.cones[:, 0] <= g["x_end"] + 1e-9)
        ys = m.path.cones[inside, 1]
        assert set(np.round(ys, 9)) == {round(g["y_right"], 9), round(g["y_left"], 9)}
        assert np.max(np.diff(np.unique(m.path.cones[inside, 0]))) <= 3.0 + 1e-9


def test_dlc_path_stays_near_lane_centres_and_cut_zero_spans_sections_2_and_4():
    for cut in (0.0, 0.5):
        m = dlc(cut=cut)
        w = SEDAN.body_width
        for g, c in zip(m.path.gates, m.centres):
            inside = (m.path.X >= g["x_start"]) & (m.path.X <= g["x_end"])
            clearance = 0.5 * (g["y_left"] - g["y_right"] - w)
            assert np.max(np.abs(m.path.Y[inside] - c)) <= cut * clearance + 1e-6
        if cut == 0.0:
            x0 = m.params["run_up"]
            assert np.allclose(m.transitions, [(x0 + 15, x0 + 45), (x0 + 70, x0 + 95)])


def test_dlc_path_is_continuous_with_bounded_curvature():
    m = dlc()
    p = m.path
    step = np.hypot(np.diff(p.X), np.diff(p.Y))
    assert np.all(step > 0) and np.max(step) < 0.11
    assert np.allclose(np.diff(p.s), step, rtol=1e-3)
    # heading agrees with the direction of the polyline, curvature with d(heading)/ds
    chord = np.arctan2(np.diff(p.Y), np.diff(p.X))
    assert np.max(np.abs(chord - 0.5 * (p.heading[1:] + p.heading[:-1]))) < 1e-4
    dh = np.diff(p.heading) / np.diff(p.s)
    assert np.max(np.abs(dh - 0.5 * (p.curvature[1:] + p.curvature[:-1]))) < 1e-4
    assert np.max(np.abs(np.diff(p.heading))) < 2e-3
    # curvature continuous: steps bounded by the quintic's third derivative 60 dy / span^3 times ds
    assert np.max(np.abs(np.diff(p.curvature))) < 60 * 3.6 / 40**3 * 0.1
    assert np.max(np.abs(p.curvature)) < 0.013  # about 6.6 m/s^2 at 85 km/h
    assert p.X[0] == 0 and p.Y[0] == 0 and p.heading[0] == 0
    assert m.closed_loop and m.path.length > m.exit_x + 100


def test_dlc_speed_profile_and_duration():
    m = dlc(decel="0.5 m/s^2")
    v0 = 85 * KMH
    t = np.linspace(0, m.default_duration, 2001)
    v = m.speed(t)
    assert m.t_gate == pytest.approx(1.0)  # default run-up: one second at the entry speed
    assert np.allclose(v[t <= 1.0], v0)
    assert np.allclose(v[t > 1.0], v0 - 0.5 * (t[t > 1.0] - 1.0))
    assert np.allclose(m.acceleration(t[t > 1.01]), -0.5)
    # the car passes the end of the layout (exit + 15 m) about one second before the end
    dist = np.concatenate([[0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    assert np.interp(m.default_duration - 1.0, t, dist) == pytest.approx(m.exit_x, abs=0.01)
    flat = dlc(decel=0)
    assert np.allclose(flat.speed(t), v0)
    assert flat.default_duration == pytest.approx(1.0 + 125 / v0 + 1.0)


def test_cone_hits_and_lateral_deviation():
    m = dlc(run_up=20)
    x = np.linspace(0, 40, 4001)
    # straight at Y = 0 through section 1: the body (half width 0.92) clears cones at +-1.137
    assert m.path.cone_hits(x, 0 * x, 0 * x) == 0
    # 0.3 m left: the left cones at 1.137 are within 0.92 of the centre line
    assert m.path.cone_hits(x[None], 0 * x[None] + 0.3, 0 * x[None])[0] == 6
    assert m.path.cone_hits(x, 0 * x + 0.3, 0 * x, half_width=0.8) == 0
    # signed normal offset from the path
    d = np.array([-0.4, 0.25])[:, None]
    sel = slice(200, 1300, 7)
    X = m.path.X[sel] - d * np.sin(m.path.heading[sel])
    Y = m.path.Y[sel] + d * np.cos(m.path.heading[sel])
    assert np.allclose(m.path.lateral_deviation(X, Y), d, atol=1e-3)


# ---------------------------------------------------------------- open-loop profiles
def test_step_steer_ramp():
    m = make_maneuver({"kind": "step_steer", "speed": 20, "amplitude": "2 deg", "start": "1 s", "rise_time": "0.2 s"})
    a = math.radians(2)
    assert m.steer(np.array([0.0, 0.99, 1.0, 1.1, 1.2, 5.0])) == pytest.approx([0, 0, 0, a / 2, a, a])
    assert not m.closed_loop and m.path is None
    step = make_maneuver({"kind": "step_steer", "speed": 20, "rise_time": 0})
    assert step.steer(np.array([0.999, 1.0])) == pytest.approx([0, math.radians(1.5)])


def test_sine_with_dwell_timing_and_peaks():
    m = make_maneuver({"kind": "sine_with_dwell", "speed": "80 km/h"})
    A, f, dwell, t0 = math.radians(3), 0.7, 0.5, 1.0
    t = np.arange(0, 6, 1e-4)
    d = m.steer(t)
    assert np.max(d) == pytest.approx(A, rel=1e-6) and np.min(d) == pytest.approx(-A, rel=1e-6)
    assert t[np.argmax(d)] == pytest.approx(t0 + 0.25 / f, abs=2e-4)
    held = t[np.abs(d + A) < 1e-9]
    assert held[0] == pytest.approx(t0 + 0.75 / f, abs=2e-4) and held[-1] - held[0] == pytest.approx(dwell, abs=2e-4)
    assert m.t_end == pytest.approx(t0 + 1 / f + dwell)
    assert np.all(d[(t < t0) | (t >= m.t_end)] == 0)
    # the independent piecewise definition of FMVSS 126
    tau = t - t0
    ref = np.where(tau < 0.75 / f, A * np.sin(2 * np.pi * f * tau), -A)
    ref = np.where(tau >= 0.75 / f + dwell, A * np.sin(2 * np.pi * f * (tau - dwell)), ref)
    ref = np.where((tau < 0) | (tau >= 1 / f + dwell), 0.0, ref)
    assert np.allclose(d, ref, atol=1e-12)
    assert np.max(np.abs(np.diff(d))) < 2 * np.pi * f * A * 1e-4 * 1.01  # continuous


def test_straight_and_steady_state_geometry():
    s = make_maneuver({"kind": "straight", "speed": "50 km/h"})
    assert np.all(s.steer(np.linspace(0, 10, 11)) == 0) and np.allclose(s.speed([0, 5]), 50 * KMH)
    m = make_maneuver({"kind": "steady_state", "speed": "72 km/h", "radius": "80 m"})
    p = m.path
    assert m.lateral_acceleration == pytest.approx(20.0**2 / 80) == steady_state_ay(20.0, 80.0)
    on = p.s > m.params["straight"] + m.params["ramp"] + 1
    assert np.allclose(p.curvature[on], 1 / 80)
    # circle points are 80 m from one centre (least-squares fit, independent of the integration)
    X, Y = p.X[on][:6000], p.Y[on][:6000]
    M = np.column_stack([2 * X, 2 * Y, np.ones_like(X)])
    cx, cy, c = np.linalg.lstsq(M, X**2 + Y**2, rcond=None)[0]
    assert math.sqrt(c + cx**2 + cy**2) == pytest.approx(80.0, rel=1e-4)
    assert np.max(np.abs(np.hypot(X - cx, Y - cy) - 80.0)) < 1e-3
    assert np.all(np.abs(p.Y[p.s <= m.params["straight"]]) < 1e-12)
    right = make_maneuver({"kind": "steady_state", "speed": 20, "direction": "right"})
    assert right.path.curvature[-1] == pytest.approx(-0.01) and right.path.Y[-5000] < 0


# ---------------------------------------------------------------- replay
def write(tmp_path, text, name="log.csv"):
    (tmp_path / name).write_text(text)
    return name


def test_replay_interpolates_with_header_units(tmp_path):
    f = write(tmp_path, "time [s],steer [deg],speed [km/h],other\n2.0,0,72,1\n3.0,2,90,1\n5.0,-2,90,1\n")
    m = make_maneuver({"kind": "replay", "file": f}, "sc:maneuver", SEDAN, tmp_path)
    t = np.array([-1.0, 0.0, 0.5, 1.0, 2.0, 3.0, 9.0])
    assert m.steer(t) == pytest.approx(np.radians([0, 0, 1, 2, 0, -2, -2]))
    assert m.speed(t) == pytest.approx(np.array([72, 72, 81, 90, 90, 90, 90]) * KMH)
    assert m.acceleration(np.array([0.5, 2.0])) == pytest.approx([18 * KMH, 0.0])
    assert m.default_duration == 3.0
    over = make_maneuver({"kind": "replay", "file": f, "speed": "60 km/h"}, "sc", SEDAN, tmp_path)
    assert np.allclose(over.speed(t), 60 * KMH)
    assert make_maneuver(over.to_dict(), "rt", SEDAN, tmp_path).to_dict() == over.to_dict()
    nospeed = write(tmp_path, "time,steer\n0,0\n1,0.1\n", "ns.csv")
    assert make_maneuver({"kind": "replay", "file": nospeed, "speed": 10}, "sc", None, tmp_path).steer(0.5) == 0.05


@pytest.mark.parametrize(
    "text, match",
    [
        ("time,steer\n0,0\n1,0\n", "missing column 'speed'"),
        ("time,steering,speed\n0,0,20\n1,0,20\n", "missing column 'steer'"),
        ("time,steer,speed\n0,0,20\n1,0,20\n1,0,20\n", "increase strictly"),
        ("time,steer,speed\n0,0,20\n2,0,20\n1,0,20\n", "increase strictly"),
        ("time,steer [m],speed\n0,0,20\n1,0,20\n", "expected an? angle"),
        ("time,steer,speed\n0,0,20\n1,x,20\n", "non-numeric"),
        ("time,steer,speed\n0,0,20\n1,0,0.5\n", "falls to 0.5"),
    ],
)
def test_replay_bad_files(tmp_path, text, match):
    f = write(tmp_path, text)
    with pytest.raises(DataError, match=match):
        make_maneuver({"kind": "replay", "file": f}, "sc", SEDAN, tmp_path)


def test_replay_missing_file(tmp_path):
    with pytest.raises(DataError, match="not found"):
        make_maneuver({"kind": "replay", "file": "nope.csv"}, "sc", SEDAN, tmp_path)


# ---------------------------------------------------------------- config contract and errors
@pytest.mark.parametrize("kind", sorted(set(MANEUVERS) - {"replay"}))
def test_every_kind_round_trips_and_has_profiles(kind):
    m = make_maneuver({"kind": kind, "speed": "60 km/h"}, "sc", SEDAN)
    d = m.to_dict()
    assert d["kind"] == kind and d["speed"] == pytest.approx(60 * KMH)
    again = make_maneuver(d, "rt", SEDAN)
    assert again.to_dict() == d
    t = np.linspace(0, m.default_duration, 50)
    assert np.array_equal(again.speed(t), m.speed(t)) and m.speed(t).shape == t.shape
    assert m.default_duration > 1
    if m.closed_loop:
        assert np.array_equal(again.path.Y, m.path.Y)
        with pytest.raises(TypeError):
            m.steer(t)
    else:
        assert np.array_equal(again.steer(t), m.steer(t)) and m.steer(t).shape == t.shape


def test_config_errors_name_the_place_and_key():
    with pytest.raises(ConfigError, match=r"^sc.yaml:maneuver: unknown key 'lateral_ofset' \(did you mean 'lateral_offset'"):
        make_maneuver({"kind": "double_lane_change", "speed": 20, "lateral_ofset": 3}, "sc.yaml:maneuver", SEDAN)
    with pytest.raises(UnitError, match=r"sc.yaml:maneuver.speed: unit 's' is a time, expected a speed"):
        make_maneuver({"kind": "straight", "speed": "85 s"}, "sc.yaml:maneuver")
    with pytest.raises(UnitError, match=r"maneuver.amplitude"):
        make_maneuver({"kind": "step_steer", "speed": 20, "amplitude": "2 m"}, "maneuver")
    with pytest.raises(ConfigError, match=r"unknown maneuver kind 'double_lane'.*did you mean 'double_lane_change'"):
        make_maneuver({"kind": "double_lane", "speed": 20}, "sc")
    with pytest.raises(ConfigError, match=r"sc.kind: missing required key"):
        make_maneuver({"speed": 20}, "sc")
    with pytest.raises(ConfigError, match=r"sc.speed: missing required key"):
        make_maneuver({"kind": "straight"}, "sc")
    for slow in (0.5, "3 km/h", -20):
        with pytest.raises(ConfigError, match=r"sc.speed: must be at least 1 m/s"):
            make_maneuver({"kind": "sine_with_dwell", "speed": slow}, "sc")
    with pytest.raises(ConfigError, match=r"direction: expected one of \['left', 'right'\]"):
        make_maneuver({"kind": "steady_state", "speed": 20, "direction": "lft"}, "sc")
    with pytest.raises(ConfigError, match="needs the vehicle"):
        make_maneuver({"kind": "double_lane_change", "speed": 20}, "sc", None)
