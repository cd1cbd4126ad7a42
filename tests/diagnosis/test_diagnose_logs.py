"""``diagbench diagnose`` on measured logs: false alarms, injected faults, gaps, rates, bad inputs.

The facts asserted come from outside the diagnosis: ``examples/track_log.csv`` was made
(``examples/make_track_log.py``) by the nonlinear sedan with a 60 ms steering dead time and
an accelerometer that rolls with the body; the "model calibrated by fit" is the sedan with
those two effects and its dead time fitted by ``diagbench fit`` on that log; faults are
injected at known log times and sizes.

The command is reached through :func:`diagbench.cli.main.main`.  Until ``diagbench/cli/main.py``
registers it, the ``cli`` fixture wraps :func:`diagbench.cli.main.build_parser` to add it
(:func:`diagbench.cli.diagnose.add_parser`); once cli.py does, the wrapper finds the command
already there and adds nothing, so the tests run unchanged.
"""
import argparse
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import diagbench.cli.main as cli_module
from diagbench.cli.diagnose import add_parser
from diagbench.diagnosis.logs import diagnose_inputs, read_diagnosis_file, read_faults_file
from diagbench.measurements.logs import load_logs
from tests.paths import ROOT

LOG = ROOT / "examples" / "track_log.csv"
FAULTS_5 = ROOT / "examples" / "faults_yaw_bias.yaml"
HIDDEN = {"steering_dead_time": {"dead_time": 0.06}, "roll_gravity": {}}  # examples/make_track_log.py
SUMMARY_FIELDS = {"scenario", "faults", "alarms", "first_alarm_time", "detection_delay", "isolated_sensor",
                  "isolation_correct", "false_alarm", "max_lateral_accel", "residual_peaks_fault_free", "settings",
                  "segments", "time_span", "vehicle_file", "logs", "false_alarms", "data", "warnings", "method"}


@pytest.fixture(scope="module")
def cli():
    """``cli(args) -> (code, stdout, stderr)`` through ``diagbench.cli.main.main`` with ``diagnose`` registered."""
    orig = cli_module.build_parser

    def build_parser():
        p = orig()
        sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        if "diagnose" not in sub.choices:
            add_parser(sub)
        return p

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cli_module, "build_parser", build_parser)

        def run(args, capsys):
            code = cli_module.main([str(a) for a in args])
            o = capsys.readouterr()
            return code, o.out, o.err

        yield run


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """The sedan with the log's two effects, its dead time fitted by ``diagbench fit`` on the track log."""
    from vehicle_models.effects import validate_effects
    from vehicle_models.params import load_vehicle

    d = tmp_path_factory.mktemp("fit")
    v = load_vehicle("sedan")
    v = v.replace(effects=validate_effects({**HIDDEN, "steering_dead_time": {"dead_time": 0.03}}, "effects"))
    (d / "sedan_effects.yaml").write_text(yaml.safe_dump(v.to_dict(), sort_keys=False), encoding="utf-8")
    code = cli_module.main(["fit", "--vehicle", str(d / "sedan_effects.yaml"), "--data", str(LOG), "--params",
                            "steering_dead_time.dead_time", "--out", str(d / "fit")])
    assert code == 0
    fitted = d / "fit" / "vehicle_fitted.yaml"
    assert yaml.safe_load(fitted.read_text())["effects"]["steering_dead_time"]["dead_time"] == pytest.approx(0.06,
                                                                                                            rel=0.1)
    return fitted


