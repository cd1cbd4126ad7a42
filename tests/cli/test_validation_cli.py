"""compare / fit / explain on the command line: outputs, the error falling, and every bad-input path."""
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from diagbench.cli.main import main
from diagbench.validation.synth import make_measurement
from vehicle_models.params import load_vehicle
from tests.paths import ROOT



@pytest.fixture(scope="module")
def log(tmp_path_factory):
    d = make_measurement(load_vehicle("sedan"), {"steering_dead_time": {"dead_time": 0.08}}, duration=15.0, seed=21)
    p = tmp_path_factory.mktemp("data") / "log.csv"
    d.to_csv(p)
    return p


def cli(args, capsys):
    code = main([str(a) for a in args])
    o = capsys.readouterr()
    return code, o.out, o.err


def test_compare_outputs_contract(tmp_path, log, capsys):
    code, out, err = cli(["compare", "--vehicle", "sedan", "--data", log, "--out", tmp_path / "c"], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "c" / "compare.json").read_text())
    for k in ("ay", "yaw_rate", "roll_rate"):
        assert set(doc["signals"][k]) >= {"fit_percent", "nrmse", "rmse", "max_abs_error", "bias", "lag"}
        s = doc["signals"][k]
        assert s["fit_percent"] == pytest.approx(100 * (1 - s["nrmse"]))
        assert set(doc["where_it_fails"][k]) >= {"intervals", "by_operating_point", "by_band"}
        assert "band99" in doc["residual_analysis"][k]
    assert doc["overall_nrmse"] == pytest.approx(np.mean([doc["signals"][k]["nrmse"] for k in ("ay", "yaw_rate", "roll_rate")]))
    # the model leads the measurement by the hidden dead time
    assert doc["signals"]["yaw_rate"]["lag"] == pytest.approx(-0.08, abs=0.02)
    for f in ("report.md", "fig_overlay.png", "fig_error.png", "fig_correlation.png", "fig_binned.png"):
        assert (tmp_path / "c" / f).is_file()


def test_explain_then_compare_baseline_shows_the_error_fall(tmp_path, log, capsys):
    code, out, err = cli(["explain", "--vehicle", "sedan", "--data", log, "--out", tmp_path / "e"], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "e" / "explain.json").read_text())
    assert doc["verdict"] == "steering_dead_time"
    assert set(doc["ranking"][0]) >= {"effect", "params", "overall_nrmse", "error_reduction", "significant", "evidence"}
    ext = yaml.safe_load((tmp_path / "e" / "vehicle_extended.yaml").read_text())
    assert ext["effects"]["steering_dead_time"]["dead_time"] == pytest.approx(0.08, rel=0.2)
    assert "step 0" in out and "step 1" in out
    code, out, err = cli(["compare", "--vehicle", tmp_path / "e" / "vehicle_extended.yaml", "--baseline", "sedan",
                          "--data", log, "--out", tmp_path / "c2"], capsys)
    assert code == 0, err
    c2 = json.loads((tmp_path / "c2" / "compare.json").read_text())
    assert c2["overall_nrmse"] < 0.5 * c2["baseline"]["overall_nrmse"]
    assert "Side by side" in (tmp_path / "c2" / "report.md").read_text()


def test_fit_outputs(tmp_path, log, capsys):
    v = load_vehicle("sedan").to_dict()
    v["effects"] = {"steering_dead_time": {"dead_time": 0.0}}
    (tmp_path / "car.yaml").write_text(yaml.safe_dump(v))
    code, out, err = cli(["fit", "--vehicle", tmp_path / "car.yaml", "--data", log, "--params",
                          "steering_dead_time.dead_time", "--out", tmp_path / "f"], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "f" / "fit.json").read_text())
    p = doc["parameters"]["steering_dead_time.dead_time"]
    assert p["value"] == pytest.approx(0.08, rel=0.05) and p["std_error"] > 0
    assert doc["overall_nrmse_after"] < doc["overall_nrmse_before"]
    fitted = yaml.safe_load((tmp_path / "f" / "vehicle_fitted.yaml").read_text())
    assert fitted["effects"]["steering_dead_time"]["dead_time"] == pytest.approx(p["value"], rel=1e-6)


