"""The robust method (issue: beyond the paper): EKF bank on the nonlinear model + adaptive limits."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import diagbench as db
from diagbench.core.errors import ConfigError
from observers.ekf import N_BODY, EKFBank
from tests.paths import ROOT

SCEN = ROOT / "fault_scenarios"


def _runs(result):
    return [(len(m["alarms"]), m["false_alarm"], m["detection_delay"], m["isolated_sensor"]) for m in result.metrics]


def test_the_shipped_robust_scenarios_do_what_they_say():
    dlc = db.load_scenario(SCEN / "robust_dlc_100kmh.yaml")
    r = db.simulate(dlc, 3)
    assert [m["alarms"] for m in r.metrics] == [[], [], []]
    # the same runs with the paper's method false-alarm (the open problem)
    paper = db.simulate(dlc.replace(method="paper"), 3)
    assert all(m["false_alarm"] for m in paper.metrics)
    yaw = db.simulate(db.load_scenario(SCEN / "robust_yaw_rate_fault_120kmh.yaml"), 3)
    for m in yaw.metrics:
        assert not m["false_alarm"] and m["isolated_sensor"] == "yaw_rate" and m["isolation_correct"]
        assert m["detection_delay"] <= 0.1
    # the paper's method in that limit manoeuvre false-alarms before the fault
    assert all(m["false_alarm"] for m in db.simulate(
        db.load_scenario(SCEN / "robust_yaw_rate_fault_120kmh.yaml").replace(method="paper"), 2).metrics)


@pytest.mark.parametrize("vehicle, maneuver", [
    ("sedan", {"kind": "double_lane_change", "speed": "110 km/h"}),
    ("suv", {"kind": "double_lane_change", "speed": "95 km/h"}),
    ("sedan", {"kind": "sine_with_dwell", "speed": "80 km/h", "amplitude": "6 deg"}),
    ("sedan", {"kind": "step_steer", "speed": "100 km/h", "amplitude": "5 deg"}),
    ("suv", {"kind": "step_steer", "speed": "100 km/h", "amplitude": "3.5 deg"}),
])
def test_no_false_alarm_in_limit_manoeuvres_and_a_small_yaw_fault_is_caught(vehicle, maneuver):
    base = db.load_scenario(SCEN / "robust_dlc_100kmh.yaml").replace(vehicle=vehicle, maneuver=maneuver, seed=7)
    free = db.simulate(base, 2)
    assert max(m["max_lateral_accel"] for m in free.metrics) > 5.5  # beyond the linear region
    assert [m["alarms"] for m in free.metrics] == [[], []], _runs(free)
    fault = {"sensor": "yaw_rate", "kind": "bias", "start": "2 s", "magnitude": "5 deg/s"}
    hit = db.simulate(base.replace(faults=[fault]), 2)
    for m in hit.metrics:
        assert not m["false_alarm"] and m["isolated_sensor"] == "yaw_rate" and m["detection_delay"] <= 0.1, _runs(hit)


@pytest.mark.parametrize("sensor, magnitude, within", [("roll_rate", "3 deg/s", 0.3), ("ay", "1 m/s^2", 0.3)])
def test_small_roll_rate_and_ay_biases_in_a_120_kmh_lane_change(sensor, magnitude, within):
    sc = db.load_scenario(SCEN / "robust_yaw_rate_fault_120kmh.yaml").replace(
        faults=[{"sensor": sensor, "kind": "bias", "start": "3 s", "magnitude": magnitude}])
    for m in db.simulate(sc, 2).metrics:
        assert not m["false_alarm"] and m["isolated_sensor"] == sensor and m["detection_delay"] <= within


def test_a_slow_yaw_rate_drift_is_found_before_twice_the_papers_threshold():
    sc = db.load_scenario(SCEN / "robust_yaw_rate_fault_120kmh.yaml").replace(
        faults=[{"sensor": "yaw_rate", "kind": "drift", "start": "1 s", "magnitude": "1 deg/s^2"}])
    paper_thr = np.degrees(sc.diagnosis.thresholds["yaw_rate"])
    for m in db.simulate(sc, 2).metrics:
        assert m["isolated_sensor"] == "yaw_rate" and not m["false_alarm"]
        assert m["detection_delay"] * 1.0 < 2 * paper_thr  # drift reached at detection [deg/s]


def test_the_filter_algebra_matches_filterpy():
    """One observer, one run: our batched EKF step against filterpy's ExtendedKalmanFilter."""
    from filterpy.kalman import ExtendedKalmanFilter

    sc = db.load_scenario(SCEN / "robust_dlc_100kmh.yaml")
    r = db.simulate(sc.replace(method="paper", duration="3 s"), 1)
    bank = EKFBank(sc.vehicle, 0.01, settings={"uncertainty": {}})  # no model-error terms: plain EKF
    est, std = bank.run(r.measured_array(), r.steer, r.speed)
    i = 1  # the yaw-rate observer: linear measurement row
    y, steer, speed = r.measured_array()[0, :, i], r.steer[0], r.speed[0]
    f = EKFBank(sc.vehicle, 0.01, settings={"uncertainty": {}})
    ekf = ExtendedKalmanFilter(dim_x=N_BODY, dim_z=1)
    ekf.x = np.zeros(N_BODY)
    ekf.P = np.diag([0.1, 0.01, 0.01, 1e-4])
    ekf.R = np.array([[f.R[i]]])
    A_prev = H = None
    for k in range(y.size):
        u = np.array([steer[k], speed[k]])
        if k:
            up = np.array([steer[k - 1], speed[k - 1]])
            f0 = f._f(ekf.x, up)
            ekf.F = f._discrete(A_prev)
            ekf.Q = f.Q[i]  # per observer
            ekf.predict_x = lambda _u=0, z=ekf.x.copy(), up=up, f0=f0: setattr(ekf, "x", f._rk4(z, up, f0))
            ekf.predict()
        if H is None:
            H = f._linearise(ekf.x, u)[2][i:i + 1]  # the yaw-rate row: e_1 up to rounding
        Hk = H
        ekf.update(np.array([y[k]]), lambda x: Hk, lambda x: np.array([x[i]]))
        f_post, A_prev, H_all = f._linearise(ekf.x, u)
        H = H_all[i:i + 1]
        mine = est[0, k, i, i]
        assert mine == pytest.approx(ekf.x[i], abs=1e-9)
        assert std[0, k, i, i] == pytest.approx(np.sqrt(ekf.P[i, i] + f.R[i]), rel=1e-6)


