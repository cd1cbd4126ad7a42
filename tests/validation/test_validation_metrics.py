"""Comparison metrics (diagbench.validation) against analytic or independent computations."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import signal as sps

from diagbench.core.errors import ConfigError, DataError
from diagbench.validation import (
    band_errors,
    binned_errors,
    compare_summary,
    estimate_lag,
    failure_intervals,
    resid_correlation,
    signal_metrics,
)

DT = 0.01


def _sines(t, shift=0.0):
    s = t - shift
    return 1.3 * np.sin(2 * np.pi * 0.7 * s) + 0.4 * np.sin(2 * np.pi * 1.9 * s + 0.3)


# --- signal_metrics ------------------------------------------------------------------------


def test_constant_offset_gives_analytic_nrmse_fit_and_bias():
    t = np.arange(0, 10, DT)
    y = _sines(t) + 0.2
    c = 0.15
    m = signal_metrics(y, y + c, DT)
    nrmse = abs(c) * math.sqrt(t.size) / np.linalg.norm(y - y.mean())
    assert m["nrmse"] == pytest.approx(nrmse, rel=1e-12)
    assert m["fit_percent"] == pytest.approx(100 * (1 - nrmse), rel=1e-12)
    assert m["rmse"] == pytest.approx(c) and m["max_abs_error"] == pytest.approx(c)
    assert m["bias"] == pytest.approx(-c)  # measurement minus model
    assert m["lag"] == pytest.approx(0.0, abs=1e-9) and m["n_ignored"] == 0


def test_perfect_and_mean_models():
    t = np.arange(0, 5, DT)
    y = _sines(t)
    assert signal_metrics(y, y, DT)["fit_percent"] == pytest.approx(100.0)
    # the mean of the measurement as model: nrmse exactly 1, fit 0 %
    m = signal_metrics(y, np.full_like(y, y.mean()), DT)
    assert m["nrmse"] == pytest.approx(1.0) and m["fit_percent"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("delay", [0.07, 0.0737, -0.05, 0.2345])
def test_lag_of_delayed_sines_to_sub_sample(delay):
    t = np.arange(0, 20, DT)
    y = _sines(t)
    yhat = _sines(t, shift=delay)  # model late by `delay`
    lag, at_limit = estimate_lag(y, yhat, DT)
    assert not at_limit
    assert abs(lag - delay) < 0.1 * DT  # well within one sample
    assert signal_metrics(y, yhat, DT)["lag"] == pytest.approx(lag)


def test_lag_integer_delay_exact_and_limit_flag():
    rng = np.random.default_rng(3)
    x = sps.lfilter([0.1], [1, -0.9], rng.standard_normal(3000))
    y, yhat = x[20:], x[:-20]  # yhat(t) = y(t - 20 samples)
    lag, _ = estimate_lag(y, yhat, DT)
    assert lag == pytest.approx(20 * DT, abs=0.5 * DT)
    lag, at_limit = estimate_lag(y, yhat, DT, max_lag=0.1)
    assert at_limit and lag == pytest.approx(0.1)


def test_nan_samples_are_ignored_and_counted():
    rng = np.random.default_rng(1)
    t = np.arange(0, 10, DT)
    y = _sines(t)
    yhat = 0.9 * y + 0.05 * rng.standard_normal(t.size)
    y_nan, yhat_nan = y.copy(), yhat.copy()
    y_nan[[5, 100, 101]] = np.nan
    yhat_nan[[300, 5]] = np.inf
    keep = np.ones(t.size, bool)
    keep[[5, 100, 101, 300]] = False
    m = signal_metrics(y_nan, yhat_nan, DT)
    r = y[keep] - yhat[keep]
    assert m["n_ignored"] == 4 and m["n_used"] == keep.sum()
    assert m["nrmse"] == pytest.approx(np.linalg.norm(r) / np.linalg.norm(y[keep] - y[keep].mean()))
    assert m["bias"] == pytest.approx(r.mean()) and m["rmse"] == pytest.approx(np.sqrt(np.mean(r**2)))
    assert abs(m["lag"]) < DT
    with pytest.raises(DataError):
        signal_metrics(np.full(10, np.nan), np.zeros(10), DT)


# --- failure intervals ----------------------------------------------------------------------


def test_failure_interval_boundaries_of_a_sine():
    t = np.arange(0, 2 + 1e-9, 0.001)
    err = np.sin(2 * np.pi * t)
    iv = failure_intervals(t, err, 0.5)
    expected = [(1 / 12, 5 / 12), (7 / 12, 11 / 12), (13 / 12, 17 / 12), (19 / 12, 23 / 12)]
    assert len(iv) == 4
    for got, (a, b) in zip(iv, expected):
        assert got["start"] == pytest.approx(a, abs=1e-5) and got["end"] == pytest.approx(b, abs=1e-5)
        assert got["peak_abs_error"] == pytest.approx(1.0, abs=1e-5)
        assert got["peak_time"] == pytest.approx(0.5 * (a + b), abs=1e-3)
    assert iv[1]["peak_error"] < 0
    assert len(failure_intervals(t, err, 0.5, min_duration=0.3)) == 4
    assert failure_intervals(t, err, 0.5, min_duration=0.34) == []


def test_failure_intervals_edges_nan_and_merge():
    t = np.arange(10) * 1.0
    err = np.array([2.0, 2.0, 0.0, 0.0, 3.0, np.nan, 3.0, 0.0, 0.0, 4.0])
    iv = failure_intervals(t, err, 1.0)
    # record start / NaN / record end: boundaries at the failing samples themselves
    assert [(i["start"], i["end"]) for i in iv][0] == (0.0, pytest.approx(1.5))
    assert iv[1]["start"] == pytest.approx(3 + 1 / 3) and iv[1]["end"] == 4.0
    assert iv[2]["start"] == 6.0 and iv[2]["end"] == pytest.approx(6 + 2 / 3)
    assert iv[3]["start"] == pytest.approx(8.25) and iv[3]["end"] == 9.0
    assert len(iv) == 4
    # failing samples 4 and 6 are 2 s apart: merged with merge_gap=2, not with 1.9
    merged = failure_intervals(t, err, 1.0, merge_gap=2.0)
    assert len(merged) == 3 and merged[1]["n_samples"] == 2 and merged[1]["start"] == pytest.approx(3 + 1 / 3)
    assert merged[1]["end"] == pytest.approx(6 + 2 / 3)
    assert len(failure_intervals(t, err, 1.0, merge_gap=1.9)) == 4
    assert len(failure_intervals(t, err, 1.0, merge_gap=3.0)) == 1
    assert failure_intervals(t, err, 1.0, min_duration=1.0)[0]["end"] == 1.5
    assert failure_intervals(t, np.zeros(10), 1.0) == []


# --- binned and band errors -------------------------------------------------------------------


def test_binned_errors_against_direct_selection():
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 10, 5000)
    err = 0.1 * x + rng.standard_normal(x.size)
    err[:7] = np.nan
    edges = [0, 2, 5, 10]
    out = binned_errors(err, {"abs_ay": x, "speed": 3 * x}, {"abs_ay": edges})
    ok = np.isfinite(err)
    counts, _ = np.histogram(x[ok], edges)
    for row, n, lo, hi in zip(out["abs_ay"], counts, edges[:-1], edges[1:]):
        sel = ok & (x >= lo) & (x < hi)
        assert row["count"] == n == sel.sum()
        assert row["rmse"] == pytest.approx(np.sqrt(np.mean(err[sel] ** 2)))
        assert row["bias"] == pytest.approx(err[sel].mean())
    assert len(out["speed"]) == 5 and sum(r["count"] for r in out["speed"]) == ok.sum()
    with pytest.raises(ConfigError, match="did you mean 'abs_ay'"):
        binned_errors(err, {"abs_ay": x}, {"abs_ax": edges})


@pytest.mark.parametrize("freq, band", [(0.25, 0), (0.8, 1), (1.5, 2), (3.0, 3)])
def test_band_errors_find_the_band_of_a_sinusoid(freq, band):
    t = np.arange(0, 40, DT)
    amp = 0.3
    out = band_errors(amp * np.sin(2 * np.pi * freq * t + 0.4), DT)
    rms = [b["rmse"] for b in out["bands"]]
    assert rms[band] == pytest.approx(amp / math.sqrt(2), rel=1e-3)
    assert all(r < 0.02 * rms[band] for i, r in enumerate(rms) if i != band)


def test_band_errors_parseval_bias_and_nan():
    rng = np.random.default_rng(2)
    e = 0.1 + rng.standard_normal(2001)
    out = band_errors(e, DT)
    parts = sum(b["rmse"] ** 2 for b in out["bands"]) + out["rmse_outside"] ** 2
    assert parts == pytest.approx(np.mean(e**2), rel=1e-10)
    assert out["rmse_total"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-10)
    # a pure bias lives entirely in the band starting at 0 Hz
    out = band_errors(np.full(500, -0.2), DT)
    assert out["bands"][0]["rmse"] == pytest.approx(0.2) and out["bands"][1]["rmse"] < 1e-12
    e[[10, 11]] = np.nan
    assert band_errors(e, DT)["n_interpolated"] == 2


# --- residual correlation -------------------------------------------------------------------------


def test_xcorr_matches_numpy_correlate():
    rng = np.random.default_rng(11)
    e, u = rng.standard_normal(400), rng.standard_normal(400)
    res = resid_correlation(e, {"u": u}, DT, max_lag_samples=10)
    e0, u0 = e - e.mean(), u - u.mean()
    full = np.correlate(e0, u0, "full") / math.sqrt(e0 @ e0 * (u0 @ u0))  # index N-1+k: sum e(t+k) u(t)
    mid = e.size - 1
    assert np.allclose(res["cross"]["u"], full[mid - 10:mid + 11])
    assert res["auto"][10] == pytest.approx(1.0)
    assert np.allclose(res["auto"], res["auto"][::-1])
    assert res["band99"] == pytest.approx(2.58 / 20.0)


def test_white_noise_stays_within_the_band():
    rng = np.random.default_rng(0)
    res = resid_correlation(rng.standard_normal(20000), {}, DT, max_lag_samples=400)
    assert res["auto_outside"]["fraction"] < 0.03  # ~1 % expected
    passed = sum(resid_correlation(np.random.default_rng(s).standard_normal(2000), {}, DT)["whiteness_ok"]
                 for s in range(20))
    assert passed >= 18


def test_filtered_residual_is_not_white():
    rng = np.random.default_rng(4)
    e = sps.lfilter([1.0], [1.0, -0.8], rng.standard_normal(5000))
    res = resid_correlation(e, {}, DT)
    auto = np.array(res["auto"])[25:]
    assert np.allclose(auto[1:6], 0.8 ** np.arange(1, 6), atol=0.05)  # AR(1): rho(k) = a^k
    assert not res["whiteness_ok"] and res["auto_outside"]["count"] > 10


def test_filtered_input_copy_shows_cross_correlation_at_its_lag():
    rng = np.random.default_rng(7)
    n = 8000
    u = rng.standard_normal(n)
    g = np.zeros(12)
    g[4:] = 0.6 * 0.5 ** np.arange(8)  # delay 4 samples, then first-order decay
    e = np.convolve(u, g)[:n] + 0.5 * rng.standard_normal(n)
    res = resid_correlation(e, {"steer": u, "other": rng.standard_normal(n)}, DT)
    cross = np.array(res["cross"]["steer"])
    lags = np.array(res["lags"])
    expected = np.interp(lags, np.arange(12), g, left=0, right=0) / math.sqrt(g @ g + 0.25)
    assert np.allclose(cross, expected, atol=0.04)  # corr(e(t), u(t-k)) = g_k / sigma_e
    out = res["cross_outside"]["steer"]
    assert out["peak_lag"] == 4 and out["count_future"] == 0
    assert {4, 5, 6} <= set(out["lags_outside"]) and min(out["lags_outside"]) == 4
    assert not res["independence_ok"]
    other = resid_correlation(e, {"other": rng.standard_normal(n)}, DT)
    assert other["independence_ok"]


def test_cross_band_widens_for_coloured_signals():
    rng = np.random.default_rng(9)
    n, a = 6000, 0.9
    u = sps.lfilter([1.0], [1.0, -a], rng.standard_normal(n))
    e = sps.lfilter([1.0], [1.0, -a], rng.standard_normal(n))
    res = resid_correlation(e, {"u": u}, DT)
    # independent AR(1) pair: var of the cross-correlation = (1 + a^2) / (1 - a^2) / N (Bartlett)
    theory = 2.58 * math.sqrt((1 + a * a) / (1 - a * a) / n)
    assert res["cross_band99"]["u"] == pytest.approx(theory, rel=0.25)
    assert res["cross_band99"]["u"] > 2 * res["band99"]


# --- compare_summary ----------------------------------------------------------------------------


def _walk_plain(obj):
    if isinstance(obj, dict):
        assert all(type(k) is str for k in obj)
        for v in obj.values():
            _walk_plain(v)
    elif isinstance(obj, list):
        for v in obj:
            _walk_plain(v)
    else:
        assert obj is None or type(obj) in (bool, int, float, str), type(obj)


def _case():
    rng = np.random.default_rng(12)
    t = np.arange(0, 20, DT)
    steer = 0.05 * np.sin(2 * np.pi * 0.4 * t)
    meas = {"ay": 60 * steer + 0.05 * rng.standard_normal(t.size), "yaw_rate": 3 * steer,
            "roll_rate": 0.5 * steer + 0.01 * rng.standard_normal(t.size), "speed": np.full(t.size, 20.0)}
    model = {"ay": 55 * steer, "yaw_rate": 3 * np.roll(steer, 5), "roll_rate": 0.5 * steer}
    meas["ay"][[3, 50]] = np.nan
    tol = {"ay": 0.3, "yaw_rate": 0.02, "roll_rate": 0.05}
    return t, meas, model, {"steer": steer, "speed": meas["speed"]}, tol


def test_compare_summary_structure_and_json():
    t, meas, model, inputs, tol = _case()
    res = compare_summary(meas, model, t, inputs, tol, bins={"abs_ay": [0, 1, 2, 4]})
    text = json.dumps(res, allow_nan=False)
    _walk_plain(json.loads(text))
    _walk_plain(res)
    assert set(res) == {"signals", "overall_nrmse", "where_it_fails", "residual_analysis"}
    nr = [signal_metrics(meas[s], model[s], DT)["nrmse"] for s in ("ay", "yaw_rate", "roll_rate")]
    assert res["overall_nrmse"] == pytest.approx(np.mean(nr))
    assert res["signals"]["ay"]["n_ignored"] == 2
    assert res["signals"]["yaw_rate"]["lag"] == pytest.approx(0.05, abs=0.1 * DT)
    wf = res["where_it_fails"]["ay"]
    assert set(wf) >= {"intervals", "by_operating_point", "by_band"}
    assert set(wf["by_operating_point"]) == {"abs_ay", "speed", "abs_steer_rate"}
    assert [b["hi"] for b in wf["by_operating_point"]["abs_ay"]] == [1, 2, 4]
    # the 5 m/s^2-per-rad gain error grows with |ay|: worst in the top bin
    rms = [b["rmse"] for b in wf["by_operating_point"]["abs_ay"]]
    assert rms[2] > rms[0]
    assert wf["intervals"] and all(i["peak_abs_error"] > 0.3 for i in wf["intervals"])
    assert not res["residual_analysis"]["ay"]["independence_ok"]  # error is 5*steer: unmodelled


def test_compare_summary_bad_inputs():
    t, meas, model, inputs, tol = _case()
    with pytest.raises(DataError, match="yaw_rte"):
        compare_summary(meas, {**model, "yaw_rte": model["yaw_rate"]}, t, inputs, {**tol, "yaw_rte": 1})
    with pytest.raises(ConfigError, match="missing"):
        compare_summary(meas, model, t, inputs, {"ay": 0.3, "yaw_rate": 0.02})
    with pytest.raises(ConfigError, match="did you mean 'roll_rate'"):
        compare_summary(meas, model, t, inputs, {**tol, "roll_rat": 1.0})
    t_bad = t.copy()
    t_bad[100:] += 0.005
    with pytest.raises(DataError, match="uniform"):
        compare_summary(meas, model, t_bad, inputs, tol)


def test_flat_measurement_gives_null_not_nan_in_json():
    t = np.arange(0, 2, DT)
    res = compare_summary({"ay": np.zeros(t.size)}, {"ay": np.full(t.size, 0.1)}, t,
                          {"steer": np.sin(t)}, {"ay": 0.05})
    assert res["signals"]["ay"]["nrmse"] is None and res["overall_nrmse"] is None
    json.dumps(res, allow_nan=False)


# --- plots ---------------------------------------------------------------------------------------


def test_plots_draw_bands_and_save(tmp_path):
    from diagbench.reporting import validation_plots as plots
    t, meas, model, inputs, tol = _case()
    res = compare_summary(meas, model, t, inputs, tol)
    rr = res["residual_analysis"]["ay"]
    axes = plots.correlation_plot(rr)
    assert len(axes) == 1 + len(rr["cross"])
    hlines = {round(abs(l.get_ydata()[0]), 12) for l in axes[0].lines if l.get_linestyle() == "--"}
    assert hlines == {round(rr["band99"], 12)}
    ax = plots.overlay_plot(t, meas["ay"], {"linear": model["ay"]})
    assert len(ax.lines) == 2
    ax = plots.error_plot(t, meas["ay"] - model["ay"], res["where_it_fails"]["ay"]["intervals"], tolerance=0.3)
    ax2 = plots.binned_error_plot(res["where_it_fails"]["ay"]["by_operating_point"], name="abs_ay")
    assert len(ax2.patches) == 5
    for i, a in enumerate([axes[0], ax, ax2]):
        a.figure.savefig(tmp_path / f"p{i}.png")
        assert (tmp_path / f"p{i}.png").stat().st_size > 1000
