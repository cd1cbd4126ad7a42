"""What the data can say (issue 15, items 4 and 7): scoring per signal, identifiability, sizes that matter."""
import numpy as np
import pytest

from diagbench.validation.explain import explain_signals
from diagbench.validation.synth import make_measurement
from vehicle_models.params import load_vehicle

MOUNT = {"yaw": np.deg2rad(3.0), "pitch": np.deg2rad(4.0), "roll": np.deg2rad(2.0)}



def test_mounting_yaw_needs_longitudinal_acceleration(sedan):
    """a_y reads -yaw a_x: at constant speed the yaw angle is not identifiable, with a_x it is fitted."""
    steady = make_measurement(sedan, {"imu_misalignment": MOUNT}, duration=25.0, seed=3, speed=(24.0, 24.0))
    r = explain_signals(sedan, steady.t, steady.steer, steady.speed, steady.y, candidates=["imu_misalignment"])
    row = r.best
    assert r.verdict == "imu_misalignment"
    assert row["not_identifiable"] == ["imu_misalignment.yaw"]
    assert row["params"]["yaw"] == 0.0  # held at its start, not reported as fitted
    assert row["params"]["roll"] == pytest.approx(MOUNT["roll"], rel=0.1)
    assert "not identifiable" in r.advice
    moving = make_measurement(sedan, {"imu_misalignment": MOUNT}, duration=25.0, seed=3, speed=(10.0, 30.0))
    r = explain_signals(sedan, moving.t, moving.steer, moving.speed, moving.y, candidates=["imu_misalignment"])
    assert r.best["not_identifiable"] == []
    assert r.best["params"]["yaw"] == pytest.approx(MOUNT["yaw"], rel=0.15)
    assert r.best["std"]["imu_misalignment.yaw"] < 0.1 * MOUNT["yaw"]


def test_a_sensor_effect_is_scored_on_its_sensor(sedan):
    """A lever arm acts on a_y only: its share of excess is taken there, and the other signals are untouched."""
    d = make_measurement(sedan, {"accel_lever_arm": {"x": 0.8}}, duration=25.0, seed=3)
    r = explain_signals(sedan, d.t, d.steer, d.speed, d.y, candidates=["accel_lever_arm", "steering_dead_time"])
    row = next(x for x in r.ranking if x["effect"] == "accel_lever_arm")
    assert row["scored_on"] == ["ay"]
    by = row["by_signal"]
    assert row["share_of_excess_removed"] == pytest.approx(by["ay"]["gain"] / by["ay"]["excess"], rel=1e-3)
    assert abs(by["yaw_rate"]["gain"]) < 0.01 and abs(by["roll_rate"]["gain"]) < 0.01
    assert r.verdict == "accel_lever_arm"


def test_an_effect_below_the_size_that_matters_is_not_named(sedan):
    """A 10 cm lever arm (under Effect.negligible's 0.15 m) is found but not named."""
    d = make_measurement(sedan, {"accel_lever_arm": {"x": 0.1}}, duration=25.0, seed=3, peak_ay=4.0,
                         noise={"ay": 0.01, "yaw_rate": 1e-4, "roll_rate": 1e-4})
    r = explain_signals(sedan, d.t, d.steer, d.speed, d.y, candidates=["accel_lever_arm"])
    row = r.ranking[0]
    assert row["params"]["x"] == pytest.approx(0.1, abs=0.02)  # the fit sees it ...
    assert row["negligible"] == ["accel_lever_arm"] and not row["significant"]  # ... and does not name it
    assert r.verdict is None


def _cand(effect, n_params, overall, blocks):
    return {"effect": effect, "n_params": n_params, "overall_nrmse": overall, "significant": True,
            "block_error": list(blocks)}


def test_ties_go_to_fewer_parameters_by_the_one_standard_error_rule():
    """A simpler candidate wins when the best one's advantage is within one standard error of the paired block
    differences (computed here by hand), and not when it is consistently beyond it."""
    from diagbench.validation.explain_ranking import TIE_SE, pick as _pick

    rng = np.random.default_rng(0)
    base = 1.0 + 0.1 * rng.random(12)
    best = _cand("sensor_delay", 3, 0.50, base)
    # the simple one is worse by 0.02 per block on average with a block-to-block scatter of 0.1: within 1 SE
    noisy = base + 0.02 + 0.1 * (rng.random(12) - 0.5) * np.sqrt(12)
    d = noisy - base
    assert d.sum() <= TIE_SE * np.sqrt(d.size) * d.std(ddof=1)  # the hand computation of the rule
    simple = _cand("roll_gravity", 0, 0.56, noisy)  # 12 % less gain of 0.5: outside the 10 % share rule
    assert _pick([best, simple], base_o=1.0)["effect"] == "roll_gravity"
    # consistently worse in every block by more than the scatter: the best one stays
    worse = _cand("roll_gravity", 0, 0.56, base + 0.05 + 0.001 * rng.random(12))
    assert _pick([best, worse], base_o=1.0)["effect"] == "sensor_delay"
    # equal parameter counts are never a tie-break: the lower error wins
    same = _cand("accel_height", 3, 0.56, noisy)
    assert _pick([best, same], base_o=1.0)["effect"] == "sensor_delay"
    # not significant: never picked
    assert _pick([dict(simple, significant=False)], base_o=1.0) is None


def test_two_effects_on_different_signals_are_named_together(tmp_path):
    """On a log of the independent reference car at 0.5 g with its accelerometer 0.7 m above the roll axis, the
    car's own tyre nonlinearity (yaw and roll rate) and the height (a_y) are both there and fix different
    signals: one step names them as a pair, fitted jointly, instead of whichever is larger alone."""
    import diagbench as db
    from tests.refsim.logs import make_log, write_csv
    from tests.refsim.model import CARS, linear_equivalent_yaml

    car = CARS["sedan"]
    log = make_log(car, excitation="random", start="turn", hidden={"accel_height": {"z": 0.7}}, noise="low",
                   seed=0, ay_peak=5.0)
    (tmp_path / "car.yaml").write_text(linear_equivalent_yaml(car), encoding="utf-8")
    r = db.explain(str(tmp_path / "car.yaml"), str(write_csv(log, tmp_path / "log.csv")))
    assert set(r.verdict.split("+")) == {"accel_height", "tire_saturation"}, (r.verdict, r.advice)
    assert r.verdict_all_params["accel_height"]["z"] == pytest.approx(0.7, rel=0.25)
    singles = {x["effect"]: x for x in r.ranking if "+" not in x["effect"]}
    assert singles["accel_height"]["significant"] and singles["tire_saturation"]["significant"]
    assert r.best["share_of_excess_removed"] > max(singles["accel_height"]["share_of_excess_removed"],
                                                   singles["tire_saturation"]["share_of_excess_removed"])
