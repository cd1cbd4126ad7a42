"""The model-validation loop on data with hidden effects (issue 3, deliverable 8).

Data come from the *nonlinear* plant with hidden effects and white sensor noise
(:mod:`diagbench.validation.synth`).  For every catalogue effect, ``explain``
must rank it first, recover its parameter within 20 % and remove at least half
of the overall NRMSE above the noise floor (the NRMSE of the noisy data against
its noise-free truth, on the same held-out window).
"""
import dataclasses

import numpy as np
import pytest

from diagbench.validation.explain import explain_signals as explain, explain_steps
from diagbench.validation.fit import fit_parameters
from diagbench.validation.synth import CATALOGUE_CASES, make_measurement
from vehicle_models.effects import EFFECTS
from vehicle_models.params import load_vehicle

pytestmark = pytest.mark.slow
DUR = 25.0

CASES = CATALOGUE_CASES
#: hidden a_y effects whose case drives the plant to 5 m/s^2, where its own tyres are no longer linear
TOGETHER_WITH_TYRES = ("accel_height",)


def test_every_catalogue_effect_has_a_case():
    assert set(CASES) == set(EFFECTS)


def heldout_floor(d, fit_fraction=0.7):
    return d.noise_floor(fit_fraction)["overall"]



@pytest.mark.parametrize("effect", sorted(CASES))
def test_explain_finds_the_hidden_effect(sedan, effect):
    params, opts = CASES[effect]
    d = make_measurement(sedan, {effect: params}, duration=DUR, seed=3, **opts)
    r = explain(sedan, d.t, d.steer, d.speed, d.y)
    top = r.ranking[0]
    if effect in TOGETHER_WITH_TYRES:
        # the plant's tyres saturate at the vehicle's friction: at 5 m/s^2 that nonlinearity (yaw and roll rate)
        # is in the data beside the hidden a_y effect, and the two are named together, each at its value
        assert top["effect"] == f"{effect}+tire_saturation" == r.verdict and top["significant"], r.ranking[:3]
        assert r.verdict_all_params["tire_saturation"]["friction"] == pytest.approx(sedan.friction, rel=0.1)
        top = dict(top, params=r.verdict_all_params[effect])
    else:
        assert top["effect"] == effect, [(x["effect"], x["overall_nrmse"]) for x in r.ranking[:3]]
        assert r.verdict == effect and top["significant"]
    for p, true in params.items():
        got = top["params"][p]
        spec = EFFECTS[effect].params[p]
        assert abs(got - true) <= 0.2 * abs(true) + 0.01 * (spec.upper - spec.lower), (p, got, true)
    base, floor = r.baseline["overall_nrmse"], heldout_floor(d)
    assert base - top["overall_nrmse"] >= 0.5 * (base - floor), (base, top["overall_nrmse"], floor)
    # the evidence names a signal and a lag
    assert top["evidence"]["signal"] in ("ay", "yaw_rate", "roll_rate")
    assert "lag_before" in top["evidence"]


def test_clean_data_gives_no_verdict(sedan):
    d = make_measurement(sedan, {}, duration=DUR, seed=4)
    r = explain(sedan, d.t, d.steer, d.speed, d.y)
    assert r.verdict is None
    assert "noise" in r.advice


def test_wrong_cornering_stiffness_is_a_parameter_problem(sedan):
    truth = sedan
    wrong = dataclasses.replace(sedan, cornering_stiffness_front=1.25 * sedan.cornering_stiffness_front,
                                cornering_stiffness_rear=1.25 * sedan.cornering_stiffness_rear)
    d = make_measurement(truth, {}, duration=DUR, seed=5)
    r = explain(wrong, d.t, d.steer, d.speed, d.y)
    assert r.verdict == "cornering_stiffness_scale"
    assert r.verdict_category == "parameter"
    assert "diagbench fit" in r.advice and "parameter" in r.advice
    assert r.verdict_params["scale"] == pytest.approx(0.8, rel=0.05)


def test_two_hidden_effects_found_by_two_steps(sedan):
    hidden = {"steering_dead_time": {"dead_time": 0.08}, "accel_lever_arm": {"x": 0.8}}
    d = make_measurement(sedan, hidden, duration=DUR, seed=6)
    steps = explain_steps(sedan, d.t, d.steer, d.speed, d.y, steps=2).steps
    found = [s.verdict for s in steps]
    assert sorted(found) == sorted(hidden)
    final = steps[-1].verdict_all_params
    assert final["steering_dead_time"]["dead_time"] == pytest.approx(0.08, rel=0.2)
    assert final["accel_lever_arm"]["x"] == pytest.approx(0.8, rel=0.2)
    # the error falls at each step
    e = [steps[0].baseline["overall_nrmse"]] + [s.best["overall_nrmse"] for s in steps]
    hist = [h["overall_nrmse"] for h in steps[0].error_history()]
    assert hist[:3] == e
    # the joint re-fit of both effects on all data (in sample) ends at least as low
    assert steps[0].error_history()[-1]["model"].startswith("joint re-fit") and hist[-1] <= e[-1] + 1e-3
    assert e[0] > e[1] > e[2]


