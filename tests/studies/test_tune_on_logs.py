"""Thresholds tuned on measured logs: a study whose base is fault-free logs, faults injected at drawn times.

The logs are synthetic test-track logs of one car (the sedan's nonlinear plant with a rolling
accelerometer its vehicle file lacks), made in tmp_path.  The checks are against independent
computations: the exposure is the logs' diagnosed time counted from the files; a held-back log's
false alarms and a faulty run's detection are those of ``diagnose_inputs`` run directly on the
log at the recommended thresholds; the fault starts lie where the study says they are drawn.
"""
import json

import numpy as np
import pytest
import yaml

from diagbench.cli.main import main
from diagbench.core.signals import SENSORS
from diagbench.diagnosis.logs import diagnose_inputs
from diagbench.diagnosis.residuals import DECISIONS
from diagbench.measurements.logs import load_logs
from diagbench.simulation.faults import fault_from_config
from diagbench.simulation.scenario import read_diagnosis
from diagbench.studies import load_study, load_sweep, run_sweep
from diagbench.studies.crossval import cross_validate
from diagbench.studies.tune import tune
from diagbench.validation.tracklog import make_track_log

N_LOGS, DURATION, RATE = 4, 30.0, 100.0


def study_data(logs="logs/*.csv", **over):
    data = {"name": "on_logs", "base": {"logs": [logs], "vehicle": "sedan", "settle": "0.5 s", "window": "5 s"},
            "runs": 36, "seed": 5,
            "axes": {"fault.sensor": {"choice": ["ay", "yaw_rate", "roll_rate"]}, "fault.kind": ["bias"],
                     "fault.magnitude": {"ay": {"choice": ["0.5 m/s^2", "2 m/s^2"]},
                                         "yaw_rate": {"choice": ["1 deg/s", "5 deg/s"]},
                                         "roll_rate": {"choice": ["2 deg/s", "5 deg/s"]}}},
            "tune": {"false_alarm_rate": "200 /h", "horizon": "1 s", "detect_within": "100 ms"}}
    data.update(over)
    return data


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    root = tmp_path_factory.mktemp("onlogs")
    (root / "logs").mkdir()
    for i in range(N_LOGS):
        make_track_log("sedan", duration=DURATION, seed=40 + i, hidden={"roll_gravity": {}},
                       speed=(15.0, 25.0)).write(root / "logs" / f"log{i}.csv")
    path = root / "study.yaml"
    path.write_text(yaml.safe_dump(study_data()))
    st = load_study(path)
    run_sweep(st, root / "out")
    return root, st, load_sweep(root / "out")


def test_exposure_is_the_logs_diagnosed_time(swept):
    root, st, data = swept
    r = tune(data, st)
    samples = [len((root / "logs" / f"log{i}.csv").read_text().splitlines()) - 1 for i in range(N_LOGS)]
    diagnosed = sum(n - int(0.5 * RATE) for n in samples) / RATE  # every sample after the settle time
    assert r["fault_free_hours"] * 3600 == pytest.approx(diagnosed, abs=1e-9)
    assert r["fault_free_runs"] == st.fault_free_windows == 6 * N_LOGS
    assert data.column("log", numeric=False)[:6].tolist() == ["log0.csv"] * 6


def test_fault_starts_drawn_inside_the_diagnosed_log(swept):
    _, st, data = swept
    faulty = data.column("fault_sensor", numeric=False) != ""
    start, end = data.column("fault_start")[faulty], data.column("log_end")[faulty]
    assert faulty.sum() == 36
    assert np.all(start >= 0.5 - 1e-9) and np.all(start <= end - 1.0 + 1e-9)  # after settle, a horizon left
    assert np.allclose(start * RATE, np.round(start * RATE))  # on ECU steps
    assert len(set(start.round(6))) > 30  # drawn, not fixed
    logs = data.column("log", numeric=False)[faulty]
    assert sorted(set(logs)) == [f"log{i}.csv" for i in range(N_LOGS)]  # faulty run j on log j % 4
    assert [st.run(i).fault for i in range(24, 30)] == [load_study(st.source).run(i).fault for i in range(24, 30)]


def test_faulty_run_agrees_with_diagnose_inputs(swept):
    root, st, data = swept
    rows = [r for r in data.rows if r["fault_sensor"] == "yaw_rate" and r["detection_delay"]][:2]
    assert rows
    for row in rows:
        v, _, inps = load_logs("sedan", [root / "logs" / row["log"]])
        f = fault_from_config({"sensor": "yaw_rate", "kind": "bias", "start": float(row["fault_start"]),
                               "magnitude": float(row["fault_magnitude"])}, "test")
        seg = diagnose_inputs(v, inps, st.base.diagnosis, [f], settle=0.5).segments[0]
        dec = seg.output.residuals.decision[0]
        after = np.flatnonzero((seg.t >= f.start - 1e-9) & (dec != DECISIONS.index("none")))
        assert seg.t[after[0]] - f.start == pytest.approx(float(row["detection_delay"]), abs=1e-6)


