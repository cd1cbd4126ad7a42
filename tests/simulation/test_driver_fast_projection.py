"""The path follower's fast projection and scalar single run against a frozen copy of the previous driver.

``FrozenFollower`` below is the driver as it was before the fast search (the full 82-sample
window around the hint at every step, ``np.interp`` through ``ReferencePath.at``), written
against the path's arrays only, so that it shares no code with :mod:`diagbench.simulation.driver`.  Every
test feeds both drivers the same poses and asks for bit-identical commands and attributes.
"""
import dataclasses
import math
import pickle

import numpy as np
import pytest
from scipy.spatial import cKDTree

import diagbench.simulation.pipeline as batch
from diagbench.simulation.driver import DriverParams, PathFollower
from diagbench.simulation.reference_path import ReferencePath
from diagbench.simulation.maneuvers import make_maneuver
from diagbench.simulation.scenario import load_scenario
from vehicle_models.lti import DeadTime
from vehicle_models.params import load_vehicle

SEDAN = load_vehicle("sedan")
L, K = SEDAN.wheelbase, SEDAN.understeer_gradient


# ---------------------------------------------------------------- the frozen reference (previous driver.py)

def _frozen_local(path, X, Y, i):
    ex, ey = X - path.X[i], Y - path.Y[i]
    c, sn = np.cos(path.heading[i]), np.sin(path.heading[i])
    along, lat = ex * c + ey * sn, -ex * sn + ey * c
    return path.s[i] + along, lat


def _frozen_project(path, tree, X, Y, hint=None):
    X, Y = np.asarray(X, dtype=float), np.asarray(Y, dtype=float)
    if hint is None:
        _, i = tree.query(np.column_stack([X.ravel(), Y.ravel()]))
        i = np.asarray(i).reshape(X.shape)
    else:
        back, ahead = int(2.0 / 0.1) + 1, int(6.0 / 0.1) + 1
        cand = np.clip(np.asarray(hint)[..., None] + np.arange(-back, ahead), 0, path.s.size - 1)
        d2 = (path.X[cand] - X[..., None]) ** 2 + (path.Y[cand] - Y[..., None]) ** 2
        k = np.argmin(d2, axis=-1)
        i = np.take_along_axis(cand, k[..., None], axis=-1)[..., 0]
        lost = (k == ahead + back - 1) & (i < path.s.size - 1)
        if np.any(lost):
            i = i.copy()
            i[lost] = _frozen_project(path, tree, X[lost], Y[lost])[2]
    s, lat = _frozen_local(path, X, Y, i)
    return s, lat, i


def _frozen_at(path, s):
    s = np.asarray(s, dtype=float)
    over = np.maximum(s - path.s[-1], 0.0)
    h = np.interp(s, path.s, path.heading)
    X = np.interp(s, path.s, path.X) + over * math.cos(path.heading[-1])
    Y = np.interp(s, path.s, path.Y) + over * math.sin(path.heading[-1])
    k = np.where(over > 0, 0.0, np.interp(s, path.s, path.curvature))
    return X, Y, h, k


def _frozen_arc(ex, ey, yaw):
    c, sn = np.cos(yaw), np.sin(yaw)
    xp, yp = ex * c + ey * sn, -ex * sn + ey * c
    return 2.0 * yp / np.maximum(xp**2 + yp**2, 1e-9)


class FrozenFollower:
    """The previous ``PathFollower`` (same constructor and attributes)."""

    def __init__(self, path, params, wheelbase, understeer_gradient, dt, n_batch=1):
        self.path, self.params = path, params or DriverParams()
        self.wheelbase, self.understeer_gradient = float(wheelbase), float(understeer_gradient)
        self.dt, self.n_batch = float(dt), int(n_batch)
        self.n_delay = int(round(self.params.delay / self.dt))
        self._delay = DeadTime(self.n_delay * self.dt, self.dt, self.n_batch, fill=0.0)
        self._tree = cKDTree(np.column_stack([path.X, path.Y]))
        self.reset()

    def reset(self):
        self._delay.reset(0.0)
        self._hint = None
        self.s, self.lateral_error, self.preview_curvature = (np.zeros(self.n_batch) for _ in range(3))

    def _b(self, a):
        return np.broadcast_to(np.asarray(a, dtype=float), (self.n_batch,))

    def command(self, t, X, Y, yaw, speed):
        X, Y, yaw, v = self._b(X), self._b(Y), self._b(yaw), self._b(speed)
        s, lat, self._hint = _frozen_project(self.path, self._tree, X, Y, self._hint)
        p = self.params
        Xp, Yp, _, _ = _frozen_at(self.path, s + np.maximum(p.preview_time * np.abs(v), p.min_preview))
        kappa = _frozen_arc(Xp - X, Yp - Y, yaw)
        if p.anticipation:
            Xs, Ys, hs, _ = _frozen_at(self.path, s)
            kappa = kappa - _frozen_arc(Xp - Xs, Yp - Ys, hs) + _frozen_at(self.path, s + np.abs(v) * p.delay)[3]
        self.s, self.lateral_error, self.preview_curvature = s, lat, kappa
        return self._delay.step((self.wheelbase + self.understeer_gradient * v**2) * kappa)


