"""The realistic test-track log generator (diagbench.validation.tracklog), checked independently of it:
held channels, sensor delays, a log that starts mid-turn, stray samples, error codes, spikes, the step
steer's partial saturation, braking, several logs of one day and the files it writes."""
import numpy as np
import pytest

from diagbench.core.errors import ConfigError, DataError
from diagbench.measurements import load_measurement
from diagbench.validation.tracklog import ERROR_CODE, make_track_day, make_track_log
from vehicle_models.effects import effects_of
from vehicle_models.linear import steady_state_yaw_gain
from vehicle_models.params import load_vehicle
from vehicle_models.response import simulate_models

G0 = 9.80665



@pytest.fixture(scope="module")
def real(sedan):
    """The user's log, short: held CAN steer, late accelerometer, error codes, spikes, a stray sample."""
    return make_track_log(sedan, "random_steer", duration=12.0, seed=4, held_steer_hz=20, sensor_delay={"ay": 0.04},
                          stray_sample_after_gap=5.0, error_codes=2, spikes=2,
                          hidden={"steering_dead_time": {"dead_time": "60 ms"}})


@pytest.fixture(scope="module")
def step(sedan):
    return make_track_log(sedan, "step_steer", duration=20.0, seed=1, noise=False)


def changes(x):
    return np.flatnonzero(np.diff(x) != 0) + 1


# ----------------------------------------------------------------------------- held channel
@pytest.mark.parametrize("hz", [20, 25, 50])
def test_held_steer_changes_only_every_k_samples(sedan, hz):
    k = 100 // hz
    log = make_track_log(sedan, "random_steer", duration=6.0, seed=2, held_steer_hz=hz)
    st = log.signals["steer"]
    ch = changes(st)
    assert ch.size > 0.5 * 6.0 * hz  # it does change (quantization may hide an update now and then)
    assert len(set(ch % k)) == 1  # ... and only on one phase of the k-sample grid
    assert np.all(np.diff(ch) % k == 0) and np.min(np.diff(ch)) == k
    u = log.held_updates
    assert log.held_hz == hz and np.all(np.diff(u) == k) and set(ch) <= set(u)
    res = np.deg2rad(0.1) / sedan.steering.ratio  # each update is the true steer at that sample (CAN resolution)
    assert np.max(np.abs(st[u] - log.clean["steer"][u])) <= 0.5 * res + 1e-12
    for a, b in zip(u[:-1], u[1:]):
        assert np.all(st[a:b] == st[a])


# ----------------------------------------------------------------------------- sensor delay
def test_delayed_channel_is_the_clean_one_shifted(sedan):
    log = make_track_log(sedan, "random_steer", duration=8.0, seed=5, sensor_delay={"ay": 0.04}, noise=False)
    assert log.delays == {"ay": 0.04}

    def lag(x, y, m=15):  # samples by which y lags x (peak of the normalised cross-correlation)
        c = [np.corrcoef(x[m:-m], y[m + j:y.size - m + j])[0, 1] for j in range(-m, m + 1)]
        return int(np.argmax(c)) - m

    assert lag(log.clean["ay"], log.signals["ay"]) == 4
    assert lag(log.clean["yaw_rate"], log.signals["yaw_rate"]) == 0
    np.testing.assert_allclose(log.signals["ay"][4:], log.clean["ay"][:-4], atol=1e-9)


# ----------------------------------------------------------------------------- start in a turn
@pytest.mark.parametrize("maneuver", ["random_steer", "step_steer"])
def test_start_in_turn_first_sample_is_the_steady_turn(sedan, maneuver):
    log = make_track_log(sedan, maneuver, duration=6.0, seed=3, start_in_turn=True, noise=False)
    c = log.clean
    r0, v0, d0 = c["yaw_rate"][0], c["speed"][0], c["steer"][0]
    assert log.start_in_turn and d0 == pytest.approx(log.turn_steer)
    assert abs(r0) > 0.05  # clearly turning, not from rest
    assert c["ay"][0] == pytest.approx(v0 * r0, rel=0.01)  # steady state: a_y = v r
    assert abs(c["roll_rate"][0]) < 1e-3 and abs(c["yaw_rate"][1] - r0) < 1e-3 * abs(r0)
    assert r0 == pytest.approx(steady_state_yaw_gain(sedan, v0) * d0, rel=0.15)  # the linear gain, tyres mildly nonlinear
    t = np.arange(801) * 0.01  # the truth held at that steer from rest settles where the log starts
    ss = simulate_models([(sedan, effects_of(log.effects))], t, np.full(t.size, d0), np.full(t.size, v0))[0]
    assert ss[-1, 1] == pytest.approx(r0, rel=0.005)
    straight = make_track_log(sedan, maneuver, duration=6.0, seed=3, noise=False)
    assert abs(straight.clean["yaw_rate"][0]) < 1e-6


