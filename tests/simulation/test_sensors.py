"""Sensor chain: bias, noise statistics, order with faults, clipping, quantization, seeding, sampling."""
import math

import numpy as np
import pytest

from diagbench.core.errors import ConfigError, UnitError
from diagbench.simulation.faults import parse_faults
from diagbench.simulation.sensors import SensorBank, ecu_times, override_specs, run_generators, sample
from vehicle_models.component_params import SENSOR_NAMES, SensorSpec
from vehicle_models.params import G, load_vehicle

IDEAL = {n: SensorSpec() for n in SENSOR_NAMES}


def true_signals(n=3, T=1001):
    t = ecu_times(T)
    return t, {
        "ay": np.stack([3.0 * np.sin(0.7 * t + i) for i in range(n)]),
        "yaw_rate": np.stack([0.3 * np.sin(0.7 * t + i) for i in range(n)]),
        "roll_rate": np.stack([0.1 * np.cos(1.1 * t + i) for i in range(n)]),
    }


def test_ideal_sensors_are_transparent():
    t, y = true_signals()
    out = SensorBank(IDEAL).measure(y, run_generators(0, 3))
    for k in y:
        np.testing.assert_array_equal(out[k], y[k])


def test_bias_and_white_noise_statistics():
    n, T = 4, 20000
    specs = {"ay": SensorSpec(noise_std=0.05, bias=0.2), "yaw_rate": SensorSpec(noise_std=math.radians(0.15),
             bias=-0.01), "roll_rate": SensorSpec(noise_std=0.003)}
    zero = {k: np.zeros((n, T)) for k in specs}
    out = SensorBank(specs).measure(zero, run_generators(42, n))
    N = n * T
    for k, s in specs.items():
        e = out[k]
        assert abs(e.mean() - s.bias) < 4 * s.noise_std / math.sqrt(N)
        assert e.std() == pytest.approx(s.noise_std, rel=4 / math.sqrt(2 * N) + 1e-3)
        # white in time, independent across runs
        r1 = np.corrcoef(e[:, :-1].ravel(), e[:, 1:].ravel())[0, 1]
        assert abs(r1) < 4 / math.sqrt(N)
        assert abs(np.corrcoef(e[0], e[1])[0, 1]) < 4 / math.sqrt(T)
    # independent across sensors
    assert abs(np.corrcoef(out["ay"].ravel(), out["yaw_rate"].ravel())[0, 1]) < 4 / math.sqrt(N)


def test_seeding_deterministic_and_batch_independent():
    bank = SensorBank(load_vehicle("sedan").sensors)
    t, y5 = true_signals(5)
    a = bank.measure(y5, run_generators(123, 5))
    b = bank.measure(y5, run_generators(123, 5))
    y2 = {k: v[:2] for k, v in y5.items()}
    c = bank.measure(y2, run_generators(123, 2))
    # runs 3, 4 alone, created with first=3 (a resumed study)
    d = bank.measure({k: v[3:] for k, v in y5.items()}, run_generators(123, 2, first=3))
    # reversed batch order
    gens = run_generators(123, 5)[::-1]
    e = bank.measure({k: v[::-1] for k, v in y5.items()}, gens)
    for k in y5:
        assert a[k].tobytes() == b[k].tobytes()
        np.testing.assert_array_equal(a[k][:2], c[k])
        np.testing.assert_array_equal(a[k][3:], d[k])
        np.testing.assert_array_equal(a[k][::-1], e[k])
    other = bank.measure(y5, run_generators(124, 5))
    assert not np.array_equal(a["ay"], other["ay"])


def test_noise_of_a_sensor_does_not_depend_on_the_others():
    bank = SensorBank({n: SensorSpec(noise_std=0.1) for n in SENSOR_NAMES})
    _, y = true_signals(2)
    full = bank.measure(y, run_generators(5, 2))
    alone = bank.measure({"roll_rate": y["roll_rate"]}, run_generators(5, 2))
    np.testing.assert_array_equal(full["roll_rate"], alone["roll_rate"])
    assert set(alone) == {"roll_rate"}


def test_run_generators_are_seedsequence_spawn():
    gens = run_generators(2024, 4)
    ref = [np.random.default_rng(s) for s in np.random.SeedSequence(2024).spawn(4)]
    for g, r in zip(gens, ref):
        np.testing.assert_array_equal(g.standard_normal(10), r.standard_normal(10))
    assert run_generators(1, 0) == []
    for bad in (-1, 1.5, "7", None, True):
        with pytest.raises(ConfigError, match="seed: expected a non-negative integer"):
            run_generators(bad, 2)


