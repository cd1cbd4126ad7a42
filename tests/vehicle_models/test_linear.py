"""The linear 3-DOF model against textbook formulas and the paper's own matrices."""
import control
import numpy as np
import pytest
from scipy.linalg import expm

from diagbench.core.errors import ConfigError
from vehicle_models.linear import (
    SAE_TO_ISO, linear_matrices, linear_model, mass_matrix, paper_matrices, stability_derivatives,
    steady_state_yaw_gain, to_statespace,
)
from vehicle_models.params import G, load_vehicle

SPEEDS = [10.0, 23.6, 27.8, 40.0]


@pytest.fixture(params=["sedan", "suv"])
def vehicle(request):
    return load_vehicle(request.param)


def no_roll_coupling(v):
    return v.replace(roll_steer_rear=0.0, camber_thrust_front=0.0)


@pytest.mark.parametrize("vx", SPEEDS)
def test_steady_state_yaw_gain_textbook(vehicle, vx):
    v = no_roll_coupling(vehicle)
    ss = linear_model(v, vx).steady_state(1.0)
    L, K = v.wheelbase, v.mass / v.wheelbase * (v.lr / v.cornering_stiffness_front - v.lf / v.cornering_stiffness_rear)
    assert ss["yaw_rate"] == pytest.approx(vx / (L + K * vx**2), rel=1e-10)
    assert steady_state_yaw_gain(v, vx) == pytest.approx(vx / (L + K * vx**2), rel=1e-12)
    # python-control's DC gain of the exported system agrees
    sys = to_statespace(v, vx)
    assert control.dcgain(sys)[1] == pytest.approx(ss["yaw_rate"], rel=1e-9)


@pytest.mark.parametrize("vx", SPEEDS)
def test_understeer_gradient(vehicle, vx):
    v = no_roll_coupling(vehicle)
    ss = linear_model(v, vx).steady_state(0.01)
    ay = ss["out_ay"]
    assert ay == pytest.approx(vx * ss["yaw_rate"], rel=1e-10)  # steady state: a_y = v_x r
    K_measured = (0.01 - v.wheelbase * ss["yaw_rate"] / vx) / ay  # delta = L/R + K a_y
    assert K_measured == pytest.approx(v.understeer_gradient, rel=1e-9)


def test_steady_state_roll_gradient(vehicle):
    # roll moment balance: (k - M_s h_s g) phi = M_s h_s a_y
    ss = linear_model(vehicle, 25.0).steady_state(0.01)
    v = vehicle
    expected = v.sprung_mass * v.roll_arm / (v.roll_stiffness - v.sprung_mass * v.roll_arm * G)
    assert ss["roll"] / ss["out_ay"] == pytest.approx(expected, rel=1e-9)


def test_roll_understeer_adds_to_gradient():
    # rear roll steer (positive = understeer) raises the gradient by lf/L ... checked by force balance:
    v = load_vehicle("sedan").replace(camber_thrust_front=0.0)
    ss = linear_model(v, 25.0).steady_state(0.01)
    roll_grad = ss["roll"] / ss["out_ay"]
    K = (0.01 - v.wheelbase * ss["yaw_rate"] / 25.0) / ss["out_ay"]
    # rear axle steered by roll_steer_rear*phi: effective extra understeer = roll_steer_rear * roll_gradient
    assert K == pytest.approx(v.understeer_gradient + v.roll_steer_rear * roll_grad, rel=1e-9)


def test_paper_sign_error_corrected(vehicle):
    d = stability_derivatives(vehicle, 25.0)
    v = vehicle
    assert d["N_r"] == pytest.approx(-(v.lf**2 * v.cornering_stiffness_front + v.lr**2 * v.cornering_stiffness_rear) / 25.0)
    assert d["N_r"] < 0  # yaw damping


@pytest.mark.parametrize("vx", SPEEDS)
def test_paper_form_converts_to_iso(vehicle, vx):
    P, Q, R = paper_matrices(vehicle, vx)
    A_sae, B_sae = -np.linalg.solve(P, Q), np.linalg.solve(P, R)
    m = linear_model(vehicle, vx)
    T = SAE_TO_ISO
    np.testing.assert_allclose(T @ A_sae @ T, m.A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(-T @ B_sae, m.B, rtol=1e-12, atol=1e-12)  # delta_iso = -delta_sae
    # the ISO mass matrix is symmetric positive definite
    Pm = mass_matrix(vehicle)
    assert np.allclose(Pm, Pm.T) and np.all(np.linalg.eigvalsh(Pm) > 0)


def test_iso_signs_left_steer(vehicle):
    """Left steer: positive yaw rate and a_y; the body rolls right side down (positive roll)."""
    m = linear_model(vehicle, 23.6)
    ss = m.steady_state(np.deg2rad(1.0))
    assert ss["yaw_rate"] > 0 and ss["out_ay"] > 0 and ss["roll"] > 0
    # first instants of a step: a_y jumps positive (direct feedthrough of the front force)
    assert m.D[0, 0] > 0
    # exact step response 0.5 s after a left step
    n = 4
    Phi = expm(np.block([[m.A, m.B], [np.zeros((1, n + 1))]]) * 0.5)
    x = Phi[:n, n] * np.deg2rad(1.0)
    assert x[1] > 0 and x[3] > 0


def test_stable_at_all_speeds(vehicle):
    A, *_ = linear_matrices(vehicle, np.linspace(3, 60, 30))
    assert np.all(np.linalg.eigvals(A).real < 0)


def test_batched_equals_single(vehicle):
    vx = np.array([12.0, 30.0])
    A, B, C, D = linear_matrices(vehicle, vx)
    for i, s in enumerate(vx):
        m = linear_model(vehicle, s)
        np.testing.assert_allclose(A[i], m.A)
        np.testing.assert_allclose(C[i], m.C)
        np.testing.assert_allclose(D[i], m.D)


def test_ay_output_is_lateral_acceleration(vehicle):
    m = linear_model(vehicle, 20.0)
    x = np.array([0.3, 0.1, 0.02, 0.01])
    d = 0.02
    vdot = (m.A @ x + m.B[:, 0] * d)[0]
    assert (m.C[0] @ x + m.D[0, 0] * d) == pytest.approx(vdot + 20.0 * x[1])


def test_statespace_labels(vehicle):
    sys = to_statespace(vehicle, 23.6)
    assert sys.output_labels == ["ay", "yaw_rate", "roll_rate"]
    assert sys.input_labels == ["steer"]


@pytest.mark.parametrize("vx", [0.0, 0.5, -3.0])
def test_speed_near_zero_is_an_error(vehicle, vx):
    with pytest.raises(ConfigError, match="below 1 m/s"):
        linear_model(vehicle, vx)
