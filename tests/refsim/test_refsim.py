"""Tests of the independent reference simulator: physics, conventions, starts, hidden effects."""
from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from tests.refsim import logs
from tests.refsim.logs import make_log, tyre_shortfall, write_csv
from tests.refsim.model import (CARS, G, SEDAN, SUV, Inputs, Options, Simulation, linear_equivalent_yaml, linear_gains,
                    steady_state)

HERE = Path(__file__).parent
FORBIDDEN = ("vehicle_models", "observers", "diagbench")


# ----------------------------------------------------------------------------- independence
def test_no_project_imports():
    files = sorted(HERE.glob("*.py"))
    assert len(files) >= 3
    for f in files:
        src = f.read_text()
        tree = ast.parse(src)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mods = [node.module or ""]
            else:
                continue
            for m in mods:
                assert m.split(".")[0] not in FORBIDDEN, f"{f.name} imports {m}"
        # no dynamic import of them either
        for name in FORBIDDEN:
            assert not re.search(rf"(__import__|import_module)\(\s*['\"]{name}", src), f.name


# ----------------------------------------------------------------------------- steady state
def _analytic_gains(car, speed, cf, cr):
    L = car.wheelbase
    K = car.mass / L * (car.lr / cf - car.lf / cr)
    yaw = speed / (L + K * speed ** 2)
    roll = car.sprung_mass * car.h_s / (car.roll_stiffness - car.sprung_mass * G * car.h_s)
    return yaw, roll


@pytest.mark.parametrize("name", ["sedan", "suv"])
@pytest.mark.parametrize("speed", [10.0, 20.0, 30.0])
def test_steady_state_gains_match_single_track_formulas(name, speed):
    car = CARS[name]
    doc = yaml.safe_load(linear_equivalent_yaml(car))
    cf, cr = doc["cornering_stiffness_front"], doc["cornering_stiffness_rear"]  # what the file says
    yaw_gain, roll_gain = _analytic_gains(car, speed, cf, cr)
    delta = 0.5 / (speed * yaw_gain)  # a_y about 0.5 m/s^2
    s = steady_state(car, delta, speed)
    assert 0.3 < abs(s["ay"]) < 1.0
    assert s["yaw_rate"] / delta == pytest.approx(yaw_gain, rel=0.02)
    assert s["roll"] / s["ay"] == pytest.approx(roll_gain, rel=0.02)
    # and by integrating: hold the steer for 10 s from straight running
    n = 12001
    inp = Inputs(-1.0, 0.001, np.where(np.arange(n) >= 1000, delta, 0.0), np.full(n, speed), np.zeros(n))
    sim = Simulation(car, inp)
    sol = sim.integrate(0.0, 10.0, np.zeros(4))
    end = sim.signals(np.array([10.0]), sol.sol(np.array([10.0])))
    assert end["yaw_rate"][0] / delta == pytest.approx(yaw_gain, rel=0.02)
    assert end["roll"][0] / end["ay"][0] == pytest.approx(roll_gain, rel=0.02)


def test_linear_equivalent_file_has_the_project_keys():
    sedan_file = HERE.parents[1] / "vehicle_models" / "vehicles" / "sedan.yaml"
    ref = yaml.safe_load(sedan_file.read_text())
    for car in (SEDAN, SUV):
        doc = yaml.safe_load(linear_equivalent_yaml(car))
        assert set(ref) - {"description"} <= set(doc)
        assert set(doc["sensors"]) == set(ref["sensors"])
        cf, cr = car.axle_stiffness
        f0, r0 = car.static_loads
        assert doc["cornering_stiffness_front"] == pytest.approx(2 * car.c_front * f0)
        assert doc["cornering_stiffness_rear"] == pytest.approx(2 * car.c_rear * r0)
        assert doc["roll_arm"] == car.h_s and doc["ixx"] == car.ixx and doc["ixz"] == car.ixz
        assert doc["camber_thrust_front"] == 0 and doc["roll_steer_rear"] == 0
        assert doc["tyres"]["roll_stiffness_front_share"] == car.share_front
        assert doc["mass"] * 9.81 * car.lr / car.wheelbase == pytest.approx(2 * f0, rel=1e-3)


