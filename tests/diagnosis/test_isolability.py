"""Structural analysis: the DM decomposition against hand derivations and an independent characterisation,
the vehicle model's isolability against a hand derivation, and the signature matrix's zeros against simulation."""
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

import diagbench as db
from diagbench.core.errors import ConfigError
from diagbench.diagnosis.isolability import FAULTS, fault_signature_matrix, isolability_analysis, \
    observer_equations, residual_equations, vehicle_structure
from diagbench.diagnosis.residuals import RESIDUALS
from diagbench.diagnosis.structure import StructuralModel, detectable_faults, dm_decomposition, \
    isolability_matrix, maximum_matching, signature_isolability, structural_redundancy
from tests.paths import ROOT

# Hand example.  e1: x1, e2: x1 x2, e3: x2 are a loop with one equation too many (M+, X+ = x1 x2);
# e4 computes x3 from x2 (M0); e5 holds x3 x4 x5, and x4, x5 appear nowhere else (M-, X- = x4 x5).
HAND = StructuralModel({"e1": ("x1",), "e2": ("x1", "x2"), "e3": ("x2",), "e4": ("x2", "x3"),
                        "e5": ("x3", "x4", "x5")},
                       faults={"f1": ("e1",), "f2": ("e3",), "f3": ("e4",), "f4": ("e5",)})


def test_dm_decomposition_of_the_hand_example():
    dm = dm_decomposition(HAND)
    assert dm.over == ("e1", "e2", "e3") and set(dm.over_unknowns) == {"x1", "x2"}
    assert dm.just == ("e4",) and dm.just_unknowns == ("x3",)
    assert dm.under == ("e5",) and set(dm.under_unknowns) == {"x4", "x5"}
    assert dm.redundancy == 1 == structural_redundancy(HAND.unknowns)
    # f1 and f2 sit in the loop: detectable; f3, f4 in the just- and under-determined parts: not
    assert detectable_faults(HAND) == ("f1", "f2")
    im = isolability_matrix(HAND)
    # without e3 the loop is e1, e2 for x1, x2: just-determined, f1 no longer detectable (and vice versa)
    assert not im["f1"]["f2"] and not im["f2"]["f1"]
    # removing e4 leaves the loop whole: f1 and f2 are isolable from f3 (and f4); f3, f4 from nothing
    assert im["f1"]["f3"] and im["f2"]["f4"] and not any(im["f3"].values()) and not any(im["f4"].values())


def test_a_second_sensor_of_x1_makes_the_loop_faults_isolable():
    """e0: x1 measured twice: redundancy 2; without e3, e0 and e1 still over-determine x1 (f1 isolable from f2)."""
    m = StructuralModel({"e0": ("x1",), **HAND.unknowns}, faults={"f0": ("e0",), **HAND.faults})
    dm = dm_decomposition(m)
    assert dm.redundancy == 2 and set(dm.over) == {"e0", "e1", "e2", "e3"}
    im = isolability_matrix(m)
    assert im["f1"]["f2"] and im["f2"]["f1"] and im["f0"]["f1"] and im["f2"]["f0"]
    assert dm_decomposition(m.without(["e3"])).over == ("e0", "e1")


def _random_structure(rng, n_eq, n_var, p):
    cols = [f"x{k}" for k in range(n_var)]
    return {f"e{i}": tuple(c for c in cols if rng.random() < p) or (cols[rng.integers(n_var)],) for i in range(n_eq)}


@pytest.mark.parametrize("seed", range(40))
def test_matching_and_over_determined_part_against_independent_computations(seed):
    rng = np.random.default_rng(seed)
    s = _random_structure(rng, int(rng.integers(3, 12)), int(rng.integers(2, 12)), float(rng.uniform(0.1, 0.5)))
    eqs, xs = list(s), sorted({x for v in s.values() for x in v})
    m = maximum_matching(s)
    assert all(x in s[e] for e, x in m.items()) and len(set(m.values())) == len(m)
    a = csr_matrix(np.array([[x in s[e] for x in xs] for e in eqs], dtype=float))
    assert len(m) == int((maximum_bipartite_matching(a, perm_type="column") >= 0).sum())
    cost = -a.toarray()  # the assignment with most edges is a maximum matching too
    r, c = linear_sum_assignment(cost)
    assert len(m) == int(-cost[r, c].sum())
    # M+ = the equations whose removal lowers the structural redundancy (Krysander's characterisation)
    phi = structural_redundancy(s)
    drop = {e for e in eqs if structural_redundancy({k: v for k, v in s.items() if k != e}) == phi - 1}
    dm = dm_decomposition(s)
    assert set(dm.over) == drop and dm.redundancy == phi
    assert set(dm.over) | set(dm.just) | set(dm.under) == set(eqs)
    assert len(dm.just) == len(dm.just_unknowns)
    assert len(dm.under) < len(dm.under_unknowns) or not dm.under_unknowns
    assert len(dm.over) > len(dm.over_unknowns) or not dm.over


