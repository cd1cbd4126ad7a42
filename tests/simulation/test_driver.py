"""Driver: delay line, parameters, and closed-loop following with a kinematic car (no plant)."""
import numpy as np
import pytest

from diagbench.simulation.driver import DRIVER_FIELDS, DriverParams, PathFollower
from diagbench.core.errors import ConfigError, UnitError
from diagbench.simulation.maneuvers import make_maneuver
from vehicle_models.params import load_vehicle

SEDAN = load_vehicle("sedan")
L, K = SEDAN.wheelbase, SEDAN.understeer_gradient


def kinematic_run(maneuvers, params=None, dt=1e-3, duration=None):
    """Kinematic bicycle with the linear understeer gradient: yaw' = v delta / (L + K v^2).

    All maneuvers must share one path; each gives its own speed profile.  Euler steps of dt.
    """
    path = maneuvers[0].path
    n = len(maneuvers)
    drv = PathFollower(path, params or DriverParams(), L, K, dt, n)
    T = duration or max(m.default_duration for m in maneuvers)
    steps = int(round(T / dt))
    X, Y, yaw = np.zeros(n), np.zeros(n), np.zeros(n)
    out = {k: np.zeros((n, steps)) for k in ("X", "Y", "yaw", "r", "delta", "v")}
    for k in range(steps):
        t = k * dt
        v = np.array([m.speed(t) for m in maneuvers], dtype=float)
        delta = drv.command(t, X, Y, yaw, v)
        r = v * delta / (L + K * v**2)
        for name, val in zip(out, (X, Y, yaw, r, delta, v)):
            out[name][:, k] = val
        X, Y, yaw = X + dt * v * np.cos(yaw), Y + dt * v * np.sin(yaw), yaw + dt * r
    return out


def test_driver_delay_is_round_delay_over_dt_samples_of_the_command():
    m = make_maneuver({"kind": "double_lane_change", "speed": "85 km/h"}, "m", SEDAN)
    plain = DriverParams(delay=0.0, anticipation=False)
    late = DriverParams(delay=0.15, anticipation=False)
    a = PathFollower(m.path, plain, L, K, 1e-3, 2)
    b = PathFollower(m.path, late, L, K, 1e-3, 2)
    assert b.n_delay == 150 and PathFollower(m.path, DriverParams(delay=0.1504), L, K, 1e-3).n_delay == 150
    rng = np.random.default_rng(2)
    poses = np.cumsum(rng.normal(scale=[0.02, 0.005, 0.0005], size=(400, 3)), axis=0)
    poses[:, 0] += 30 + 0.02 * np.arange(400)
    ya = np.array([a.command(0.0, x, y, h, 23.6) for x, y, h in poses])
    yb = np.array([b.command(0.0, x, y, h, 23.6) for x, y, h in poses])
    assert np.array_equal(yb[150:], ya[:250]) and np.all(yb[:150] == 0)
    assert np.all(ya[:, 0] == ya[:, 1])  # scalar poses broadcast over the batch


def test_driver_params_schema():
    p = DriverParams.from_config({"delay": "150 ms", "preview_time": "0.8 s", "min_preview": "4 m"}, "sc:driver")
    assert (p.delay, p.preview_time, p.min_preview, p.anticipation) == pytest.approx((0.15, 0.8, 4.0, True))
    assert DriverParams.from_config(p.to_dict()) == p
    assert DriverParams.from_config(None) == DriverParams()
    assert set(DRIVER_FIELDS) == set(DriverParams().to_dict())
    with pytest.raises(ConfigError, match=r"^sc:driver: unknown key 'dealy' \(did you mean 'delay'"):
        DriverParams.from_config({"dealy": 0.1}, "sc:driver")
    with pytest.raises(UnitError, match=r"sc:driver.delay: unit 'm' is a length"):
        DriverParams.from_config({"delay": "0.15 m"}, "sc:driver")
    with pytest.raises(ConfigError, match=r"sc:driver.preview_time: must be > 0"):
        DriverParams.from_config({"preview_time": 0}, "sc:driver")
    with pytest.raises(ConfigError, match=r"anticipation: expected true or false"):
        DriverParams.from_config({"anticipation": "yes"}, "sc:driver")