def test_settings_are_validated_and_the_paper_method_is_the_default(tmp_path):
    sc = db.load_scenario(SCEN / "paper_dlc_100kmh.yaml")
    assert sc.diagnosis.method == "paper" and "method" not in sc.to_dict().get("diagnosis", {})
    text = (SCEN / "robust_dlc_100kmh.yaml").read_text()
    for bad, match in [("  method: robus\n", "did you mean 'robust'"),
                       ("  method: robust\n  robust: {k_sigma: 0.5}\n", "k_sigma"),
                       ("  method: robust\n  robust: {persistence: 0}\n", "persistence"),
                       ("  method: robust\n  robust: {uncertainty: {friction: 2}}\n", "uncertainty.friction"),
                       ("  method: robust\n  robust: {floor_ay: 1 deg/s}\n", "floor_ay"),
                       ("  method: paper\n  robust: {k_sigma: 4}\n", "method is 'paper'")]:
        p = tmp_path / "s.yaml"
        p.write_text(text.replace("  method: robust\n", bad))
        with pytest.raises(ConfigError, match=match):
            db.load_scenario(p)
    p = tmp_path / "u.yaml"
    p.write_text(text.replace("  method: robust\n", "  method: robust\n  robust: {uncertainty: {frictio: 0.1}}\n"))
    with pytest.raises(ConfigError, match="uncertainty.frictio"):
        db.simulate(db.load_scenario(p))


def test_reevaluate_keeps_the_adaptive_limits():
    sc = db.load_scenario(SCEN / "robust_yaw_rate_fault_120kmh.yaml").replace(duration="4 s")
    r = db.simulate(sc, 1)
    again = r.reevaluate()
    assert again.residuals.limits is not None
    assert np.array_equal(again.residuals.decision, r.residuals.decision)
    strict = r.reevaluate(persistence=1)
    assert strict.metrics[0]["detection_delay"] <= r.metrics[0]["detection_delay"]


