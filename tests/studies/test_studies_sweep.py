"""Sweeps: the same runs as simulate, independent of batching, resumable byte for byte; tune and its outputs."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import diagbench as db
from diagbench.cli.main import main
from diagbench.diagnosis.residuals import SUMS
from diagbench.core.signals import SENSORS
from diagbench.studies import load_study, load_sweep, run_sweep
from diagbench.studies import batches as batches_mod
from diagbench.studies.batches import RESIDUAL_NAMES
from tests.paths import ROOT

SCEN = ROOT / "fault_scenarios"

#: 3 s runs at two speeds, random faults on every sensor, fault-free runs, two noise seeds
SMALL = {
    "name": "small", "scenario": str(SCEN / "paper_dlc_85kmh.yaml"), "seed": 3, "runs": 24, "batch_size": 100,
    "axes": {
        "speed": ["70 km/h", "85 km/h"], "duration": ["3 s"],
        "fault.sensor": {"choice": ["none", "ay", "yaw_rate", "roll_rate"], "weights": [2, 1, 1, 1]},
        "fault.kind": ["bias"],
        "fault.magnitude": {"ay": {"choice": ["0.5 m/s^2", "2 m/s^2"]}, "yaw_rate": {"choice": ["2 deg/s", "6 deg/s"]},
                            "roll_rate": {"choice": ["2 deg/s", "6 deg/s"]}},
        "fault.start": {"uniform": ["1 s", "2 s"]},
        "thresholds.yaw_rate": {"uniform": ["1 deg/s", "5 deg/s"]},
    },
    "tune": {"horizon": "0.5 s", "detect_within": "100 ms"},
}


def write_study(tmp_path, data=SMALL, name="study.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """One uninterrupted sweep of SMALL (batch size 100)."""
    tmp = tmp_path_factory.mktemp("sweep")
    st = load_study(write_study(tmp))
    run_sweep(st, tmp / "out")
    return st, tmp / "out"


def test_a_plain_study_gives_the_runs_of_simulate(tmp_path):
    p = write_study(tmp_path, {"name": "plain", "scenario": str(SCEN / "paper_yaw_rate_fault.yaml"), "runs": 4,
                               "axes": {"duration": ["4 s"]}})
    run_sweep(load_study(p), tmp_path / "out", batch_size=3)
    rows = load_sweep(tmp_path / "out").rows
    ref = db.simulate(db.load_scenario(SCEN / "paper_yaw_rate_fault.yaml").replace(duration="4 s"), 4).table()
    assert len(rows) == 4
    det = load_sweep(tmp_path / "out").det  # the base scenario's fault (3 s): reduced from its start on
    assert np.all(det[:, 0] > 0.07) and np.all(np.isfinite(det[:, :101])) and np.all(np.isnan(det[:, 101:]))
    # delays at any threshold from the reduced maxima = the first crossing in the full residual traces
    from diagbench.studies.detection import detection_delays, first_onset

    res = db.simulate(db.load_scenario(SCEN / "paper_yaw_rate_fault.yaml").replace(duration="4 s"), 4)
    pair = np.maximum(res.residuals.values["Y1"], res.residuals.values["Y2"])
    for thr in (0.05, 0.15, 0.2, 0.3):
        got = detection_delays(det, thr, first_onset(np.full(4, 3.0), 100.0), np.full(4, 3.0), 100.0)
        for i in range(4):
            k = np.flatnonzero((res.t >= 3.0 - 1e-9) & (pair[i] > thr))
            assert got[i] == (res.t[k[0]] - 3.0 if k.size else np.inf)
    for a, b in zip(rows, ref):
        assert a["isolated_sensor"] == b["isolated_sensor"] and a["false_alarm"] == str(b["false_alarm"])
        for k in ("first_alarm_time", "detection_delay", "max_lateral_accel", "fault_magnitude", "fault_start",
                  *(f"peak_margin_{r}" for r in RESIDUAL_NAMES)):
            assert float(a[k]) == b[k], k


def test_interrupted_and_resumed_equals_uninterrupted(swept, tmp_path, monkeypatch):
    st, ref = swept
    out = tmp_path / "out"
    calls = []
    real = batches_mod.simulate_batch

    def dying(study, specs, *a, **k):  # the third batch never finishes
        calls.append(len(specs))
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(study, specs, *a, **k)

    monkeypatch.setattr("diagbench.studies.batches.simulate_batch", dying)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(st, out, batch_size=5)
    partial = load_sweep(out)
    assert len(partial.rows) == 10  # two batches of 5 kept, the one in flight lost
    assert not (out / "sweep.json").exists()
    monkeypatch.setattr("diagbench.studies.batches.simulate_batch", real)
    batches_mod._PLANTS.clear()  # as in a new process: plants and observers designed again
    batches_mod._BANKS.clear()
    s = run_sweep(st, out, batch_size=7)  # another batch size: the same table
    assert s["simulated"] == 14
    for f in ("results.csv", "sweep.json", "study.json"):
        assert (out / f).read_bytes() == (ref / f).read_bytes(), f
    a, b = load_sweep(out), load_sweep(ref)
    for k in ("run", "ff_peak", "ff_time", "det", "iso"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert run_sweep(st, out)["simulated"] == 0  # a finished sweep is not run again


def test_fewer_runs_reuse_the_first_runs(swept, tmp_path):
    st, ref = swept
    run_sweep(st.with_runs(9), tmp_path / "out")
    lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert lines == (ref / "results.csv").read_text().splitlines()[:10]


def test_reduced_residuals_give_the_false_alarms_of_every_run(swept):
    st, out = swept
    d = load_sweep(out)
    idx = {r: i for i, r in enumerate(RESIDUAL_NAMES)}
    ff = [i for i, r in enumerate(d.rows) if r["fault_sensor"] == ""]
    assert ff
    for i in ff:  # per-run thresholds (a yaw-rate threshold axis): the reduced peaks say which runs alarm
        r = d.rows[i]
        alarms = any(max(d.ff_peak[i, idx[a]], d.ff_peak[i, idx[b]]) > float(r[f"threshold_{s}"])
                     for s, (a, b) in SUMS.items())
        assert alarms == (r["false_alarm"] == "True")
        assert d.ff_time[i] == pytest.approx(3.0)
        assert np.all(np.isnan(d.det[i]))
    faulty = [i for i, r in enumerate(d.rows) if r["fault_sensor"]]
    for i in faulty:
        assert np.all(np.diff(d.det[i][~np.isnan(d.det[i])]) >= 0) and np.all(d.iso[i] <= d.det[i])
        assert d.ff_time[i] < float(d.rows[i]["fault_start"]) + 0.01


def test_designs_of_different_base_scenarios_are_not_shared(tmp_path):
    a = {"name": "a", "scenario": str(SCEN / "paper_dlc_85kmh.yaml"), "runs": 1, "axes": {"duration": ["2 s"]}}
    b = {**a, "scenario": str(SCEN / "paper_dlc_100kmh.yaml")}
    sa, sb = load_study(write_study(tmp_path, a, "a.yaml")), load_study(write_study(tmp_path, b, "b.yaml"))
    assert sa.run(0).design_key == sb.run(0).design_key and sa.cache_key(sa.run(0)) != sb.cache_key(sb.run(0))


def test_vehicle_spread_changes_the_plant_only(tmp_path):
    base = {"name": "spread", "scenario": str(SCEN / "paper_dlc_85kmh.yaml"), "seed": 1, "runs": 2,
            "axes": {"duration": ["2 s"]}}
    spread = {**base, "axes": {"duration": ["2 s"], "vehicle.cornering_stiffness_rear": ["0 %", "-30 %"]}}
    run_sweep(load_study(write_study(tmp_path, base, "a.yaml")), tmp_path / "a")
    run_sweep(load_study(write_study(tmp_path, spread, "b.yaml")), tmp_path / "b")
    a, b = load_sweep(tmp_path / "a").rows, load_sweep(tmp_path / "b").rows
    assert b[0]["vehicle_cornering_stiffness_rear"] == "0.0" and b[1]["vehicle_cornering_stiffness_rear"] == "-0.3"
    for k in ("max_lateral_accel", "peak_L1", "peak_Y2"):
        assert b[0][k] == a[0][k], k  # 0 %: the batched-vehicle plant gives the nominal plant exactly
        assert b[1][k] != a[1][k], k


def run_cli(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_sweep_resume_and_refusals(swept, tmp_path, capsys):
    st, ref = swept
    p = write_study(tmp_path)
    code, out, err = run_cli(["sweep", p, "--out", tmp_path / "o", "--runs", 10], capsys)
    assert code == 0 and out.startswith("small: 10 runs (10 simulated") and err == ""
    code, out, _ = run_cli(["sweep", p, "--out", tmp_path / "o"], capsys)
    assert code == 0 and "24 runs (14 simulated" in out
    assert (tmp_path / "o" / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()
    other = write_study(tmp_path, {**SMALL, "seed": 4}, "other.yaml")
    code, _, err = run_cli(["sweep", other, "--out", tmp_path / "o"], capsys)
    assert code == 2 and "another study" in err and err.count("\n") == 1
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x.txt").write_text("x")
    code, _, err = run_cli(["sweep", p, "--out", tmp_path / "busy"], capsys)
    assert code == 2 and "holds no sweep" in err
    code, _, err = run_cli(["sweep", p, "--out", tmp_path / "o", "--batch-size", 0], capsys)
    assert code == 2 and "--batch-size" in err
    code, _, err = run_cli(["sweep", p, "--out", tmp_path], capsys)  # would hold the study file
    assert code == 2 and "holds the input" in err


def test_cli_ctrl_c_keeps_finished_batches(tmp_path, capsys, monkeypatch):
    p = write_study(tmp_path)
    real = batches_mod.simulate_batch
    calls = []

    def dying(study, specs, *a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(study, specs, *a, **k)

    monkeypatch.setattr("diagbench.studies.batches.simulate_batch", dying)
    code, _, err = run_cli(["sweep", p, "--out", tmp_path / "o", "--batch-size", 4], capsys)
    assert code == 130 and "interrupted after 4 of 24 runs" in err and "run the same command again" in err


def test_tune_writes_report_thresholds_and_json(swept, tmp_path, capsys):
    st, ref = swept
    p = write_study(tmp_path)
    out = tmp_path / "o"
    code, text, _ = run_cli(["tune", p, "--out", out, "--false-alarm-rate", "30 /h", "--detect-within", "50 ms"],
                            capsys)
    assert code == 0 and "thresholds ay" in text and text.strip().endswith("report.md")
    r = json.loads((out / "tune.json").read_text())
    assert r["target"]["false_alarm_rate_per_hour"] == pytest.approx(30.0)
    assert r["target"]["detect_within"] == pytest.approx(0.05)
    for f in ("report.md", "thresholds.yaml", "fig_roc.png", "fig_delay_vs_magnitude.png",
              "fig_false_alarms_vs_speed.png", "fig_false_alarms_vs_lateral_accel.png"):
        assert (out / f).stat().st_size > 0, f
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()
    # the snippet is accepted by a scenario file and gives the recommended thresholds
    snippet = yaml.safe_load((out / "thresholds.yaml").read_text())
    scen = yaml.safe_load((SCEN / "paper_dlc_85kmh.yaml").read_text())
    scen["diagnosis"] = snippet["diagnosis"]
    scen["vehicle"] = "sedan"
    (tmp_path / "tuned.yaml").write_text(yaml.safe_dump(scen))
    sc = db.load_scenario(tmp_path / "tuned.yaml")
    for s in SENSORS:
        assert sc.diagnosis.thresholds[s] == pytest.approx(r["recommended"][s]["threshold"], rel=1e-9)
    # the recommended thresholds keep the fault-free runs of the sweep within what tune.json reports
    d = load_sweep(out)
    ff = np.array([row["fault_sensor"] == "" for row in d.rows])
    idx = {n: i for i, n in enumerate(RESIDUAL_NAMES)}
    hit = np.zeros(ff.sum(), bool)
    for s, (a, b) in SUMS.items():
        hit |= np.maximum(d.ff_peak[ff, idx[a]], d.ff_peak[ff, idx[b]]) > sc.diagnosis.thresholds[s]
    assert int(hit.sum()) == r["system"]["false_alarm_runs"]
    again = (out / "report.md").read_bytes()
    run_cli(["tune", p, "--out", out, "--false-alarm-rate", "30 /h", "--detect-within", "50 ms"], capsys)
    assert (out / "report.md").read_bytes() == again and "Recommended thresholds" in again.decode()


def test_tune_option_errors(tmp_path, capsys):
    p = write_study(tmp_path)
    code, _, err = run_cli(["tune", p, "--out", tmp_path / "o", "--false-alarm-rate", "3 m"], capsys)
    assert code == 2 and "--false-alarm-rate" in err
    code, _, err = run_cli(["tune", p, "--out", tmp_path / "o", "--runs", 4, "--detect-within", "2 s"], capsys)
    assert code == 2 and "--detect-within" in err and "horizon" in err


def test_reduced_peaks_follow_persistence(tmp_path):
    scen = yaml.safe_load((SCEN / "paper_dlc_100kmh.yaml").read_text())
    scen.update(vehicle="sedan", duration="3 s", diagnosis={"persistence": 3})
    (tmp_path / "p3.yaml").write_text(yaml.safe_dump(scen))
    study = {"name": "p3", "scenario": "p3.yaml", "runs": 12, "seed": 2,
             "axes": {"thresholds.yaw_rate": {"uniform": ["0.5 deg/s", "6 deg/s"]},
                      "thresholds.ay": {"uniform": ["0.3 m/s^2", "2 m/s^2"]},
                      "thresholds.roll_rate": {"uniform": ["0.5 deg/s", "6 deg/s"]}}}
    run_sweep(load_study(write_study(tmp_path, study)), tmp_path / "out")
    d = load_sweep(tmp_path / "out")
    idx = {r: i for i, r in enumerate(RESIDUAL_NAMES)}
    got = [any(max(d.ff_peak[i, idx[a]], d.ff_peak[i, idx[b]]) > float(r[f"threshold_{s}"])
               for s, (a, b) in SUMS.items()) for i, r in enumerate(d.rows)]
    assert got == [r["false_alarm"] == "True" for r in d.rows]
    assert 0 < sum(got) < 12  # both outcomes occur


def test_tune_outputs_are_listed_and_a_busy_folder_is_refused(tmp_path):
    from diagbench.reporting import study as report
    from diagbench.studies import runner

    assert set(report.FIGURES.values()) | {"tune.json", "thresholds.yaml", "report.md"} == set(runner.TUNE_OUTPUTS)
    st = load_study(write_study(tmp_path)).with_runs(2)
    out = tmp_path / "o"
    run_sweep(st, out)
    with runner._locked(out):
        with pytest.raises(db.ConfigError, match="another sweep is running"):
            run_sweep(st, out)