def test_recommended_thresholds_hold_their_bound_on_held_back_logs(swept):
    _, st, data = swept
    cv = cross_validate(data, st)
    assert len(cv["folds"]) == N_LOGS
    for f in cv["folds"]:
        assert f["demonstrated"], f  # 18 training windows show 200 /h
        assert f["bound_per_hour"] <= 200.0
        assert f["holds"], f
    pl = cv["pooled"]
    assert pl["rate_per_hour"] <= pl["bound_per_hour"]


def test_cv_figure_agrees_with_diagnose_inputs_on_the_held_back_log(swept):
    root, st, data = swept
    cv = cross_validate(data, st)
    assert any(f["false_alarm_windows"] for f in cv["folds"])  # the comparison counts alarms, not only zeros
    for fold in cv["folds"]:
        v, _, inps = load_logs("sedan", [root / "logs" / fold["log"]])
        thr = {s: float(fold['thresholds'][s]) for s in SENSORS}  # SI
        diag = read_diagnosis({"thresholds": thr}, "test")
        seg = diagnose_inputs(v, inps, diag, [], settle=0.5).segments[0]
        alarm = seg.output.residuals.decision[0] != DECISIONS.index("none")
        k = int(fold["log"][3])
        spans = [w for w in st.base.windows() if w[0] == k]
        assert len(spans) == fold["windows"]
        direct = sum(bool(alarm[a:b].any()) for _, _, a, b in spans)
        assert direct == fold["false_alarm_windows"]
        assert fold["hours"] * 3600 == pytest.approx(sum(b - a for *_, a, b in spans) / RATE)


def test_results_do_not_depend_on_batching(swept, tmp_path):
    root, st, _ = swept
    run_sweep(st, tmp_path / "b", batch_size=4)
    assert (tmp_path / "b" / "results.csv").read_bytes() == (root / "out" / "results.csv").read_bytes()


def test_cli_tune_on_logs_writes_cross_validation(swept, tmp_path, capsys):
    root, _, _ = swept
    path = root / "study.yaml"
    assert main(["tune", str(path), "--out", str(tmp_path / "t"), "--workers", "1", "--cross-validate"]) == 0
    out = capsys.readouterr().out
    assert "fault-free windows of the logs" in out and "cross-validated over 4 logs" in out
    r = json.loads((tmp_path / "t" / "tune.json").read_text())
    assert [f["log"] for f in r["cross_validation"]["folds"]] == [f"log{i}.csv" for i in range(N_LOGS)]
    assert "## Cross-validation over logs" in (tmp_path / "t" / "report.md").read_text()


@pytest.mark.parametrize("change, message", [
    (lambda d, root: d["base"].update(logs=["logs/nope.csv"]), "base.logs[0]: log 'logs/nope.csv' not found"),
    (lambda d, root: d["base"].update(logs=["bad/cut.csv"]), "base.logs[0] (cut.csv)"),
    (lambda d, root: d["axes"].update(speed=["80 km/h"]), "axes.speed: 'speed' varies the simulated plant"),
    (lambda d, root: d["axes"].update({"vehicle.mass": {"normal": ["0 %", "5 %"]}}), "axes.vehicle.mass: 'vehicle.mass'"),
    (lambda d, root: d["axes"].update({"fault.start": {"uniform": ["1 s", "2 s"]}}), "the fault start is drawn"),
    (lambda d, root: d.update(scenario="paper_dlc_85kmh.yaml"), "give exactly one of 'scenario'"),
    (lambda d, root: d["axes"].update({"fault.sensor": {"choice": ["none", "ay"]}}), "none is not a choice on logs"),
])
def test_bad_input_is_one_line_exit_2(swept, tmp_path, capsys, change, message):
    root, _, _ = swept
    bad = root / "bad"
    bad.mkdir(exist_ok=True)
    lines = (root / "logs" / "log0.csv").read_text().splitlines()
    (bad / "cut.csv").write_text("\n".join(",".join(x.split(",")[:-1]) for x in lines) + "\n")  # no roll_rate
    data = study_data()
    change(data, root)
    path = root / "bad_study.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and message in err, err
    assert not (tmp_path / "o").exists()
