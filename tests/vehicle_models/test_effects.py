"""The effect catalogue: registry contract, schema errors, and the linear forms against physics."""
import numpy as np
import pytest
from scipy.linalg import expm

from diagbench.core.errors import ConfigError
from vehicle_models.effects import EFFECTS, augmented_matrices, effects_of, make_effect, validate_effects
from vehicle_models.linear import linear_matrices
from vehicle_models.params import G, load_vehicle, vehicle_from_dict



@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_registry_contract(name):
    cls = EFFECTS[name]
    assert cls.name == name and cls.doc and cls.observers and cls.category in ("physics", "sensor", "parameter")
    e = make_effect(name, {})
    assert make_effect(name, e.to_dict()).to_dict() == e.to_dict()
    for p, spec in cls.params.items():
        assert spec.lower <= spec.initial <= spec.upper


def test_fixed_names_and_parameters():
    want = {"steering_dead_time": {"dead_time"}, "steering_lag": {"time_constant"}, "tire_saturation": {"friction"},
            "tire_relaxation": {"relaxation_length"}, "accel_lever_arm": {"x"}, "roll_gravity": set(),
            "sensor_bias": {"ay", "yaw_rate", "roll_rate"}, "cornering_stiffness_scale": {"scale"}}
    for name, params in want.items():
        assert set(EFFECTS[name].params) == params


def test_schema_errors_and_units():
    with pytest.raises(ConfigError, match=r"unknown effect 'steering_deadtime' \(did you mean 'steering_dead_time'\?\)"):
        validate_effects({"steering_deadtime": {}}, "car.yaml.effects")
    with pytest.raises(ConfigError, match=r"unknown parameter 'delay'; expected \['dead_time'\]"):
        validate_effects({"steering_dead_time": {"delay": 0.1}}, "car.yaml.effects")
    with pytest.raises(ConfigError, match=r"dead_time: unit 'm' is a length, expected a time"):
        validate_effects({"steering_dead_time": {"dead_time": "80 m"}}, "car.yaml.effects")
    assert validate_effects({"steering_dead_time": {"dead_time": "80 ms"}})["steering_dead_time"]["dead_time"] == \
        pytest.approx(0.08)


def test_vehicle_file_effects_round_trip(sedan):
    d = sedan.to_dict()
    d["effects"] = {"steering_dead_time": {"dead_time": "60 ms"}, "roll_gravity": {}}
    v = vehicle_from_dict(d)
    assert v.effects == {"steering_dead_time": {"dead_time": pytest.approx(0.06)}, "roll_gravity": {}}
    assert vehicle_from_dict(v.to_dict()).effects == v.effects


def test_no_effects_is_the_linear_model(sedan):
    m = augmented_matrices(sedan, 25.0, [])
    A, B, C, D = linear_matrices(sedan, 25.0)
    np.testing.assert_allclose(m.A, A)
    np.testing.assert_allclose(m.C, C)
    np.testing.assert_allclose(m.D, D)


def test_relaxation_tends_to_linear_model_and_slows_the_response(sedan):
    A, B, C, D = linear_matrices(sedan, 25.0)
    ss = C @ -np.linalg.solve(A, B[:, 0]) + D[:, 0]
    for sigma in (1e-4, 0.6):
        m = augmented_matrices(sedan, 25.0, effects_of({"tire_relaxation": {"relaxation_length": sigma}}))
        ssm = m.C @ -np.linalg.solve(m.A, m.B[:, 0]) + m.D[:, 0]
        np.testing.assert_allclose(ssm[:2], ss[:2], rtol=1e-9)  # steady state unchanged
        # the lag pole is -v_x / sigma
        ev = np.linalg.eigvals(m.A)
        if sigma > 0.1:
            assert np.min(np.abs(ev.real + 25.0 / sigma)) < 0.5 * 25.0 / sigma
    # no direct feedthrough of steer to a_y with relaxation (the force builds up)
    m = augmented_matrices(sedan, 25.0, effects_of({"tire_relaxation": {"relaxation_length": 0.6}}))
    assert abs(m.D[0, 0]) < 1e-12 < abs(D[0, 0])


def test_lever_arm_and_roll_gravity_rows(sedan):
    x = np.array([0.3, 0.1, 0.02, 0.01])
    d = 0.02
    A, B, C, D = linear_matrices(sedan, 20.0)
    ay = C[0] @ x + D[0, 0] * d
    rdot = A[1] @ x + B[1, 0] * d
    m = augmented_matrices(sedan, 20.0, effects_of({"accel_lever_arm": {"x": 0.7}, "roll_gravity": {}}))
    assert m.C[0] @ x + m.D[0, 0] * d == pytest.approx(ay + 0.7 * rdot + G * x[3])