def test_the_vehicle_model_by_hand():
    """Steer and speed drive a just-determined model (4 states, 4 derivatives, delta, delta_cmd, vx: 11
    unknowns, 11 equations); each of the three sensors adds one redundancy.  Steer sensor and actuator are in
    series (delta_cmd appears only in their two equations): never isolable from each other."""
    m = vehicle_structure()
    assert len(m.equations) == 14 and len(m.variables) == 11
    dm = dm_decomposition(m)
    assert dm.redundancy == 3 and set(dm.over) == set(m.equations)
    assert detectable_faults(m) == FAULTS
    im = isolability_matrix(m)
    sensors = ("ay", "yaw_rate", "roll_rate")
    for a in sensors:
        assert all(im[a][b] for b in FAULTS if b != a), a
    assert not im["steer"]["steering_actuator"] and not im["steering_actuator"]["steer"]
    assert im["speed"]["steer"] and im["steer"]["speed"]
    driven = m.without([f"m_{s}" for s in sensors])
    assert structural_redundancy(driven.unknowns) == 0 and not dm_decomposition(driven).over
    for s in sensors:  # one observer: steer, speed and one sensor: redundancy 1, every equation used
        obs = {e: m.unknowns[e] for e in observer_equations(s)}
        assert dm_decomposition(obs).redundancy == 1 and set(dm_decomposition(obs).over) == set(obs)
    for name, eqs in residual_equations().items():  # a residual: two sensors, redundancy 2, all of it used
        d = dm_decomposition({e: m.unknowns[e] for e in eqs})
        assert d.redundancy == 2 and set(d.over) == set(eqs), name


def test_the_signature_matrix_and_what_it_isolates():
    a = isolability_analysis(["yaw_rate"])
    fsm = a["signature_matrix"]
    for name, (meas, obs) in RESIDUALS.items():  # the compared sensor, the observer's sensor and the inputs
        want = {f: int(f in (meas, obs) or f in ("steer", "steering_actuator", "speed")) for f in FAULTS}
        assert fsm[name] == want, name
    iso = a["residual_isolable"]
    for x in ("ay", "yaw_rate", "roll_rate"):
        assert all(iso[x][y] for y in ("ay", "yaw_rate", "roll_rate") if y != x)
        assert not iso[x]["steer"] and iso["steer"][x]  # every residual sees steer; Y2, R2 do not see ay
        assert a["table"][x] == {"all_fire": x, "possible": [x, "unknown"]}
        # a steer fault firing part of its residuals may be named x: the table does not isolate x from steer
        assert not a["table_isolates"][x]["steer"] and not a["table_isolates"]["steer"][x]
        assert [y for y in FAULTS if a["table_isolates"][x][y]] == [y for y in ("ay", "yaw_rate", "roll_rate") if y != x]
    assert a["not_told_apart"] == [["steer", "steering_actuator", "speed"]]
    assert not a["columns_differ"]["steer"]["speed"] and a["columns_differ"]["ay"]["steer"]
    assert a["table"]["steer"]["all_fire"] == "unknown"
    assert a["injected"] == ["yaw_rate"] and a["model"]["redundancy"] == 3
    assert any("steer, steering_actuator, speed" in n and "not isolable" in n for n in a["notes"])
    with pytest.raises(ConfigError, match="brake"):
        isolability_analysis(["brake"])


def test_signature_isolability_is_fdt_s_definition():
    fsm = {"r1": {"a": 1, "b": 1, "c": 0}, "r2": {"a": 1, "b": 0, "c": 1}}
    iso = signature_isolability(fsm)
    assert iso["a"] == {"a": False, "b": True, "c": True}
    assert iso["b"] == {"a": False, "b": False, "c": True} and iso["c"] == {"a": False, "b": True, "c": False}
    m = vehicle_structure()
    assert fault_signature_matrix(m, {"r": ("m_ay",)}) == {"r": {f: int(f == "ay") for f in FAULTS}}


@pytest.mark.parametrize("sensor", ["ay", "yaw_rate", "roll_rate"])
def test_a_zero_of_the_matrix_is_a_residual_the_fault_leaves_untouched(sensor):
    """A bias on ``sensor`` in the simulated pipeline changes exactly the residuals of its column."""
    sc = db.load_scenario(ROOT / "fault_scenarios" / "paper_dlc_85kmh.yaml").replace(duration="3 s", seed=2)
    mag = {"ay": "1.5 m/s^2", "yaw_rate": "6 deg/s", "roll_rate": "6 deg/s"}[sensor]
    clean = db.simulate(sc, 1)
    faulty = db.simulate(sc.replace(faults=[{"sensor": sensor, "kind": "bias", "start": "1 s", "magnitude": mag}]), 1)
    fsm = isolability_analysis()["signature_matrix"]
    for name in RESIDUALS:
        d = float(np.max(np.abs(faulty.residuals.values[name] - clean.residuals.values[name])))
        if fsm[name][sensor]:
            assert d > 1e-3, (name, d)
        else:
            assert d == 0.0, (name, d)