def _faults(tmp_path, entries, name="faults.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(entries), encoding="utf-8")
    return p


def _summary(out):
    return json.loads((Path(out) / "summary.json").read_text())


def _md5(p):
    return hashlib.md5(Path(p).read_bytes()).hexdigest()


# ------------------------------------------------------------------ the engineer's two questions
def test_fault_free_log_no_false_alarm_with_the_calibrated_model(tmp_path, cli, calibrated, capsys):
    code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", LOG, "--out", tmp_path / "d"], capsys)
    assert code == 0, err
    s = _summary(tmp_path / "d")
    assert SUMMARY_FIELDS <= set(s)
    assert s["scenario"] == "track_log.csv" and s["method"] == "paper" and s["faults"] == []
    assert s["false_alarm"] is False and s["alarms"] == [] and s["first_alarm_time"] is None
    assert s["detection_delay"] is None and s["isolation_correct"] is None
    assert max(s["residual_peaks_fault_free"].values()) < 0.5  # calibrated: well inside the thresholds
    assert s["max_lateral_accel"] == pytest.approx(np.abs(np.loadtxt(LOG, delimiter=",", skiprows=1)[:, 3]).max(),
                                                   abs=1e-3)
    assert s["time_span"] == {"start": 0.0, "end": 40.0, "diagnosed": pytest.approx(40.01)}
    assert [x["samples"] for x in s["segments"]] == [4001]
    assert s["settings"]["diagnosis"]["thresholds"]["yaw_rate"] == pytest.approx(0.07)
    assert "validity" not in s  # no true tyre forces in a log
    for f in ("report.md", "signals.csv", "fig_sensors_observers.png", "fig_signatures.png",
              "fig_residual_margins.png"):
        assert (tmp_path / "d" / f).stat().st_size > 0
    assert "no alarm" in out and "false alarm False" in out


def test_the_datasheet_sedan_false_alarms_on_the_log(tmp_path, cli, capsys):
    """The shipped sedan lacks the log's 60 ms dead time: model error alone crosses the thresholds."""
    code, out, err = cli(["diagnose", "--vehicle", "sedan", "--data", LOG, "--end", 20, "--out", tmp_path / "d"],
                         capsys)
    assert code == 0, err
    s = _summary(tmp_path / "d")
    assert s["false_alarm"] is True and s["faults"] == []
    assert max(s["residual_peaks_fault_free"].values()) > 1.0
    assert s["false_alarms"] and len(s["false_alarms"]) == len(s["alarms"])
    assert {"time", "sensor", "residuals", "ay", "speed"} <= set(s["false_alarms"][0])
    assert "## False alarms" in (tmp_path / "d" / "report.md").read_text()


@pytest.mark.parametrize("faults", ["shipped_5", "12"])
def test_injected_yaw_rate_bias_is_detected_and_isolated(tmp_path, cli, calibrated, capsys, faults):
    if faults == "shipped_5":  # examples/faults_yaw_bias.yaml: 5 deg/s from 20 s
        path, start, mag, cut = FAULTS_5, 20.0, np.deg2rad(5.0), []
    else:
        path, start, mag = _faults(tmp_path, [{"sensor": "yaw_rate", "kind": "bias", "start": "27.5 s",
                                               "magnitude": "12 deg/s"}]), 27.5, np.deg2rad(12.0)
        cut = ["--start", 21, "--end", 33]
    before = _md5(LOG)
    code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", LOG, "--faults", path, *cut,
                          "--out", tmp_path / "d"], capsys)
    assert code == 0, err
    s = _summary(tmp_path / "d")
    assert s["faults"][0]["start"] == start and s["faults"][0]["magnitude"] == pytest.approx(mag)
    assert s["false_alarm"] is False
    assert s["detection_delay"] is not None and s["detection_delay"] <= 0.05
    assert s["first_alarm_time"] == pytest.approx(start, abs=0.05)  # log time
    assert s["isolated_sensor"] == "yaw_rate" and s["isolation_correct"] is True
    assert _md5(LOG) == before  # the log is never modified
    sig = np.genfromtxt(tmp_path / "d" / "signals.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    added = sig["meas_yaw_rate"] - sig["logged_yaw_rate"]
    on = sig["time"] >= start - 1e-9
    assert np.allclose(added[on], mag, atol=1e-7) and np.all(added[~on] == 0)
    assert np.array_equal(sig["fault_active"].astype(bool), on)


# ------------------------------------------------------------------ log handling
def test_gaps_restart_the_observers_and_times_stay_in_log_time(tmp_path, cli, calibrated, capsys):
    rows = LOG.read_text().splitlines()
    t = np.array([float(r.split(",")[0]) for r in rows[1:]])
    keep = ~((t >= 15.0) & (t < 17.0))
    gapped = tmp_path / "gapped.csv"
    gapped.write_text("\n".join([rows[0]] + [r for r, k in zip(rows[1:], keep) if k]) + "\n", encoding="utf-8")
    fl = _faults(tmp_path, [{"sensor": "yaw_rate", "kind": "bias", "start": "18 s", "magnitude": "12 deg/s"}])
    code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", gapped, "--start", 2, "--end", 30,
                          "--faults", fl, "--out", tmp_path / "d"], capsys)
    assert code == 0, err
    s = _summary(tmp_path / "d")
    segs = [(x["t0"], x["t1"]) for x in s["segments"]]
    assert segs == [(2.0, pytest.approx(14.99)), (17.0, 30.0)]
    assert s["first_alarm_time"] == pytest.approx(18.0) and s["detection_delay"] == pytest.approx(0.0, abs=0.02)
    assert s["isolated_sensor"] == "yaw_rate" and s["false_alarm"] is False
    # the second piece is diagnosed from a restart: as if the log began there
    from vehicle_models.params import load_vehicle

    d = read_diagnosis_file()
    whole = diagnose_inputs(load_vehicle(calibrated), load_logs(calibrated, [gapped], start=2, end=30)[2], d)
    alone = diagnose_inputs(load_vehicle(calibrated), load_logs(calibrated, [gapped], start=17, end=30)[2], d)
    assert whole.segments[1].t[0] == alone.segments[0].t[0] == 17.0
    # (the banks differ only by their speed grids: 2-30 s and 17-30 s reach other speeds)
    assert np.allclose(whole.segments[1].output.estimates, alone.segments[0].output.estimates, rtol=1e-3, atol=1e-4)