def test_nonlinearity_at_3_mps2_is_small_and_documented():
    for name in ("sedan", "suv"):
        s = tyre_shortfall(name, ay=3.0)
        for axle in ("front", "rear"):
            assert 0.01 < s[axle] < 0.06  # tanh curve: about 4 % of axle force at 0.3 g
        assert -0.03 < s["yaw_gain"] < 0.0
        small = tyre_shortfall(name, ay=0.5)
        assert small["front"] < 0.003


# ----------------------------------------------------------------------------- signs and symmetry
def test_symmetry_and_iso_signs():
    inputs, t0, steady = logs._build(SEDAN, "random", "mid", 3.0, 10.0, 4, None, 4.0)
    neg = Inputs(inputs.t0, inputs.dt, -inputs.steer, inputs.speed, inputs.ax)
    t = np.arange(1000) * 0.01
    out = []
    for inp in (inputs, neg):
        _, signals = logs._run(SEDAN, inp, t0, steady, Options(), 10.05)
        out.append(signals(t))
    a, b = out
    for k in ("ay", "yaw_rate", "roll", "roll_rate", "vy"):
        scale = np.abs(a[k]).max()
        assert np.abs(a[k] + b[k]).max() < 1e-4 * scale, k
    # a steady left turn: a_y > 0, r > 0, body rolls right side down (phi > 0), left wheels unload
    s = steady_state(SEDAN, 0.02, 20.0)
    assert s["ay"] > 0 and s["yaw_rate"] > 0 and s["roll"] > 0
    fz = s["fz"]
    assert fz[0] < fz[1] and fz[2] < fz[3]


# ----------------------------------------------------------------------------- hidden sensor effects
def _pair(hidden, start="mid", excitation="random", duration=10.0, seed=5, **kw):
    return make_log("sedan", excitation, start, hidden=hidden, duration=duration, noise="none", seed=seed, **kw)


def test_accel_lever_arm_height_roll_gravity_bias():
    L = _pair({"accel_lever_arm": {"x": 0.8}})
    np.testing.assert_allclose(L["ay"], L["true_ay"] + 0.8 * L["true_yaw_acc"], atol=1e-12)
    assert np.abs(0.8 * L["true_yaw_acc"]).max() > 0.1
    L = _pair({"accel_height": {"z": 0.6}})
    np.testing.assert_allclose(L["ay"], L["true_ay"] - 0.6 * L["true_roll_acc"], atol=1e-12)
    L = _pair({"roll_gravity": {}})
    np.testing.assert_allclose(L["ay"], L["true_ay"] + G * np.sin(L["true_roll"]), atol=1e-12)
    L = _pair({"sensor_bias": {"ay": 0.3, "yaw_rate": 0.01, "roll_rate": -0.01}})
    np.testing.assert_allclose(L["ay"], L["true_ay"] + 0.3, atol=1e-12)
    np.testing.assert_allclose(L["yaw_rate"], L["true_yaw_rate"] + 0.01, atol=1e-12)
    np.testing.assert_allclose(L["roll_rate"], L["true_roll_rate"] - 0.01, atol=1e-12)
    # physical effects on the sensor only: the car itself is the nominal one
    N = _pair({})
    np.testing.assert_array_equal(L["true_ay"], N["true_ay"])


def test_sensor_delay_shifts_each_channel():
    L = _pair({"sensor_delay": {"ay": 0.04, "yaw_rate": 0.0, "roll_rate": -0.02}})
    np.testing.assert_allclose(L["ay"][4:], L["true_ay"][:-4], atol=1e-7)
    np.testing.assert_allclose(L["roll_rate"][:-2], L["true_roll_rate"][2:], atol=1e-7)
    np.testing.assert_array_equal(L["yaw_rate"], L["true_yaw_rate"])
    # the first samples come from the pre-roll, not from a held value
    assert abs(L["ay"][0] - L["true_ay"][0]) > 1e-3


