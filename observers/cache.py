"""An on-disk cache of designed observers, keyed by everything the design depends on.

Designing a bank (pole placement at every grid speed, the low-speed Kalman
gains, the stability check between grid speeds) takes a few tenths of a second
and imports ``scipy.signal``; a repeat run of the same scenario needs neither.
The designed tables are stored as one ``.npz`` file (no pickle: a file is data,
never code) under :func:`cache_dir`, named after a key that hashes

* every input of the design (the vehicle's parameters and effects, the poles,
  the ECU period, the speed range and grid step: whatever the caller passes to
  :func:`design_key`), encoded exactly (floats by their bits), and
* the code that computes it: the package version, the numpy and scipy
  versions and the source of ``observers/``, ``vehicle_models/`` and
  ``diagbench/core/`` (:func:`code_version`).

Any change of any of these is a miss.  A file is written whole or not at all
(a temporary file in the same folder, then :func:`os.replace`), so concurrent
writers of one key leave one valid file (the last one's: both computed the same
numbers).  A file that cannot be read, holds another key or lacks an entry is
ignored (the caller designs again and overwrites it); a folder that cannot be
written disables storing, silently: the cache only ever saves time.

``DIAGBENCH_CACHE`` names the folder (default ``$XDG_CACHE_HOME/diagbench``,
else ``~/.cache/diagbench``); ``DIAGBENCH_CACHE=off`` disables the cache.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["FORMAT", "cache_dir", "code_version", "design_key", "load", "store"]

#: version of the file layout (part of every key; a new layout never reads an old file)
FORMAT = 1
#: the folder keeps at most this many designs: storing one more deletes the least recently used
MAX_FILES = 512
#: the values of ``DIAGBENCH_CACHE`` that disable the cache
OFF = ("off", "0", "no", "false", "none")
_ROOT = Path(__file__).resolve().parents[1]
_SOURCES = ("observers", "vehicle_models", "diagbench/core")
_code_version: str | None = None


class Uncacheable(TypeError):
    """A design input that :func:`design_key` cannot encode exactly (the design is then not cached)."""


def cache_dir() -> Path | None:
    """The folder of the cached designs, or None when ``DIAGBENCH_CACHE`` is ``off``.

    Returns
    -------
    Path or None
        ``$DIAGBENCH_CACHE/observers``, by default under ``$XDG_CACHE_HOME/diagbench`` or
        ``~/.cache/diagbench`` (not created here).
    """
    env = os.environ.get("DIAGBENCH_CACHE", "").strip()
    if env.lower() in OFF:
        return None
    if env:
        return Path(env).expanduser() / "observers"
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or Path.home() / ".cache"
    return Path(base) / "diagbench" / "observers"


def code_version() -> str:
    """A hash of the code a design comes from: versions of diagbench, numpy and scipy, and the sources.

    Returns
    -------
    str
        Hex digest (computed once per process).
    """
    global _code_version
    if _code_version is None:
        h = hashlib.blake2b(digest_size=16)
        for name in ("diagbench", "numpy", "scipy"):
            h.update(f"{name}={_version(name)};".encode())
        for folder in _SOURCES:
            for f in sorted((_ROOT / folder).rglob("*.py")):
                h.update(f.relative_to(_ROOT).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
        _code_version = h.hexdigest()
    return _code_version


def _version(dist: str) -> str:
    """The installed version of a distribution ('?' if it has no metadata)."""
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "?"


def _canon(x, out: list) -> None:
    """Append an exact, unambiguous encoding of ``x`` to ``out`` (strings); :class:`Uncacheable` if none."""
    if x is None or isinstance(x, (bool, np.bool_, str)):
        out.append(f"{type(x).__name__}:{x!r}")
    elif isinstance(x, (int, np.integer)):
        out.append(f"int:{int(x)}")
    elif isinstance(x, (float, np.floating)):
        out.append(f"float:{float(x).hex()}")
    elif isinstance(x, (complex, np.complexfloating)):
        out.append(f"complex:{complex(x).real.hex()},{complex(x).imag.hex()}")
    elif isinstance(x, np.ndarray):
        if x.dtype.hasobject:
            raise Uncacheable(f"an object array ({x.shape})")
        out.append(f"array:{x.dtype.str}:{x.shape}:{np.ascontiguousarray(x).tobytes().hex()}")
    elif isinstance(x, (list, tuple)):
        out.append(f"{type(x).__name__}[{len(x)}](")
        for v in x:
            _canon(v, out)
        out.append(")")
    elif isinstance(x, dict) or (hasattr(x, "keys") and hasattr(x, "items") and not dataclasses.is_dataclass(x)):
        items = []
        for k, v in x.items():
            key: list = []
            _canon(k, key)
            items.append(("".join(key), v))
        out.append(f"map[{len(items)}](")
        for k, v in sorted(items, key=lambda kv: kv[0]):
            out.append(k)
            _canon(v, out)
        out.append(")")
    elif dataclasses.is_dataclass(x) and not isinstance(x, type):
        out.append(f"{type(x).__module__}.{type(x).__qualname__}(")
        for f in dataclasses.fields(x):
            out.append(f.name + "=")
            _canon(getattr(x, f.name), out)
        out.append(")")
    elif hasattr(x, "__dict__") and not isinstance(x, type) and not callable(x):
        out.append(f"{type(x).__module__}.{type(x).__qualname__}(")
        _canon(dict(vars(x)), out)
        out.append(")")
    else:
        raise Uncacheable(f"a {type(x).__name__}")


def design_key(kind: str, **inputs) -> str | None:
    """The cache key of a design of ``kind`` from ``inputs`` and the current code.

    Parameters
    ----------
    kind : str
        What is designed (``observer-bank``); different kinds never share a key.
    **inputs
        Everything the design depends on: numbers, strings, arrays, sequences, mappings,
        dataclasses and plain objects (encoded by their attributes).

    Returns
    -------
    str or None
        Hex digest; None if an input cannot be encoded exactly (the design is not cached).
    """
    parts = [f"format:{FORMAT}", f"kind:{kind}", f"code:{code_version()}"]
    try:
        _canon(inputs, parts)
    except (Uncacheable, RecursionError):
        return None
    return hashlib.blake2b("\n".join(parts).encode(), digest_size=20).hexdigest()


def _path(folder: Path, key: str) -> Path:
    return folder / f"{key}.npz"


def _prune(folder: Path) -> None:
    """Delete the least recently used designs beyond :data:`MAX_FILES` (a file another process removes first
    is skipped)."""
    files = []
    for f in folder.glob("*.npz"):
        try:
            files.append((f.stat().st_mtime, f.name, f))
        except OSError:
            continue
    for _, _, f in sorted(files)[:max(0, len(files) - MAX_FILES)]:
        try:
            f.unlink()
        except OSError:
            pass


def load(key: str | None, names) -> tuple[dict, dict] | None:
    """The stored design of ``key``: its arrays and its metadata, or None (off, missing, unreadable, foreign).

    Parameters
    ----------
    key : str or None
        From :func:`design_key` (None: not cacheable, so None).
    names : iterable of str
        The arrays the caller needs: a file without one of them is ignored.

    Returns
    -------
    (dict name -> ndarray, dict) or None
    """
    folder = cache_dir()
    if key is None or folder is None:
        return None
    try:
        with np.load(_path(folder, key), allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
        meta = json.loads(str(arrays.pop("__meta__")[()]))
        if meta.get("format") != FORMAT or meta.get("key") != key or not set(names) <= set(arrays):
            return None
        try:
            os.utime(_path(folder, key))  # used now: pruned last
        except OSError:
            pass
        return arrays, meta
    except Exception:  # noqa: BLE001 - any unreadable or foreign file is a miss (and is rewritten)
        return None


def store(key: str | None, arrays: dict, meta: dict) -> bool:
    """Store a design under ``key``, whole or not at all; never raises for the file system.

    Parameters
    ----------
    key : str or None
        From :func:`design_key` (None: nothing is stored).
    arrays : dict name -> ndarray
        Numeric arrays (no objects).
    meta : dict
        JSON-serialisable metadata (``format`` and ``key`` are added).

    Returns
    -------
    bool
        Whether the file was written.
    """
    folder = cache_dir()
    if key is None or folder is None:
        return False
    text = json.dumps({**meta, "format": FORMAT, "key": key}, sort_keys=True)
    tmp = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{key[:12]}-", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, __meta__=np.array(text), **arrays)
        os.replace(tmp, _path(folder, key))
        _prune(folder)
        return True
    except OSError:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        return False


# -- the observer bank's design -------------------------------------------------------------------------

def bank_key(vehicle, poles: dict, dt: float, speed_range, grid_step: float, effects) -> str | None:
    """The key of an :class:`~observers.bank.ObserverBank`'s design (None: an input cannot be encoded).

    Parameters
    ----------
    vehicle : VehicleParams
    poles : dict sensor -> poles
        Each observer's poles as the bank designs it (defaults filled in).
    dt : float
        ECU period [s].
    speed_range : (float, float) or None
    grid_step : float
        Scheduling grid step [m/s].
    effects : list of Effect
        The observers' model effects.

    Returns
    -------
    str or None
    """
    return design_key("observer-bank", vehicle=vehicle, poles=poles, dt=dt, speed_range=speed_range,
                      grid_step=grid_step, effects=list(effects))


def store_bank(key: str | None, states, offset, observers: dict, spectral_radius: dict | None) -> bool:
    """Store a designed bank: its state names and offset, its observers, its stability check.

    Parameters
    ----------
    key : str or None
        From :func:`bank_key`.
    states : tuple of str
    offset : ndarray (3,)
    observers : dict sensor -> ScheduledObserver
    spectral_radius : dict sensor -> float or None
        The result of the check between grid speeds (None: not checked).

    Returns
    -------
    bool
        Whether the file was written.
    """
    arrays = {"offset": np.asarray(offset)}
    meta: dict = {"states": list(states), "spectral_radius": spectral_radius, "observers": {}}
    for s, ob in observers.items():
        scalars = {}
        for f in dataclasses.fields(ob):
            v = getattr(ob, f.name)
            if isinstance(v, np.ndarray):
                arrays[f"{s}.{f.name}"] = v
            else:
                scalars[f.name] = list(v) if isinstance(v, tuple) else v
        meta["observers"][s] = scalars
    return store(key, arrays, meta)


def load_bank(key: str | None, sensors) -> dict | None:
    """A bank stored by :func:`store_bank`, or None (a miss).

    Parameters
    ----------
    key : str or None
        From :func:`bank_key`.
    sensors : sequence of str
        The observers the bank must hold.

    Returns
    -------
    dict or None
        ``states`` (tuple), ``offset`` (ndarray), ``observers`` (dict sensor -> ScheduledObserver),
        ``spectral_radius`` (dict or None).
    """
    from observers.schedule import ScheduledObserver

    fields = [f.name for f in dataclasses.fields(ScheduledObserver)]
    found = load(key, ["offset"])
    if found is None:
        return None
    arrays, meta = found
    try:
        observers = {}
        for s in sensors:
            kw = {k: tuple(v) if isinstance(v, list) else v for k, v in meta["observers"][s].items()}
            kw.update({k: arrays[f"{s}.{k}"] for k in fields if f"{s}.{k}" in arrays})
            if set(kw) != set(fields):
                return None
            observers[s] = ScheduledObserver(**kw)
        return {"states": tuple(meta["states"]), "offset": arrays["offset"], "observers": observers,
                "spectral_radius": meta["spectral_radius"]}
    except (KeyError, TypeError, ValueError):
        return None
