"""``diagnose`` says why: false-alarm episodes, their regime, evidence and the pointer to what ``explain`` checks.

The rules are checked on synthetic episodes built to trigger each one (and on near misses that must
not), the signature fit on residuals of known form, and end to end on logs of the nonlinear sedan
with a known hidden effect (:func:`diagbench.validation.tracklog.make_track_log`) diagnosed with the
datasheet sedan: the pointer must name that effect.
"""
from __future__ import annotations

import dataclasses
import json
import shlex

import numpy as np
import pytest

import diagbench.cli.main as cli_module
from diagbench.diagnosis.why import (AX_HIGH, STEER_MOVING, TAU_PLAUSIBLE, alarm_episodes, episode_pointer,
                                     false_alarm_episodes, signature)
from diagbench.reporting.diagnose_why import MAX_ROWS, explain_commands, why_markdown, worst_line
from diagbench.validation.tracklog import make_track_log
from tests.paths import ROOT
from vehicle_models.effects.chain import AX_WINDOW

LOG = ROOT / "examples" / "track_log.csv"
LAG = ("steering_dead_time", "steering_lag", "tire_relaxation", "sensor_delay")


# ------------------------------------------------------------------ episodes
def test_alarm_runs_become_episodes_and_close_runs_join():
    rate = 100.0
    x = np.zeros(200, bool)
    x[10:15] = x[20:22] = True  # 5 samples apart: one episode
    x[100:101] = True  # alone
    x[150:160] = True  # 40 samples (0.4 s) after the previous one: apart
    x[199] = True  # at the end
    assert alarm_episodes(x, rate, 0.3) == [(10, 22), (100, 101), (150, 160), (199, 200)]
    assert alarm_episodes(x, rate, 0.0) == [(10, 15), (20, 22), (100, 101), (150, 160), (199, 200)]
    assert alarm_episodes(np.zeros(5, bool), rate) == []


def test_signature_finds_the_term_and_its_coefficient():
    t = np.arange(0, 2, 0.01)
    y = np.sin(2 * np.pi * 0.8 * t)
    dy = 2 * np.pi * 0.8 * np.cos(2 * np.pi * 0.8 * t)
    rng = np.random.default_rng(0)
    terms = {"offset": np.ones(t.size), "lag": dy, "gain": y}
    tau = 0.07  # y(t) = y_model(t - tau): y - y_model = sin(w (t - tau)) - sin(w t)
    lag = signature(np.sin(2 * np.pi * 0.8 * (t - tau)) - y, terms)
    assert lag["term"] == "lag" and -lag["coefficient"] == pytest.approx(tau, rel=0.05)
    off = signature(0.3 + 0.01 * rng.standard_normal(t.size), terms)
    assert off["term"] == "offset" and off["coefficient"] == pytest.approx(0.3, abs=0.005)
    gain = signature(0.2 * y, terms)
    assert gain["term"] == "gain" and gain["coefficient"] == pytest.approx(0.2)
    assert signature(rng.standard_normal(t.size), terms)["term"] is None  # white noise: no signature
    assert signature(np.zeros(t.size), terms) is None


# ------------------------------------------------------------------ rules on synthetic episodes
def _fired(residual="Y1", sensor="yaw_rate", observer="ay", term=None, **sig):
    unit = "m/s^2" if sensor == "ay" else "deg/s"
    s = None if term is None else {"term": term, "share": 0.9, "coefficient": sig.pop("coefficient", 0.1), **sig}
    return {"residual": residual, "sensor": sensor, "observer": observer, "value": 5.0, "limit": 4.0,
            "unit": unit, "ratio": 1.25, "signature": s, "model_error": None}


def _episode(fired=None, **regime):
    """A neutral episode (mid-corner in the linear range, steer held, no a_x) with ``regime`` overrides."""
    g = {"abs_ay_max": 2.0, "abs_ax_max": 0.2, "abs_steer_max_deg": 1.5, "abs_steer_rate_max_deg_s": 1.0,
         "abs_roll_max_deg": 0.8, "linear_limit_ay": 5.0, "calibrated_up_to": None, "beyond_calibration": None,
         "abs_ay_of_friction": 0.2}
    g.update(regime)
    return {"regime": g, "fired": fired or [_fired()]}


def _rules(ep):
    return [x["rule"] for x in episode_pointer(ep)["reasons"]]


def test_a_neutral_episode_holds_no_rule_and_points_to_the_whole_catalogue():
    p = episode_pointer(_episode())
    assert p == {"candidates": [], "params": [], "reasons": []}


