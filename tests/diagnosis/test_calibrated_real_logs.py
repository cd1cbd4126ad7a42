"""The calibrated diagnosis end to end on realistic logs of an independent simulator, as a user runs it.

The car (``tests/refsim``, no project code) is 10-15 % off its datasheet in every parameter, its
steer sensor reads 0.3-0.6 deg off, its IMU vibrates more with |a_y|, the road has a crown and a
bank segment, and the car accelerates and brakes through the manoeuvres; the logs start in motion.
The user has the datasheet file, a calibration log (a slalom growing to 0.9 g) and a test log of
the same car (random steer to 1-5 m/s^2 on another road): ``fit`` on the first, ``diagnose
--method robust`` on the second, fault-free and with biases injected at a known time.
"""
import json

import pytest
import yaml

import diagbench.cli.main as cli_module

START = 15.0


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    from tests.refsim.logs import write_csv
    from tests.refsim.realistic import realistic_pair

    d = tmp_path_factory.mktemp("realistic")
    pair = realistic_pair("sedan", 2, tests=("calibration",), calibration="slalom")
    data = yaml.safe_load(pair["datasheet_yaml"])
    data["effects"] = {"steer_offset": {"offset": 0.0}}  # to be fitted: the datasheet knows no offset
    (d / "datasheet.yaml").write_text(yaml.safe_dump(data), encoding="utf-8")
    write_csv(pair["calibration"], d / "slalom.csv")
    write_csv(pair["tests"]["calibration"], d / "test.csv")
    code = cli_module.main(["fit", "--vehicle", str(d / "datasheet.yaml"), "--data", str(d / "slalom.csv"),
                            "--params", "cornering_stiffness_front,cornering_stiffness_rear,izz,steer_offset.offset",
                            "--out", str(d / "fit")])
    assert code == 0
    return d, pair


def _diagnose(d, vehicle, out, fault=None):
    args = ["diagnose", "--vehicle", str(vehicle), "--data", str(d / "test.csv"), "--method", "robust",
            "--out", str(d / out)]
    if fault:
        (d / f"{out}.yaml").write_text(yaml.safe_dump([fault]), encoding="utf-8")
        args += ["--faults", str(d / f"{out}.yaml")]
    assert cli_module.main(args) == 0
    return json.loads((d / out / "summary.json").read_text())


def test_the_fitted_vehicle_carries_its_model_error_and_the_steer_offset(car):
    d, pair = car
    v = yaml.safe_load((d / "fit" / "vehicle_fitted.yaml").read_text())
    true = pair["true_params"]["sensors"]["steer_offset"]
    assert v["effects"]["steer_offset"]["offset"] == pytest.approx(true, abs=0.002)  # rad road wheel
    bands = [c for c in v["model_error"]["cells"] if c["speed"] is None]
    assert bands[-1]["abs_ay"][0] >= 6.0  # the slalom reached the limit regime


def test_calibrated_no_false_alarm_and_every_bias_found_and_isolated(car):
    d, _ = car
    vf = d / "fit" / "vehicle_fitted.yaml"
    free = _diagnose(d, vf, "free")
    assert free["false_alarm"] is False and not free["alarms"]
    assert not any("no measured model_error" in w for w in free["warnings"])
    for sensor, mag, within in (("yaw_rate", "5 deg/s", 0.5), ("roll_rate", "3 deg/s", 0.6), ("ay", "1 m/s^2", 0.5)):
        s = _diagnose(d, vf, f"bias_{sensor}", {"sensor": sensor, "kind": "bias", "start": f"{START} s",
                                                 "magnitude": mag})
        assert s["false_alarm"] is False, sensor
        assert s["detection_delay"] is not None and s["detection_delay"] <= within, (sensor, s["detection_delay"])
        assert s["isolated_sensor"] == sensor


def test_uncalibrated_the_warning_and_false_alarms(car):
    d, _ = car
    s = _diagnose(d, d / "datasheet.yaml", "datasheet")
    assert any("no measured model_error" in w for w in s["warnings"])
    assert s["false_alarm"] is True  # the datasheet's 10-15 % errors and the steer offset cross its limits
