"""The compiled detrended rolling median / MAD of find_spikes against numpy over the whole sliding view."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from diagbench.measurements import rolling
from diagbench.measurements.quality import SPIKE_WINDOW, find_spikes


def _median(a):
    if np.isnan(a).any():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmedian(a, axis=1)
    return np.median(a, axis=1)


def _reference(x, half):
    """The textbook computation: a (T, 2 half + 1) sliding view of the edge-padded signal."""
    view = np.lib.stride_tricks.sliding_window_view(np.pad(x, half, mode="edge"), 2 * half + 1)
    offs = np.arange(-half, half + 1, dtype=float)
    slope = (_median(view[:, half + 1:]) - _median(view[:, :half])) / (half + 1)
    det = view - np.nan_to_num(slope)[:, None] * offs
    base = _median(det)
    return base, _median(np.abs(det - base[:, None]))


def _signal(n, seed, nans):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    x = np.sin(2 * np.pi * 0.3 * t) + rng.normal(0, 0.05, n)
    x[rng.integers(0, n, 20)] += rng.normal(0, 3, 20)              # spikes
    x[5000:5020] = np.round(x[5000:5020], 1)                        # ties
    x[7000:7011] = 0.0
    if nans:
        x[rng.integers(0, n, 50)] = np.nan
        x[:3] = np.nan                                              # NaN padding at the edge
        x[9000:9030] = np.nan                                       # a window of NaN only
    return x


@pytest.mark.parametrize("nans", [False, True])
@pytest.mark.parametrize("half", [5, 2, 4])
def test_compiled_equals_numpy(monkeypatch, nans, half):
    x = _signal(12_000, half, nans)
    monkeypatch.setattr(rolling, "COMPILED_FROM", 1000)
    base, mad = rolling.rolling_base_mad(x, half)
    ref_base, ref_mad = _reference(x, half)
    np.testing.assert_array_equal(base, ref_base)
    np.testing.assert_array_equal(mad, ref_mad)


def test_numpy_blocks_equal_one_view(monkeypatch):
    """Without numba: the numpy path in blocks of rows gives the one-view result."""
    x = _signal(12_000, 3, True)
    monkeypatch.setattr(rolling, "COMPILED_FROM", 1000)
    monkeypatch.setattr(rolling, "_kernel", False)
    monkeypatch.setattr(rolling, "_BLOCK", 777)
    base, mad = rolling.rolling_base_mad(x, 5)
    ref_base, ref_mad = _reference(x, 5)
    np.testing.assert_array_equal(base, ref_base)
    np.testing.assert_array_equal(mad, ref_mad)


def test_find_spikes_same_on_both_paths(monkeypatch):
    x = _signal(12_000, 7, True)
    short = find_spikes(x)
    monkeypatch.setattr(rolling, "COMPILED_FROM", 1000)
    assert short.size >= 15
    np.testing.assert_array_equal(find_spikes(x), short)
    assert SPIKE_WINDOW == 11


def _local_step(x, half):
    d = np.abs(np.diff(x))
    d = np.where(np.isfinite(d) & (d > 0), d, np.inf)
    lo = np.minimum(np.concatenate([[np.inf], d]), np.concatenate([d, [np.inf]]))
    view = np.lib.stride_tricks.sliding_window_view(np.pad(lo, half, mode="constant", constant_values=np.inf),
                                                    2 * half + 1)
    m = view.min(axis=1)
    return np.where(np.isfinite(m), m, 0.0)


def _find_spikes(x, k=6.0, window=11):
    """The Hampel test written out on whole arrays (find_spikes' definition)."""
    fin = np.isfinite(x)
    half = window // 2
    base, mad = _reference(np.where(fin, x, np.nan), half)
    res = np.where(fin, x - base, np.nan)
    r = res[np.isfinite(res)]
    glob = float(np.median(np.abs(r - np.median(r)))) if r.size else 0.0
    steps = np.abs(np.diff(x[fin]))
    steps = steps[steps > 0]
    floor = max(3.0 * (float(steps.min()) if steps.size else 0.0), 1e-12 * (1.0 + float(np.nanmax(np.abs(x)))))
    thr = np.maximum(k * 1.4826 * np.maximum(np.nan_to_num(mad), glob), np.maximum(floor, 3.0 * _local_step(x, half)))
    return np.flatnonzero(np.isfinite(res) & (np.abs(res) > thr))


@pytest.mark.parametrize("case", ["noise", "nan", "inf", "quantized", "held"])
@pytest.mark.parametrize("compiled", [False, True])
def test_find_spikes_equals_its_definition(monkeypatch, case, compiled):
    x = _signal(12_000, 11, case == "nan")
    if case == "inf":
        x[[100, 4000]] = [np.inf, -np.inf]
    elif case == "quantized":
        x = np.round(x, 2)
    elif case == "held":
        x = np.repeat(x[::5], 5)
    if compiled:
        monkeypatch.setattr(rolling, "COMPILED_FROM", 1000)
    got = find_spikes(x)
    want = _find_spikes(x)
    np.testing.assert_array_equal(got, want)
    assert case in ("inf", "held") or want.size > 0  # the definition finds the spikes put in
