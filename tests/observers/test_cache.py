"""The on-disk cache of designed observer banks (``observers.cache``).

A cached bank must be the freshly designed one bit for bit; any change of what the design depends on
must miss; a broken or foreign file is ignored and rewritten; concurrent writers leave a valid file.
Whether a bank was designed is seen by counting calls of the design (``ObserverBank._design``).
"""
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from observers import cache
from observers.bank import ObserverBank
from observers.poles import DEFAULT_POLES
from tests.paths import ROOT

RANGE = (8.0, 30.0)
TABLES = ("Ad", "Bd", "L", "M", "Ci", "Di", "C", "D", "poles", "grid", "offset", "weight")


@pytest.fixture
def designs(monkeypatch, tmp_path):
    """A fresh cache folder; the number of banks designed (not loaded) so far, as ``designs()``."""
    monkeypatch.setenv("DIAGBENCH_CACHE", str(tmp_path / "cache"))
    count = [0]
    original = ObserverBank._design

    def counted(self, *a, **k):
        count[0] += 1
        return original(self, *a, **k)

    monkeypatch.setattr(ObserverBank, "_design", counted)
    return lambda: count[0]


def _files(tmp_path):
    return sorted((tmp_path / "cache" / "observers").glob("*"))


def _inputs(seed=0, n=2, T=300):
    rng = np.random.default_rng(seed)
    steer = 0.03 * np.sin(np.linspace(0, 6, T))[None] * rng.uniform(0.5, 1.5, (n, 1))
    speed = np.linspace(12.0, 28.0, T)[None].repeat(n, 0)
    y = rng.normal(0.0, 1.0, (n, T, 3)) * np.array([1.0, 0.1, 0.05]) + steer[..., None]
    return y, steer, speed


def test_a_cached_bank_is_the_designed_one_bit_for_bit(sedan, designs, tmp_path, monkeypatch):
    fresh = ObserverBank(sedan, dt_ecu=0.01, speed_range=RANGE)  # designed and stored
    assert designs() == 1 and len(_files(tmp_path)) == 1
    cached = ObserverBank(sedan, dt_ecu=0.01, speed_range=RANGE)
    assert designs() == 1  # loaded, not designed
    monkeypatch.setenv("DIAGBENCH_CACHE", "off")
    independent = ObserverBank(sedan, dt_ecu=0.01, speed_range=RANGE)  # designed without the cache
    assert designs() == 2 and cache.cache_dir() is None
    for other in (fresh, independent):
        for s in other.observers:
            a, b = cached.observers[s], other.observers[s]
            for k in TABLES:
                x, y = getattr(a, k), getattr(b, k)
                assert (x is None) == (y is None), k
                if x is not None:
                    assert x.dtype == y.dtype and np.array_equal(x, y), (s, k)
            assert (a.sensor, a.dt, a.names, a.states, a.switch_speed) == \
                   (b.sensor, b.dt, b.names, b.states, b.switch_speed)
        assert cached.states == other.states and cached.poles == other.poles
        assert cached.spectral_radius == other.spectral_radius
        y, steer, speed = _inputs()
        est_a, est_b = cached.run(y, steer, speed), other.run(y, steer, speed)
        assert est_a.tobytes() == est_b.tobytes()  # the same bits, not just close
        np.testing.assert_array_equal(cached.check_interpolated_stability()["yaw_rate"],
                                      other.spectral_radius["yaw_rate"])


@pytest.mark.parametrize("change", ["pole", "vehicle", "dt", "speed_range", "grid_step", "effects", "code"])
def test_changing_any_input_misses_the_cache(sedan, designs, monkeypatch, change):
    base = dict(vehicle=sedan, poles=None, dt_ecu=0.01, speed_range=RANGE, grid_step=1.0)
    ObserverBank(**base)
    ObserverBank(**base)
    assert designs() == 1
    poles = {"yaw_rate": tuple(DEFAULT_POLES["yaw_rate"][:-1]) + (DEFAULT_POLES["yaw_rate"][-1] * 1.01,)}
    other = {"pole": {"poles": poles}, "vehicle": {"vehicle": sedan.replace(izz=sedan.izz * 1.001)},
             "dt": {"dt_ecu": 0.005}, "speed_range": {"speed_range": (8.0, 31.0)}, "grid_step": {"grid_step": 0.5},
             "effects": {"vehicle": sedan.replace(effects={"steering_lag": {"time_constant": 0.04}})},
             "code": {}}[change]
    if change == "code":
        monkeypatch.setattr(cache, "_code_version", "another version of the design code")
    ObserverBank(**{**base, **other})
    assert designs() == 2
    ObserverBank(**{**base, **other})
    assert designs() == 2  # the changed design is cached in its turn


def test_the_key_covers_each_number_exactly():
    key = cache.design_key("x", a=0.1, b=[1, 2.0], c={"p": (1j, None)}, d=np.arange(3.0))
    assert key == cache.design_key("x", d=np.arange(3.0), c={"p": (1j, None)}, b=[1, 2.0], a=0.1)
    assert key != cache.design_key("x", a=np.nextafter(0.1, 1.0), b=[1, 2.0], c={"p": (1j, None)}, d=np.arange(3.0))
    assert key != cache.design_key("x", a=0.1, b=[1, 2.0], c={"p": (1j, None)}, d=np.arange(3.0, dtype=np.float32))
    assert key != cache.design_key("y", a=0.1, b=[1, 2.0], c={"p": (1j, None)}, d=np.arange(3.0))
    assert cache.design_key("x", t=True) != cache.design_key("x", t=np.True_) != cache.design_key("x", t=1)
    assert cache.design_key("x", f=lambda: 0) is None  # cannot be encoded: not cached


