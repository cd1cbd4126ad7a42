"""Safe parsing (issue 7): YAML aliases refused, size and nesting limits, one line, exit 2, fast.

Every YAML file the tool reads (scenario, vehicle, mapping) goes through
:func:`diagbench.core.schema.load_yaml`: a "billion laughs" bomb in a free-text field
fails at its first alias, before anything is expanded, with one line naming the
file and the line.
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

import pytest
import yaml

from diagbench.cli.main import main
from diagbench.core.errors import ConfigError, DataError
from diagbench.measurements import load_measurement
from diagbench.measurements import raw_table
from diagbench.measurements.mapping import read_mapping_file
from diagbench.simulation.scenario import load_scenario
from diagbench.core.schema import MAX_YAML_BYTES, MAX_YAML_DEPTH, load_yaml
from vehicle_models.params import load_vehicle, shipped_vehicles
from tests.paths import DATA, ROOT

SCEN = ROOT / "fault_scenarios" / "paper_yaw_rate_fault.yaml"


def bomb(levels: int = 9, key: str = "lol") -> str:
    """A billion-laughs YAML fragment: anchors a0..a8, each a list of 9 aliases of the previous one.

    Expanded, the last anchor holds 9**9 (387 million) strings: gigabytes of memory.
    """
    lines = [f"{key}0: &a0 ['lol', 'lol', 'lol', 'lol', 'lol', 'lol', 'lol', 'lol', 'lol']"]
    for i in range(1, levels):
        lines.append(f"{key}{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def scenario_text(**lines) -> str:
    d = yaml.safe_load(SCEN.read_text())
    d.update(lines)
    return yaml.safe_dump(d, sort_keys=False)


def check_cli(path: Path, capsys) -> str:
    """``diagbench check path``: exit 2 within a second; the one-line message (without the prefix)."""
    t0 = time.perf_counter()
    code = main(["check", str(path)])
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 2, err
    assert elapsed < 1.0, f"took {elapsed:.2f} s"
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("diagbench: error: "), err
    assert "Traceback" not in err
    return lines[0][len("diagbench: error: "):]


# ----------------------------------------------------------------------------- aliases
def test_alias_bomb_in_scenario_description(tmp_path, capsys):
    # the bomb's anchors hang off a free-text field: `description: &a8 *a7` after the anchors
    text = scenario_text().replace("description:", bomb(key="x_") + "description: *a8\nold_description:", 1)
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    msg = check_cli(path, capsys)
    assert msg.startswith(f"{path}: line ")
    assert "YAML aliases (*a0) are not allowed" in msg


def test_alias_bomb_inside_description_value(tmp_path, capsys):
    # the classic form: everything inside the description's own value
    inner = "".join(f"\n  - &b{i} [" + ", ".join([f"*b{i - 1}" if i else "'lol'"] * 9) + "]" for i in range(9))
    path = tmp_path / "bomb2.yaml"
    path.write_text(scenario_text().replace("description: ", "description:" + inner + "\nx_description: ", 1))
    msg = check_cli(path, capsys)
    assert "line 4:" in msg and "YAML aliases (*b0) are not allowed" in msg, msg


def test_alias_bomb_in_vehicle_file(tmp_path, capsys):
    car = tmp_path / "car.yaml"
    car.write_text(shipped_vehicles()["sedan"].read_text().replace("description:", bomb() + "description: *a8\n#", 1))
    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(vehicle="car.yaml"))
    msg = check_cli(path, capsys)
    assert msg.startswith(f"{car}: line ") and "YAML aliases (*a0) are not allowed" in msg, msg
    with pytest.raises(ConfigError, match=r"car.yaml: line \d+: YAML aliases \(\*a0\) are not allowed"):
        load_vehicle(car)


def test_alias_bomb_in_mapping_file(tmp_path):
    m = tmp_path / "m.yaml"
    m.write_text(bomb() + (DATA / "logger_mapping.yaml").read_text())
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        load_measurement(DATA / "logger.csv", m)
    assert time.perf_counter() - t0 < 1.0
    msg = str(info.value)
    assert msg == f"{m}: line 2: YAML aliases (*a0) are not allowed: write the value out in full"
    with pytest.raises(ConfigError, match="YAML aliases"):
        read_mapping_file(m)


def test_merge_key_is_an_alias_too(tmp_path, capsys):
    path = tmp_path / "merge.yaml"
    path.write_text(scenario_text().replace("maneuver:", "base: &m {kind: straight}\nmaneuver:\n  <<: *m\n  x:", 1))
    msg = check_cli(path, capsys)
    assert "line" in msg and "YAML aliases (*m) are not allowed" in msg, msg


def test_anchor_without_alias_is_harmless(tmp_path):
    path = tmp_path / "anchor.yaml"
    path.write_text(SCEN.read_text().replace("name: paper_yaw_rate_fault", "name: &n paper_yaw_rate_fault"))
    assert load_scenario(path).name == "paper_yaw_rate_fault"


# ----------------------------------------------------------------------------- size, nesting, characters
def test_too_large_scenario_file(tmp_path, capsys):
    path = tmp_path / "big.yaml"
    path.write_text(scenario_text(description="x" * (MAX_YAML_BYTES + 10)))
    size = path.stat().st_size
    msg = check_cli(path, capsys)
    assert msg == (f"{path}: scenario file is {size} bytes, larger than the 1 MiB ({MAX_YAML_BYTES} bytes) "
                   "limit for YAML files")


def test_too_large_vehicle_and_mapping_files(tmp_path):
    car = tmp_path / "car.yaml"
    car.write_text(shipped_vehicles()["sedan"].read_text() + "#" * MAX_YAML_BYTES + "\n")
    with pytest.raises(ConfigError, match=r"car.yaml: vehicle file is \d+ bytes, larger than the 1 MiB"):
        load_vehicle(car)
    m = tmp_path / "m.yaml"
    m.write_text("#" * (MAX_YAML_BYTES + 1))
    with pytest.raises(ConfigError, match=r"m.yaml: mapping file is \d+ bytes, larger than the 1 MiB"):
        read_mapping_file(m)


def test_file_at_the_limit_is_read(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("a: 1\n" + "#" * (MAX_YAML_BYTES - 6) + "\n")
    assert path.stat().st_size == MAX_YAML_BYTES
    assert load_yaml(path) == {"a": 1}


def test_deep_nesting(tmp_path, capsys):
    path = tmp_path / "deep.yaml"
    path.write_text(scenario_text().replace("description:", "x: " + "[" * 200_000 + "]" * 200_000 + "\nd:", 1))
    msg = check_cli(path, capsys)
    assert msg.endswith(f"nested deeper than {MAX_YAML_DEPTH} levels of mappings and lists"), msg
    assert "line 2" in msg


@pytest.mark.parametrize("text, expected", [
    ("a: 1\nb: \x00\n", r"line 2 is not valid YAML \(character #x0000 is not allowed\)"),
    ("a: [1,\n", r"line 2 is not valid YAML \(expected the node content, but found '<stream end>'\)"),
    ("a: !!python/object:os.system x\n", r"line 1 is not valid YAML \(could not determine a constructor"),
    ("? [1]\n: 2\n", r"line 1 is not valid YAML \(found unhashable key\)"),
    ("- 1\n", r"expected a mapping of keys at the top level, got list"),
])
def test_malformed_yaml_one_line(tmp_path, text, expected):
    path = tmp_path / "x.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=expected) as info:
        load_yaml(path)
    assert len(str(info.value).splitlines()) == 1 and str(info.value).startswith(str(path))


def test_integer_too_large_for_a_float(tmp_path, capsys):
    car = tmp_path / "car.yaml"
    car.write_text(shipped_vehicles()["sedan"].read_text().replace("mass: 1650", "mass: 1" + "0" * 400, 1))
    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(vehicle="car.yaml"))
    assert check_cli(path, capsys) == f"{car}.mass: value must be finite, got an integer of 401 digits"


def test_unit_with_a_line_break_one_line(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(plant={"rate": "1000 H\u2028z"}))
    msg = check_cli(path, capsys)
    assert msg.startswith(f"{path}.plant.rate: cannot read '1000 H\\u2028z' as a number with a unit"), msg


def test_unknown_key_with_a_line_break_one_line(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(**{"na\nme": 1}))
    with pytest.raises(ConfigError, match=r"s.yaml: unknown key 'na\\nme'") as info:
        load_scenario(path)
    assert len(str(info.value).splitlines()) == 1


def test_mapping_unit_and_column_checks(tmp_path):
    m = tmp_path / "m.yaml"
    for body, expected in [
        ("columns: {ay: {column: ay, unit: [g]}}", r"m.yaml.columns.ay.unit: expected a unit such as 'deg/s'"),
        ("columns: {ay: {column: ay, unit: furlong}}", r"m.yaml.columns.ay.unit: unknown unit 'furlong'"),
        ('columns: {ay: {column: ay, unit: "g\\a"}}', r"m.yaml.columns.ay.unit: unknown unit 'g\\x07'"),
        ('columns: {ay: {column: "a\\ny"}}', r"m.yaml.columns.ay.column: 'a\\ny' holds a control character"),
        ("columns: {ay: {column: ay, offset: 1" + "0" * 400 + "}}", r"m.yaml.columns.ay.offset: expected a number"),
        ("columns: {ay: {column: ay, scale: 1" + "0" * 400 + "}}", r"m.yaml.columns.ay.scale: must be a finite"),
    ]:
        m.write_text(body + "\n")
        with pytest.raises(ConfigError, match=expected):
            read_mapping_file(m)


def test_measurement_option_integer_too_large():
    with pytest.raises(ConfigError, match=r"^start: expected a finite number of seconds"):
        load_measurement(DATA / "canonical.csv", start=10 ** 400)


def test_measurement_file_size_limit(tmp_path, monkeypatch):
    path = tmp_path / "log.csv"
    shutil.copy(DATA / "canonical.csv", path)
    monkeypatch.setattr(raw_table, "MAX_MEASUREMENT_BYTES", 1000)
    with pytest.raises(DataError, match=r"log.csv: measurement file is \d+ bytes, larger than the 1000 bytes limit"):
        load_measurement(path)
    assert raw_table.MAX_MEASUREMENT_BYTES == 1000


def test_measurement_size_limit_is_2_gib(tmp_path):
    path = tmp_path / "huge.csv"
    with open(path, "wb") as f:  # sparse: takes no disk space
        f.truncate(2 * 2**30 + 1)
    t0 = time.perf_counter()
    with pytest.raises(DataError, match=r"huge.csv: measurement file is 2 GiB, larger than the 2 GiB limit; "
                                        r"cut it"):
        load_measurement(path)
    assert time.perf_counter() - t0 < 1.0


# ----------------------------------------------------------------------------- a key given twice (issue 17)
def _cli_error(args, capsys) -> str:
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("diagbench: error: "), err
    return lines[0][len("diagbench: error: "):]


def _twice(path: Path, line: int, first: int, key: str) -> str:
    return (f"{path}: line {line}: key '{key}' is given twice in the same mapping (first on line {first}): give "
            "each key once (YAML would keep only the last value)")


def test_duplicate_key_in_scenario_top_level(tmp_path, capsys):
    """`duration: 8 s` then `duration: 80 s`: the last one used to win silently."""
    path = tmp_path / "s.yaml"
    text = SCEN.read_text()
    path.write_text(text.replace("duration: 8 s\n", "duration: 8 s\nduration: 80 s\n", 1))
    line = text[:text.index("duration: 8 s")].count("\n") + 1
    assert check_cli(path, capsys) == _twice(path, line + 1, line, "duration")


def test_duplicate_key_in_nested_maneuver(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    text = SCEN.read_text()
    path.write_text(text.replace("  speed: 85 km/h\n", "  speed: 85 km/h\n  speed: 120 km/h\n", 1))
    line = text[:text.index("  speed: 85 km/h")].count("\n") + 1
    assert check_cli(path, capsys) == _twice(path, line + 1, line, "speed")


def test_duplicate_key_in_vehicle_file(tmp_path, capsys):
    car = tmp_path / "car.yaml"
    text = shipped_vehicles()["sedan"].read_text()
    assert "\nmass: " in text
    car.write_text(text.replace("\nmass: ", "\nmass: 900\nmass: ", 1))
    line = text[:text.index("\nmass: ")].count("\n") + 2
    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(vehicle="car.yaml"))
    assert check_cli(path, capsys) == _twice(car, line + 1, line, "mass")
    msg = _cli_error(["compare", "--vehicle", car, "--data", DATA / "canonical.csv", "--out", tmp_path / "o"], capsys)
    assert msg == _twice(car, line + 1, line, "mass")


def test_duplicate_key_in_mapping_file(tmp_path, capsys):
    m = tmp_path / "m.yaml"
    m.write_text("format: csv\ndelimiter: \";\"\ndecimal: \",\"\nsteering_ratio: 15.5\n"
                 "time: {column: Timestamp, unit: ms}\ncolumns:\n  speed: VehSpd\n  steering_wheel: SWA\n"
                 "  ay: LatAccel\n  yaw_rate: {column: YawRate, unit: deg/s, sign: -1, sign: 1}\n"
                 "  roll_rate: RollRate\n")
    msg = _cli_error(["compare", "--vehicle", "sedan", "--data", DATA / "logger.csv", "--mapping", m,
                      "--out", tmp_path / "o"], capsys)
    assert msg == _twice(m, 10, 10, "sign")
    with pytest.raises(ConfigError, match="key 'sign' is given twice"):
        read_mapping_file(m)


def test_duplicate_key_in_faults_and_study_files(tmp_path, capsys):
    from diagbench.diagnosis.logs import read_faults_file
    from diagbench.studies import load_study

    faults = tmp_path / "faults.yaml"
    faults.write_text("- sensor: yaw_rate\n  kind: bias\n  start: 3 s\n  magnitude: 2 deg/s\n  start: 5 s\n")
    with pytest.raises(ConfigError) as info:
        read_faults_file(faults)
    assert str(info.value) == _twice(faults, 5, 3, "start")
    msg = _cli_error(["diagnose", "--vehicle", "sedan", "--data", DATA / "canonical.csv", "--faults", faults,
                      "--out", tmp_path / "o"], capsys)
    assert msg == _twice(faults, 5, 3, "start")
    study = tmp_path / "study.yaml"
    text = (ROOT / "fault_scenarios" / "study_threshold_tuning.yaml").read_text()
    shutil.copy(ROOT / "fault_scenarios" / "paper_dlc_85kmh.yaml", tmp_path / "paper_dlc_85kmh.yaml")
    study.write_text(text.replace("runs: 24000\n", "runs: 24000\nruns: 10\n", 1))
    line = text[:text.index("runs: 24000")].count("\n") + 1
    with pytest.raises(ConfigError) as info:
        load_study(study)
    assert str(info.value) == _twice(study, line + 1, line, "runs")
    assert check_cli(study, capsys) == _twice(study, line + 1, line, "runs")


def test_same_key_in_different_mappings_is_fine(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("a: {unit: g}\nb: {unit: g}\nc: [{x: 1}, {x: 2}]\n")
    assert load_yaml(path) == {"a": {"unit": "g"}, "b": {"unit": "g"}, "c": [{"x": 1}, {"x": 2}]}
