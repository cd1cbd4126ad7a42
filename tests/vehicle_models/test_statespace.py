"""The one interface of the linear models: LinearModel and AugmentedModel discretise and export alike."""
import numpy as np
import pytest

from diagbench.core.errors import ConfigError
from vehicle_models.effects import augmented_matrices, effects_of
from vehicle_models.linear import STATES, linear_model, to_statespace
from vehicle_models.lti import discretise, discretise_foh
from vehicle_models.params import load_vehicle
from vehicle_models.statespace import AugmentedModel, StateSpaceModel

SEDAN = load_vehicle("sedan")


def test_both_models_are_state_space_models_with_the_same_matrices_without_effects():
    lin, aug = linear_model(SEDAN, 20.0), augmented_matrices(SEDAN, 20.0)
    assert isinstance(lin, StateSpaceModel) and isinstance(aug, AugmentedModel) and isinstance(aug, StateSpaceModel)
    assert lin.states == STATES == aug.states
    for k in "ABCD":
        np.testing.assert_allclose(getattr(aug, k), getattr(lin, k), rtol=1e-12, atol=1e-12)


def test_discretise_is_the_lti_one():
    lin = linear_model(SEDAN, 20.0)
    aug = augmented_matrices(SEDAN, np.array([10.0, 30.0]), effects_of({"steering_lag": {"time_constant": 0.05}}))
    for m in (lin, aug):
        for got, want in zip(m.discretise(0.01), discretise(m.A, m.B, 0.01)):
            np.testing.assert_array_equal(got, want)
        for got, want in zip(m.discretise_foh(0.01), discretise_foh(m.A, m.B, 0.01)):
            np.testing.assert_array_equal(got, want)


def test_to_statespace_labels_the_model_and_refuses_what_it_cannot_hold():
    pytest.importorskip("control")
    sys = linear_model(SEDAN, 20.0).to_statespace(name="x")
    ref = to_statespace(SEDAN, 20.0)
    np.testing.assert_array_equal(sys.A, ref.A)
    assert sys.state_labels == ref.state_labels and sys.output_labels == ref.output_labels
    aug = augmented_matrices(SEDAN, 20.0, effects_of({"steering_dead_time": {"dead_time": 0.05}}), pade=True)
    assert aug.to_statespace().state_labels == list(aug.states)
    with pytest.raises(ConfigError, match="exact shift"):
        augmented_matrices(SEDAN, 20.0, effects_of({"steering_dead_time": {"dead_time": 0.05}})).to_statespace()
    with pytest.raises(ConfigError, match="one model"):
        augmented_matrices(SEDAN, np.array([10.0, 20.0])).to_statespace()
