"""Fault kinds against their analytic expressions, timing to the sample, units, bad inputs."""
import math

import numpy as np
import pytest

from diagbench.core.errors import ConfigError, UnitError
from diagbench.simulation.faults import (FAULT_KINDS, Fault, apply_faults, fault_active_mask, fault_from_config,
                              parse_faults)

FS = 100.0
T_END = 10.0
t = np.arange(int(T_END * FS) + 1) / FS  # 0.00 .. 10.00 s, 1001 samples


def signal(n=3):
    """A smooth non-trivial signal, different per run."""
    return np.stack([0.1 * (i + 1) * np.sin(1.3 * t + i) for i in range(n)])


def one(cfg):
    (f,) = parse_faults([cfg], "sc.yaml:faults")
    return f


def rngs(n, seed=7):
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


# -------------------------------------------------------------- analytic effects
def test_bias_is_a_step():
    y = signal()
    f = one({"sensor": "yaw_rate", "kind": "bias", "start": "3 s", "end": "5 s", "magnitude": "12 deg/s"})
    out = f.apply(t, y)
    win = (t >= 3.0 - 1e-12) & (t < 5.0 - 1e-12)
    np.testing.assert_allclose(out[:, win], y[:, win] + math.radians(12), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out[:, ~win], y[:, ~win])


def test_drift_is_a_ramp_from_start():
    y = signal()
    f = one({"sensor": "roll_rate", "kind": "drift", "start": 2.5, "magnitude": "0.5 deg/s/s"})
    out = f.apply(t, y)
    rate = math.radians(0.5)
    expected = y + np.where(t >= 2.5, rate * (t - 2.5), 0.0)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-15)
    # after 4 s of drift the error is 2 deg/s
    k = int(round(6.5 * FS))
    assert out[0, k] - y[0, k] == pytest.approx(math.radians(2.0), abs=1e-12)


def test_drift_on_ay_in_m_per_s3():
    y = signal(1)
    f = one({"sensor": "ay", "kind": "drift", "start": 1, "end": 4, "magnitude": "0.2 m/s^3"})
    out = f.apply(t, y)
    k = int(round(3.99 * FS))
    assert out[0, k] - y[0, k] == pytest.approx(0.2 * 2.99, abs=1e-12)
    assert out[0, 400] == y[0, 400]  # t = 4.00 s: ended


def test_stuck_freezes_at_the_start_sample():
    y = signal()
    f = one({"sensor": "yaw_rate", "kind": "stuck", "start": 3.0, "end": 6.0})
    out = f.apply(t, y)
    np.testing.assert_array_equal(out[:, 300:600], np.repeat(y[:, 300:301], 300, axis=1))
    np.testing.assert_array_equal(out[:, :300], y[:, :300])
    np.testing.assert_array_equal(out[:, 600:], y[:, 600:])


def test_stuck_at_magnitude():
    f = one({"sensor": "ay", "kind": "stuck", "start": 1.0, "magnitude": "0.5 g"})
    out = f.apply(t, signal())
    assert np.all(out[:, 100:] == pytest.approx(0.5 * 9.80665))


def test_scale_multiplies():
    y = signal()
    for m, expect in ((1.3, 1.3), ("130 %", 1.3), (-1, -1.0)):
        f = one({"sensor": "ay", "kind": "scale", "start": 0, "magnitude": m})
        np.testing.assert_allclose(f.apply(t, y), y * expect, rtol=1e-15, atol=0)


def test_noise_fault_statistics_and_window():
    n = 4
    y = np.zeros((n, t.size))
    f = one({"sensor": "yaw_rate", "kind": "noise", "start": 2, "end": 9, "magnitude": "1 deg/s"})
    out = f.apply(t, y, rngs(n))
    win = f.active(t)
    np.testing.assert_array_equal(out[:, ~win], 0.0)
    e = out[:, win].ravel()
    sigma = math.radians(1.0)
    # 2800 samples: sample std within ~3 % of sigma, mean within a few sigma/sqrt(N)
    assert np.std(e) == pytest.approx(sigma, rel=0.05)
    assert abs(np.mean(e)) < 4 * sigma / math.sqrt(e.size)
    # white: lag-1 autocorrelation near 0
    r1 = np.mean([np.corrcoef(out[i, win][:-1], out[i, win][1:])[0, 1] for i in range(n)])
    assert abs(r1) < 0.06