def test_lag_and_pade_step_responses(sedan):
    """Steering lag: the steer reaching the tyres is 1 - exp(-t/tau); Padé: all-pass with the delay's phase."""
    tau = 0.08
    m = augmented_matrices(sedan, 25.0, effects_of({"steering_lag": {"time_constant": tau}}))
    n = m.A.shape[0]
    t = 0.05
    Phi = expm(np.block([[m.A, m.B], [np.zeros((1, n + 1))]]) * t)
    assert Phi[n - 1, n] == pytest.approx(1 - np.exp(-t / tau), rel=1e-9)  # the filter state
    m = augmented_matrices(sedan, 25.0, effects_of({"steering_dead_time": {"dead_time": 0.1}}), pade=True)
    assert m.A.shape == (5, 5) and m.delay == 0.0
    # DC gain of the whole model is unchanged by a delay
    A, B, C, D = linear_matrices(sedan, 25.0)
    np.testing.assert_allclose(m.C @ -np.linalg.solve(m.A, m.B[:, 0]) + m.D[:, 0],
                               C @ -np.linalg.solve(A, B[:, 0]) + D[:, 0], rtol=1e-9, atol=1e-12)
    m2 = augmented_matrices(sedan, 25.0, effects_of({"steering_dead_time": {"dead_time": 0.1}}), pade=False)
    assert m2.delay == pytest.approx(0.1) and m2.A.shape == (4, 4)
    neg = augmented_matrices(sedan, 25.0, effects_of({"steering_dead_time": {"dead_time": -0.05}}), pade=True)
    assert neg.A.shape == (4, 4)  # a logging latency is not passed to the observers


def test_bias_offsets_and_stiffness_scale(sedan):
    m = augmented_matrices(sedan, 25.0, effects_of({"sensor_bias": {"ay": 0.3, "yaw_rate": 0.01, "roll_rate": 0}}))
    np.testing.assert_allclose(m.offset, [0.3, 0.01, 0.0])
    m = augmented_matrices(sedan, 25.0, effects_of({"cornering_stiffness_scale": {"scale": 0.8}}))
    v2 = sedan.replace(cornering_stiffness_front=0.8 * sedan.cornering_stiffness_front,
                       cornering_stiffness_rear=0.8 * sedan.cornering_stiffness_rear)
    np.testing.assert_allclose(m.A, linear_matrices(v2, 25.0)[0])


@pytest.mark.parametrize("phi", [0.02, -0.05, 0.1])
def test_roll_gravity_sign_from_the_specific_force(phi):
    """An accelerometer rolled right side down by phi reads the specific force a - g_vec on its y axis.

    ISO axes, z up: g_vec = (0, 0, -g), so the specific force of a body accelerating a_y to the left is
    (0, a_y, +g); the rolled sensor's y axis is (0, cos phi, sin phi).
    """
    ay = 3.0
    f = np.array([0.0, ay, G])
    y_axis = np.array([0.0, np.cos(phi), np.sin(phi)])
    reading = f @ y_axis
    sig = {"ay": np.array([ay]), "roll": np.array([phi]), "yaw_acc": np.zeros(1), "yaw_rate": np.zeros(1),
           "roll_rate": np.zeros(1)}
    make_effect("roll_gravity").nonlinear_output(sig)
    # the effect neglects the cos(phi) ~ 1 - phi^2/2 on a_y
    assert sig["ay"][0] == pytest.approx(reading, abs=ay * phi**2)
    assert np.sign(sig["ay"][0] - ay) == np.sign(phi)


def test_a_plugin_effect_as_in_the_readme(sedan):
    """The README's plugin example: one class, registered by name, reaches the linear model and simulations."""
    from vehicle_models.effects import Effect, ParamSpec, register
    from vehicle_models.response import simulate_model

    @register
    class YawRateScale(Effect):
        name = "yaw_rate_scale_test"
        params = {"scale": ParamSpec("dimensionless", default=1.0, lower=0.8, upper=1.2, initial=1.0)}
        doc = "The yaw-rate sensor reads scale times the true yaw rate."
        category = "sensor"
        observers = "yaw-rate output row scaled"

        def output_terms(self, m):
            m.C[..., 1, :] *= self.values["scale"]

        def nonlinear_output(self, sig):
            sig["yaw_rate"] = sig["yaw_rate"] * self.values["scale"]

    try:
        effs = validate_effects({"yaw_rate_scale_test": {"scale": 1.1}})
        m = augmented_matrices(sedan, 25.0, effects_of(effs))
        np.testing.assert_allclose(m.C[1], 1.1 * linear_matrices(sedan, 25.0)[2][1])
        t = np.arange(0, 5, 0.01)
        steer = 0.01 * np.sin(2 * np.pi * 0.5 * t)
        base = simulate_model(sedan, t, steer, np.full(t.size, 25.0), effects=[])
        for fx in (effs, {**effs, "tire_saturation": {"friction": 1.0}}):  # linear and nonlinear paths
            y = simulate_model(sedan, t, steer, np.full(t.size, 25.0), effects=effects_of(fx))
            np.testing.assert_allclose(y["yaw_rate"], 1.1 * base["yaw_rate"], rtol=2e-2, atol=1e-4)
    finally:
        EFFECTS.pop("yaw_rate_scale_test")