def test_steer_offset_sign():
    L = _pair({"steer_offset": {"offset": 0.004}})
    np.testing.assert_allclose(L["steer"], L["true_steer"] + 0.004, atol=1e-15)
    N = _pair({})
    np.testing.assert_array_equal(L["true_yaw_rate"], N["true_yaw_rate"])  # the car does not see it


def test_imu_misalignment_rotation():
    yaw, pitch, roll = 0.03, -0.04, 0.02
    L = _pair({"imu_misalignment": {"yaw": yaw, "pitch": pitch, "roll": roll}}, start="braking")
    assert L["true_ax"].min() < -3.0
    R = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()  # body <- sensor
    f = np.stack([L["true_ax"], L["true_ay"], np.full_like(L["true_ay"], G)])
    w = np.stack([L["true_roll_rate"], np.zeros_like(L["true_ay"]), L["true_yaw_rate"]])
    np.testing.assert_allclose(L["ay"], (R.T @ f)[1], atol=1e-12)
    np.testing.assert_allclose(L["roll_rate"], (R.T @ w)[0], atol=1e-12)
    np.testing.assert_allclose(L["yaw_rate"], (R.T @ w)[2], atol=1e-12)
    # small-angle reading: a_x leaks in under yaw, gravity under roll; gyro axes mix under pitch
    approx = L["true_ay"] - yaw * L["true_ax"] + roll * G
    assert np.abs(L["ay"] - approx).max() < 0.02
    np.testing.assert_allclose(L["yaw_rate"], L["true_yaw_rate"] + pitch * L["true_roll_rate"],
                               atol=2e-3 * np.abs(L["true_yaw_rate"]).max())
    np.testing.assert_allclose(L["roll_rate"], L["true_roll_rate"] - pitch * L["true_yaw_rate"],
                               atol=2e-3 * np.abs(L["true_yaw_rate"]).max())
    # one angle at a time: the documented leaks
    Y = _pair({"imu_misalignment": {"yaw": 0.05}}, start="braking")
    np.testing.assert_allclose(Y["ay"], Y["true_ay"] * math.cos(0.05) - Y["true_ax"] * math.sin(0.05), atol=1e-12)
    X = _pair({"imu_misalignment": {"roll": 0.05}})
    np.testing.assert_allclose(X["ay"], X["true_ay"] * math.cos(0.05) + G * math.sin(0.05), atol=1e-12)


# ----------------------------------------------------------------------------- hidden physics
def test_dead_time_shifts_the_response():
    T = 0.1
    N = _pair({}, start="step")
    D = _pair({"steering_dead_time": {"dead_time": T}}, start="step")
    k = int(round(T / 0.01))
    np.testing.assert_array_equal(D["steer"], N["steer"])
    np.testing.assert_allclose(D["true_yaw_rate"][k:], N["true_yaw_rate"][:-k],
                               atol=1e-4 * np.abs(N["true_yaw_rate"]).max())
    np.testing.assert_allclose(D["true_ay"][k + 1:], N["true_ay"][1:-k], atol=1e-4 * np.abs(N["true_ay"]).max())
    assert np.abs(D["true_ay"][:k]).max() == 0.0


def test_steering_lag_filters_the_road_wheel_angle():
    tau = 0.08
    L = _pair({"steering_lag": {"time_constant": tau}})
    dw, din = L["true_delta_wheel"], L["true_steer_tyre"]
    ddw = np.gradient(dw, 0.01)
    err = tau * ddw - (din - dw)
    assert np.abs(err[2:-2]).max() < 2e-3 * np.abs(din).max()
    assert np.abs(din - dw).max() > 0.05 * np.abs(din).max()


def _steady_yaw_gain(opts, car=SEDAN, speed=20.0, delta=0.005, ax=0.0):
    n = 2001
    inp = Inputs(-1.0, 0.001, np.full(n, delta), np.full(n, speed), np.full(n, ax))
    sim = Simulation(car, inp, opts)
    x = sim.steady_state(0.0)
    sig = sim.signals(np.array([0.0]), x[:, None])
    return float(sig["yaw_rate"][0]) / delta, sig