def test_range_clip_then_quantization():
    spec = SensorSpec(resolution=0.01, range=2.0 * G)  # the default ay sensor
    bank = SensorBank({"ay": spec})
    y = np.array([[30.0, -30.0, 0.004, 0.006, -0.016, 1.234, 19.6]])
    out = bank.measure({"ay": y}, run_generators(0, 1))["ay"]
    # 2 g = 19.6133 -> 19.61 after rounding to 0.01
    np.testing.assert_allclose(out[0], [19.61, -19.61, 0.0, 0.01, -0.02, 1.23, 19.6], atol=1e-12)
    assert np.signbit(out[0, 2]) == False  # noqa: E712 (no negative zero)


def test_quantized_output_lies_on_the_grid():
    res = math.radians(0.03)
    bank = SensorBank({"yaw_rate": SensorSpec(noise_std=math.radians(0.15), resolution=res, range=1.3)})
    _, y = true_signals(3)
    out = bank.measure({"yaw_rate": y["yaw_rate"]}, run_generators(9, 3))["yaw_rate"]
    q = out / res
    np.testing.assert_allclose(q, np.round(q), atol=1e-9)
    # quantization error at most res/2 on top of the noise: compare with an unquantized bank
    raw = SensorBank({"yaw_rate": SensorSpec(noise_std=math.radians(0.15), range=1.3)}).measure(
        {"yaw_rate": y["yaw_rate"]}, run_generators(9, 3))["yaw_rate"]
    assert np.max(np.abs(out - raw)) <= res / 2 + 1e-15


def test_faults_act_before_clip_and_quantization():
    t = ecu_times(1001)
    spec = SensorSpec(bias=math.radians(1.0), resolution=math.radians(0.03), range=1.3)
    bank = SensorBank({"yaw_rate": spec})
    zero = {"yaw_rate": np.zeros((2, t.size))}
    faults = parse_faults([
        {"sensor": "yaw_rate", "kind": "bias", "start": 3, "end": 4, "magnitude": "12 deg/s"},
        {"sensor": "yaw_rate", "kind": "stuck", "start": 5, "end": 6, "magnitude": "200 deg/s"},
        {"sensor": "yaw_rate", "kind": "dropout", "start": 7, "end": 8},
        {"sensor": "yaw_rate", "kind": "scale", "start": 8, "magnitude": -2.0},
    ])
    out = bank.measure(zero, run_generators(0, 2), faults, t)["yaw_rate"]
    res = spec.resolution

    def q(x):
        return round(x / res) * res

    assert out[0, 299] == pytest.approx(q(math.radians(1.0)), abs=1e-15)      # sensor bias only
    assert out[0, 300] == pytest.approx(q(math.radians(13.0)), abs=1e-15)     # visible at 3.00 s
    assert out[0, 400] == pytest.approx(q(math.radians(1.0)), abs=1e-15)      # ended at 4.00 s
    assert out[0, 550] == pytest.approx(q(1.3), abs=1e-15)                    # stuck 200 deg/s, clipped
    assert out[0, 750] == 0.0                                                 # dropout reads 0
    assert out[0, 900] == pytest.approx(q(-2.0 * math.radians(1.0)), abs=1e-15)  # scale acts on the bias too
    with pytest.raises(ValueError, match="ECU times t are needed"):
        bank.measure(zero, run_generators(0, 2), faults)


def test_inputs_not_modified():
    t, y = true_signals(2)
    keep = {k: v.copy() for k, v in y.items()}
    bank = SensorBank(load_vehicle("suv").sensors)
    faults = parse_faults([{"sensor": "ay", "kind": "bias", "start": 1, "magnitude": 1.0},
                           {"sensor": "roll_rate", "kind": "noise", "start": 2, "magnitude": 0.01}])
    out = bank.measure(y, run_generators(3, 2), faults, t)
    for k in y:
        np.testing.assert_array_equal(y[k], keep[k])
        assert out[k] is not y[k]


def test_sample_takes_the_plant_value_at_each_tick():
    t_plant = np.arange(5001) / 1000.0               # 1 kHz, 0..5 s
    sig = np.stack([t_plant, np.sin(t_plant)])
    t_ecu, s = sample(t_plant, sig, 0.01)
    assert t_ecu.size == 501 and t_ecu[300] == 3.0 and t_ecu[-1] == 5.0
    np.testing.assert_array_equal(s[0], t_ecu)
    np.testing.assert_array_equal(s[1], np.sin(t_ecu))
    d = sample(t_plant, {"ay": sig, "yaw_rate": sig[0]}, 0.01)[1]
    np.testing.assert_array_equal(d["yaw_rate"], t_ecu)