def test_tyre_limit_at_the_linear_limit_or_beyond_the_calibration():
    p = episode_pointer(_episode(abs_ay_max=6.0))
    assert _rules(_episode(abs_ay_max=6.0)) == ["tyre_limit"] and p["candidates"][0] == "tire_saturation"
    assert "linear limit 5.00" in p["reasons"][0]["reason"]
    beyond = _episode(abs_ay_max=3.0, calibrated_up_to=2.0, beyond_calibration=True)
    assert _rules(beyond) == ["tyre_limit"] and "calibrated" in episode_pointer(beyond)["reasons"][0]["reason"]
    assert _rules(_episode(abs_ay_max=4.9)) == []


def test_lag_needs_a_moving_steer_and_a_plausible_lag():
    moving = np.rad2deg(STEER_MOVING) + 1.0
    ep = _episode([_fired(term="lag", lag_s=0.08, coefficient=-0.08)], abs_steer_rate_max_deg_s=moving)
    p = episode_pointer(ep)
    assert _rules(ep) == ["lag"] and tuple(p["candidates"]) == LAG and "80 ms later" in p["reasons"][0]["reason"]
    held = _episode([_fired(term="lag", lag_s=0.08)], abs_steer_rate_max_deg_s=np.rad2deg(STEER_MOVING) - 0.5)
    too_long = _episode([_fired(term="lag", lag_s=TAU_PLAUSIBLE + 0.1)], abs_steer_rate_max_deg_s=moving)
    assert _rules(held) == [] and _rules(too_long) == []
    early = _episode([_fired(term="lag", lag_s=-0.05)], abs_steer_rate_max_deg_s=moving)
    assert "earlier than the model" in episode_pointer(early)["reasons"][0]["reason"]


def test_offset_only_when_it_stays_over_the_piece():
    ep = _episode([_fired(term="offset", coefficient=-2.0, piece_median=-0.5)])
    assert _rules(ep) == ["offset"] and episode_pointer(ep)["candidates"] == ["steer_offset", "sensor_bias"]
    assert _rules(_episode([_fired(term="offset", coefficient=-2.0, piece_median=0.5)])) == []  # other sign
    assert _rules(_episode([_fired(term="offset", coefficient=-2.0, piece_median=-0.1)])) == []  # a plateau


def test_on_the_straight_a_lateral_residual_is_an_offset():
    ep = _episode(abs_steer_max_deg=0.2, abs_ay_max=0.3)
    assert _rules(ep) == ["straight"] and episode_pointer(ep)["candidates"] == ["steer_offset", "sensor_bias"]
    roll_only = _episode([_fired("R2", "roll_rate", "yaw_rate")], abs_steer_max_deg=0.2, abs_ay_max=0.3)
    assert _rules(roll_only) == []


def test_braking_points_to_load_transfer_and_on_ay_to_misalignment():
    ep = _episode(abs_ax_max=AX_HIGH + 1)
    assert _rules(ep) == ["braking"] and episode_pointer(ep)["candidates"] == ["longitudinal_load_transfer"]
    ay = _episode([_fired("L1", "ay", "yaw_rate")], abs_ax_max=AX_HIGH + 1)
    assert episode_pointer(ay)["candidates"] == ["longitudinal_load_transfer", "imu_misalignment"]
    assert _rules(_episode(abs_ax_max=AX_HIGH - 0.5)) == []


def test_ay_with_roll_and_gain_errors():
    ep = _episode([_fired("L2", "ay", "roll_rate", term="roll", coefficient=1.0)])
    assert _rules(ep) == ["ay_roll"] and episode_pointer(ep)["candidates"] == ["roll_gravity", "accel_height"]
    lat = episode_pointer(_episode([_fired(term="gain", coefficient=0.2)]))
    assert lat["candidates"] == ["cornering_stiffness_scale", "steering_compliance"]
    assert lat["params"] == ["cornering_stiffness_front", "cornering_stiffness_rear"]
    roll = episode_pointer(_episode([_fired("R2", "roll_rate", "yaw_rate", term="gain")]))
    assert roll["candidates"] == [] and roll["params"] == ["roll_stiffness", "roll_damping"]
    assert _rules(_episode([_fired(term="gain")], abs_ay_max=6.0)) == ["tyre_limit"]  # beyond linear: the tyres


def test_rules_add_up_in_order_without_repeats():
    moving = np.rad2deg(STEER_MOVING) + 1.0
    ep = _episode([_fired(term="lag", lag_s=0.06), _fired("L1", "ay", "yaw_rate")], abs_ay_max=6.0,
                  abs_ax_max=AX_HIGH + 1, abs_steer_rate_max_deg_s=moving)
    p = episode_pointer(ep)
    assert _rules(ep) == ["tyre_limit", "lag", "braking"]
    assert p["candidates"] == ["tire_saturation", "cornering_stiffness_scale", *LAG, "longitudinal_load_transfer",
                               "imu_misalignment"]


