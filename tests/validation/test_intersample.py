"""How the model treats the input between samples: linear (first-order hold, logs) or held (plant loop).

A logged steering angle is a continuous signal sampled; a model that holds
each sample until the next lags its states by half a sample against the data.
Checked against scipy's ``lsim`` (linear interpolation of the input, an
independent discretisation) and against the independent reference simulator
of ``tests/refsim`` (``solve_ivp`` of a two-track car on a continuous steer).
"""
import numpy as np
import pytest
from scipy.signal import lsim

from diagbench.core.errors import ArgumentError, ConfigError
from tests.refsim.logs import make_log
from tests.refsim.model import CARS, linear_equivalent_yaml
from vehicle_models.effects import effects_of
from vehicle_models.integrate import run_plant
from vehicle_models.linear import body_matrices
from vehicle_models.lti import discretise, discretise_foh
from vehicle_models.params import load_vehicle
from vehicle_models.plant import NonlinearPlant
from vehicle_models.response import simulate_model, simulate_models



def _nrmse(a, b):
    return np.sqrt(np.mean((a - b) ** 2, axis=0)) / np.std(b, axis=0)


def test_foh_weights_sum_to_the_zoh_input_matrix_and_match_lsim(sedan):
    A, B, _ = body_matrices(sedan, 20.0)
    Ad, B0, B1 = discretise_foh(A, B, 0.01)
    Az, Bz = discretise(A, B, 0.01)
    np.testing.assert_allclose(Ad, Az, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(B0 + B1, Bz, rtol=1e-10, atol=1e-14)
    # the recursion x+ = Ad x + B0 u_k + B1 u_k+1 against lsim's exact response to a piecewise-linear input
    t = np.arange(0, 5, 0.01)
    u = np.deg2rad(2) * np.sin(2 * np.pi * 1.3 * t) + np.deg2rad(1) * np.sign(np.sin(2 * np.pi * 0.3 * t))
    _, _, x_ref = lsim((A, B, np.eye(4), np.zeros((4, 1))), u, t, interp=True)
    x = np.zeros(4)
    X = [x]
    for k in range(t.size - 1):
        x = Ad @ x + B0[:, 0] * u[k] + B1[:, 0] * u[k + 1]
        X.append(x)
    np.testing.assert_allclose(np.array(X), x_ref, atol=1e-9 * np.abs(x_ref).max())


def test_simulate_model_from_rest_equals_lsim_of_the_body_at_constant_speed(sedan):
    """``a_y = v_y' + v_x r`` and the rates of lsim (linear interpolation) vs the model's foh path."""
    vx = 22.0
    A, B, _ = body_matrices(sedan, vx)
    C = np.vstack([A[0] + np.array([0, vx, 0, 0]), [0, 1, 0, 0], [0, 0, 1, 0]])
    D = np.array([[B[0, 0]], [0], [0]])
    t = np.arange(0, 8, 0.01)
    rng = np.random.default_rng(3)
    steer = np.convolve(rng.standard_normal(t.size), np.ones(25) / 25, mode="same") * np.deg2rad(3)
    _, ref, _ = lsim((A, B, C, D), steer, t, interp=True)
    got = simulate_model(sedan, t, steer, np.full(t.size, vx), effects=[])
    y = np.column_stack([got["ay"], got["yaw_rate"], got["roll_rate"]])
    assert np.all(_nrmse(y, ref) < 1e-6), _nrmse(y, ref)
    zoh = simulate_model(sedan, t, steer, np.full(t.size, vx), effects=[], intersample="zoh")
    yz = np.column_stack([zoh["ay"], zoh["yaw_rate"], zoh["roll_rate"]])
    assert np.all(_nrmse(yz, ref) > 1e-3)  # a held input lags: measurably worse


@pytest.fixture(scope="module")
def ref_small(tmp_path_factory):
    """A clean reference log in the linear range (|a_y| <= 0.5 m/s^2) and the car's linear-equivalent file."""
    car = CARS["sedan"]
    p = tmp_path_factory.mktemp("foh") / "car.yaml"
    p.write_text(linear_equivalent_yaml(car), encoding="utf-8")
    log = make_log(car, excitation="sweep", start="mid", hidden={}, noise="none", seed=3, ay_peak=0.5)
    return load_vehicle(str(p)), log


@pytest.mark.parametrize("effects", [[], ["tire_saturation"]])
def test_reference_log_in_the_linear_range_is_matched_with_foh_and_not_with_zoh(ref_small, effects):
    """The two-track reference, integrated continuously, is the linear model to 0.3 % with foh (linear and
    nonlinear path); holding the samples leaves 1.5-5 % (the half-sample lag)."""
    v, log = ref_small
    effs = effects_of({"tire_saturation": {"friction": v.friction}} if effects else {})
    y = np.column_stack([log["ay"], log["yaw_rate"], log["roll_rate"]])
    got = {m: _nrmse(simulate_models([(v, effs)], log["time"], log["steer"], log["speed"], y=y,
                                     intersample=m)[0], y) for m in ("foh", "zoh")}
    assert np.all(got["foh"] < 0.003), got
    assert np.all(got["zoh"] > 0.01), got


def test_bad_intersample_and_output_inputs_are_refused(sedan):
    t = np.arange(0, 1, 0.01)
    with pytest.raises(ArgumentError, match="intersample"):
        simulate_models([(sedan, [])], t, np.zeros(t.size), np.full(t.size, 20.0), intersample="linear")
    plant = NonlinearPlant(sedan)
    with pytest.raises(ConfigError, match="output_inputs must have shape"):
        run_plant(plant, t, np.full(t.size, 20.0), np.zeros((1, t.size)), output_inputs=np.zeros((1, 3, 3)))


def test_cli_intersample_option(tmp_path, capsys):
    """``--intersample`` reaches the model: on a reference log, zoh is measurably worse; a bad value exits 2."""
    import json

    from diagbench.cli.main import main
    from tests.refsim.logs import write_csv

    car = CARS["sedan"]
    log = make_log(car, excitation="random", start="turn", hidden={}, duration=12.0, noise="none", seed=5,
                   ay_peak=1.0)
    (tmp_path / "car.yaml").write_text(linear_equivalent_yaml(car), encoding="utf-8")
    csv = write_csv(log, tmp_path / "log.csv")
    got = {}
    for mode in ("foh", "zoh"):
        out = tmp_path / mode
        code = main(["compare", "--vehicle", str(tmp_path / "car.yaml"), "--data", str(csv), "--out", str(out),
                     "--intersample", mode])
        assert code == 0, capsys.readouterr().err
        doc = json.loads((out / "compare.json").read_text())
        assert doc["startup"]["intersample"] == mode
        got[mode] = doc["signals"]["yaw_rate"]["nrmse"]
    assert got["zoh"] > 5 * got["foh"], got
    with pytest.raises(SystemExit) as ex:
        main(["explain", "--vehicle", str(tmp_path / "car.yaml"), "--data", str(csv), "--out", str(tmp_path / "bad"),
              "--intersample", "linear"])
    err = capsys.readouterr().err
    assert ex.value.code == 2 and "--intersample" in err and "linear" in err
    assert not (tmp_path / "bad").exists()
