"""Low speed: no false alarm from the testbench itself, faults still found (issue: hardening, item 1).

At low speed the vehicle's lateral/yaw modes are fast (~1/v_x) and the a_y pair
passes near unobservability; pole placement of the fixed default poles there
amplified one gyro's 0.15 deg/s noise into a_y estimates above the 1.2 m/s^2
threshold (65 false alarms in a 10 s straight run at 5 m/s) and the bank refused
speeds near 7.7 m/s.  The observers now switch to a steady-state Kalman gain
below the speed where the placement is unhealthy (observers/lowspeed.py).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import diagbench as db
from diagbench.diagnosis.validity import validity_report
from tests.paths import ROOT

BASE = db.load_scenario(ROOT / "fault_scenarios" / "paper_yaw_rate_fault.yaml")


def _rows(result):
    rows = result.table()
    return rows.to_dict("records") if hasattr(rows, "to_dict") else rows


def _straight(vehicle: str, speed: float, faults=(), seed: int = 3):
    sc = BASE.replace(maneuver={"kind": "straight", "speed": speed}, duration="10 s", faults=list(faults), seed=seed,
                      vehicle=vehicle)
    return sc


@pytest.mark.parametrize("vehicle", ["sedan", "suv"])
def test_a_fault_free_straight_run_never_alarms_from_2_to_60_m_s(vehicle):
    for speed in (2.0, 3.0, 5.0, 7.6, 10.0, 15.0, 30.0, 60.0):
        rows = _rows(db.simulate(_straight(vehicle, speed), 3))
        assert [r["n_alarms"] for r in rows] == [0, 0, 0], (vehicle, speed)
        # and not by luck: every residual stays well below its threshold (noise std is ~4-5 % of it)
        assert max(r[f"peak_margin_{k}"] for r in rows for k in ("L1", "L2", "Y1", "Y2", "R1", "R2")) < 0.5


@pytest.mark.parametrize("speed", [3.0, 7.6])
@pytest.mark.parametrize("sensor, magnitude", [("yaw_rate", "12 deg/s"), ("roll_rate", "8 deg/s"),
                                                ("ay", "2.5 m/s^2")])
def test_a_fault_at_low_speed_is_still_detected_and_isolated(speed, sensor, magnitude):
    fault = {"sensor": sensor, "kind": "bias", "start": "4 s", "magnitude": magnitude}
    rows = _rows(db.simulate(_straight("sedan", speed, [fault]), 2))
    for r in rows:
        assert r["isolated_sensor"] == sensor and r["isolation_correct"]
        assert r["detection_delay"] is not None and r["detection_delay"] < 0.05
        assert r["first_alarm_time"] >= 4.0  # nothing before the fault


def test_a_false_alarm_inside_the_linear_region_is_not_blamed_on_the_tyres():
    t = np.arange(0, 1.0, 0.01)
    f = np.full(t.size, 1000.0)
    true = {"ay": np.full(t.size, 0.5), "slip_front": np.zeros(t.size), "slip_rear": np.zeros(t.size),
            "force_front": f, "force_rear": f, "force_front_linear": f, "force_rear_linear": f}
    metrics = {"alarms": [{"time": 0.09, "sensor": "unknown"}]}
    text = validity_report(t, true, metrics, np.zeros(t.size, bool))["explanation"]
    assert "not tyre saturation" in text and "saturating tyres deliver" not in text
    # outside the linear region the tyres are blamed, as before
    true["force_front"] = f * 0.7
    text = validity_report(t, true, metrics, np.zeros(t.size, bool))["explanation"]
    assert "saturating tyres deliver" in text


def test_the_predicted_residual_noise_matches_the_simulated_one_and_check_warns_on_tight_thresholds():
    from diagbench.simulation.pipeline import noise_warnings, preflight
    from diagbench.diagnosis.residuals import RESIDUALS
    from observers.lowspeed import residual_noise

    sc = _straight("sedan", 5.0).replace(thresholds={"ay": "0.2 m/s^2", "yaw_rate": "0.5 deg/s"})
    bank = preflight(sc)
    predicted = residual_noise(bank, RESIDUALS)
    res = db.simulate(sc, 4)
    skip = res.t > 1.0  # past the (zero) start-up
    est_idx = {"ay": 0, "yaw_rate": 1, "roll_rate": 2}
    for name, (sensor, observer) in RESIDUALS.items():
        j, i = est_idx[sensor], est_idx[observer]
        signed = res.measured[sensor][:, skip] - res.estimates[:, skip, i, j]  # straight: zero mean
        g = int(np.argmin(np.abs(bank.grid - 5.0)))
        assert np.std(signed) == pytest.approx(predicted[name][g], rel=0.1), name
    warn = noise_warnings(sc, bank)
    assert {w.split(":")[0] for w in warn} == {"residual L1", "residual L2", "residual Y1", "residual Y2"}
    assert noise_warnings(_straight("sedan", 5.0), bank) == []


def test_check_warns_when_sensor_noise_alone_would_cross_a_threshold(tmp_path, capsys):
    import yaml

    from diagbench.cli.main import main

    p = tmp_path / "tight.yaml"
    p.write_text(yaml.safe_dump({"name": "tight", "vehicle": "sedan", "maneuver": {"kind": "straight", "speed": "5 m/s"},
                                 "duration": "5 s", "diagnosis": {"thresholds": {"yaw_rate": "0.5 deg/s"}}}))
    assert main(["check", str(p)]) == 0
    err = capsys.readouterr().err
    assert "warning: residual Y1" in err and "false alarms per hour" in err
    ok = tmp_path / "ok.yaml"
    ok.write_text(yaml.safe_dump({"name": "ok", "vehicle": "sedan", "maneuver": {"kind": "straight", "speed": "5 m/s"},
                                  "duration": "5 s"}))
    assert main(["check", str(ok)]) == 0 and "warning" not in capsys.readouterr().err