def test_sample_holds_the_latest_plant_value_on_unaligned_grids():
    t_plant = np.arange(0.0, 2.0, 0.0007)
    sig = np.cos(3 * t_plant)[None, :]
    t_ecu, s = sample(t_plant, sig, 0.01)
    for j, tk in enumerate(t_ecu):  # brute force: last plant sample at or before the tick
        i = max(i for i in range(t_plant.size) if t_plant[i] <= tk + 1e-12)
        assert s[0, j] == sig[0, i]
    assert t_ecu[0] == 0.0 and t_ecu[-1] <= t_plant[-1]
    # plant starting between ticks: first tick is the first one inside the record
    t_ecu2, _ = sample(t_plant + 0.004, sig, 0.01)
    assert t_ecu2[0] == pytest.approx(0.01)


def test_sample_bad_input():
    with pytest.raises(ValueError, match="strictly increasing"):
        sample(np.array([0.0, 0.1, 0.1]), np.zeros(3), 0.01)
    with pytest.raises(ValueError, match="last axis"):
        sample(np.arange(3.0), np.zeros((2, 4)), 0.01)
    with pytest.raises(ValueError, match="ecu_dt must be > 0"):
        sample(np.arange(3.0), np.zeros(3), 0.0)


def test_ecu_times_exact_decimals():
    t = ecu_times(1001)
    np.testing.assert_array_equal(t, [k / 100 for k in range(1001)])
    assert ecu_times(3, 0.3).tolist() == [0.0, 0.3, 0.6]


def test_override_specs_merges_with_units():
    base = load_vehicle("sedan").sensors
    new = override_specs(base, {"yaw_rate": {"noise_std": "0.2 deg/s", "bias": "0.5 deg/s"},
                                "ay": {"range": "1.5 g"}}, "sc.yaml:sensors")
    assert new["yaw_rate"].noise_std == pytest.approx(math.radians(0.2))
    assert new["yaw_rate"].bias == pytest.approx(math.radians(0.5))
    assert new["yaw_rate"].resolution == base["yaw_rate"].resolution   # untouched field kept
    assert new["ay"].range == pytest.approx(1.5 * G)
    assert new["roll_rate"] == base["roll_rate"]
    assert base["yaw_rate"].noise_std == pytest.approx(math.radians(0.15))  # input unchanged
    assert override_specs(base, None) == dict(base)


@pytest.mark.parametrize("cfg, err, pattern", [
    ({"yaw": {"bias": 0.1}}, ConfigError, r"sc.yaml:sensors: unknown key 'yaw' \(did you mean 'yaw_rate'\?\)"),
    ({"ay": {"noise": 0.1}}, ConfigError, r"sc.yaml:sensors.ay: unknown key 'noise' \(did you mean 'noise_std'\?\)"),
    ({"ay": {"noise_std": "0.1 deg/s"}}, UnitError, r"sc.yaml:sensors.ay.noise_std: unit 'deg/s'.*acceleration"),
    ({"yaw_rate": {"noise_std": -0.1}}, ConfigError, r"sc.yaml:sensors.yaw_rate.noise_std: must be >= 0"),
    ({"roll_rate": {"range": 0}}, ConfigError, r"sc.yaml:sensors.roll_rate.range: must be > 0"),
    ({"ay": 0.1}, ConfigError, r"sc.yaml:sensors.ay: expected a mapping"),
    ([1], ConfigError, r"sc.yaml:sensors: expected a mapping"),
])
def test_override_specs_bad_input(cfg, err, pattern):
    with pytest.raises(err, match=pattern) as info:
        override_specs(load_vehicle("sedan").sensors, cfg, "sc.yaml:sensors")
    assert "\n" not in str(info.value)


def test_bank_bad_input():
    with pytest.raises(ConfigError, match=r"unknown key 'yawrate' \(did you mean 'yaw_rate'\?\)"):
        SensorBank({"yawrate": SensorSpec()})
    with pytest.raises(ConfigError, match="expected a SensorSpec"):
        SensorBank({"ay": {"noise_std": 0.1}})
    with pytest.raises(ConfigError, match="noise_std >= 0"):
        SensorBank({"ay": SensorSpec(noise_std=-1.0)})
    bank = SensorBank({"ay": SensorSpec()})
    with pytest.raises(ConfigError, match="no sensor 'yaw_rate' in the bank"):
        bank.measure({"yaw_rate": np.zeros((1, 5))}, run_generators(0, 1))
    with pytest.raises(ValueError, match="one generator per run"):
        bank.measure({"ay": np.zeros((2, 5))}, run_generators(0, 1))
    with pytest.raises(ValueError, match=r"expected \(n_runs, n_steps\)"):
        bank.measure({"ay": np.zeros(5)}, run_generators(0, 1))
    assert SensorBank(load_vehicle("sedan").sensors).to_dict()["yaw_rate"]["noise_std"] == pytest.approx(
        math.radians(0.15))
