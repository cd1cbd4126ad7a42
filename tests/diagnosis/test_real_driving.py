"""The robust filters on real driving: a steer zero offset estimated online, faults still found.

The log is made by the nonlinear sedan with a known steer-sensor zero error (the logged road-wheel
angle reads 0.5 deg more than the tyres see); the vehicle file does not know it.  The truth is the
generator's offset; the faults are injected at known times and sizes.
"""
from pathlib import Path

import numpy as np
import pytest

from diagbench.diagnosis.logs import diagnose_inputs, read_diagnosis_file
from diagbench.diagnosis.residuals import DECISIONS
from diagbench.measurements.inputs import model_inputs
from diagbench.measurements.loader import load_measurement
from diagbench.simulation.faults import parse_faults
from diagbench.validation.tracklog import make_track_log
from vehicle_models.params import load_vehicle

OFFSET = np.radians(0.5)


def _log(v, seed, folder):
    tl = make_track_log(v, "random_steer", duration=30, seed=seed, hidden={"steer_offset": {"offset": OFFSET}},
                        peak_ay=3.0)
    path, _ = tl.write(folder / f"offset{seed}.csv")
    return model_inputs(load_measurement(path, vehicle=v))


@pytest.fixture(scope="module")
def offset_log(tmp_path_factory):
    v = load_vehicle("sedan")
    return v, _log(v, 6, tmp_path_factory.mktemp("rd"))


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory, offset_log):
    """The sedan calibrated on another log of the car: its steer offset fitted, and the model error it leaves."""
    from diagbench.validation.fit import fit_parameters
    from diagbench.validation.model_error import with_model_error

    v, _ = offset_log
    cal = _log(v, 7, tmp_path_factory.mktemp("cal"))
    names = ["steer_offset.offset"]
    fr = fit_parameters(v, {"steer_offset": {"offset": 0.0}}, names, cal.t, cal.steer, cal.speed, cal.y,
                        segments=cal.segments)
    assert fr.effects_["steer_offset"]["offset"] == pytest.approx(OFFSET, abs=np.radians(0.05))
    return with_model_error(v.replace(effects=fr.effects_), cal, names, source="cal")


def _diagnose(v, inp, real, faults=()):
    diag = read_diagnosis_file(None, "robust")
    diag = type(diag)(**{**diag.__dict__, "robust": {**diag.robust, "real_driving": real}})
    return diagnose_inputs(v, inp, diag, parse_faults(list(faults), "faults"))


def _peak(res, names):
    seg = res.segments[0]
    r = seg.output.residuals
    return max(float(np.max((r.values[k][0] / r.limits[k][0])[seg.enabled])) for k in names)


def test_the_steer_offset_is_estimated_and_the_false_alarms_it_caused_go(offset_log):
    v, inp = offset_log
    off = _diagnose(v, inp, False)
    on = _diagnose(v, inp, True)
    est = on.bank.bias_estimates[0, :, :, 0]  # (T, observer): the steer-offset state
    last = est[-500:].mean(axis=0)
    assert last[0] == pytest.approx(OFFSET, abs=np.radians(0.12))  # the a_y observer
    assert last[1] == pytest.approx(OFFSET, abs=np.radians(0.12))  # the yaw-rate observer
    assert _peak(on, ("L1", "Y1")) < 0.5 * _peak(off, ("L1", "Y1"))  # the a_y and yaw-rate observers' pair


@pytest.mark.parametrize("fault, sensor, within", [
    ({"sensor": "yaw_rate", "kind": "bias", "start": "18 s", "magnitude": "5 deg/s"}, "yaw_rate", 0.2),
    ({"sensor": "ay", "kind": "bias", "start": "18 s", "magnitude": "1 m/s^2"}, "ay", 0.5),
    ({"sensor": "roll_rate", "kind": "bias", "start": "18 s", "magnitude": "3 deg/s"}, "roll_rate", 0.5),
])
def test_the_offset_state_does_not_mask_a_sensor_fault(offset_log, calibrated, fault, sensor, within):
    _, inp = offset_log
    res = _diagnose(calibrated, inp, True, [fault])
    seg = res.segments[0]
    dec = seg.output.residuals.decision[0]
    t_first = seg.t[np.flatnonzero(dec != 0)]
    assert t_first.size and t_first[0] >= 18.0 - 1e-9  # nothing before the fault
    assert t_first[0] - 18.0 <= within
    named = [DECISIONS[c] for c in dec[(seg.t >= t_first[0]) & (seg.t < t_first[0] + 1.0)] if c != 0]
    assert named[0] == sensor


