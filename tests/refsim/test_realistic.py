"""Tests of the realistic logs (tests/refsim/realistic.py): bank, vibration, true car, speed, determinism."""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

from tests.refsim import realistic as R
from tests.refsim.model import CARS, G, Inputs, Options, Simulation

FLAT = {"crown": 0.0, "segments": []}


def _const_inputs(steer, speed, bank):
    n = 2001
    return Inputs(-1.0, 0.001, np.full(n, steer), np.full(n, speed), np.zeros(n), bank=np.full(n, bank))


@lru_cache(maxsize=None)
def _log(manoeuvre, seed=3, **kw):
    return R.make_realistic_log("sedan", manoeuvre, seed, **dict(kw))


# ----------------------------------------------------------------------------- the road
@pytest.mark.parametrize("name", ["sedan", "suv"])
@pytest.mark.parametrize("bank_deg", [3.0, -2.0])
def test_straight_run_on_a_bank_needs_the_understeer_steer(name, bank_deg):
    """r = 0 on a bank theta needs delta = K g sin(theta); the car crabs; the accelerometer reads g sin(theta)."""
    car, v, theta = CARS[name], 20.0, math.radians(bank_deg)

    def state(steer):
        return Simulation(car, _const_inputs(steer, v, theta), Options()).steady_state(0.0)

    steer = brentq(lambda d: state(d)[1], -0.05, 0.05, xtol=1e-12)
    x = state(steer)
    cf, cr = car.axle_stiffness
    L, gs = car.wheelbase, G * math.sin(theta)
    assert steer == pytest.approx(car.understeer_gradient * gs, rel=0.02)   # linear single track
    assert np.sign(steer) == np.sign(theta)          # right side down: steer left, up the bank
    assert x[0] / v == pytest.approx(-car.mass * gs * car.lf / (L * cr), rel=0.02)   # beta = -F_r / C_r
    kphi, mgh = car.roll_stiffness, car.sprung_mass * G * car.h_s
    assert x[2] == pytest.approx(mgh * theta / (kphi - mgh), rel=0.02)   # body rolls further down the bank
    sim = Simulation(car, _const_inputs(steer, v, theta), Options())
    sig = sim.signals(np.array([0.0]), x[:, None])
    assert abs(sig["ay"][0]) < 1e-9 and abs(sig["yaw_rate"][0]) < 1e-12
    flat = R._sensed(sig, np.zeros(1), roll_gravity=False)
    assert flat["ay"][0] == pytest.approx(gs, abs=1e-8)
    body = R._sensed(sig, np.zeros(1), roll_gravity=True)
    assert body["ay"][0] == pytest.approx(G * math.sin(theta + x[2]), abs=1e-8)
    assert R.bank_steer(car, theta) == pytest.approx(steer, rel=0.02)


def test_flat_road_unchanged_and_bank_profile_shape():
    car = CARS["sedan"]
    n = 2001
    base = Inputs(-1.0, 0.001, np.full(n, 0.02), np.full(n, 20.0), np.zeros(n))
    a = Simulation(car, base).steady_state(0.0)
    b = Simulation(car, _const_inputs(0.02, 20.0, 0.0)).steady_state(0.0)
    np.testing.assert_array_equal(a, b)
    road = {"crown": math.atan(0.015), "segments": [{"start": 100.0, "length": 80.0, "ramp": 30.0,
                                                     "angle": math.radians(-3.0)}]}
    s = np.linspace(0, 400, 4001)
    th = R.bank_profile(s, road)
    assert th[0] == pytest.approx(math.atan(0.015)) and th[-1] == pytest.approx(math.atan(0.015))
    assert np.degrees(th[(s >= 130) & (s <= 180)]) == pytest.approx(-3.0)
    assert np.max(np.abs(np.diff(th))) < 2 * math.radians(4.5) / 300 * 1.5   # smoothstep: no jump