# ---------------------------------------------------------------- helpers

def assert_same(new, ref, what=""):
    new, ref = np.asarray(new), np.asarray(ref)
    assert new.shape == ref.shape and new.dtype == ref.dtype, what
    assert np.array_equal(new, ref, equal_nan=new.dtype.kind == "f"), what
    if new.dtype.kind == "f":  # the same zeros too
        assert np.array_equal(np.signbit(new), np.signbit(ref)), what


def lockstep(path, poses, params=None, dt=0.01, n=None):
    """Feed both drivers the poses ``[(X, Y, yaw, v), ...]``; compare every output and attribute."""
    n = n or np.size(poses[0][0])
    new, ref = PathFollower(path, params, L, K, dt, n), FrozenFollower(path, params, L, K, dt, n)
    for k, (X, Y, yaw, v) in enumerate(poses):
        assert_same(new.command(k * dt, X, Y, yaw, v), ref.command(k * dt, X, Y, yaw, v), f"command, step {k}")
        for name in ("s", "lateral_error", "preview_curvature"):
            assert_same(getattr(new, name), getattr(ref, name), f"{name}, step {k}")
    return new, ref


def closed_loop(path, speeds, params=None, dt=0.01, steps=None, y0=0.0, yaw0=0.0, x0=0.0, noise=0.0, seed=0):
    """Kinematic bicycle steered by the frozen driver; both drivers see the same poses.

    ``speeds`` (n,) or a callable of time; ``y0``/``yaw0``/``x0`` offsets of the start,
    ``noise`` a random pose disturbance [m, rad] per step.
    """
    rng = np.random.default_rng(seed)
    n = np.size(speeds(0.0)) if callable(speeds) else np.size(speeds)
    steps = steps or 800
    new, ref = PathFollower(path, params, L, K, dt, n), FrozenFollower(path, params, L, K, dt, n)
    X, Y, yaw = np.full(n, x0, dtype=float), np.broadcast_to(np.asarray(y0, float), (n,)).copy(), np.full(n, yaw0)
    for k in range(steps):
        v = np.broadcast_to(np.asarray(speeds(k * dt) if callable(speeds) else speeds, dtype=float), (n,))
        if noise:
            X, Y = X + rng.normal(0, noise, n), Y + rng.normal(0, noise, n)
        d_ref = ref.command(k * dt, X, Y, yaw, v)
        assert_same(new.command(k * dt, X, Y, yaw, v), d_ref, f"command, step {k}")
        for name in ("s", "lateral_error", "preview_curvature"):
            assert_same(getattr(new, name), getattr(ref, name), f"{name}, step {k}")
        r = v * d_ref / (L + K * v**2)
        X, Y, yaw = X + dt * v * np.cos(yaw), Y + dt * v * np.sin(yaw), yaw + dt * r
    return X, Y


def dlc(speed="85 km/h"):
    return make_maneuver({"kind": "double_lane_change", "speed": speed}, "m", SEDAN)


@pytest.fixture
def spy(monkeypatch):
    """Counts of the full window searches and of the whole-path (k-d tree) searches."""
    count = {"window": 0, "global": 0}
    window, whole = ReferencePath._nearest_in_window, ReferencePath._nearest_global

    def w(self, X, Y, hint):
        count["window"] += 1
        return window(self, X, Y, hint)

    def g(self, X, Y):
        count["global"] += 1
        return whole(self, X, Y)

    monkeypatch.setattr(ReferencePath, "_nearest_in_window", w)
    monkeypatch.setattr(ReferencePath, "_nearest_global", g)
    return count


