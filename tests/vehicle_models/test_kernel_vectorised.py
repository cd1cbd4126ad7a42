"""The vectorised compiled plant loop: its elementary functions, and the same numbers as numpy (batches, single
runs, varied vehicles and effects), whatever a run's place in the batch or the argument layouts."""
import dataclasses

import numpy as np
import pytest

from diagbench.simulation.scenario import load_scenario
from vehicle_models.kernel import loop as kernel
from vehicle_models.actuators import SteeringActuator
from vehicle_models.effects.chain import SteerPath
from vehicle_models.integrate import run_plant
from vehicle_models.component_params import SteeringParams
from vehicle_models.params import load_vehicle
from vehicle_models.plant import NonlinearPlant

pytestmark = pytest.mark.skipif(not kernel.available(), reason="numba not installed (pip install -e '.[fast]')")

SEDAN, SUV = load_vehicle("sedan"), load_vehicle("suv")
#: numba against numpy: relative to each signal's peak (both use ~1 ulp elementary functions; measured ~1e-14)
TOL = 1e-12


def rel_diff(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def compliant(v, k=2e-6):
    return dataclasses.replace(v, steering=dataclasses.replace(v.steering, compliance=k))


def with_effects(v, effects):
    return dataclasses.replace(v, effects=effects)


@pytest.fixture(scope="module")
def elementary():
    import numba

    from vehicle_models.kernel import compiled as K
    def loop(fn):
        @numba.njit(error_model="numpy")
        def run(x, out):
            for i in range(x.size):
                out[i] = fn(x[i])
        return run

    return {"atan": (loop(K.atan), np.arctan), "sin": (loop(K.sin), np.sin), "cos": (loop(K.cos), np.cos)}


def ulps(y, x, ref):
    """|y - ref(x)| in units of the last place of ref(x), the reference in extended precision."""
    exact = ref(x.astype(np.longdouble))
    return np.abs(y.astype(np.longdouble) - exact) / np.spacing(np.abs(exact.astype(np.float64))).astype(np.longdouble)


@pytest.mark.parametrize("name,lo,hi,max_ulp", [("atan", -1.0, 1.0, 1.5), ("atan", -40.0, 40.0, 1.5),
                                                ("sin", -3.2, 3.2, 2.0), ("sin", -200.0, 200.0, 2.0),
                                                ("cos", -3.2, 3.2, 2.0), ("cos", -1e5, 1e5, 3.0)])
def test_elementary_functions_are_accurate_to_a_few_ulp(elementary, name, lo, hi, max_ulp):
    fn, ref = elementary[name]
    x = np.random.default_rng(3).uniform(lo, hi, 200_000)
    out = np.empty_like(x)
    fn(x, out)
    assert float(np.max(ulps(out, x, ref))) <= max_ulp


def test_elementary_functions_special_values(elementary):
    atan, _ = elementary["atan"]
    x = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1e-300, 5e-324, 1e300, -1e300, np.sqrt(2) - 1, 1 + np.sqrt(2)])
    out = np.empty_like(x)
    atan(x, out)
    np.testing.assert_array_equal(np.signbit(out[:2]), [False, True])
    assert out[2] == np.pi / 2 and out[3] == -np.pi / 2 and np.isnan(out[4])
    np.testing.assert_allclose(out[5:], np.arctan(x[5:]), rtol=3e-16, atol=0)
    big = np.exp(np.random.default_rng(4).uniform(-60, 60, 50_000))
    out = np.empty_like(big)
    atan(big, out)
    assert float(np.max(ulps(out, big, np.arctan))) <= 2.0
    for name in ("sin", "cos"):
        fn, ref = elementary[name]
        x = np.array([0.0, np.pi / 2, np.pi, 1e-300, np.nan, np.inf])
        out = np.empty_like(x)
        fn(x, out)
        np.testing.assert_allclose(out[:4], ref(x[:4]), rtol=0, atol=3e-16)
        assert np.isnan(out[4]) and np.isnan(out[5])