def test_negative_dead_time_is_allowed_and_explained(sedan):
    # the logged steer lags the vehicle by 60 ms (logger latency): the model needs a negative dead time
    d = make_measurement(sedan, {}, duration=DUR, seed=7)
    k = 6
    late_steer = np.concatenate([np.zeros(k), d.steer[:-k]])
    r = explain(sedan, d.t, late_steer, d.speed, d.y, candidates=["steering_dead_time", "steering_lag"])
    assert r.verdict == "steering_dead_time"
    assert r.verdict_params["dead_time"] == pytest.approx(-0.06, abs=0.012)
    assert "logged steer lags the vehicle" in r.advice


def test_fit_recovers_known_parameters_within_5_percent(sedan):
    truth = dataclasses.replace(sedan, cornering_stiffness_front=90000.0, cornering_stiffness_rear=140000.0,
                                roll_stiffness=80000.0, roll_damping=7000.0)
    d = make_measurement(truth, {}, duration=DUR, seed=8)
    names = ["cornering_stiffness_front", "cornering_stiffness_rear", "roll_stiffness", "roll_damping"]
    fr = fit_parameters(sedan, {"tire_saturation": {"friction": sedan.friction}}, names, d.t, d.steer,
                        d.speed, d.y)
    for n, got, se in zip(names, fr.values_, fr.std_errors_):
        want = getattr(truth, n)
        assert abs(got - want) <= 0.05 * want, (n, got, want)
        assert np.isfinite(se) and se > 0
    assert np.mean(list(fr.nrmse_after.values())) < np.mean(list(fr.nrmse_before.values()))


def test_fit_standard_errors_match_the_monte_carlo_spread(sedan):
    """On data from the model itself plus white noise, the reported SE must match the spread of the estimates."""
    from vehicle_models.response import simulate_models
    from diagbench.validation.synth import DEFAULT_NOISE

    d0 = make_measurement(sedan, {}, duration=15.0, seed=0)
    truth = simulate_models([(sedan, [])], d0.t, d0.steer, d0.speed)[0]
    names = ["cornering_stiffness_front", "roll_stiffness"]
    mask = np.zeros(truth.shape[0], bool)
    mask[: int(0.7 * truth.shape[0])] = True  # as explain does: the SE must count only the scored samples
    vals, ses = [], []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        y = truth + np.stack([DEFAULT_NOISE[k] * rng.standard_normal(truth.shape[0])
                              for k in ("ay", "yaw_rate", "roll_rate")], axis=-1)
        fr = fit_parameters(sedan, {}, names, d0.t, d0.steer, d0.speed, y, mask=mask)
        vals.append(fr.values_)
        ses.append(fr.std_errors_)
    spread = np.std(vals, axis=0, ddof=1)
    reported = np.mean(ses, axis=0)
    # 10 samples: the spread itself is uncertain by ~25 %
    assert np.all(reported > 0.6 * spread) and np.all(reported < 1.6 * spread), (reported, spread)


def test_a_parameter_verdict_refits_the_parameters_instead_of_adding_a_pseudo_effect(sedan):
    """explain --steps: cornering_stiffness_scale is a wrong value, so the stiffnesses are re-fitted into the vehicle."""
    wrong = dataclasses.replace(sedan, cornering_stiffness_front=1.25 * sedan.cornering_stiffness_front,
                                cornering_stiffness_rear=1.25 * sedan.cornering_stiffness_rear)
    d = make_measurement(sedan, {}, duration=DUR, seed=5)
    r = explain_steps(wrong, d.t, d.steer, d.speed, d.y, steps=2,
                      candidates=["cornering_stiffness_scale", "steering_dead_time"])
    assert r.steps[0].verdict == "cornering_stiffness_scale" and r.steps[0].refitted
    final = r.final_vehicle()
    assert "cornering_stiffness_scale" not in final.effects
    for k in ("cornering_stiffness_front", "cornering_stiffness_rear"):
        assert getattr(final, k) == pytest.approx(getattr(sedan, k), rel=0.05), k
    assert r.error_history()[1]["model"].startswith("fit cornering_stiffness_front")