def test_compliance_scale_and_load_transfer_change_the_stiffness_as_defined():
    car, v = SEDAN, 20.0
    cf, cr = car.axle_stiffness
    k = 4e-6
    g, _ = _steady_yaw_gain(Options(compliance=k))
    assert g == pytest.approx(_analytic_gains(car, v, cf / (1 + k * cf), cr)[0], rel=0.02)
    g, _ = _steady_yaw_gain(Options(stiffness_scale=0.8))
    assert g == pytest.approx(_analytic_gains(car, v, 0.8 * cf, 0.8 * cr)[0], rel=0.02)
    # braking at 4 m/s^2 with load-sensitive stiffness: load moves to the front axle
    dfz = car.mass * 4.0 * car.cg_height / car.wheelbase
    g_ls, sig = _steady_yaw_gain(Options(load_sensitive=True), ax=-4.0)
    cf_b, cr_b = cf + car.c_front * dfz, cr - car.c_rear * dfz
    assert sig["c_alpha"][:2].sum() == pytest.approx(cf_b, rel=1e-3)
    assert g_ls == pytest.approx(_analytic_gains(car, v, cf_b, cr_b)[0], rel=0.02)
    g_static, _ = _steady_yaw_gain(Options(), ax=-4.0)
    assert g_static == pytest.approx(_analytic_gains(car, v, cf, cr)[0], rel=0.02)
    assert g_ls > 1.05 * g_static  # less understeer under braking


def test_longitudinal_load_transfer_log_differs_only_with_ax():
    N = _pair({}, start="braking")
    L = _pair({"longitudinal_load_transfer": {}}, start="braking")
    assert np.abs(L["true_yaw_rate"] - N["true_yaw_rate"]).max() > 0.03 * np.abs(N["true_yaw_rate"]).max()
    N = _pair({}, start="turn")
    L = _pair({"longitudinal_load_transfer": {}}, start="turn")  # a_x = 0: lateral transfer only, tiny
    assert np.abs(L["true_yaw_rate"] - N["true_yaw_rate"]).max() < 0.01 * np.abs(N["true_yaw_rate"]).max()


def test_tire_saturation_limits_ay_and_relaxation_keeps_steady_state():
    L = make_log("sedan", "dwell", "turn", hidden={"tire_saturation": {"friction": 0.6}}, duration=12.0,
                 noise="none", seed=1, ay_peak=8.0)
    N = make_log("sedan", "dwell", "turn", duration=12.0, noise="none", seed=1, ay_peak=8.0)
    assert np.abs(N["true_ay"]).max() == pytest.approx(8.0, rel=0.03)
    assert np.abs(L["true_ay"]).max() < 0.62 * G
    g0, _ = _steady_yaw_gain(Options())
    g1, _ = _steady_yaw_gain(Options(relaxation=0.8))
    assert g1 == pytest.approx(g0, rel=1e-6)
    R = _pair({"tire_relaxation": {"relaxation_length": 0.8}}, start="step")
    N = _pair({}, start="step")
    assert np.abs(R["true_ay"][0]) < 0.2 * np.abs(N["true_ay"][0])  # the force has to build up


# ----------------------------------------------------------------------------- starts
def test_step_start():
    for exc in logs.EXCITATIONS:
        L = make_log("suv", exc, "step", duration=10.0, noise="none", seed=2)
        assert L["true_yaw_rate"][0] == 0.0 and L["true_roll_rate"][0] == 0.0 and L["true_roll"][0] == 0.0
        assert abs(L["true_ay"][0]) > 0.5
        assert abs(L["steer"][0]) > 0.0