@pytest.mark.parametrize("damage", ["garbage", "truncated", "foreign", "missing entry"])
def test_a_corrupt_or_foreign_file_is_ignored_and_rewritten(sedan, designs, tmp_path, damage):
    ObserverBank(sedan, speed_range=RANGE)
    (path,) = _files(tmp_path)
    good = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(b"not a cache file")
    elif damage == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif damage == "foreign":  # a valid file of another design under this name
        ObserverBank(sedan, speed_range=(9.0, 30.0))
        other = next(p for p in _files(tmp_path) if p != path)
        path.write_bytes(other.read_bytes())
    else:
        with zipfile.ZipFile(path) as z:
            kept = {n: z.read(n) for n in z.namelist() if n != "yaw_rate.M.npy"}
        with zipfile.ZipFile(path, "w") as z:
            for n, data in kept.items():
                z.writestr(n, data)
    n = designs()
    bank = ObserverBank(sedan, speed_range=RANGE)
    assert designs() == n + 1  # designed again ...
    assert path.read_bytes() == good  # ... and the file written anew
    ObserverBank(sedan, speed_range=RANGE)
    assert designs() == n + 1
    assert bank.spectral_radius["ay"] < 1.0


def test_off_or_an_unwritable_folder_stores_nothing_and_still_designs(sedan, designs, tmp_path, monkeypatch):
    monkeypatch.setenv("DIAGBENCH_CACHE", "OFF")
    ObserverBank(sedan, speed_range=RANGE)
    ObserverBank(sedan, speed_range=RANGE)
    assert designs() == 2 and not (tmp_path / "cache").exists()
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("DIAGBENCH_CACHE", str(blocker))  # its observers/ folder cannot be made
    ObserverBank(sedan, speed_range=RANGE)
    assert designs() == 3


def test_the_default_folder_is_the_users_cache(monkeypatch, tmp_path):
    monkeypatch.delenv("DIAGBENCH_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache.cache_dir() == tmp_path / "diagbench" / "observers"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_dir() == tmp_path / "home" / ".cache" / "diagbench" / "observers"


WRITER = r"""
import sys
from observers import cache
from observers.bank import ObserverBank
from vehicle_models.params import load_vehicle
b = ObserverBank(load_vehicle("sedan"), speed_range=(8.0, 30.0))
from observers.poles import DEFAULT_POLES
key = cache.bank_key(b.vehicle, dict(DEFAULT_POLES), b.dt, b.speed_range, b.grid_step, b.effects)
print("ready", flush=True)
sys.stdin.readline()
for _ in range(int(sys.argv[1])):
    assert cache.store_bank(key, b.states, b.offset, b.observers, b.spectral_radius)
print(key, flush=True)
"""


def test_two_concurrent_writers_leave_a_valid_file(sedan, designs, tmp_path):
    """Two processes write the same key 40 times each, at once, while this one reads it."""
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, "40"], cwd=ROOT, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True) for _ in range(2)]
    for p in procs:
        assert p.stdout.readline().strip() == "ready"
    for p in procs:  # start both writers together
        p.stdin.write("go\n")
        p.stdin.flush()
    while any(p.poll() is None for p in procs):
        for f in _files(tmp_path):
            if f.suffix == ".npz":
                assert cache.load(f.stem, ["offset"]) is not None  # never a partial file
    keys = {p.stdout.read().strip() for p in procs}
    assert all(p.wait() == 0 for p in procs) and len(keys) == 1
    (key,) = keys
    assert [f.name for f in _files(tmp_path)] == [f"{key}.npz"]  # no temporary file left
    stored = cache.load_bank(key, ("ay", "yaw_rate", "roll_rate"))
    assert stored is not None and stored["spectral_radius"]["yaw_rate"] < 1.0
    ObserverBank(sedan, speed_range=RANGE)  # the writers' file is this bank's design
    assert designs() == 0


def test_the_folder_keeps_the_most_recently_used_designs(sedan, designs, tmp_path, monkeypatch):
    monkeypatch.setattr(cache, "MAX_FILES", 2)
    ObserverBank(sedan, speed_range=(8.0, 30.0))
    (old,) = _files(tmp_path)
    ObserverBank(sedan, speed_range=(9.0, 30.0))
    os.utime(old, (1.0, 1.0))  # the (8, 30) design: used long ago ...
    ObserverBank(sedan, speed_range=(10.0, 30.0))  # ... so storing a third design removes it
    assert len(_files(tmp_path)) == 2 and old not in _files(tmp_path)
    n = designs()
    ObserverBank(sedan, speed_range=(9.0, 30.0))  # still cached
    assert designs() == n
    ObserverBank(sedan, speed_range=(8.0, 30.0))  # designed again
    assert designs() == n + 1
