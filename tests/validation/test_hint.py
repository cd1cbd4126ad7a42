"""residual_hint: physically named terms that explain what is left of a residual, out of sample.

Most tests build the residual directly: a band-limited "truth" (a_y, yaw
rate, roll rate) stands for the model's output ``yhat``, and the measurement
is ``truth + hidden term + white noise``.  One test uses the project's plant
(:func:`~diagbench.validation.synth.make_measurement`) with an accelerometer
lever arm.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from diagbench.core.errors import ArgumentError
from diagbench.validation.hint import TERMS, hint_terms, residual_hint
from vehicle_models.response import OUT

DT = 0.01
G = 9.80665
NOISE = (0.05, np.deg2rad(0.15), np.deg2rad(0.15))
KEYS = {"signal", "term", "meaning", "share_explained", "coefficient", "unit"}


def _log(seed=0, duration=30.0, speed_swing=(24.0, 4.0, 30.0)):
    """Band-limited steer, truth (a_y, r, p) and roll angle, slowly varying speed, white noise (T, 3)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration / DT)) + 1) * DT
    sos = butter(4, 1.5, fs=1 / DT, output="sos")

    def band(rms):
        x = sosfiltfilt(sos, rng.standard_normal(t.size))
        return x / np.std(x) * rms

    mean, swing, period = speed_swing
    speed = mean + swing * np.sin(2 * np.pi * t / period)
    steer = band(0.01)
    r = band(0.08)
    phi = band(0.02)  # body roll about zero [rad]
    p = np.gradient(phi, DT)
    ay = speed * r + band(0.2)
    truth = np.column_stack([ay, r, p])
    noise = np.column_stack([s * rng.standard_normal(t.size) for s in NOISE])
    return {"t": t, "steer": steer, "speed": speed, "truth": truth, "noise": noise, "phi": phi}


def _hint(d, y, **kw):
    return residual_hint(d["t"], d["steer"], d["speed"], y, d["truth"], **kw)


def _top(hints, signal):
    rows = [h for h in hints if h["signal"] == signal]
    assert rows, f"no term for {signal}: {hints}"
    return rows[0]


def test_lever_arm_gives_yaw_acceleration_with_x():
    d = _log(1)
    y = d["truth"] + d["noise"]
    y[:, 0] += 0.8 * np.gradient(d["truth"][:, 1], DT)
    hints = _hint(d, y)
    top = _top(hints, "ay")
    assert top["term"] == "yaw_acc"
    assert top["coefficient"] == pytest.approx(0.8, rel=0.1)
    assert top["unit"] == "m"
    assert top["share_explained"] > 0.5
    assert set(top) == KEYS and top["meaning"] == TERMS["yaw_acc"][0]
    assert [h["signal"] for h in hints] == ["ay"]  # nothing on the rates
    shares = [h["share_explained"] for h in hints]
    assert shares == sorted(shares, reverse=True)


def test_misalignment_gives_ax():
    d = _log(2, speed_swing=(20.0, 5.0, 10.0))  # a_x up to 3 m/s^2
    y = d["truth"] + d["noise"]
    y[:, 0] += 0.05 * np.gradient(d["speed"], DT)
    top = _top(_hint(d, y), "ay")
    assert top["term"] == "ax"
    assert top["coefficient"] == pytest.approx(0.05, rel=0.1)
    assert top["unit"] == "1"


def test_roll_gravity_gives_roll_angle_with_g():
    d = _log(3)
    y = d["truth"] + d["noise"]
    y[:, 0] += G * d["phi"]
    top = _top(_hint(d, y), "ay")
    assert top["term"] == "roll"
    assert top["coefficient"] == pytest.approx(G, rel=0.1)
    assert top["unit"] == "m/s^2"


def test_constant_gives_bias():
    d = _log(4)
    y = d["truth"] + d["noise"]
    y[:, 0] += 0.3
    y[:, 1] += 0.01
    hints = _hint(d, y)
    for sig, c, unit in (("ay", 0.3, "m/s^2"), ("yaw_rate", 0.01, "rad/s")):
        top = _top(hints, sig)
        assert top["term"] == "bias" and top["unit"] == unit
        assert top["coefficient"] == pytest.approx(c, rel=0.1)
    assert not [h for h in hints if h["signal"] == "roll_rate"]


def test_white_noise_gives_nothing():
    non_empty = 0
    for seed in range(20):
        d = _log(100 + seed)
        non_empty += bool(_hint(d, d["truth"] + d["noise"]))
    assert non_empty <= 1