# ---------------------------------------------------------------- kinematic closed loops

@pytest.mark.parametrize("speed", ["60 km/h", "85 km/h", "120 km/h"])
@pytest.mark.parametrize("n", [1, 2, 7])
def test_dlc_closed_loop_is_bit_identical(speed, n):
    m = dlc(speed)
    X, _ = closed_loop(m.path, np.full(n, m.v0) * np.linspace(1.0, 1.1, n), steps=int(m.default_duration / 0.01))
    assert np.all(X > m.exit_x)  # through the whole layout


@pytest.mark.parametrize("n", [1, 64])
def test_batch_of_different_runs_is_bit_identical(n):
    m = dlc("100 km/h")
    rng = np.random.default_rng(5)
    speeds = m.v0 * rng.uniform(0.7, 1.2, n)
    closed_loop(m.path, speeds, y0=rng.normal(0, 0.5, n), noise=0.002, steps=600, seed=3)


def test_batch_of_identical_runs_that_part_and_meet_again(monkeypatch):
    """Identical runs are computed once for all (as one run); runs that differ, in arrays; both match."""
    calls = {"one": 0}
    one = PathFollower._follow_one

    def spy(self, *a):
        calls["one"] += 1
        return one(self, *a)

    monkeypatch.setattr(PathFollower, "_follow_one", spy)
    m = dlc("85 km/h")
    n, rng = 5, np.random.default_rng(4)
    x = 2.0 + 0.236 * np.arange(300)
    y = np.interp(x, m.path.X, m.path.Y) + 0.05 * np.sin(x / 7.0)
    poses = [(np.full(n, x[k]), np.full(n, y[k]), np.full(n, 0.01 * np.sin(k / 20.0)), np.full(n, 23.6))
             for k in range(300)]
    for k in range(100, 140):  # run 2 leaves the others for a while, far enough to take another path sample
        X, Y, yaw, v = (a.copy() for a in poses[k])
        X[2] += 1.0
        Y[2] -= 0.3
        poses[k] = (X, Y, yaw, v)
    yaw = np.zeros(n)
    yaw[4] = -0.0  # the same value, not the same bits: not the same run
    poses[200] = (poses[200][0], poses[200][1], yaw, poses[200][3])
    poses[201] = tuple(a.copy() for a in poses[201])
    poses[201][1][3] = np.nextafter(poses[201][1][3], np.inf)  # one ulp apart
    lockstep(m.path, poses, n=n)
    assert 200 < calls["one"] < 296  # not the first step, nor while run 2 is away, nor at steps 200-201


@pytest.mark.parametrize("n", [1, 3])
def test_repeated_laps_overlapping_path(n):
    m = make_maneuver({"kind": "steady_state", "speed": 8, "radius": 15, "straight": 4, "ramp": 8, "hold": 14},
                      "m", SEDAN)
    closed_loop(m.path, np.full(n, 8.0), dt=0.02, steps=int(m.default_duration / 0.02))


@pytest.mark.parametrize("n", [1, 4])
def test_straight_path(n):
    path = ReferencePath.from_curvature(300.0, lambda s: np.zeros_like(s))
    closed_loop(path, np.linspace(20.0, 30.0, n), y0=np.linspace(-2.0, 3.0, n), yaw0=0.05, steps=500)


@pytest.mark.parametrize("n", [1, 5])
def test_large_lateral_offset_and_re_entry(n, spy):
    """Start 4-8 m beside the path and at an angle: the driver steers back on (the fast bound does not
    depend on the offset, so few full-window searches)."""
    m = dlc("70 km/h")
    closed_loop(m.path, np.full(n, m.v0), y0=np.linspace(4.0, -8.0, n), yaw0=0.3, x0=-3.0, steps=900)
    assert spy["global"] == 1  # the first step only
    assert spy["window"] < 30  # of 899 batch steps (the first few, behind the path's start)


