"""`check` means `run` will work: preflight refuses, before any simulation, what the run would refuse."""
from pathlib import Path

import pytest

import diagbench as db
from diagbench.simulation.pipeline import preflight
from diagbench.core.errors import ConfigError, DiagbenchError
from vehicle_models.params import load_vehicle, vehicle_from_dict
from tests.paths import ROOT

DLC85 = db.load_scenario(ROOT / "fault_scenarios" / "paper_dlc_85kmh.yaml")


def test_a_good_scenario_passes_and_its_bank_covers_the_run():
    bank = preflight(DLC85)
    lo, hi = bank.speed_range
    speed = DLC85.maneuver.speed(0.0)
    assert lo <= speed <= hi and hi == pytest.approx(85 / 3.6)


@pytest.mark.parametrize("change, match", [
    ({"poles": {"ay": [-1e5, -2e5, -3e5, -4e5]}}, "too fast for dt"),
    ({"poles": {"yaw_rate": [-5, -6, -7, -7]}}, "distinct"),
])
def test_what_run_would_refuse_is_refused_up_front(change, match):
    sc = DLC85.replace(**change)
    with pytest.raises(DiagbenchError, match=match):
        preflight(sc)


@pytest.mark.parametrize("speed", ["8 m/s", "10 m/s"])
def test_a_slow_lane_change_through_the_singular_speed_runs_without_false_alarm(speed):
    """Entering at 8 m/s crossed the a_y pair's singular speed (704 alarms); 10 m/s was refused."""
    sc = DLC85.replace(speed=speed)
    preflight(sc)  # `check` passes ...
    rows = db.simulate(sc, 2).table()
    rows = rows.to_dict("records") if hasattr(rows, "to_dict") else rows
    assert [r["n_alarms"] for r in rows] == [0, 0]  # ... and the run does not alarm


def test_a_long_lane_change_coasts_down_to_half_its_entry_speed_and_runs():
    """The coast-down used to run to 1 m/s, where the bank refuses: 120 s at 85 km/h failed after simulating."""
    sc = DLC85.replace(duration="120 s")
    lo, hi = preflight(sc).speed_range
    assert lo == pytest.approx(0.5 * 85 / 3.6) and hi == pytest.approx(85 / 3.6)
    assert sc.maneuver.speed(119.0) == pytest.approx(0.5 * 85 / 3.6)
    # a slow entry no longer defaults to minutes at walking pace
    assert DLC85.replace(speed="5 m/s").maneuver.default_duration < 60.0


def test_values_that_are_not_a_car_and_faults_that_change_nothing():
    d = load_vehicle("sedan").to_dict()
    d["lf"] = 120  # 120 cm written as metres
    with pytest.raises(ConfigError, match=r"lf: must be <= 6"):
        vehicle_from_dict(d, "car.yaml")
    for fault in ({"sensor": "yaw_rate", "kind": "bias", "start": 1.0, "magnitude": 0.0},
                  {"sensor": "ay", "kind": "scale", "start": 1.0, "magnitude": 1.0}):
        with pytest.raises(ConfigError, match="changes nothing"):
            DLC85.replace(faults=[fault])


def test_simulate_refuses_before_it_simulates(monkeypatch):
    import diagbench.simulation.pipeline as batch

    called = []
    monkeypatch.setattr(batch, "simulate_plant", lambda *a, **k: called.append(1))
    with pytest.raises(DiagbenchError):
        batch.simulate(DLC85.replace(poles={"ay": [-1e5, -2e5, -3e5, -4e5]}))
    assert not called