# ----------------------------------------------------------------------------- stray sample, error codes, spikes
def test_stray_sample_is_gap_seconds_after_the_previous(real):
    t = real.time
    assert t[-1] - t[-2] == pytest.approx(5.0) and real.stray_time == pytest.approx(t[-1]) and real.stray_gap == 5.0
    np.testing.assert_allclose(np.diff(t[:-1]), 0.01, atol=1e-9)
    assert t.size == 1202 and t[-2] == pytest.approx(12.0)


def test_error_codes_appear_in_the_file_where_the_truth_says(tmp_path, real):
    path, mapping = real.write(tmp_path / "log.csv")
    assert mapping is None
    head = path.read_text().splitlines()[0].split(",")
    assert head == ["time [s]", "speed [km/h]", "steer [deg]", "ay [m/s^2]", "yaw_rate [deg/s]", "roll_rate [deg/s]"]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    at = np.flatnonzero(data[:, 2] == ERROR_CODE)
    np.testing.assert_array_equal(at, real.error_index)
    # two codes, each a whole CAN update of the held channel (5 samples), isolated from each other
    groups = np.split(at, np.flatnonzero(np.diff(at) > 1) + 1)
    assert len(groups) == 2 and all(g.size == 5 for g in groups)
    assert all(g[0] in set(real.held_updates) for g in groups)
    spiked = np.concatenate(list(real.spike_index.values()))
    assert spiked.size == 2 and not set(spiked) & set(at)
    for k, idx in real.spike_index.items():
        off = np.abs(real.signals[k][idx] - real.clean[k][np.maximum(idx - (k == "ay") * 4, 0)])
        assert np.all(off > (1.4 * G0 if k == "ay" else 1.4))  # beyond what a car can do


# ----------------------------------------------------------------------------- step steer and braking
def test_step_steer_saturates_only_in_a_part(step):
    ay = np.abs(step.clean["ay"])
    assert ay.max() >= 0.9 * G0
    above = np.mean(ay > 0.6 * G0)
    assert 0.05 < above < 0.3
    t = step.time
    assert ay[t < 0.35 * t[-1]].max() < 0.25 * G0 and ay[t > 0.8 * t[-1]].max() < 0.25 * G0  # gentle elsewhere


def test_braking_out_of_the_manoeuvre(sedan):
    log = make_track_log(sedan, "step_steer", duration=12.0, seed=1, brake_from=7.0, noise=False)
    v, t = log.clean["speed"], log.time
    assert np.all(v[t < 7.0] == pytest.approx(80 / 3.6)) and v[-1] == pytest.approx(5.0)
    a = np.gradient(v, t)
    assert a[(t > 7.5) & (v > 5.5)].mean() == pytest.approx(-4.0, rel=0.02)