def _in_sample_share(d, y, signal=0):
    """Best in-sample share of one library term, on the samples residual_hint uses."""
    terms = hint_terms(d["t"], d["steer"], d["speed"], y, d["truth"])
    names = [k for k in terms if not k.startswith("model_rate:")] + [f"model_rate:{OUT[signal]}"]
    X = np.column_stack([terms[k] for k in names])
    r = y[:, signal] - d["truth"][:, signal]
    ok = np.isfinite(r) & np.all(np.isfinite(X), axis=1)
    X, r = X[ok], r[ok]
    return max((x @ r) ** 2 / (x @ x) / (r @ r) for x in X.T)


def test_term_fitting_in_sample_noise_is_rejected():
    # coloured noise in the band of the terms: some term always fits part of it in sample
    sos = butter(2, 1.0, fs=1 / DT, output="sos")
    for seed in range(10):
        d = _log(200 + seed)
        e = sosfiltfilt(sos, np.random.default_rng(seed).standard_normal(d["t"].size))
        y = d["truth"].copy()
        y[:, 0] += 0.1 * e / np.std(e)
        share = _in_sample_share(d, y)
        assert share > 0.005
        # in sample the best term would pass a threshold of its own share; out of sample it does not
        assert _hint(d, y, min_share=share) == []
        assert _hint(d, y) == []


def test_nans_and_two_segments():
    a, b = _log(6, duration=20.0), _log(7, duration=15.0)
    x = 0.8
    parts = []
    for d in (a, b):
        y = d["truth"] + d["noise"]
        y[:, 0] += x * np.gradient(d["truth"][:, 1], DT)
        parts.append(y)
    n = a["t"].size
    t = np.concatenate([a["t"], b["t"] + 100.0])  # a second log, after a gap
    cat = {k: np.concatenate([a[k], b[k]]) for k in ("steer", "speed", "truth")}
    y = np.concatenate(parts)
    rng = np.random.default_rng(0)
    y[rng.random(y.shape) < 0.02] = np.nan  # scattered dropouts
    y[500:600, 1] = np.nan  # a 1 s gap of the yaw rate
    yhat = cat["truth"].copy()
    yhat[700:720] = np.nan
    segs = [(0, n), (n, t.size)]
    hints = residual_hint(t, cat["steer"], cat["speed"], y, yhat, segments=segs)
    top = _top(hints, "ay")
    assert top["term"] == "yaw_acc" and top["coefficient"] == pytest.approx(x, rel=0.1)
    # no derivative crosses the boundary, where the yaw rate jumps from one log to the other
    terms = hint_terms(t, cat["steer"], cat["speed"], y, yhat, segments=segs)
    rdot = np.concatenate([np.gradient(d["truth"][:, 1], DT) for d in (a, b)])
    near = slice(n - 15, n + 15)
    ok = np.isfinite(terms["yaw_acc"][near])
    assert ok.any() and np.all(np.abs(terms["yaw_acc"][near][ok]) < 3 * np.max(np.abs(rdot)))
    assert np.all(np.isnan(terms["yaw_acc"][500:600]))
    assert np.all(np.isnan(terms["steer_delay_200ms"][n:n + 20]))  # no delay reaches into the first log


def test_bad_arguments():
    d = _log(8, duration=5.0)
    with pytest.raises(ArgumentError, match="segments"):
        residual_hint(d["t"], d["steer"], d["speed"], d["truth"], d["truth"], segments=[(0, 10**6)])
    with pytest.raises(ArgumentError):
        residual_hint(d["t"], d["steer"], d["speed"], d["truth"][:, :2], d["truth"])
    with pytest.raises(ArgumentError, match="min_share"):
        residual_hint(d["t"], d["steer"], d["speed"], d["truth"], d["truth"], min_share=1.5)
    # too short to hold anything out of sample: no hint, no error
    assert residual_hint(d["t"][:100], d["steer"][:100], d["speed"][:100], d["truth"][:100] + 1.0,
                         d["truth"][:100]) == []


def test_project_model_lever_arm_names_yaw_acceleration():
    from diagbench.validation.synth import make_measurement
    from vehicle_models.params import load_vehicle
    from vehicle_models.response import simulate_model

    vehicle = load_vehicle("sedan")
    m = make_measurement(vehicle, hidden={"accel_lever_arm": {"x": 0.8}}, duration=30.0, seed=3)
    base = simulate_model(vehicle, m.t, m.steer, m.speed, y=m.y)
    yhat = np.column_stack([base[k] for k in OUT])
    hints = residual_hint(m.t, m.steer, m.speed, m.y, yhat)
    top = _top(hints, "ay")
    assert top["term"] == "yaw_acc"
    assert top["coefficient"] == pytest.approx(0.8, rel=0.1)