def test_a_sweep_of_a_robust_study_gives_the_runs_of_simulate_and_tune_takes_it(tmp_path):
    import csv

    from diagbench.studies import load_study, run_sweep
    from diagbench.studies.runner import load_sweep
    from diagbench.studies.tune import tune

    p = tmp_path / "study.yaml"
    p.write_text(f"name: robust_small\nscenario: {SCEN / 'robust_yaw_rate_fault_120kmh.yaml'}\nruns: 3\nseed: 1\n"
                 "axes:\n  duration: [4 s]\n")
    study = load_study(p)
    run_sweep(study, tmp_path / "out")
    rows = list(csv.DictReader((tmp_path / "out" / "results.csv").open()))
    direct = db.simulate(db.load_scenario(SCEN / "robust_yaw_rate_fault_120kmh.yaml").replace(duration="4 s"), 3)
    assert [r["isolated_sensor"] for r in rows] == [m["isolated_sensor"] for m in direct.metrics] == ["yaw_rate"] * 3
    assert [float(r["detection_delay"]) for r in rows] == pytest.approx([m["detection_delay"] for m in direct.metrics])
    with pytest.raises(ConfigError, match="no fault-free run"):  # tunable (tests/studies/test_tune_robust.py), given some
        tune(load_sweep(tmp_path / "out", study.runs), study)


def test_the_filters_carry_the_vehicles_model_effects():
    """Steer dead time and lag, sensor latencies, accelerometer height and offsets: modelled as in the plant."""
    from vehicle_models.params import load_vehicle

    fx = {"steering_dead_time": {"dead_time": 0.06}, "steering_lag": {"time_constant": 0.05},
          "sensor_delay": {"ay": 0.03, "roll_rate": 0.02}, "accel_height": {"z": 0.4},
          "sensor_bias": {"ay": 0.2, "yaw_rate": 0.005, "roll_rate": -0.004}}
    veh = load_vehicle("sedan").replace(effects=fx)
    sc = db.load_scenario(SCEN / "robust_dlc_100kmh.yaml").replace(vehicle=veh, speed="110 km/h")
    assert [m["alarms"] for m in db.simulate(sc, 2).metrics] == [[], []]
    hit = db.simulate(sc.replace(faults=[YAW5]), 2)
    for m in hit.metrics:
        assert m["isolated_sensor"] == "yaw_rate" and m["detection_delay"] <= 0.1 and not m["false_alarm"]
    # without the effects in its model, the same filters false-alarm on that vehicle's signals
    plain = EKFBank(load_vehicle("sedan"), 0.01)
    r = db.simulate(sc, 1)
    est, std = plain.run(r.measured_array(), r.steer, r.speed)
    off = ~np.eye(3, dtype=bool)  # the cross estimates the residuals use
    assert np.any((np.abs(r.measured_array()[:, :, None, :] - est) > 4 * std + 0.12)[..., off])


YAW5 = {"sensor": "yaw_rate", "kind": "bias", "start": "3 s", "magnitude": "5 deg/s"}


def test_tyre_relaxation_is_modelled_and_bad_inputs_are_refused():
    from diagbench.core.errors import DataError
    from vehicle_models.params import load_vehicle

    veh = load_vehicle("sedan").replace(effects={"tire_relaxation": {"relaxation_length": 0.8}})
    sc = db.load_scenario(SCEN / "robust_dlc_100kmh.yaml").replace(vehicle=veh)
    r = db.simulate(sc, 2)
    assert [m["alarms"] for m in r.metrics] == [[], []]  # the lagged slips are filter states (6 of them)
    bank = EKFBank(veh, 0.01)
    assert bank.nz == 6
    y, steer, speed = r.measured_array()[:1, :50].copy(), r.steer[:1, :50], r.speed[:1, :50].copy()
    y[0, 20, 1] = np.nan
    with pytest.raises(DataError, match="non-finite"):
        bank.run(y, steer, speed)
    speed[0, 10] = 0.0
    with pytest.raises(DataError, match="below the model's minimum"):
        bank.run(r.measured_array()[:1, :50], steer, speed)
    with pytest.raises(ConfigError, match="numeric vehicle parameter"):
        EKFBank(veh, 0.01, settings={"uncertainty": {"sensors": 0.1}})