# ----------------------------------------------------------------------------- files and the loader
@pytest.mark.parametrize("fmt", ["csv", "vbo"])
def test_written_log_loads_and_the_findings_say_what_is_wrong(tmp_path, sedan, real, fmt):
    log = real if fmt == "csv" else make_track_log(sedan, "random_steer", duration=12.0, seed=4, held_steer_hz=20,
                                                   stray_sample_after_gap=5.0, error_codes=2, spikes=2,
                                                   steering_wheel=True)
    path, mapping = log.write(tmp_path / f"log.{fmt}")
    m = load_measurement(path, mapping, vehicle=sedan)
    text = "\n".join(str(f) for f in m.findings)
    kinds = {f.kind for f in m.findings}
    assert {"gap", "held", "invalid", "dropped", "segments"} <= kinds
    assert "gap of 5 s" in text and "sample-and-hold" in text and "20 Hz updates" in text
    assert "beyond the physical limit" in text and "2.79e+04 deg in the file" in text
    assert len(m.segments) == 1 and m.time.size == log.time.size - 1
    [d] = m.dropped
    assert d.start == log.time.size - 1 and d.t0 - m.t0_file == pytest.approx(log.stray_time)
    sig = "steering_wheel" if log.steering_wheel else "steer"
    assert m.held[sig].rate_hz == pytest.approx(20.0)
    assert m.invalid[sig]["limit"] == log.error_index.size
    for k, idx in log.spike_index.items():
        if idx.size:
            assert m.invalid[k]["spike"] + m.invalid[k]["limit"] >= idx.size
            assert not m.valid[k][idx].any()
    err = np.sqrt(np.mean((m["steer"] - log.clean["steer"][:-1]) ** 2))  # rebuilt steer close to the truth
    assert err < 0.05 * np.std(log.clean["steer"])


@pytest.mark.parametrize("fmt", ["csv", "vbo"])
def test_deg_rad_mixup_in_the_mapping(tmp_path, real, fmt):
    path, mapping = real.write(tmp_path / f"mix.{fmt}", mapping_error="deg_rad_mixup")
    assert "unit: rad" in mapping.read_text()
    with pytest.raises(DataError, match="is it deg"):
        load_measurement(path, mapping, vehicle="sedan")


def test_several_logs_of_one_car_from_one_day(tmp_path, sedan):
    day = make_track_day(sedan, [{"maneuver": "random_steer"}, {"maneuver": "sine_sweep"}], seed=7, duration=5.0,
                         hidden={"steering_dead_time": {"dead_time": 0.06}}, noise=False)
    assert [d.maneuver for d in day] == ["random_steer", "sine_sweep"] and [d.seed for d in day] == [7000, 7001]
    assert all(d.hidden == {"steering_dead_time": {"dead_time": 0.06}} for d in day)
    times = []
    for i, d in enumerate(day):
        m = load_measurement(d.write(tmp_path / f"run{i}.vbo")[0], tmp_path / f"run{i}.yaml")
        times.append(m.t0_file)
    assert times == [pytest.approx(36000.0), pytest.approx(37200.0)]


# ----------------------------------------------------------------------------- determinism, bad input
def test_same_seed_same_log_other_seed_other_log(sedan, real):
    again = make_track_log(sedan, "random_steer", duration=12.0, seed=4, held_steer_hz=20, sensor_delay={"ay": 0.04},
                           stray_sample_after_gap=5.0, error_codes=2, spikes=2,
                           hidden={"steering_dead_time": {"dead_time": 0.06}})
    for k in real.signals:
        np.testing.assert_array_equal(again.signals[k], real.signals[k])
    np.testing.assert_array_equal(again.error_index, real.error_index)
    other = make_track_log(sedan, "random_steer", duration=12.0, seed=5)
    assert not np.allclose(other.signals["steer"], real.signals["steer"][:-1])
    assert real.hidden == {"steering_dead_time": {"dead_time": pytest.approx(0.06)}}
    assert real.effects["tire_saturation"] == {"friction": sedan.friction}


@pytest.mark.parametrize("kwargs, match", [
    ({"maneuver": "step_ster"}, "did you mean 'step_steer'"),
    ({"sensor_delay": {"ay": -0.01}}, "sensor_delay.ay"),
    ({"sensor_delay": {"lat_acc": 0.01}}, "sensor_delay.lat_acc"),
    ({"held_steer_hz": 200}, "held_steer_hz"),
    ({"brake_from": 99.0}, "brake_from"),
    ({"error_codes": 50}, "do not fit"),
    ({"hidden": {"steering_deadtime": {}}}, "did you mean 'steering_dead_time'"),
])
def test_bad_arguments_are_config_errors(sedan, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        make_track_log(sedan, **{"duration": 5.0, **kwargs})


def test_bad_write_arguments(tmp_path, real):
    with pytest.raises(ConfigError, match="did you mean 'vbo'"):
        real.write(tmp_path / "x.dat", fmt="vbox")
    with pytest.raises(ConfigError, match="mapping_error"):
        real.write(tmp_path / "x.csv", mapping_error="sign_flip")
