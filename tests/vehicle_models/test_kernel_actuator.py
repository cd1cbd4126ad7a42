"""The steering actuator and the steer path as pure state updates (vehicle_models.kernel.steer), in the
classes and inside the compiled plant loop (run_plant with ``actuator=``): the same numbers as before."""
import dataclasses

import numpy as np
import pytest

from diagbench.core.errors import ConfigError
from diagbench.simulation.scenario import load_scenario
from vehicle_models.kernel import loop as kernel
from vehicle_models.actuators import SteeringActuator
from vehicle_models.effects.chain import SteerPath
from vehicle_models.integrate import run_plant
from vehicle_models.component_params import SteeringParams
from vehicle_models.params import load_vehicle
from vehicle_models.plant import LinearPlant, NonlinearPlant

DT = 1e-3
SEDAN = load_vehicle("sedan")
needs_numba = pytest.mark.skipif(not kernel.available(), reason="numba not installed (pip install -e '.[fast]')")


# -- the classes as they were before the pure functions (the reference)
class LegacyDeadTime:
    def __init__(self, delay, dt, n=1, fill=None):
        steps = delay / dt
        self.whole = int(np.floor(steps + 1e-9))
        frac = steps - self.whole
        self.frac = 0.0 if frac < 1e-9 else float(frac)
        self.n, self._fill, self._buf, self._k = int(n), fill, None, 0

    def step(self, u):
        u = np.broadcast_to(np.asarray(u, dtype=float), (self.n,))
        size = self.whole + 2
        if self._buf is None:
            start = u if self._fill is None else np.broadcast_to(np.asarray(self._fill, dtype=float), (self.n,))
            self._buf = np.tile(start, (size, 1))
        k = self._k
        self._buf[k % size] = u
        self._k += 1
        out = self._buf[(k - self.whole) % size]
        if self.frac:
            out = (1.0 - self.frac) * out + self.frac * self._buf[(k - self.whole - 1) % size]
        return np.array(out)


class LegacyActuator:
    def __init__(self, p, dt, n, value=0.0):
        self.p, n_delay = p, int(round(p.dead_time / dt))
        self.alpha = float(np.exp(-dt / p.time_constant)) if p.time_constant > 0 else 0.0
        self.max_step = p.max_rate * dt
        value = np.broadcast_to(np.asarray(value, dtype=float), (n,))
        self.delay = LegacyDeadTime(n_delay * dt, dt, n, fill=np.array(value))
        self.y = np.array(value)

    def step(self, cmd):
        delayed = self.delay.step(cmd)
        angle = self.y
        filtered = self.alpha * self.y + (1.0 - self.alpha) * np.clip(delayed, -self.p.max_angle, self.p.max_angle)
        self.y = np.array(angle + np.clip(filtered - angle, -self.max_step, self.max_step))
        return self.y.copy()


class LegacyPath:
    def __init__(self, delay, lags, dt, n):
        self.dead_time = LegacyDeadTime(delay, dt, n)
        self.alpha = [float(np.exp(-dt / tau)) if tau > 0 else 0.0 for tau in lags]
        self.y, self._prev = [None] * len(lags), None

    def step(self, steer):
        d = self.dead_time.step(steer)
        if not self.alpha:
            return d
        if self._prev is None:
            self.y, self._prev = [np.array(d) for _ in self.alpha], d
        inp = self._prev
        for j, a in enumerate(self.alpha):
            old = self.y[j].copy()
            self.y[j] = a * self.y[j] + (1.0 - a) * np.asarray(inp)
            inp = old
        self._prev = d
        return self.y[-1].copy()