@pytest.fixture(scope="module")
def dlc_runs():
    ms = [make_maneuver({"kind": "double_lane_change", "speed": f"{v} km/h", "run_up": "25 m"}, "m", SEDAN)
          for v in (85, 100)]
    return ms, kinematic_run(ms)


def test_kinematic_car_follows_the_dlc_at_85_and_100_kmh_without_cone_hits(dlc_runs):
    ms, out = dlc_runs
    path = ms[0].path
    assert np.array_equal(path.Y, ms[1].path.Y)  # same layout, two speeds in one batch
    dev = path.lateral_deviation(out["X"], out["Y"])
    assert np.max(np.abs(dev)) < 0.05  # well inside the 0.5 m asked for
    assert np.all(path.cone_hits(out["X"], out["Y"], out["yaw"]) == 0)
    # the car really went through the layout: past the exit, into section 3 and back
    assert np.all(out["X"][:, -1] > ms[0].exit_x)
    g3 = path.gates[1]
    in3 = (out["X"] > g3["x_start"]) & (out["X"] < g3["x_end"])
    assert np.all(np.any(in3, axis=1)) and np.all((out["Y"][in3] > g3["y_right"]) & (out["Y"][in3] < g3["y_left"]))
    # lateral acceleration v r matches the path's v^2 kappa demand (about 0.68 g at 100 km/h)
    ay = np.max(np.abs(out["v"] * out["r"]), axis=1)
    demand = np.max(np.abs(path.curvature)) * np.array([ms[0].v0, ms[1].v0]) ** 2
    assert np.all(ay < demand * 1.02) and np.all(ay > 0.85 * demand)


def test_batch_runs_are_independent(dlc_runs):
    ms, out = dlc_runs
    single = kinematic_run(ms[1:], duration=max(m.default_duration for m in ms))
    assert np.allclose(single["delta"][0], out["delta"][1], atol=1e-12)


def test_plain_pure_pursuit_cuts_corners_more_than_the_anticipating_driver(dlc_runs):
    ms, out = dlc_runs
    pp = kinematic_run(ms[:1], DriverParams(anticipation=False), dt=2e-3)
    dev_pp = np.max(np.abs(ms[0].path.lateral_deviation(pp["X"], pp["Y"])))
    dev = np.max(np.abs(ms[0].path.lateral_deviation(out["X"][0], out["Y"][0])))
    assert dev_pp > 0.3 > 10 * dev


def test_steady_state_yaw_rate_converges_to_v_over_r_with_understeer_compensation():
    v, R = 25.0, 100.0
    m = make_maneuver({"kind": "steady_state", "speed": v, "radius": R, "hold": "6 s"}, "m", SEDAN)
    out = kinematic_run([m], dt=2e-3)
    late = slice(-500, None)  # last second
    assert np.allclose(out["r"][0, late], v / R, rtol=2e-3)
    # the steer that holds the circle is the understeer-corrected Ackermann angle (L + K v^2) / R
    assert np.allclose(out["delta"][0, late], (L + K * v**2) / R, rtol=2e-3)
    assert np.max(np.abs(m.path.lateral_deviation(out["X"][0, late], out["Y"][0, late]))) < 0.02


def test_follower_keeps_its_place_over_repeated_laps():
    # 15 m circle at 8 m/s: more than one lap, the path overlaps itself
    m = make_maneuver({"kind": "steady_state", "speed": 8, "radius": 15, "straight": 4, "ramp": 8, "hold": 14},
                      "m", SEDAN)
    out = kinematic_run([m], dt=4e-3)
    lap = 2 * np.pi * 15 / 8
    assert m.default_duration - 1.5 > lap
    dev = m.path.lateral_deviation(out["X"][0], out["Y"][0])
    assert np.max(np.abs(dev)) < 0.05
    assert np.allclose(out["r"][0, -200:], 8 / 15, rtol=5e-3)