@pytest.mark.parametrize("n", [1, 6])
def test_jumps_lost_and_non_finite_poses(n, spy):
    """Poses that jump ahead (beyond the window: the whole path is searched), back, far sideways, or are NaN."""
    m = dlc("80 km/h")
    path = m.path
    rng = np.random.default_rng(11)
    x = np.linspace(0.0, 150.0, 400)[:, None] + rng.normal(0, 0.05, (400, n))
    x[100:] += 25.0  # a jump of 25 m ahead (the window reaches 6 m)
    x[200:] -= 12.0  # and back
    y = np.interp(x, path.X, path.Y) + rng.normal(0, 0.05, (400, n))
    y[250:260] += 40.0  # far off the path for a while
    yaw = rng.normal(0, 0.05, (400, n))
    v = np.full(n, m.v0)
    poses = [(x[k], y[k], yaw[k], v) for k in range(400)]
    poses[300] = (np.full(n, np.nan), y[300], yaw[300], v)
    poses[301] = (x[301], y[301], np.full(n, np.nan), v)
    lockstep(path, poses, n=n)
    assert spy["global"] >= 2  # the first step, the jump
    assert n == 1 or spy["window"] >= 3  # a batch's short window could not place them


def test_beyond_the_path_end_and_before_its_start():
    path = ReferencePath.from_curvature(40.0, lambda s: 0.02 * np.sin(s / 6.0))
    for n in (1, 3):
        closed_loop(path, np.full(n, 15.0), x0=-4.0, y0=np.linspace(0.0, 1.0, n), steps=600)  # to ~85 m


def test_bounds_taken_in_as_the_vehicle_gets_further(monkeypatch):
    """A batch's bounds cover the path a block at a time, as far as the vehicles got (one run needs none)."""
    from diagbench.simulation.reference_path import _PathTables

    monkeypatch.setattr(_PathTables, "block", 50)
    monkeypatch.setattr(_PathTables, "lead", 70)
    m = dlc("85 km/h")
    for n in (1, 3):
        path = dlc("85 km/h").path  # (new tables)
        closed_loop(path, np.full(n, m.v0) * np.linspace(1.0, 1.02, n), steps=700)  # ~165 m
        if n == 1:
            assert path._fast.upto == 0
        else:
            assert 1650 < path._fast.upto <= 1850 < path.s.size


def test_path_with_coincident_samples(spy):
    """Two samples at one place: the bound cannot separate them, every batch step takes the full window."""
    base = ReferencePath.from_curvature(120.0, lambda s: 0.01 * np.ones_like(s))
    X, Y = base.X.copy(), base.Y.copy()
    X[300], Y[300] = X[299], Y[299]
    path = ReferencePath(base.s, X, Y, base.heading, base.curvature)
    with np.errstate(all="raise"):  # (the tables' own divisions by zero are silenced)
        path._lookup().extend(1000)
    for n in (1, 2):
        closed_loop(path, np.full(n, 15.0), y0=np.linspace(0.0, 0.5, n), steps=200)
    assert spy["window"] == 199  # the batch's steps after the first


def test_path_shorter_than_the_search_window():
    path = ReferencePath.from_curvature(0.4, lambda s: np.zeros_like(s))  # 5 samples
    for n in (1, 2):
        closed_loop(path, np.full(n, 5.0), y0=np.linspace(0.3, -0.3, n), steps=100)


@pytest.mark.parametrize("params", [DriverParams(anticipation=False), DriverParams(delay=0.0),
                                    DriverParams(delay=0.33, preview_time=0.4, min_preview=2.0),
                                    DriverParams(preview_time=2.5, min_preview=12.0)])
@pytest.mark.parametrize("n", [1, 3])
def test_driver_parameters(params, n):
    m = dlc("90 km/h")
    closed_loop(m.path, np.full(n, m.v0), params=params, steps=700)


@pytest.mark.parametrize("dt", [1e-3, 0.1])
def test_driver_rates(dt):
    """1 kHz (tiny steps) and 10 Hz (2.4 m per step: the window must follow the advance)."""
    m = dlc("85 km/h")
    for n in (1, 2):
        closed_loop(m.path, np.full(n, m.v0), dt=dt, steps=int(6.0 / dt))


def test_varying_and_reverse_speed_scalar_inputs():
    m = dlc("85 km/h")
    closed_loop(m.path, lambda t: 23.6 * np.cos(0.6 * t), steps=800)  # slows down, then reverses
    # scalars broadcast over the batch; a reset starts over
    poses = [(30.0 + 0.2 * k, 0.01 * k, 0.001 * k, 20.0) for k in range(50)]
    new, ref = lockstep(m.path, poses, n=3)
    new.reset(), ref.reset()
    for k, pose in enumerate(poses):
        assert_same(new.command(0.0, *pose), ref.command(0.0, *pose))


