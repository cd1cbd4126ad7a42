"""The compiled plant loop (vehicle_models.kernel) against the numpy loop: same numbers, same contract."""
import dataclasses

import numpy as np
import pytest

from diagbench.core.errors import ConfigError
from diagbench.simulation.scenario import load_scenario
from vehicle_models.kernel import loop as kernel
from vehicle_models.integrate import run_plant
from vehicle_models.params import load_vehicle
from vehicle_models.plant import LinearPlant, NonlinearPlant

SEDAN = load_vehicle("sedan")
SUV = load_vehicle("suv")
needs_numba = pytest.mark.skipif(not kernel.available(), reason="numba not installed (pip install -e '.[fast]')")


def rel_diff(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def variant(v, name):
    relax = {"tire_relaxation": {"relaxation_length": 0.5}}
    compliant = dataclasses.replace(v.steering, compliance=2e-6)
    return {"nonlinear": v, "relaxation": dataclasses.replace(v, effects=relax),
            "compliance": dataclasses.replace(v, steering=compliant),
            "relaxation+compliance": dataclasses.replace(v, effects=relax, steering=compliant)}[name]


@needs_numba
@pytest.mark.parametrize("name", ["nonlinear", "relaxation", "compliance", "relaxation+compliance"])
def test_closed_loop_lane_change_kernel_matches_numpy(name, monkeypatch):
    """The 100 km/h DLC (driver, actuator, saturating tyres) through simulate_plant, both loops."""
    from diagbench.simulation.pipeline import simulate_plant

    sc = load_scenario("fault_scenarios/paper_dlc_100kmh.yaml")
    sc = sc.replace(vehicle=variant(sc.vehicle, name), duration=3.0)
    t_nb, nb, steer_nb, _ = simulate_plant(sc, 2, 10)
    monkeypatch.setenv("DIAGBENCH_KERNEL", "numpy")
    assert not kernel.available()
    t_np, ref, steer_np, _ = simulate_plant(sc, 2, 10)
    np.testing.assert_array_equal(t_nb, t_np)
    assert set(nb) == set(ref)
    assert np.max(np.abs(ref["ay"])) > 4.0  # the tyres saturate: the nonlinear part is exercised
    for key in ref:
        assert rel_diff(nb[key], ref[key]) < 1e-12, key
    assert rel_diff(steer_nb, steer_np) < 1e-12


def open_loop_case(n=3, T=1501):
    t = np.arange(T) * 1e-3
    speed = 22.0 + 4.0 * t / t[-1]
    steer = np.stack([a * np.sin(2 * np.pi * 0.8 * t) for a in np.linspace(0.01, 0.06, n)])
    return t, speed, steer


@needs_numba
def test_per_run_vehicles_and_relaxation_lengths_match_numpy():
    """One vehicle per run, per-run relaxation (one run without lag), uneven time steps."""
    plant = NonlinearPlant([SEDAN, SUV, variant(SEDAN, "compliance")], relaxation_length=[0.6, 0.0, 0.3])
    t, speed, steer = open_loop_case()
    t = t + 1e-4 * np.sin(t)  # steps that differ
    rec = np.arange(0, t.size, 7)
    _, a = run_plant(plant, t, speed, steer, record=rec, kernel="numba")
    _, b = run_plant(plant, t, speed, steer, record=rec, kernel="numpy")
    for key in b:
        assert rel_diff(a[key], b[key]) < 1e-12, key


@needs_numba
def test_threaded_batch_gives_the_same_numbers_as_serial(monkeypatch):
    import numba

    n = kernel.THREADED_MIN_RUNS
    plant = NonlinearPlant(SEDAN, relaxation_length=0.4)
    t, speed, steer = open_loop_case(n, kernel.THREADED_MIN_STEPS // n + 2)
    out = []
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        try:
            out.append(run_plant(plant, t, speed, steer, kernel="numba")[1])
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for key in out[0]:
        np.testing.assert_array_equal(out[0][key], out[1][key])


@pytest.mark.parametrize("kern", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_array_callback_and_block_callback_give_identical_runs(kern):
    plant = NonlinearPlant(SEDAN)
    t, speed, steer = open_loop_case(2, 403)
    x0 = plant.x0(2)
    seen = []

    def per_step(k, tk, x):
        assert not x.flags.writeable  # the loop's state is not the callback's to change
        seen.append(k)
        return steer[:, k]

    rec = np.arange(0, t.size, 10)
    _, a = run_plant(plant, t, speed, steer, record=rec, kernel=kern)
    _, b = run_plant(plant, t, speed, per_step, x0=x0, record=rec, kernel=kern)
    calls = []
    _, c = run_plant(plant, t, speed, lambda k, tk, x: calls.append(k) or steer[:, k:k + 25], x0=x0, record=rec,
                     kernel=kern)
    assert seen == list(range(t.size)) and calls == list(range(0, t.size, 25))
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
        np.testing.assert_array_equal(a[key], c[key])


def test_numpy_loop_evaluates_outputs_as_step_by_step():
    """run_plant evaluates the outputs once on the recorded (n, R) states: the same as per step."""
    plant = NonlinearPlant([SEDAN, SUV], relaxation_length=[0.5, 0.2])
    t, speed, steer = open_loop_case(2, 201)
    _, rec = run_plant(plant, t, speed, steer, kernel="numpy")
    X = np.stack([rec[k] for k in plant.state_names], axis=-1)
    for k in (0, 57, 200):
        out = plant.outputs(t[k], X[:, k], np.stack([steer[:, k], np.full(2, speed[k])], axis=-1))
        for key, val in out.items():
            np.testing.assert_array_equal(rec[key][:, k], val)


def test_derivatives_keep_extra_leading_axes():
    """(n, 3, 7) and (n, 3, 5, 7) states (the EKF's sigma points) give the (n, 7) numbers element by element."""
    rng = np.random.default_rng(5)
    for plant in (NonlinearPlant([SEDAN, SUV]), NonlinearPlant([SEDAN, variant(SUV, "compliance")],
                                                              relaxation_length=[0.5, 0.0])):
        for shape in ((2, 3), (2, 3, 5)):
            x = rng.normal(size=shape + (plant.n_states,)) * 0.05
            u = np.stack([rng.normal(size=shape) * 0.03, 15.0 + 10.0 * rng.random(shape)], axis=-1)
            xdot = plant.derivatives(0.0, x, u)
            assert xdot.shape == x.shape
            flat_x = np.moveaxis(x.reshape(2, -1, plant.n_states), 1, 0)
            flat_u = np.moveaxis(u.reshape(2, -1, 2), 1, 0)
            for m in range(flat_x.shape[0]):
                np.testing.assert_array_equal(plant.derivatives(0.0, flat_x[m], flat_u[m]),
                                              xdot.reshape(2, -1, plant.n_states)[:, m])


def test_kernel_choice_errors(monkeypatch):
    t, speed, steer = open_loop_case(1, 11)
    with pytest.raises(ConfigError, match="kernel must be"):
        run_plant(NonlinearPlant(SEDAN), t, speed, steer, kernel="fortran")
    with pytest.raises(ConfigError, match="supports NonlinearPlant, not LinearPlant"):
        run_plant(LinearPlant(SEDAN), t, speed, steer, kernel="numba")
    assert kernel.plant_kernel(LinearPlant(SEDAN)) is None  # the default falls back to numpy
    run_plant(LinearPlant(SEDAN), t, speed, steer)
    monkeypatch.setenv("DIAGBENCH_KERNEL", "numpy")
    assert not kernel.available() and kernel.plant_kernel(NonlinearPlant(SEDAN)) is None
    with pytest.raises(ConfigError, match="DIAGBENCH_KERNEL=numpy"):
        run_plant(NonlinearPlant(SEDAN), t, speed, steer, kernel="numba")


@needs_numba
def test_kernel_refuses_a_batch_of_another_size_and_caches_per_physics_version():
    import numba

    from vehicle_models.kernel import compiled as kernel_numba
    k = kernel.PlantKernel(NonlinearPlant([SEDAN, SUV]))
    t, speed, steer = open_loop_case(3, 11)
    slot = np.full(t.size, -1, dtype=np.int64)
    with pytest.raises(ConfigError, match="built for 2 runs"):
        k.advance(np.zeros((3, 7)), t, speed, steer, 0, 5, slot, np.empty((3, 0, 7)), np.empty((3, 0, 2)))
    # the compiled code is cached in a folder named after the physics sources; numba's own setting is left alone
    assert kernel_numba._STAMP in kernel_numba.CACHE_DIR.name
    assert numba.config.CACHE_DIR != str(kernel_numba.CACHE_DIR)