def test_noise_fault_deterministic_and_batch_independent():
    f = one({"sensor": "ay", "kind": "noise", "start": 1, "magnitude": "0.3 m/s^2"})
    a = f.apply(t, np.zeros((5, t.size)), rngs(5))
    b = f.apply(t, np.zeros((5, t.size)), rngs(5))
    c = f.apply(t, np.zeros((2, t.size)), rngs(2))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[:2], c)
    assert not np.array_equal(a[0], a[1])
    with pytest.raises(ValueError, match="one generator per run"):
        f.apply(t, np.zeros((2, t.size)), None)


def test_dropout_reads_substitute():
    y = signal()
    out = one({"sensor": "roll_rate", "kind": "dropout", "start": 4, "end": 4.5}).apply(t, y)
    np.testing.assert_array_equal(out[:, 400:450], 0.0)
    np.testing.assert_array_equal(out[:, 450:], y[:, 450:])
    out = one({"sensor": "roll_rate", "kind": "dropout", "start": 4, "magnitude": "-5 deg/s"}).apply(t, y)
    np.testing.assert_allclose(out[:, 400:], math.radians(-5))


# -------------------------------------------------------------------- timing
@pytest.mark.parametrize("grid", ["exact", "k_times_dt", "cumsum"])
def test_fault_at_3s_is_visible_at_sample_3_00(grid):
    n = 301 + 300
    if grid == "exact":
        tt = np.arange(n) / 100.0
    elif grid == "k_times_dt":
        tt = np.arange(n) * 0.01
    else:  # accumulated floating point error
        tt = np.concatenate([[0.0], np.cumsum(np.full(n - 1, 0.01))])
    f = one({"sensor": "yaw_rate", "kind": "bias", "start": "3 s", "end": "5 s", "magnitude": 1.0})
    mask = f.active(tt)
    assert not mask[299] and mask[300]     # 2.99 s not yet, 3.00 s faulty
    assert mask[499] and not mask[500]     # 4.99 s faulty, 5.00 s healthy again
    assert mask.sum() == 200
    out = f.apply(tt, np.zeros((1, n)))
    assert out[0, 299] == 0.0 and out[0, 300] == 1.0


def test_ms_start_and_fault_after_the_end():
    f = one({"sensor": "ay", "kind": "bias", "start": "2530 ms", "magnitude": 1})
    assert np.flatnonzero(f.active(t))[0] == 253
    late = one({"sensor": "ay", "kind": "stuck", "start": 20})
    y = signal()
    np.testing.assert_array_equal(late.apply(t, y), y)


def test_active_mask_union():
    fs = parse_faults([
        {"sensor": "ay", "kind": "bias", "start": 1, "end": 2, "magnitude": 1},
        {"sensor": "yaw_rate", "kind": "bias", "start": 5, "end": 6, "magnitude": 1},
    ])
    m = fault_active_mask(fs, t)
    expected = ((t >= 1 - 1e-12) & (t < 2 - 1e-12)) | ((t >= 5 - 1e-12) & (t < 6 - 1e-12))
    np.testing.assert_array_equal(m, expected)
    np.testing.assert_array_equal(fault_active_mask(fs, t, sensor="ay"), (t >= 1 - 1e-12) & (t < 2 - 1e-12))
    assert not fault_active_mask([], t).any()


