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