def test_the_commands_parse_with_explain_and_fit_as_they_are():
    p = {"candidates": ["steering_dead_time", "steer_offset"], "params": ["roll_stiffness"]}
    cmds = explain_commands(p, (10.0, 20.5), "sedan", "examples/track_log.csv", "map.yaml", "out/why_1")
    parser = cli_module.build_parser()
    ex = parser.parse_args(shlex.split(cmds[0])[1:])
    assert ex.candidates == "steering_dead_time,steer_offset" and (ex.start, ex.end) == (10.0, 20.5)
    assert ex.vehicle == "sedan" and ex.data == ["examples/track_log.csv"] and ex.mapping == ["map.yaml"]
    fit = parser.parse_args(shlex.split(cmds[1])[1:])
    assert fit.params == "roll_stiffness" and fit.out == "out/why_1_fit"
    whole = explain_commands({"candidates": [], "params": []}, (0, 10), "v.yaml", "log.csv")
    assert len(whole) == 1 and "--candidates" not in whole[0]


# ------------------------------------------------------------------ end to end
def _log(tmp_path, name, **kw):
    p = tmp_path / f"{name}.csv"
    make_track_log("sedan", **kw).write(p)
    return p


@pytest.fixture(scope="module")
def dead_time_diagnosis(tmp_path_factory):
    import diagbench as db

    p = _log(tmp_path_factory.mktemp("why"), "dead", maneuver="random_steer", duration=20, seed=2,
             hidden={"steering_dead_time": {"dead_time": 0.08}})
    return p, db.diagnose("sedan", p)


def test_a_hidden_dead_time_is_pointed_to(dead_time_diagnosis):
    p, res = dead_time_diagnosis
    eps = false_alarm_episodes(res)
    assert eps, "the datasheet sedan must false-alarm on a log with an 80 ms dead time"
    for e in eps:
        assert "steering_dead_time" in e["pointer"]["candidates"], e["pointer"]
        assert e["model_error"] == "no model_error: uncalibrated vehicle"
        assert all(f["model_error"] is None for f in e["fired"])
    lags = [f["signature"]["lag_s"] for e in eps for f in e["fired"] if (f["signature"] or {}).get("term") == "lag"]
    assert 0.05 < np.median(lags) < 0.15  # the observers' closed loop reads a dead time a little longer
    # every alarm sample with no fault is in one episode; the regime is the log's at the worst sample
    s = res.segments[0]
    alarm = (s.output.residuals.decision[0] != 0) & s.enabled
    inside = np.zeros(s.t.size, bool)
    for e in eps:
        inside |= (s.t >= e["start"] - 1e-9) & (s.t <= e["end"] + 1e-9)
        k = int(np.argmin(np.abs(s.t - e["peak_time"])))
        assert e["regime"]["ay"] == pytest.approx(s.logged[k, 0], abs=1e-3)
        assert e["regime"]["speed"] == pytest.approx(s.speed[k], abs=1e-3)
        m = int(round(AX_WINDOW * 100 / 2))
        dv = np.polyfit(s.t[k - m:k + m + 1], s.speed[k - m:k + m + 1], 1)[0]  # a_x: the slope of the speed
        assert e["regime"]["ax"] == pytest.approx(dv, abs=1e-3)
        for f in e["fired"]:
            assert f["ratio"] == pytest.approx(f["value"] / f["limit"], rel=1e-3) and f["ratio"] > 1.0
    assert not (alarm & ~inside).any()


def test_a_hidden_steer_offset_is_pointed_to(tmp_path):
    import diagbench as db

    p = _log(tmp_path, "offset", maneuver="random_steer", duration=30, seed=2,
             hidden={"steer_offset": {"offset": "0.5 deg"}})
    eps = false_alarm_episodes(db.diagnose("sedan", p))
    assert eps
    assert any("steer_offset" in e["pointer"]["candidates"] for e in eps)
    assert not any("steering_dead_time" in e["pointer"]["candidates"] for e in eps)