def test_turn_start_is_steady():
    for exc in logs.EXCITATIONS:
        L = make_log("sedan", exc, "turn", duration=10.0, noise="none", seed=3,
                     hidden={"steering_lag": {"time_constant": 0.05}, "tire_relaxation": {"relaxation_length": 0.5}})
        assert L["true_ay"][0] > 0.5 and L["true_roll"][0] > 0
        assert abs(L["true_yaw_acc"][0]) < 1e-4
        assert abs(L["true_roll_acc"][0]) < 1e-4
        assert abs(L["true_roll_rate"][0]) < 1e-8
        assert abs(L["true_ay"][0] - L["true_speed"][0] * L["true_yaw_rate"][0]) < 1e-4  # v_y' = 0


def test_mid_start_every_state_moving():
    for exc in logs.EXCITATIONS:
        L = make_log("sedan", exc, "mid", duration=10.0, noise="none", seed=4)
        for k in ("true_yaw_rate", "true_roll_rate", "true_roll", "true_yaw_acc", "true_vy"):
            assert abs(L[k][0]) > 1e-3 * np.abs(L[k]).max(), (exc, k)


def test_rest_fade_and_braking_speed_profiles():
    L = make_log("sedan", "random", "rest_fade", duration=20.0, noise="none", seed=1)
    assert L["speed"][0] == pytest.approx(3.0)
    assert L["speed"][-1] > 15.0 and np.all(np.diff(L["speed"]) >= -1e-9)
    assert L["steer"][0] == 0.0 and np.abs(L["steer"][:50]).max() < 0.1 * np.abs(L["steer"]).max()
    B = make_log("sedan", "random", "braking", duration=20.0, noise="none", seed=1)
    ax = B["true_speed_dot"]
    assert ax[0] < -3.0 and np.all(ax[:300] < -3.0) and ax.min() >= -5.0
    assert B["speed"].min() >= 5.0 and B["speed"][300] < B["speed"][0] - 10.0
    assert np.abs(B["true_ay"]).max() == pytest.approx(3.0, rel=0.03)


# ----------------------------------------------------------------------------- logs
def test_determinism_and_noise_levels():
    a = make_log("sedan", "random", "mid", duration=8.0, noise="low", seed=11)
    b = make_log("sedan", "random", "mid", duration=8.0, noise="low", seed=11)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    c = make_log("sedan", "random", "mid", duration=8.0, noise="low", seed=12)
    assert not np.array_equal(a["steer"], c["steer"])
    h = make_log("sedan", "random", "mid", duration=8.0, noise="high", seed=11)
    for k, sd in (("ay", 0.05), ("yaw_rate", math.radians(0.15)), ("roll_rate", math.radians(0.15))):
        assert np.std(a[k] - a["true_" + k]) == pytest.approx(sd, rel=0.15)
        assert np.std(h[k] - h["true_" + k]) == pytest.approx(3 * sd, rel=0.15)


def test_write_csv(tmp_path):
    L = make_log("suv", "sweep", "turn", duration=5.0, seed=1)
    p = write_csv(L, tmp_path / "log.csv", comment="refsim suv sweep turn")
    lines = p.read_text().splitlines()
    assert lines[0].startswith("# ") and lines[1] == "time,speed,steer,ay,yaw_rate,roll_rate"
    data = np.loadtxt(p, delimiter=",", skiprows=2)
    assert data.shape == (500, 6)
    for i, k in enumerate(("time", "speed", "steer", "ay", "yaw_rate", "roll_rate")):
        np.testing.assert_allclose(data[:, i], L[k], rtol=1e-9, atol=1e-12)
    p2 = write_csv(L, tmp_path / "log2.csv", include_roll=True)
    assert p2.read_text().splitlines()[0].endswith(",roll")


def test_unknown_names_are_refused():
    with pytest.raises(ValueError, match="unknown hidden effect"):
        make_log(hidden={"yaw_rate_scale": {}})
    with pytest.raises(ValueError, match="no parameter"):
        make_log(hidden={"steering_dead_time": {"delay": 0.1}})
    with pytest.raises(ValueError, match="unknown start"):
        make_log(start="parked")
    with pytest.raises(ValueError, match="unknown excitation"):
        make_log(excitation="chirp")