def test_observers_settle_after_a_restart_mid_manoeuvre(calibrated):
    """Restarted at 13.3 s (mid-manoeuvre), the observers start from the steady state of the first steer:
    without a settling window their transient alone sets residual bits at once; the default window hides it."""
    v, _, inps = load_logs(calibrated, [LOG], start=13.3, end=17)
    raw = diagnose_inputs(v, inps, read_diagnosis_file(), settle=0).segments[0]
    assert raw.output.residuals.decision[0, 0] != 0 and raw.enabled.all()
    settled = diagnose_inputs(v, inps, read_diagnosis_file()).segments[0]
    assert not settled.output.residuals.decision.any() and settled.enabled.sum() == settled.t.size - 50
    assert np.array_equal(raw.output.residuals.values["L1"], settled.output.residuals.values["L1"])


def test_a_50_hz_log_is_put_on_the_ecu_grid(tmp_path, cli, calibrated, capsys):
    rows = LOG.read_text().splitlines()
    slow = tmp_path / "log50.csv"
    slow.write_text("\n".join([rows[0]] + rows[1::2]) + "\n", encoding="utf-8")
    code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", slow, "--faults", FAULTS_5, "--end", 25,
                          "--out", tmp_path / "d"], capsys)
    assert code == 0, err
    s = _summary(tmp_path / "d")
    assert s["segments"][0]["samples"] == 2501  # 100 Hz ECU steps over 0..25 s
    assert any("ECU grid" in f for f in s["data"]["findings"])
    assert s["false_alarm"] is False and s["isolated_sensor"] == "yaw_rate"
    assert s["first_alarm_time"] == pytest.approx(20.0, abs=0.05)


def test_a_vbox_log_as_it_comes_off_the_track(tmp_path, cli, calibrated, capsys):
    """VBO through examples/mappings/vbox.yaml: start in a turn, steering wheel held at 20 Hz, error codes,
    spikes, a stray sample after a gap; the calibrated model raises nothing until the injected bias."""
    from diagbench.validation.tracklog import make_track_log

    log = make_track_log("sedan", "random_steer", duration=20.0, seed=5, hidden=HIDDEN, held_steer_hz=20,
                         start_in_turn=True, stray_sample_after_gap=3.0, error_codes=2, spikes=2,
                         steering_wheel=True, peak_ay=3.0)
    data, _ = log.write(tmp_path / "run.vbo")
    fl = _faults(tmp_path, [{"sensor": "yaw_rate", "kind": "bias", "start": "12 s", "magnitude": "12 deg/s"}])
    code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", data, "--mapping",
                          ROOT / "examples" / "mappings" / "vbox.yaml", "--faults", fl, "--out", tmp_path / "d"],
                         capsys)
    assert code == 0, err
    s = _summary(tmp_path / "d")
    assert s["false_alarm"] is False and s["isolated_sensor"] == "yaw_rate"
    assert s["first_alarm_time"] == pytest.approx(12.0, abs=0.05)
    assert s["time_span"]["end"] == pytest.approx(20.0)  # the stray sample after the gap is left out
    assert "sample-and-hold" in out and "spike" in out