def test_a_calibrated_vehicle_replaces_the_fixed_uncertainty_and_an_uncalibrated_one_is_warned(offset_log,
                                                                                               calibrated):
    v, inp = offset_log
    plain = _diagnose(v, inp, True)
    cal = _diagnose(calibrated, inp, True)
    assert plain.bank.uncertainty == {"cornering_stiffness_front": 0.03, "cornering_stiffness_rear": 0.03,
                                      "friction": 0.03, "izz": 0.03} and plain.bank.model_error is None
    assert cal.bank.model_error is calibrated.model_error and plain.bank.uncertainty_above is None
    # the parameter uncertainty acts only beyond the calibrated |a_y| (robust.beyond_calibration: widen)
    assert cal.bank.uncertainty == plain.bank.uncertainty
    assert cal.bank.uncertainty_above == calibrated.model_error.max_abs_ay
    assert any("no measured model_error" in w and "diagbench fit" in w for w in plain.warnings)
    assert not any("no measured model_error" in w for w in cal.warnings)
    # the limits follow the measured error: the limit of Y1 at a sample is k * sqrt(filter var + error^2 - R) + floor
    seg = cal.segments[0]
    rms, _, _ = calibrated.model_error.lookup("yaw_rate", np.abs(seg.output.estimates[0, :, 0, 0]), seg.speed)
    assert np.all(seg.output.std[0, :, 0, 1] >= np.sqrt(np.maximum(rms ** 2 - cal.bank.R[1], 0)) - 1e-12)


def test_steps_beyond_the_calibrated_a_y_are_not_judged_and_the_policy_is_a_setting(calibrated):
    from diagbench.diagnosis.calibration import BEYOND_HOLD, beyond_calibration

    base = read_diagnosis_file(None, "robust")
    top = calibrated.model_error.max_abs_ay
    ay = np.zeros(1000)
    ay[300:350] = top + 0.5
    assert beyond_calibration(calibrated, base, ay, 100.0) is None  # the default widens instead (in the filters)
    diag = type(base)(**{**base.__dict__, "robust": {**base.robust, "beyond_calibration": "suspend"}})
    off = beyond_calibration(calibrated, diag, ay, 100.0)
    assert np.flatnonzero(off).tolist() == list(range(300, 350 + int(BEYOND_HOLD * 100)))
    assert beyond_calibration(calibrated, diag, np.full(10, top - 0.1), 100.0) is None
    assert beyond_calibration(calibrated, read_diagnosis_file(None, "paper"), ay, 100.0) is None
    ext = type(diag)(**{**base.__dict__, "robust": {**base.robust, "beyond_calibration": "extrapolate"}})
    assert beyond_calibration(calibrated, ext, ay, 100.0) is None
    with pytest.raises(Exception, match="beyond_calibration: expected widen, suspend or extrapolate"):
        from diagbench.diagnosis.adaptive import read_robust

        read_robust({"beyond_calibration": "skip"})


def test_a_filter_chasing_a_grip_its_model_lacks_is_restarted_not_left_in_a_spin():
    """1.6 g read by the accelerometer of a car whose model has mu = 1: no slip angle reaches it."""
    from diagbench.diagnosis.methods import make_bank

    v = load_vehicle("sedan")
    diag = read_diagnosis_file(None, "robust")
    real = type(diag)(**{**diag.__dict__, "robust": {**diag.robust, "real_driving": True}})
    T = 600
    t = np.arange(T) * 0.01
    steer = np.where((t > 1.0) & (t < 4.0), np.radians(4.0), 0.0)[None]
    speed = np.full((1, T), 20.0)
    y = np.zeros((1, T, 3))
    y[0, :, 0] = np.where((t > 1.0) & (t < 4.0), 1.6 * 9.81, 0.0)  # then straight again
    bank = make_bank(v, real, (20.0, 20.0))
    est, std = bank.run(y, steer, speed)
    assert bank.restarts and all(o == 0 for _, o, _ in bank.restarts)  # the a_y observer, and only it
    # while its own sensor is out of its reach it judges no other sensor: its estimates' std is infinite
    d = bank.distrusted[0, :, 0]
    assert d[(t > 1.2) & (t < 3.9)].mean() > 0.5 and not d[t < 1.0].any()
    assert np.isinf(std[0, d, 0]).all() and np.isfinite(std[0, ~d, 0]).all()
    assert abs(est[0, -1, 0, 1]) < np.radians(2.0)  # its yaw-rate estimate is back near the truth (0) at the end