# ---------------------------------------------------------------- the path API the driver shares

def test_project_and_at_unchanged():
    m = dlc("85 km/h")
    path, tree = m.path, cKDTree(np.column_stack([m.path.X, m.path.Y]))
    rng = np.random.default_rng(2)
    X, Y = rng.uniform(-20, 400, (3, 50)), rng.normal(0, 3, (3, 50))
    for a, b in zip(path.project(X, Y), _frozen_project(path, tree, X, Y)):
        assert_same(a, b)
    hint = path.project(X, Y)[2]
    for a, b in zip(path.project(X + 1.0, Y, hint), _frozen_project(path, tree, X + 1.0, Y, hint)):
        assert_same(a, b)
    s = rng.uniform(-10, 500, 200)
    for a, b in zip(path.at(s), _frozen_at(path, s)):
        assert_same(a, b)
    assert_same(path.lateral_deviation(X, Y), _frozen_project(path, tree, X, Y)[1])


def test_path_pickles_without_its_tables():
    m = dlc("85 km/h")
    PathFollower(m.path, None, L, K, 0.01).command(0.0, 1.0, 0.1, 0.0, 20.0)
    assert m.path._fast is not None
    copy = pickle.loads(pickle.dumps(m.path))
    assert copy._fast is None
    poses = [(1.0 + 0.2 * k, 0.1, 0.0, 20.0) for k in range(20)]
    a, b = lockstep(copy, poses, n=1), lockstep(m.path, poses, n=1)
    assert_same(a[0].s, b[0].s)


# ---------------------------------------------------------------- whole simulations

def _assert_same_results(new, ref, where="result"):
    if dataclasses.is_dataclass(new) and not isinstance(new, type):
        for f in dataclasses.fields(new):
            if f.name != "scenario":
                _assert_same_results(getattr(new, f.name), getattr(ref, f.name), f"{where}.{f.name}")
    elif isinstance(new, dict):
        assert new.keys() == ref.keys(), where
        for k in new:
            _assert_same_results(new[k], ref[k], f"{where}[{k!r}]")
    elif isinstance(new, (list, tuple)):
        assert len(new) == len(ref), where
        for j, (a, b) in enumerate(zip(new, ref)):
            _assert_same_results(a, b, f"{where}[{j}]")
    elif isinstance(new, np.ndarray):
        assert_same(new, ref, where)
    else:
        assert new == ref or (new != new and ref != ref), where


@pytest.mark.parametrize("scenario, n", [("paper_yaw_rate_fault.yaml", 1), ("paper_yaw_rate_fault.yaml", 3),
                                         ("paper_dlc_100kmh.yaml", 1), ("paper_dlc_100kmh.yaml", 2)])
def test_simulate_matches_the_frozen_driver(scenario, n, monkeypatch):
    sc = load_scenario(f"fault_scenarios/{scenario}")
    new = batch.simulate(sc, n)
    monkeypatch.setattr(batch, "PathFollower", FrozenFollower)
    ref = batch.simulate(sc, n)
    _assert_same_results(new, ref)
    assert np.ptp(new.position["Y"]) > 2.0  # a real lane change


def test_simulate_plant_with_a_vehicle_spread_matches_the_frozen_driver(monkeypatch):
    """Different plant vehicles per run: the runs of one batch leave the path differently."""
    sc = load_scenario("fault_scenarios/paper_dlc_100kmh.yaml")
    vehicles = [dataclasses.replace(SEDAN, cornering_stiffness_rear=SEDAN.cornering_stiffness_rear * f,
                                    mass=SEDAN.mass * g) for f, g in ((1.0, 1.0), (0.7, 1.1), (1.3, 0.9), (0.8, 1.25))]
    new = batch.simulate_plant(sc, vehicles=vehicles)
    monkeypatch.setattr(batch, "PathFollower", FrozenFollower)
    ref = batch.simulate_plant(sc, vehicles=vehicles)
    _assert_same_results(list(new), list(ref))
    assert np.ptp(new[1]["Y"][:, -1]) > 0.01  # the runs differ