def test_several_logs_in_one_command(tmp_path, cli, calibrated, capsys):
    """A fleet: the calibrated model on the log and on a 50 Hz copy (different rates), worst case on top."""
    rows = LOG.read_text().splitlines()
    slow = tmp_path / "log50.csv"
    slow.write_text("\n".join([rows[0]] + rows[1::2]) + "\n", encoding="utf-8")
    code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", LOG, "--data", slow, "--end", 12,
                          "--out", tmp_path / "d"], capsys)
    assert code == 0, err
    s = _summary(tmp_path / "d")
    assert [lg["log"] for lg in s["logs"]] == ["track_log.csv", "log50.csv"]
    assert s["false_alarm"] is False and not any(lg["false_alarm"] for lg in s["logs"])
    assert "0 of 2 logs with a false alarm" in out
    assert (tmp_path / "d" / "fig_signatures_2.png").is_file()


# ------------------------------------------------------------------ the limit (robust method)
@pytest.fixture(scope="module")
def limit_log(tmp_path_factory):
    """A fault-free step steer of the same car to about 1 g: the tyres saturate in the step."""
    from diagbench.validation.tracklog import make_track_log

    p = tmp_path_factory.mktemp("limit") / "step.csv"
    make_track_log("sedan", "step_steer", duration=20.0, seed=3, hidden=HIDDEN).write(p)
    return p


def test_paper_method_false_alarms_at_the_tyre_limit(tmp_path, cli, calibrated, limit_log, capsys):
    code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", limit_log, "--end", 15,
                          "--out", tmp_path / "d"], capsys)
    assert code == 0, err
    s = _summary(tmp_path / "d")
    assert s["false_alarm"] is True and s["max_lateral_accel"] > 8.0
    assert abs(s["false_alarms"][0]["ay"]) > 5.0  # the first false alarm is in the step, beyond the linear range


def test_robust_method_holds_at_the_limit(tmp_path, cli, calibrated, limit_log, capsys):
    code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", limit_log, "--method", "robust",
                          "--end", 15, "--out", tmp_path / "free"], capsys)
    assert code == 0, err
    assert _summary(tmp_path / "free")["false_alarm"] is False
    fl = _faults(tmp_path, [{"sensor": "yaw_rate", "kind": "bias", "start": "9 s", "magnitude": "5 deg/s"}])
    code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", limit_log, "--method", "robust",
                          "--end", 15, "--faults", fl, "--out", tmp_path / "bias"], capsys)
    assert code == 0, err
    s = _summary(tmp_path / "bias")
    assert s["detection_delay"] is not None and s["detection_delay"] <= 0.5
    assert s["isolated_sensor"] == "yaw_rate" and s["false_alarm"] is False


# ------------------------------------------------------------------ files and settings
def test_diagnosis_file_and_method_option(tmp_path):
    p = tmp_path / "diag.yaml"
    p.write_text("thresholds: {yaw_rate: 3 deg/s}\npersistence: 2\necu_rate: 50 Hz\n", encoding="utf-8")
    d = read_diagnosis_file(p)
    assert d.thresholds["yaw_rate"] == pytest.approx(np.deg2rad(3.0)) and d.persistence == 2 and d.ecu_rate == 50
    assert d.method == "paper" and read_diagnosis_file(p, "robust").method == "robust"
    sc = tmp_path / "scenario.yaml"
    sc.write_text("name: x\ndiagnosis: {thresholds: {ay: 0.9}}\n", encoding="utf-8")
    assert read_diagnosis_file(sc).thresholds["ay"] == pytest.approx(0.9)  # a scenario's diagnosis:
    assert read_faults_file(FAULTS_5)[0].to_dict() == {"sensor": "yaw_rate", "kind": "bias", "start": 20.0,
                                                       "end": None, "magnitude": pytest.approx(np.deg2rad(5))}


def test_noise_faults_are_seeded(calibrated):
    from diagbench.simulation.faults import parse_faults
    from vehicle_models.params import load_vehicle

    v, _, inps = load_logs(calibrated, [LOG], end=10)
    noise = parse_faults([{"sensor": "roll_rate", "kind": "noise", "start": "5 s", "magnitude": "1 deg/s"}])
    a, b, c = (diagnose_inputs(v, inps, read_diagnosis_file(), noise, seed=s) for s in (1, 1, 2))
    assert np.array_equal(a.segments[0].measured, b.segments[0].measured)
    assert not np.array_equal(a.segments[0].measured, c.segments[0].measured)
    assert np.array_equal(a.segments[0].measured[:500], a.segments[0].logged[:500])  # before 5 s: untouched