def open_loop(n, T=1501, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(T) * 1e-3
    speed = 20.0 + 8.0 * t / t[-1]
    amp = rng.uniform(0.01, 0.09, n)  # the largest saturate the tyres
    steer = amp[:, None] * np.sin(2 * np.pi * rng.uniform(0.4, 1.2, n)[:, None] * t[None, :])
    return t, speed, steer


PLANTS = {
    "one vehicle": lambda n: NonlinearPlant(SEDAN),
    "one per run": lambda n: NonlinearPlant([SEDAN, SUV, compliant(SEDAN, 0.0)] * (n // 3) + [SUV] * (n % 3)),
    "relaxation per run": lambda n: NonlinearPlant(SUV, relaxation_length=np.linspace(0.0, 0.8, n)),
    "compliance": lambda n: NonlinearPlant(compliant(SUV)),
    "compliance, relaxation, per run": lambda n: NonlinearPlant(
        [compliant(SEDAN), compliant(SUV, 4e-6)] * (n // 2) + [compliant(SEDAN)] * (n % 2),
        relaxation_length=0.4),
}


@pytest.mark.parametrize("name", PLANTS)
def test_batch_matches_numpy(name):
    """11 runs (vector lanes and a scalar remainder), saturating steer, every output and state."""
    n = 11
    plant = PLANTS[name](n)
    t, speed, steer = open_loop(n)
    rec = np.arange(0, t.size, 5)
    _, a = run_plant(plant, t, speed, steer, record=rec, kernel="numba")
    _, b = run_plant(plant, t, speed, steer, record=rec, kernel="numpy")
    assert np.max(np.abs(b["ay"])) > 5.0  # beyond the linear range
    for key in b:
        assert rel_diff(a[key], b[key]) < TOL, key


SIGMA = np.linspace(0.0, 0.8, 13)
ALONE = {  # a batch of 13 runs, and run i alone
    "one vehicle": (lambda: NonlinearPlant(SEDAN), lambda i: NonlinearPlant(SEDAN)),
    "relaxation per run": (lambda: NonlinearPlant(SUV, relaxation_length=SIGMA),
                           lambda i: NonlinearPlant(SUV, relaxation_length=float(SIGMA[i]))),
    "compliance": (lambda: NonlinearPlant(compliant(SUV)), lambda i: NonlinearPlant(compliant(SUV))),
}


@pytest.mark.parametrize("name", ALONE)
def test_a_run_gives_the_same_bits_alone_and_anywhere_in_a_batch(name):
    """The runs of a batch are integrated with the same operations wherever they sit (vector lanes, the
    scalar remainder): one run alone gives its numbers bit for bit."""
    batch_plant, alone_plant = ALONE[name]
    t, speed, steer = open_loop(13, T=801, seed=1)
    _, batch = run_plant(batch_plant(), t, speed, steer, kernel="numba")
    for i in (0, 5, 12):
        _, alone = run_plant(alone_plant(i), t, speed, steer[i:i + 1], kernel="numba")
        for key in alone:
            np.testing.assert_array_equal(alone[key][0], batch[key][i], err_msg=key)


def test_threaded_blocks_that_do_not_divide_the_batch_give_the_serial_numbers():
    import numba

    n = kernel.THREADED_MIN_RUNS + 3
    plant = NonlinearPlant([SEDAN, SUV] * (n // 2) + [SEDAN], relaxation_length=0.3)
    t, speed, steer = open_loop(n, T=kernel.THREADED_MIN_STEPS // n + 5, seed=2)
    out = []
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        try:
            out.append(run_plant(plant, t, speed, steer, kernel="numba")[1])
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for key in out[0]:
        np.testing.assert_array_equal(out[0][key], out[1][key])


DT = 1e-3


def actuated(plant, n, kern, p, path, every=10, N=1201):
    t = np.arange(N) * DT
    speed = np.full(N, 24.0)
    act = SteeringActuator(p, DT, n)
    sp = None if path is None else SteerPath(*path, DT, n)
    gains = np.linspace(0.5, 1.5, n)

    def driver(k, tk, x):  # yaw-rate feedback around a sine: the command depends on the state
        return gains * (0.06 * np.sin(2 * np.pi * 0.7 * tk) - 0.3 * x[:, 1])

    angle = np.empty((n, N))
    _, rec = run_plant(plant, t, speed, driver, x0=plant.x0(n), kernel=kern, actuator=act, steer_path=sp,
                       every=every, actuator_angle=angle)
    return angle, rec


@pytest.mark.parametrize("n", [1, 9])
@pytest.mark.parametrize("p,path", [(SteeringParams(), None),
                                    (SteeringParams(dead_time=0.021, time_constant=0.03, max_angle=0.5,
                                                    max_rate=1.5), (0.0137, (0.02, 0.004))),
                                    (SteeringParams(dead_time=0.0, time_constant=0.0, max_angle=0.04,
                                                    max_rate=0.2), (0.0253, ()))])
def test_closed_loop_with_actuator_and_steer_path_matches_numpy(n, p, path):
    plant = NonlinearPlant([compliant(SUV)] * n, relaxation_length=0.5) if n > 1 else NonlinearPlant(SEDAN)
    a_nb, nb = actuated(plant, n, "numba", p, path)
    a_np, ref = actuated(plant, n, "numpy", p, path)
    assert rel_diff(a_nb, a_np) < TOL
    for key in ref:
        assert rel_diff(nb[key], ref[key]) < TOL, key


@pytest.mark.parametrize("effects", [{"steering_dead_time": {"dead_time": 0.03},
                                      "steering_lag": {"time_constant": 0.05},
                                      "tire_relaxation": {"relaxation_length": 0.6}}, {}])
def test_simulate_plant_lane_change_at_the_limit_matches_numpy(effects, monkeypatch):
    from diagbench.simulation.pipeline import simulate_plant

    sc = load_scenario("fault_scenarios/paper_dlc_100kmh.yaml")
    sc = sc.replace(vehicle=with_effects(sc.vehicle, effects), duration=2.5)
    vehicles = [sc.vehicle, with_effects(compliant(sc.vehicle), effects), with_effects(SUV, effects)]
    t_nb, nb, steer_nb, _ = simulate_plant(sc, vehicles=vehicles)
    monkeypatch.setenv("DIAGBENCH_KERNEL", "numpy")
    t_np, ref, steer_np, _ = simulate_plant(sc, vehicles=vehicles)
    np.testing.assert_array_equal(t_nb, t_np)
    assert np.max(np.abs(ref["ay"])) > 4.0
    for key in ref:
        assert rel_diff(nb[key], ref[key]) < TOL, key
    assert rel_diff(steer_nb, steer_np) < TOL


def test_arrays_of_another_layout_or_dtype_give_the_same_numbers_without_a_new_compile():
    """Fortran-ordered, read-only and int32 arguments go through copies (written ones copied back): the
    compiled loop keeps its one signature."""
    from vehicle_models.kernel import compiled as kernel_numba
    plant = NonlinearPlant([SEDAN, SUV])
    t, speed, steer = open_loop(2, T=301)
    pk = kernel.PlantKernel(plant)
    N = t.size
    slot = np.full(N, -1, dtype=np.int64)
    slot[::10] = np.arange(slot[::10].size)
    R = int(slot.max()) + 1
    ref_x, ref_xr, ref_ur = plant.x0(2), np.zeros((2, R, 7)), np.zeros((2, R, 2))
    pk.advance(ref_x, t, speed, steer.copy(), 0, N, slot, ref_xr, ref_ur)
    x, xr, ur = np.asfortranarray(plant.x0(2)), np.zeros((2, R, 7), order="F"), np.zeros((2, R, 2))
    t_ro, st = t.copy(), np.asfortranarray(steer)
    t_ro.flags.writeable = False
    pk.advance(x, t_ro, speed.tolist(), st, 0, N, slot.astype(np.int32), xr, ur)
    np.testing.assert_array_equal(x, ref_x)
    np.testing.assert_array_equal(xr, ref_xr)
    np.testing.assert_array_equal(ur, ref_ur)
    assert len(kernel_numba.advance_serial.signatures) == 1


def test_rhs_source_takes_the_elementary_functions_from_its_namespace():
    """The one physics source evaluated with the kernel's namespace on numpy arrays elsewhere (by name):
    ``xp`` replaces numpy's arctan, sin and cos only."""
    from vehicle_models.kernel.rhs import _axle_forces_numpy, make_nonlinear_rhs, nonlinear_rhs

    calls = []

    class Spy:
        def __getattr__(self, name):
            calls.append(name)
            return getattr(np, name)

    rhs = make_nonlinear_rhs(np.where, _axle_forces_numpy, Spy())
    p = NonlinearPlant(SEDAN).params
    args = (0.3, 0.2, 0.01, 0.02, 0.5, 0.0, 0.0, 0.03, 25.0, p, False, 0.0, False, False)
    a, b = rhs(*args)[0], nonlinear_rhs(*args)[0]
    np.testing.assert_array_equal(np.array(a), np.array(b))
    assert set(calls) == {"arctan", "cos", "sin"}
