"""Nothing the user gave is lost: --out validated before any work, new or --force, never holding an input; Ctrl-C."""
import shutil
from pathlib import Path

import pytest
import yaml

from diagbench.cli.main import main
from tests.paths import ROOT

LOG = ROOT / "examples" / "track_log.csv"


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture()
def scenario(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({"name": "s", "vehicle": "sedan", "duration": "1 s",
                                 "maneuver": {"kind": "straight", "speed": "20 m/s"}}))
    return p


@pytest.mark.parametrize("out, match", [("", "give an output folder"), ("afile.txt/sub", "is a file"),
                                        ("/proc/x", "not writable")])
def test_bad_out_is_refused_before_any_work(tmp_path, capsys, scenario, monkeypatch, out, match):
    import diagbench.simulation.pipeline as batch

    (tmp_path / "afile.txt").write_text("mine")
    monkeypatch.chdir(tmp_path)
    called = []
    monkeypatch.setattr(batch, "simulate_plant", lambda *a, **k: called.append(1))
    code, _, err = run(["run", scenario, "--out", out], capsys)
    assert code == 2 and match in err and len(err.strip().splitlines()) == 1, err
    assert not called  # refused before any simulation
    assert (tmp_path / "afile.txt").read_text() == "mine"


def test_non_empty_out_is_kept_unless_force_and_force_replaces_it_whole(tmp_path, capsys, scenario):
    out = tmp_path / "o"
    out.mkdir()
    (out / "report.md").write_text("my own notes")
    (out / "stale.png").write_text("old")
    code, _, err = run(["run", scenario, "--out", out], capsys)
    assert code == 2 and "not empty" in err and "--force" in err
    assert (out / "report.md").read_text() == "my own notes"
    # a folder diagbench did not write is never replaced, even with --force
    code, _, err = run(["run", scenario, "--out", out, "--force"], capsys)
    assert code == 2 and "not written by diagbench" in err, err
    assert (out / "report.md").read_text() == "my own notes" and (out / "stale.png").exists()
    # one diagbench wrote is replaced whole
    mine = tmp_path / "mine"
    assert run(["run", scenario, "--out", mine], capsys)[0] == 0
    (mine / "stale.png").write_text("old")
    code, _, err = run(["run", scenario, "--out", mine, "--force"], capsys)
    assert code == 0, err
    assert not (mine / "stale.png").exists()  # replaced whole: nothing of the older content stays
    assert (mine / "summary.json").exists() and (mine / ".diagbench-output").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".diagbench")]


def test_an_input_inside_out_is_never_replaced(tmp_path, capsys):
    out = tmp_path / "fit"
    out.mkdir()
    veh = out / "vehicle_fitted.yaml"
    shutil.copy(ROOT / "vehicle_models" / "vehicles" / "sedan.yaml", veh)
    before = veh.read_text()
    for extra in ([], ["--force"]):
        code, _, err = run(["fit", "--vehicle", veh, "--data", LOG, "--params", "izz", "--out", out, *extra], capsys)
        assert code == 2 and "holds the input" in err, err
        assert veh.read_text() == before


def test_ctrl_c_is_one_line_and_exit_130(tmp_path, capsys, scenario, monkeypatch):
    import diagbench.simulation.pipeline as batch

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(batch, "simulate_plant", interrupted)
    out = tmp_path / "o"
    code, _, err = run(["run", scenario, "--out", out], capsys)
    assert code == 130 and err.strip() == "diagbench: interrupted; nothing written"
    assert not out.exists()


def test_check_refuses_what_run_would_refuse(tmp_path, capsys):
    p = tmp_path / "slow.yaml"
    p.write_text(yaml.safe_dump({"name": "fast", "vehicle": "sedan",
                                 "maneuver": {"kind": "double_lane_change", "speed": "80 km/h"},
                                 "diagnosis": {"poles": {"ay": [-1e5, -2e5, -3e5, -4e5]}}}))
    code, _, err = run(["check", p], capsys)
    assert code == 2 and "too fast for dt" in err and len(err.strip().splitlines()) == 1, err
    ok = ROOT / "fault_scenarios" / "paper_dlc_85kmh.yaml"
    code, out, err = run(["check", ok], capsys)
    assert code == 0 and "observers designed for" in out