# ------------------------------------------------------------ apply_faults
def test_apply_faults_in_list_order_and_inputs_untouched():
    y = {"ay": signal(), "yaw_rate": signal() * 2, "roll_rate": signal() * 3}
    keep = {k: v.copy() for k, v in y.items()}
    bias = {"sensor": "ay", "kind": "bias", "start": 0, "magnitude": 0.5}
    scale = {"sensor": "ay", "kind": "scale", "start": 0, "magnitude": 2.0}
    a = apply_faults(parse_faults([bias, scale]), t, y)
    b = apply_faults(parse_faults([scale, bias]), t, y)
    np.testing.assert_allclose(a["ay"], (y["ay"] + 0.5) * 2.0, atol=1e-15)
    np.testing.assert_allclose(b["ay"], y["ay"] * 2.0 + 0.5, atol=1e-15)
    for k in y:
        np.testing.assert_array_equal(y[k], keep[k])
    assert a["yaw_rate"] is y["yaw_rate"]  # unfaulted signals pass through
    with pytest.raises(ConfigError, match="no such measured signal"):
        apply_faults(parse_faults([bias]), t, {"yaw_rate": y["yaw_rate"]})


@pytest.mark.parametrize("kind", sorted(FAULT_KINDS))
def test_registry_contract(kind):
    """Every kind: round trip, no effect outside its window, input untouched, new array."""
    cls = FAULT_KINDS[kind]
    assert issubclass(cls, Fault) and cls.kind == kind
    mag = {"scale": 1.5}.get(kind, 0.3)
    f = one({"sensor": "yaw_rate", "kind": kind, "start": 2, "end": 7, "magnitude": mag})
    d = f.to_dict()
    assert d == {"sensor": "yaw_rate", "kind": kind, "start": 2.0, "end": 7.0, "magnitude": mag}
    assert fault_from_config(d, "x") == f
    y = signal()
    keep = y.copy()
    out = f.apply(t, y, rngs(3))
    assert out is not y and out.shape == y.shape
    np.testing.assert_array_equal(y, keep)
    win = f.active(t)
    np.testing.assert_array_equal(out[:, ~win], y[:, ~win])
    assert not np.allclose(out[:, win], y[:, win])


def test_to_dict_si_and_open_end():
    f = one({"sensor": "yaw_rate", "kind": "bias", "start": "3000 ms", "magnitude": "12 deg/s"})
    assert f.to_dict() == {"sensor": "yaw_rate", "kind": "bias", "start": 3.0, "end": None,
                           "magnitude": pytest.approx(0.20944, abs=1e-5)}
    assert f.magnitude == pytest.approx(math.radians(12), rel=1e-15)
    s = one({"sensor": "ay", "kind": "stuck", "start": 1})
    assert s.to_dict()["magnitude"] is None and fault_from_config(s.to_dict(), "x") == s
    assert one({"sensor": "ay", "kind": "dropout", "start": 1}).magnitude == 0.0


def test_units():
    assert one({"sensor": "ay", "kind": "bias", "start": 0, "magnitude": "0.1 g"}).magnitude == pytest.approx(
        0.980665)
    assert one({"sensor": "roll_rate", "kind": "bias", "start": 0, "magnitude": "-3 deg/s"}).magnitude == \
        pytest.approx(-math.radians(3))
    assert one({"sensor": "yaw_rate", "kind": "drift", "start": 0, "magnitude": "0.5 deg/s^2"}).magnitude == \
        pytest.approx(math.radians(0.5))
    assert one({"sensor": "ay", "kind": "bias", "start": 0, "magnitude": 1.5}).magnitude == 1.5  # bare = SI
    assert parse_faults(None) == [] and parse_faults([]) == []


# --------------------------------------------------------------- bad input
OK = {"sensor": "yaw_rate", "kind": "bias", "start": 3, "magnitude": "12 deg/s"}