def test_log_sensors_see_the_bank():
    """In a log: ay - bias reads the specific force; the roll gyro reads p + theta'; the offset is in the steer."""
    road = {"crown": math.atan(0.015), "segments": [{"start": 60.0, "length": 50.0, "ramp": 15.0,
                                                     "angle": math.radians(4.0)}]}
    L = R.make_realistic_log("sedan", "step", 3, vibration=False, road=road)
    m = L["meta"]
    bias = m["sensors"]["bias"]
    theta, phi = L["true_bank"], L["true_roll"]
    f = np.cos(phi) * (L["true_ay"] + G * np.sin(theta)) + np.sin(phi) * G * np.cos(theta)
    assert np.std(L["ay"] - bias["ay"] - f) < 0.06 and abs(np.mean(L["ay"] - bias["ay"] - f)) < 0.01
    dtheta = np.gradient(theta, L["time"])
    e = L["roll_rate"] - bias["roll_rate"] - L["true_roll_rate"]
    assert np.max(np.abs(dtheta)) > math.radians(3.0)
    assert np.std(e - dtheta) < math.radians(0.17) < np.std(e)     # white noise 0.15 deg/s and 0.03 deg/s steps
    res = math.radians(0.1) / CARS["sedan"].steering_ratio
    off = L["steer"] - L["true_steer"]
    assert np.max(np.abs(off - m["sensors"]["steer_offset"])) <= res / 2 + 1e-12
    assert math.radians(0.3) <= abs(m["sensors"]["steer_offset"]) <= math.radians(0.6)


# ----------------------------------------------------------------------------- vibration
def test_vibration_std_grows_with_ay_as_specified():
    n = 60000
    ay = np.linspace(0.0, 12.0, n)
    v = np.full(n, 20.0)
    for ch, (k0, k_ay, k_v) in R.VIBRATION.items():
        x = R.imu_vibration(ay, v, np.random.default_rng(1), ch)
        for lo in (0.0, 4.0, 8.0, 11.0):
            w = (ay >= lo) & (ay < lo + 1.0)
            spec = k0 + k_ay * (lo + 0.5) + k_v * 20.0
            assert np.std(x[w]) == pytest.approx(spec, rel=0.06), (ch, lo)
        assert np.std(x[ay > 10]) > 2.5 * np.std(x[ay < 1])


def test_vibration_is_aliased_like_an_unfiltered_100_hz_imu():
    """The 60-150 Hz band folds to low frequencies at 100 Hz; the 10-40 Hz body band leaves 0-5 Hz empty."""
    n = 60000
    ay, v = np.zeros(n), np.zeros(n)

    def low_share(alias):
        x = R.imu_vibration(ay, v, np.random.default_rng(2), "ay", alias=alias)
        p = np.abs(np.fft.rfft(x)) ** 2
        f = np.fft.rfftfreq(n, 0.01)
        return p[(f > 0) & (f < 5)].sum() / p.sum()

    aliased, clean = low_share(True), low_share(False)
    # folded share: 0-5 Hz gets the 95-105 Hz part of the high band (about a tenth of it: 30 % * 0.1)
    assert 0.01 < aliased < 0.08
    assert clean < 0.002


# ----------------------------------------------------------------------------- the true car
def test_parameter_draw_is_10_to_15_percent_off_the_datasheet():
    signs = set()
    for name in ("sedan", "suv"):
        nom = R.nominal_car(name)
        doc = yaml.safe_load(R.linear_equivalent_yaml(nom))
        assert doc["friction"] == R.NOMINAL_FRICTION
        for seed in range(12):
            true, f = R.true_car(name, seed)
            cf, cr = true.axle_stiffness
            got = {"axle_front": cf / doc["cornering_stiffness_front"], "axle_rear": cr / doc["cornering_stiffness_rear"],
                   "izz": true.izz / doc["izz"], "ixx": true.ixx / doc["ixx"], "lf": true.lf / doc["lf"],
                   "roll_stiffness": true.roll_stiffness / doc["roll_stiffness"],
                   "roll_damping": true.roll_damping / doc["roll_damping"], "friction": true.friction / doc["friction"]}
            for k, ratio in got.items():
                assert 0.10 - 1e-9 <= abs(ratio - 1) <= 0.15 + 1e-9, (name, seed, k)
                assert ratio == pytest.approx(f[k], rel=1e-12)
                signs.add((k, ratio > 1))
            assert true.lf + true.lr == pytest.approx(doc["lf"] + doc["lr"])
            assert true.mass == doc["mass"] and true.friction > 1.25
    assert len(signs) == 2 * len(R.PERTURBED) - 1          # both signs drawn, friction only up