def test_model_error_evidence_of_a_calibrated_vehicle(dead_time_diagnosis):
    from diagbench.diagnosis.logs import diagnose_inputs
    from diagbench.measurements.inputs import model_inputs
    from diagbench.measurements.loader import load_measurement
    from vehicle_models.model_error import model_error_from_dict
    from vehicle_models.params import load_vehicle

    p, base = dead_time_diagnosis
    cell = {"ay": {"mean": 0.0, "std": 0.1, "correlation_time": 0.2},
            "yaw_rate": {"mean": 0.0, "std": "0.5 deg/s", "correlation_time": 0.3},
            "roll_rate": {"mean": 0.0, "std": "1 deg/s", "correlation_time": 0.1}}
    me = model_error_from_dict({"source": "test", "cells": [{"abs_ay": [0, 2], "speed": None, "seconds": 10, **cell}]})
    v = dataclasses.replace(load_vehicle("sedan"), model_error=me)
    res = diagnose_inputs(v, model_inputs(load_measurement(p, vehicle=v)), base.diagnosis)  # the paper's method
    eps = false_alarm_episodes(res)
    rms = {"ay": 0.1, "yaw_rate": 0.5, "roll_rate": 1.0}  # display units
    for e in eps:
        assert e["model_error"] == "model_error: test" and e["regime"]["calibrated_up_to"] == 2.0
        assert e["regime"]["beyond_calibration"] == (e["regime"]["abs_ay_max"] > 2.0)
        if e["regime"]["beyond_calibration"]:
            assert "tyre_limit" in [x["rule"] for x in e["pointer"]["reasons"]]
        for f in e["fired"]:
            m = f["model_error"]
            assert m["sigma"] == pytest.approx(rms[f["sensor"]]) and m["correlation_time"] > 0
            assert m["sigmas"] == pytest.approx(f["value"] / rms[f["sensor"]], rel=1e-3)
            k = int(np.argmin(np.abs(res.segments[0].t - f["time"])))
            assert m["covered"] == (abs(res.segments[0].logged[k, 0]) < 2.0)
    assert any(not f["model_error"]["covered"] for e in eps for f in e["fired"])


def test_summary_report_and_terminal_say_why(tmp_path, capsys):
    out = tmp_path / "d"
    code = cli_module.main(["diagnose", "--vehicle", "sedan", "--data", str(LOG), "--end", "20", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    eps = s["false_alarm_episodes"]
    assert eps and all(any(e["start"] - 1e-9 <= a["time"] <= e["end"] + 1e-9 for e in eps)
                       for a in s["false_alarms"])
    assert {"time", "sensor", "residuals", "ay", "speed", "steer_deg"} == set(s["false_alarms"][0]) - {"log"}
    worst = max(eps, key=lambda e: e["worst"]["ratio"])
    assert worst["worst"]["ratio"] == pytest.approx(max(s["residual_peaks_fault_free"].values()), abs=0.01)
    assert all("steering_dead_time" in e["pointer"]["candidates"] for e in eps)  # the log's hidden 60 ms
    for e in eps:
        lo, hi = e["pointer"]["window"]
        assert 0.0 <= lo <= e["start"] and e["end"] <= hi <= 20.0 and hi - lo >= 9.9
        assert e["pointer"]["commands"][0].startswith(f"diagbench explain --vehicle sedan --data {LOG} ")
    md = (out / "report.md").read_text()
    assert "## Why the false alarms" in md and worst["pointer"]["commands"][0] in md
    assert md.count("| track_log.csv |") >= len(eps)
    lines = text.splitlines()
    assert lines[-2].startswith(f"why: worst false alarm {worst['start']:.2f} s (track_log.csv): "
                                f"{worst['worst']['residual']} {worst['worst']['ratio']:.2f}x")
    assert "steering_dead_time" in lines[-2] and "report.md" in lines[-1]


def test_the_report_caps_its_rows_and_says_nothing_without_an_episode():
    f = _fired()
    ep = {"log": "x.csv", "start": 1.0, "end": 1.1, "duration": 0.1, "worst": {"residual": "Y1", "ratio": 1.25},
          "model_error": "no model_error: uncalibrated vehicle", "fired": [f],
          "regime": {"ay": 1.0, "abs_ay_max": 2.0, "abs_ay_of_linear_limit": 0.4, "abs_ay_of_calibrated": None,
                     "speed": 20.0, "ax": 0.1, "steer_rate_deg_s": 3.0, "abs_steer_rate_max_deg_s": 4.0,
                     "roll_deg": 0.5},
          "pointer": {"candidates": [], "params": [], "reasons": [], "commands": ["diagbench explain ..."]}}
    md = why_markdown([dict(ep, start=float(i)) for i in range(MAX_ROWS + 5)])
    assert sum(line.startswith("| ") and "x.csv" in line for line in md) == MAX_ROWS
    assert "| ... 5 more | | | | | | | |" in md and "- no rule holds: try the whole catalogue" in md
    assert why_markdown([]) == [] and worst_line([]) is None