def commands(n=3, N=1200, seed=0):
    """Steps, ramps and noise, large enough to hit the angle and rate limits."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * DT
    base = 0.5 * np.sign(np.sin(2 * np.pi * 1.3 * t)) + 0.3 * np.sin(2 * np.pi * 0.4 * t)
    return base[None, :] * np.linspace(0.2, 1.6, n)[:, None] + 0.05 * rng.standard_normal((n, N))


ACTUATORS = {
    "defaults": SteeringParams(),
    "all zero": SteeringParams(dead_time=0.0, time_constant=0.0, max_angle=0.3, max_rate=1e9),
    "dead time + lag": SteeringParams(dead_time=0.025, time_constant=0.04, max_angle=0.6, max_rate=2.0),
    "dead time rounding": SteeringParams(dead_time=0.0126, time_constant=0.01, max_angle=0.2, max_rate=0.5),
    "saturating": SteeringParams(dead_time=0.003, time_constant=0.08, max_angle=0.05, max_rate=0.3),
}
PATHS = {"none": (0.0, ()), "whole delay": (0.02, ()), "fractional delay": (0.0253, ()),
         "lag": (0.0, (0.05,)), "delay + lags": (0.0137, (0.03, 0.002, 0.11)), "tiny lag": (0.0004, (1e-5,))}


@pytest.mark.parametrize("name", ACTUATORS)
def test_actuator_class_matches_the_legacy_one(name):
    p = ACTUATORS[name]
    cmd = commands()
    new, old = SteeringActuator(p, DT, 3), LegacyActuator(p, DT, 3)
    a = np.stack([new.step(c) for c in cmd.T], axis=1)
    b = np.stack([old.step(c) for c in cmd.T], axis=1)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(np.diff(a, axis=1))) <= p.max_rate * DT * (1 + 1e-12)
    assert np.max(np.abs(a)) <= p.max_angle * (1 + 1e-12)


@pytest.mark.parametrize("name", PATHS)
def test_steer_path_class_matches_the_legacy_one(name):
    delay, lags = PATHS[name]
    u = commands(seed=1)
    new, old = SteerPath(delay, lags, DT, 3), LegacyPath(delay, lags, DT, 3)
    a = np.stack([new.step(c) for c in u.T], axis=1)
    b = np.stack([old.step(c) for c in u.T], axis=1)
    np.testing.assert_array_equal(a, b)


def test_actuator_reset_to_a_value_fills_the_dead_time():
    p = ACTUATORS["dead time + lag"]
    new, old = SteeringActuator(p, DT, 2), LegacyActuator(p, DT, 2, value=[0.1, -0.2])
    new.reset(np.array([0.1, -0.2]))
    for c in commands(2, 200).T:
        np.testing.assert_array_equal(new.step(c), old.step(c))


def plant_case(n=3, N=1201, vehicle=SEDAN):
    t = np.arange(N) * DT
    return NonlinearPlant(vehicle), t, np.full(N, 23.0)


def actuated(plant, t, speed, cmd, p, path, kernel_name, every=1, **kw):
    n = cmd.shape[0] if not callable(cmd) else kw.pop("n")
    act = SteeringActuator(p, DT, n)
    sp = None if path is None else SteerPath(*path, DT, n)
    angle = np.empty((n, t.size))
    t_rec, rec = run_plant(plant, t, speed, cmd, x0=plant.x0(n), kernel=kernel_name, actuator=act, steer_path=sp,
                           every=every, actuator_angle=angle, signals=("ay", "yaw_rate", "slip_front"), **kw)
    return angle, rec, act, sp


@needs_numba
@pytest.mark.parametrize("aname,pname", [("defaults", "none"), ("all zero", "fractional delay"),
                                         ("dead time + lag", "delay + lags"), ("dead time rounding", "lag"),
                                         ("saturating", "whole delay"), ("saturating", "tiny lag")])
def test_compiled_actuator_and_path_match_the_classes(aname, pname):
    """Open-loop commands: the compiled actuator + path equal the classes stepped in Python."""
    plant, t, speed = plant_case()
    cmd = 0.1 * commands(3, t.size, seed=2)
    a_nb, rec_nb, act_nb, sp_nb = actuated(plant, t, speed, cmd, ACTUATORS[aname], PATHS[pname], "numba")
    a_np, rec_np, act_np, sp_np = actuated(plant, t, speed, cmd, ACTUATORS[aname], PATHS[pname], "numpy")
    np.testing.assert_array_equal(a_nb, a_np)  # the same arithmetic: bit for bit
    ref = LegacyActuator(ACTUATORS[aname], DT, 3)
    legacy = np.stack([ref.step(c) for c in cmd.T], axis=1)
    np.testing.assert_array_equal(a_nb, legacy)
    for key in rec_np:
        scale = np.max(np.abs(rec_np[key]))
        assert np.max(np.abs(rec_nb[key] - rec_np[key])) <= 1e-12 * scale, key
    # the objects' states were advanced in place: stepping on gives the same numbers
    c = np.full(3, 0.01)
    np.testing.assert_array_equal(act_nb.step(c), act_np.step(c))
    np.testing.assert_array_equal(sp_nb.step(c), sp_np.step(c))
    assert act_nb._delay.k == sp_nb.dead_time.k == t.size + 1
    # the angle at the tyres, from the kernel itself, in two calls (the states carry over)
    pk = kernel.plant_kernel(plant)
    n, N = 3, t.size
    x, slot = plant.x0(n), np.full(N, -1, dtype=np.int64)
    x_rec, u_rec, steer, angle = np.empty((n, 0, 7)), np.empty((n, 0, 2)), np.empty((n, N)), np.empty((n, N))
    act, sp = SteeringActuator(ACTUATORS[aname], DT, n), SteerPath(*PATHS[pname], DT, n)
    for k0, k1 in ((0, 7), (7, N)):
        pk.advance_steer(x, t, speed, np.ascontiguousarray(cmd), k0, k1, slot, x_rec, u_rec, act, sp, steer, angle)
    np.testing.assert_array_equal(angle, legacy)
    path = LegacyPath(*PATHS[pname], DT, n)
    np.testing.assert_array_equal(steer, np.stack([path.step(c) for c in legacy.T], axis=1))


def test_actuated_run_plant_matches_the_per_step_callback():
    """The numpy loop with ``actuator=`` is the old per-step callback, bit for bit (also for a linear plant)."""
    for plant in (NonlinearPlant(SEDAN), LinearPlant(SEDAN)):
        _, t, speed = plant_case(N=601)
        cmd = 0.05 * commands(2, t.size, seed=3)
        p, path = ACTUATORS["dead time + lag"], PATHS["delay + lags"]
        angle, rec, _, _ = actuated(plant, t, speed, cmd, p, path, "numpy")
        act, sp = SteeringActuator(p, DT, 2), SteerPath(*path, DT, 2)
        seen = np.empty((2, t.size))

        def per_step(k, tk, x):
            seen[:, k] = act.step(cmd[:, k])
            return sp.step(seen[:, k])
        _, ref = run_plant(plant, t, speed, per_step, x0=plant.x0(2), kernel="numpy",
                           signals=("ay", "yaw_rate", "slip_front"))
        np.testing.assert_array_equal(angle, seen)
        for key in ref:
            np.testing.assert_array_equal(rec[key], ref[key])


@pytest.mark.parametrize("kernel_name", [pytest.param("numba", marks=needs_numba), "numpy"])
def test_driver_callback_every_m_steps_and_held(kernel_name):
    """The callback runs at k = 0, m, 2m, ... (and at the last step if it is one), sees the state there,
    and its command is held in between; the result equals a per-step callback doing the same."""
    plant, t, speed = plant_case(N=1001)
    p, path, m = ACTUATORS["dead time + lag"], PATHS["fractional delay"], 10
    calls = []

    def driver(k, tk, x):
        calls.append(k)
        assert tk == t[k] and not x.flags.writeable
        return -0.5 * x[:, 1] + 0.02 * np.sin(3.0 * tk) * np.array([1.0, 2.0])  # yaw-rate feedback
    angle, rec, _, _ = actuated(plant, t, speed, driver, p, path, kernel_name, every=m, n=2)
    assert calls == list(range(0, t.size, m))
    act, sp = SteeringActuator(p, DT, 2), SteerPath(*path, DT, 2)
    cmd = np.zeros(2)

    def per_step(k, tk, x):
        nonlocal cmd
        if k % m == 0:
            cmd = -0.5 * x[:, 1] + 0.02 * np.sin(3.0 * tk) * np.array([1.0, 2.0])
        return sp.step(act.step(cmd))
    _, ref = run_plant(plant, t, speed, per_step, x0=plant.x0(2), kernel=kernel_name,
                       signals=("ay", "yaw_rate", "slip_front"))
    assert np.max(np.abs(rec["yaw_rate"])) > 1e-3
    for key in ref:
        np.testing.assert_array_equal(rec[key], ref[key])


def test_run_plant_actuator_arguments_are_checked():
    plant, t, speed = plant_case(N=11)
    act = SteeringActuator(SteeringParams(), DT, 1)
    with pytest.raises(ConfigError, match="need an actuator"):
        run_plant(plant, t, speed, np.zeros((1, 11)), every=5)
    with pytest.raises(ConfigError, match="every"):
        run_plant(plant, t, speed, lambda k, tk, x: np.zeros(1), x0=plant.x0(1), actuator=act, every=0)
    with pytest.raises(ConfigError, match="actuator_angle"):
        run_plant(plant, t, speed, np.zeros((1, 11)), actuator=act, actuator_angle=np.zeros((1, 3)))


@needs_numba
def test_compiled_actuator_refuses_another_batch_size():
    plant, t, speed = plant_case(N=11)
    with pytest.raises(ConfigError, match="runs"):
        run_plant(plant, t, speed, np.zeros((2, 11)), kernel="numba", actuator=SteeringActuator(SteeringParams(),
                                                                                                 DT, 3))


@needs_numba
@pytest.mark.parametrize("effects", [{"steering_dead_time": {"dead_time": 0.0375},
                                      "steering_lag": {"time_constant": 0.04}},
                                     {"tire_relaxation": {"relaxation_length": 0.5}}])
def test_simulate_plant_compiled_matches_numpy(effects, monkeypatch):
    """simulate_plant (driver every 10 steps, actuator and steer path compiled) against the numpy loop."""
    from diagbench.simulation.pipeline import simulate_plant

    sc = load_scenario("fault_scenarios/paper_dlc_100kmh.yaml")
    steering = dataclasses.replace(sc.vehicle.steering, dead_time=0.012, time_constant=0.03)
    sc = sc.replace(vehicle=dataclasses.replace(sc.vehicle, effects=effects, steering=steering), duration=2.0)
    t_nb, nb, steer_nb, _ = simulate_plant(sc, 2, 10)
    monkeypatch.setenv("DIAGBENCH_KERNEL", "numpy")
    t_np, ref, steer_np, _ = simulate_plant(sc, 2, 10)
    np.testing.assert_array_equal(t_nb, t_np)
    assert set(nb) == set(ref)
    for key in ref:
        scale = max(np.max(np.abs(ref[key])), 1e-300)
        assert np.max(np.abs(nb[key] - ref[key])) <= 1e-12 * scale, key
    assert np.max(np.abs(steer_nb - steer_np)) <= 1e-12 * np.max(np.abs(steer_np))


@pytest.mark.parametrize("kernel_name", [pytest.param("numba", marks=needs_numba), "numpy"])
def test_without_steer_path_the_tyres_see_the_actuator(kernel_name):
    plant, t, speed = plant_case(N=401)
    cmd = 0.05 * commands(2, t.size, seed=4)
    p = ACTUATORS["saturating"]
    angle, rec, _, _ = actuated(plant, t, speed, cmd, p, None, kernel_name)
    _, ref = run_plant(plant, t, speed, angle, x0=plant.x0(2), kernel=kernel_name,
                       signals=("ay", "yaw_rate", "slip_front"))
    ref_act = LegacyActuator(p, DT, 2)
    np.testing.assert_array_equal(angle, np.stack([ref_act.step(c) for c in cmd.T], axis=1))
    for key in ref:
        np.testing.assert_array_equal(rec[key], ref[key])