# ----------------------------------------------------------------------------- speed
def test_speed_profile_reaches_its_speeds_with_bounded_jerk():
    t = np.arange(0, 30, 0.001)
    v, a = R.speed_profile(t, 10.0, [(2.0, 2.0, 22.0), (15.0, -3.0, 14.0)], jerk=6.0)
    assert v[0] == 10.0 and np.all(a[t < 2.0] == 0)
    assert v[np.searchsorted(t, 14.0)] == pytest.approx(22.0, abs=0.05) and v[-1] == pytest.approx(14.0, abs=0.05)
    assert a.max() == pytest.approx(2.0) and a.min() == pytest.approx(-3.0)
    assert np.max(np.abs(np.diff(a))) <= 6.0 * 0.001 + 1e-12
    np.testing.assert_allclose(v[1:], 10.0 + np.cumsum(a[:-1]) * 0.001, atol=1e-9)   # v' = a_x


def test_swd_log_accelerates_on_the_straight_and_reaches_the_limit():
    L = _log("swd")
    v, t, m = L["true_speed"], L["time"], L["meta"]
    kmh = 3.6 * v
    assert kmh[0] == pytest.approx(37.0, abs=0.1) and abs(L["true_ay"][0]) > 1.0   # starts in a curve
    t37, t56 = t[np.argmax(kmh > 37.5)], t[np.argmax(kmh >= 56.0)]
    assert 2.0 < t37 < t56 < t37 + 3.2
    straight = (t > t37) & (t < t56)
    assert np.all(np.abs(L["true_ay"][straight]) < 0.8) and np.all(L["true_ax"][straight] > 0.5)
    assert kmh[t < m["window"][0]].max() == pytest.approx(80.0, abs=0.5)
    assert 0.95 * G < m["peak_ay"] <= 1.01 * 1.25 * G
    assert np.min(L["true_ax"][t > m["window"][0]]) == pytest.approx(-3.0, abs=0.01)


def test_longitudinal_load_transfer_under_braking():
    L = _log("step", vibration=False)
    true = R.true_car("sedan", 3)[0]
    front = L["true_fz"][0] + L["true_fz"][1]
    expected = true.mass * G * true.lr / true.wheelbase - true.mass * L["true_ax"] * true.cg_height / true.wheelbase
    brake = L["true_ax"] < -1.9
    assert brake.sum() > 50
    np.testing.assert_allclose(front[brake], expected[brake], rtol=1e-6)


# ----------------------------------------------------------------------------- the pair, determinism
def test_same_seed_same_arrays_other_seed_other_log():
    a = R.make_realistic_log("sedan", "calibration", seed=4)
    b = R.make_realistic_log("sedan", "calibration", seed=4)
    c = R.make_realistic_log("sedan", "calibration", seed=5)
    for k, x in a.items():
        if k != "meta":
            np.testing.assert_array_equal(x, b[k])
    assert a["meta"] == b["meta"]
    assert not np.array_equal(a["ay"], c["ay"]) and not np.array_equal(a["steer"], c["steer"])
    assert 2.0 < np.max(np.abs(a["true_ay"])) < 5.5 and np.ptp(a["true_speed"]) > 5.0


def test_realistic_pair_is_one_car_in_every_log(tmp_path):
    p = R.realistic_pair("suv", seed=2, tests=("step",))
    logs = [p["calibration"]] + list(p["tests"].values())
    for L in logs:
        assert L["meta"]["sensors"] == p["true_params"]["sensors"]
        R.write_csv(L, tmp_path / f"{L['meta']['manoeuvre']}.csv")
    doc = yaml.safe_load(p["datasheet_yaml"])
    assert doc["cornering_stiffness_front"] == pytest.approx(R.nominal_car("suv").axle_stiffness[0])
    head = (tmp_path / "step.csv").read_text().splitlines()[:2]
    assert head[0] == "time,speed,steer,ay,yaw_rate,roll_rate" and len(head[1].split(",")) == 6