def test_outputs_are_deterministic_and_a_fault_before_the_cut_is_noted(tmp_path, cli, calibrated, capsys):
    fl = _faults(tmp_path, [{"sensor": "roll_rate", "kind": "noise", "start": "1 s", "magnitude": "2 deg/s"}])
    outs = []
    for i in range(2):
        code, out, err = cli(["diagnose", "--vehicle", calibrated, "--data", LOG, "--start", 3, "--end", 8,
                              "--faults", fl, "--out", tmp_path / f"d{i}"], capsys)
        assert code == 0, err
        outs.append(out)
    for f in ("summary.json", "signals.csv", "report.md", "fig_signatures.png"):
        assert (tmp_path / "d0" / f).read_bytes() == (tmp_path / "d1" / f).read_bytes(), f
    assert outs[0].replace(str(tmp_path / "d0"), str(tmp_path / "d1")) == outs[1]
    assert "starts at 1 s, before the first diagnosed sample" in outs[0]


def _bad_mapping(tmp):
    p = tmp / "map.yaml"
    p.write_text("columns: {yaw_rate: {column: yaw_rate, unit: deg/s}}\ncolumn_mapping: 1\n", encoding="utf-8")
    return ["--mapping", p], ["map.yaml", "column_mapping"]


BAD = {
    "missing log": (lambda tmp: (["--data", tmp / "nope.csv"], ["nope.csv", "not found"])),
    "bad mapping": (lambda tmp: (["--data", LOG, *_bad_mapping(tmp)[0]], _bad_mapping(tmp)[1])),
    "unknown sensor": (lambda tmp: (["--data", LOG, "--faults", _faults(tmp, [{"sensor": "yaw", "kind": "bias",
                                     "start": 1, "magnitude": "1 deg/s"}])], ["faults.yaml[0].sensor", "yaw_rate"])),
    "start outside": (lambda tmp: (["--data", LOG, "--faults", _faults(tmp, [{"sensor": "ay", "kind": "bias",
                                    "start": "45 s", "magnitude": 1}])], ["faults.yaml[0].start", "outside the log",
                                                                          "track_log.csv"])),
    "not a list": (lambda tmp: (["--data", LOG, "--faults", _faults(tmp, {"sensor": "ay", "kind": "bias"})],
                                ["faults.yaml", "expected a list of faults"])),
    "bad unit": (lambda tmp: (["--data", LOG, "--faults", _faults(tmp, [{"sensor": "ay", "kind": "bias", "start": 1,
                                                                          "magnitude": "3 deg/s"}])],
                              ["faults.yaml[0].magnitude"])),
    "missing faults file": (lambda tmp: (["--data", LOG, "--faults", tmp / "none.yaml"], ["none.yaml", "not found"])),
    "diagnosis key": (lambda tmp: (["--data", LOG, "--diagnosis", _faults(tmp, {"threshold": 1}, "diag.yaml")],
                                   ["diag.yaml", "threshold", "did you mean 'thresholds'"])),
    "out holds input": (lambda tmp: (["--data", LOG, "--faults", _faults(tmp, []), "--force"], ["holds the input",
                                                                                               "faults.yaml"])),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_inputs_give_one_line_errors(tmp_path, cli, capsys, case):
    args, words = BAD[case](tmp_path)
    out = tmp_path if case == "out holds input" else tmp_path / "out"
    code, stdout, err = cli(["diagnose", "--vehicle", "sedan", *args, "--out", out], capsys)
    assert code == 2, (stdout, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("diagbench: error:"), err
    for w in words:
        assert w in lines[0], lines[0]
    assert not (tmp_path / "out").exists()


def test_out_is_refused_when_not_empty(tmp_path, cli, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("x")
    code, _, err = cli(["diagnose", "--vehicle", "sedan", "--data", LOG, "--out", tmp_path / "out"], capsys)
    assert code == 2 and "not empty" in err and (tmp_path / "out" / "keep.txt").is_file()