def _bad_csv(tmp_path, text):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    return p


@pytest.mark.parametrize("case", ["missing data", "missing column", "deg/s as rad/s",
                                  "standstill", "too short", "bad mapping", "missing vehicle", "duplicate params",
                                  "bad params", "bad effect param", "bad tolerance", "bad steps", "missing baseline"])
def test_validation_bad_inputs(tmp_path, log, capsys, case):
    hdr = "time,speed,steer,ay,yaw_rate,roll_rate\n"
    rows = [f"{0.01 * i:.2f},20,0.01,0.5,0.02,0.001\n" for i in range(300)]
    args = ["compare", "--vehicle", "sedan", "--data", log, "--out", tmp_path / "o"]
    want = {
        "missing data": r"not found",
        "missing column": r"roll_rate",
        "deg/s as rad/s": r"deg/s",
        "standstill": r"speed",
        "too short": r"no segment .* at least .* 2 s",
        "duplicate params": r"--params: izz given more than once",
        "bad mapping": r"mapping|unknown key",
        "missing vehicle": r"vehicle file not found",
        "bad params": r"not a fittable vehicle parameter",
        "bad effect param": r"has no effect 'steering_lag'",
        "bad tolerance": r"--tolerance",
        "bad steps": r"--steps",
        "missing baseline": r"vehicle file not found",
    }[case]
    if case == "missing data":
        args[4] = tmp_path / "none.csv"
    elif case == "missing column":
        args[4] = _bad_csv(tmp_path, "time,speed,steer,ay,yaw_rate\n" + "".join(r.rsplit(",", 1)[0] + "\n" for r in rows))
    elif case == "deg/s as rad/s":
        args[4] = _bad_csv(tmp_path, hdr + "".join(r.replace(",0.02,", ",40,") for r in rows))
    elif case == "standstill":
        args[4] = _bad_csv(tmp_path, hdr + "".join(r.replace(",20,", ",0.5,") for r in rows))
    elif case == "too short":  # gaps every second leave no piece of uniform sampling as long as min_segment
        args[4] = _bad_csv(tmp_path, hdr + "".join(r for i, r in enumerate(rows) if i % 100 != 50))
    elif case == "duplicate params":
        args = ["fit", "--vehicle", "sedan", "--data", log, "--out", tmp_path / "o", "--params", "izz,izz"]
    elif case == "bad mapping":
        m = tmp_path / "map.yaml"
        m.write_text("colums: {}\n")
        args += ["--mapping", m]
    elif case == "missing vehicle":
        args[2] = tmp_path / "nocar.yaml"
    elif case == "bad params":
        args = ["fit", "--vehicle", "sedan", "--data", log, "--out", tmp_path / "o", "--params", "cornering_stifness"]
    elif case == "bad effect param":
        args = ["fit", "--vehicle", "sedan", "--data", log, "--out", tmp_path / "o", "--params",
                "steering_lag.time_constant"]
    elif case == "bad tolerance":
        args += ["--tolerance", "ay=3 deg"]
    elif case == "bad steps":
        args = ["explain", "--vehicle", "sedan", "--data", log, "--out", tmp_path / "o", "--steps", "0"]
    elif case == "missing baseline":
        args += ["--baseline", tmp_path / "nobase.yaml"]
    code, out, err = cli(args, capsys)
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("diagbench: error:"), err
    assert re.search(want, lines[0]), lines[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("data, mapping", [("run.vbo", ROOT / "examples" / "mappings" / "vbox.yaml"),
                                           ("logger.csv", ROOT / "tests" / "data" / "logger_mapping.yaml")])
def test_compare_real_log_formats_through_a_mapping(tmp_path, capsys, data, mapping):
    """A VBOX .vbo file and a European logger CSV load unedited; the model they were made with fits them."""
    code, out, err = cli(["compare", "--vehicle", "sedan", "--data", ROOT / "tests" / "data" / data,
                          "--mapping", mapping, "--out", tmp_path / "c"], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "c" / "compare.json").read_text())
    # the test logs come from the sedan's linear model plus noise: the fit is good on every signal
    assert all(doc["signals"][k]["fit_percent"] > 80 for k in ("ay", "yaw_rate", "roll_rate"))