@pytest.mark.parametrize("change, err, pattern", [
    ({"sensor": "yaw"}, ConfigError, r"faults\[0\]\.sensor: unknown sensor 'yaw' \(did you mean 'yaw_rate'\?\)"),
    ({"sensor": None}, ConfigError, r"faults\[0\]\.sensor: missing required key"),
    ({"kind": "bais"}, ConfigError, r"faults\[0\]\.kind: unknown fault kind 'bais' \(did you mean 'bias'\?\)"),
    ({"kind": None}, ConfigError, r"faults\[0\]\.kind: missing required key"),
    ({"magnitude": "12 m/s"}, UnitError, r"faults\[0\]\.magnitude: unit 'm/s' is a speed, expected an? angular_rate"),
    ({"magnitude": "12 furlong"}, UnitError, r"faults\[0\]\.magnitude: unknown unit 'furlong'"),
    ({"magnitude": True}, UnitError, r"faults\[0\]\.magnitude: expected a number"),
    ({"kind": "drift", "magnitude": "1 deg/s"}, UnitError, r"expected an? angular_acceleration"),
    ({"sensor": "ay", "kind": "drift", "magnitude": "1 m/s^2"}, UnitError, r"expected an? jerk"),
    ({"kind": "scale", "magnitude": "2 deg/s"}, UnitError, r"expected an? dimensionless"),
    ({"end": 3}, ConfigError, r"faults\[0\]\.end: end \(3 s\) must be after start \(3 s\)"),
    ({"end": "2 s"}, ConfigError, r"faults\[0\]\.end: end \(2 s\) must be after start"),
    ({"start": -1}, ConfigError, r"faults\[0\]\.start: must be >= 0"),
    ({"start": None}, ConfigError, r"faults\[0\]\.start: missing required key"),
    ({"start": "3 m"}, UnitError, r"faults\[0\]\.start: unit 'm' is a length, expected an? time"),
    ({"magnitude": None}, ConfigError, r"faults\[0\]\.magnitude: missing required key"),
    ({"kind": "drift", "magnitude": None}, ConfigError, r"faults\[0\]\.magnitude: missing required key"),
    ({"kind": "scale", "magnitude": None}, ConfigError, r"faults\[0\]\.magnitude: missing required key"),
    ({"kind": "noise", "magnitude": None}, ConfigError, r"faults\[0\]\.magnitude: missing required key"),
    ({"kind": "noise", "magnitude": "-1 deg/s"}, ConfigError, r"faults\[0\]\.magnitude: must be >= 0"),
    ({"magnitdue": 1}, ConfigError, r"faults\[0\]: unknown key 'magnitdue' \(did you mean 'magnitude'\?\)"),
])
def test_bad_fault_gives_one_line_error(change, err, pattern):
    cfg = {**OK, **change}  # a None value counts as a missing key, as in YAML
    with pytest.raises(err, match=pattern) as info:
        parse_faults([cfg], "sc.yaml:faults")
    assert "\n" not in str(info.value)
    assert str(info.value).startswith("sc.yaml:faults[0]")


def test_bad_fault_lists():
    with pytest.raises(ConfigError, match=r"sc.yaml:faults: expected a list of faults, got dict"):
        parse_faults({"sensor": "ay"}, "sc.yaml:faults")
    with pytest.raises(ConfigError, match=r"sc.yaml:faults\[1\]: expected a mapping"):
        parse_faults([OK, "bias"], "sc.yaml:faults")
    with pytest.raises(ConfigError, match=r"faults\[1\]\.kind: unknown fault kind 'offset'"):
        parse_faults([OK, {**OK, "kind": "offset"}], "sc.yaml:faults")


def test_direct_construction_is_checked():
    cls = FAULT_KINDS["bias"]
    assert cls("ay", 1.0, magnitude=0.5).to_dict()["magnitude"] == 0.5
    with pytest.raises(ConfigError, match="unknown sensor 'ax'"):
        cls("ax", 1.0, magnitude=0.5)
    with pytest.raises(ConfigError, match="needs a magnitude"):
        cls("ay", 1.0)
    with pytest.raises(ConfigError, match="must be after start"):
        cls("ay", 2.0, 1.0, 0.5)
