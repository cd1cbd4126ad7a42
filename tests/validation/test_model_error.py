"""The ``model_error:`` section: schema, look-up, measurement, and what ``fit``/``explain`` write.

The figures asserted come from outside the code under test: residuals of known standard
deviation and correlation time (an AR(1) sequence, whose autocorrelation falls to 1/e at its
time constant), and a log made by the model itself with known sensor noise (a well-fitted model's
out-of-sample error is that noise).
"""
import dataclasses

import numpy as np
import pytest
import yaml

from diagbench.core.errors import ConfigError
from diagbench.measurements.inputs import ModelInputs
from diagbench.validation.model_error import measure_model_error, with_model_error
from vehicle_models.model_error import model_error_from_dict
from vehicle_models.params import load_vehicle, vehicle_from_dict


def _cell(lo, hi, ay, yaw, roll, speed=None, seconds=10.0):
    st = lambda s: {"mean": 0.0, "std": s, "correlation_time": 0.1}  # noqa: E731
    return {"abs_ay": [lo, hi], "speed": speed, "seconds": seconds, "ay": st(ay), "yaw_rate": st(yaw),
            "roll_rate": st(roll)}


SECTION = {"source": "test", "method": "hand", "cells": [
    _cell(0, 2, 0.1, 0.002, 0.003), _cell(2, 4, 0.2, 0.004, 0.005),
    _cell(2, 4, 0.4, 0.008, 0.006, speed=[20, 30]), _cell(6, None, 0.6, 0.01, 0.01)]}


def test_the_section_round_trips_through_the_vehicle_file():
    v = load_vehicle("sedan")
    w = vehicle_from_dict({**v.to_dict(), "model_error": SECTION}, "x.yaml")
    text = yaml.safe_dump(w.to_dict())
    w2 = vehicle_from_dict(yaml.safe_load(text), "y.yaml")
    assert w2.model_error == w.model_error and w2.to_dict() == w.to_dict()
    assert v.model_error is None and "model_error" not in v.to_dict()


def test_units_are_read_and_bad_sections_are_refused_naming_the_key():
    me = model_error_from_dict({"cells": [{**_cell(0, 2, 0.1, 0.0, 0.0), "yaw_rate":
                                            {"mean": 0, "std": "0.5 deg/s", "correlation_time": "200 ms"}}]})
    st = me.cells[0].stat("yaw_rate")
    assert st.std == pytest.approx(np.radians(0.5)) and st.correlation_time == pytest.approx(0.2)
    bad = [({"cells": []}, "cells: expected a non-empty list"),
           ({"cells": [_cell(0, 2, -0.1, 0, 0)]}, r"cells\[0\].ay.std: expected a finite value >= 0"),
           ({"cells": [_cell(2, 1, 0.1, 0, 0)]}, r"cells\[0\].abs_ay: expected 0 <= low < high"),
           ({"cells": [_cell(0, 2, 0.1, 0, 0, speed=[0, 10])]}, "at least one band cell"),
           ({"cells": [_cell(0, 2, 0.1, 0, 0), _cell(2, 4, 0.1, 0, 0, speed=[0, 10])]}, "needs its band's own cell"),
           ({"cells": [_cell(0, 3, 0.1, 0, 0), _cell(2, 4, 0.1, 0, 0)]}, "overlap"),
           ({"cells": [{**_cell(0, 2, 0.1, 0, 0), "ay": {"std": 0.1, "mean": 0}}]}, "correlation_time: missing"),
           ({"cells": [_cell(0, 2, 0.1, 0, 0)], "colour": 1}, "colour"),
           ({"cells": [{**_cell(0, 2, 0.1, 0, 0), "ay": {"mean": 0, "std": "1 deg/s", "correlation_time": 0}}]},
            "ay.std")]
    for data, match in bad:
        with pytest.raises(ConfigError, match=match):
            model_error_from_dict(data, "v.yaml.model_error")


def test_lookup_takes_the_speed_cell_then_the_band_and_marks_what_the_calibration_did_not_reach():
    me = model_error_from_dict(SECTION)
    rms, tau, cov = me.lookup("ay", [0.5, 3.0, 3.0, 5.0, 7.0, 12.0], [10, 10, 25, 10, 10, 10])
    assert rms.tolist() == pytest.approx([0.1, 0.2, 0.4, 0.6, 0.6, 0.6])  # 5: between bands -> the larger
    assert cov.tolist() == [True, True, True, False, True, True]  # the last band is open
    assert me.max_abs_ay == np.inf
    closed = model_error_from_dict({"cells": SECTION["cells"][:2]})
    rms, _, cov = closed.lookup("yaw_rate", [1.0, 9.0], [10.0, 10.0])
    assert rms.tolist() == pytest.approx([0.002, 0.004]) and cov.tolist() == [True, False]


def _inputs(y, speed, dt=0.01):
    t = np.arange(y.shape[0]) * dt
    return ModelInputs(t=t, steer=np.zeros_like(t), speed=speed, y=y, segments=((0, t.size),), dt=dt,
                       log_index=np.zeros(t.size, int))


def test_measured_cells_recover_a_known_std_and_correlation_time():
    rng = np.random.default_rng(0)
    dt, n = 0.01, 60000
    ay = np.where(np.arange(n) < n // 2, 0.5, 3.0)  # half the time in each of two bands
    taus = {0: 0.05, 1: 0.2, 2: 0.4}
    err = np.zeros((n, 3))
    for j, tau in taus.items():
        a = np.exp(-dt / tau)
        w = rng.standard_normal(n) * np.sqrt(1 - a * a)
        for k in range(1, n):
            err[k, j] = a * err[k - 1, j] + w[k]
    sd = np.where(ay[:, None] < 2, [0.05, 0.002, 0.003], [0.2, 0.006, 0.004])
    yhat = np.column_stack([ay, np.zeros(n), np.zeros(n)])
    me = measure_model_error(_inputs(yhat + err * sd, np.full(n, 20.0)), yhat)
    bands = me.bands()
    assert [b.abs_ay for b in bands] == [(0.0, 1.0), (2.0, 4.0)]
    for b, row in zip(bands, ([0.05, 0.002, 0.003], [0.2, 0.006, 0.004])):
        for j, s in enumerate(("ay", "yaw_rate", "roll_rate")):
            st = b.stat(s)
            assert st.std == pytest.approx(row[j], rel=0.08)
            assert st.correlation_time == pytest.approx(taus[j], rel=0.25)
    assert all(c.speed is None for c in me.cells)  # one speed band: no speed cells


def test_speed_cells_appear_only_where_two_speed_bands_are_covered():
    n = 4000
    y = np.zeros((n, 3))
    y[:, 0] = 0.5
    speed = np.where(np.arange(n) < n // 2, 15.0, 25.0)
    y[:, 1] = np.where(speed < 20, 0.001, 0.004) * np.sign(np.sin(np.arange(n)))
    me = measure_model_error(_inputs(y, speed), np.column_stack([y[:, 0], np.zeros(n), np.zeros(n)]))
    cells = {c.speed: c for c in me.cells}
    assert set(cells) == {None, (10.0, 20.0), (20.0, 30.0)}
    assert cells[(10.0, 20.0)].stat("yaw_rate").rms == pytest.approx(0.001, rel=1e-3)
    assert cells[(20.0, 30.0)].stat("yaw_rate").rms == pytest.approx(0.004, rel=1e-3)
    rms, _, _ = me.lookup("yaw_rate", [0.5, 0.5], [12.0, 28.0])
    assert rms.tolist() == pytest.approx([0.001, 0.004], rel=1e-3)


def test_a_well_fitted_model_shows_its_logs_noise_out_of_sample():
    """A log of the sedan itself (no hidden effect), fitted from a 20 % wrong stiffness: the error is the noise."""
    from diagbench.measurements.inputs import model_inputs
    from diagbench.measurements.loader import load_measurement
    from diagbench.validation.synth import DEFAULT_NOISE
    from diagbench.validation.tracklog import make_track_log

    v = load_vehicle("sedan")
    tl = make_track_log(v, "random_steer", duration=24, seed=4, noise=True)
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        path, _ = tl.write(Path(d) / "log.csv")
        inp = model_inputs(load_measurement(path, vehicle=v))
    wrong = v.replace(cornering_stiffness_rear=v.cornering_stiffness_rear * 1.2)
    out = with_model_error(wrong, inp, ["cornering_stiffness_rear"], source="fit on log.csv")
    me = out.model_error
    assert "re-fitted on the other folds" in me.method and me.source == "fit on log.csv"
    band = me.bands()[0]
    for s in ("ay", "yaw_rate", "roll_rate"):
        assert band.stat(s).std == pytest.approx(DEFAULT_NOISE[s], rel=0.35), s
    as_given = with_model_error(wrong, inp, [], source="x").model_error  # nothing re-fitted: the 20 % error shows
    assert as_given.bands()[0].stat("yaw_rate").rms > 1.5 * band.stat("yaw_rate").rms
    assert dataclasses.replace(out, model_error=None) == dataclasses.replace(wrong, model_error=None)


def test_a_heavy_tailed_error_is_sized_by_its_tail_and_a_gaussian_one_by_its_rms():
    rng = np.random.default_rng(3)
    n = 40000
    gauss = rng.standard_normal(n) * 0.1
    spiky = np.where(rng.random(n) < 0.005, 2.0, 0.0) * rng.choice([-1, 1], n) + rng.standard_normal(n) * 0.05
    y = np.column_stack([gauss, spiky, gauss])
    me = measure_model_error(_inputs(np.column_stack([np.full(n, 0.5), y[:, 1:]]), np.full(n, 20.0)),
                             np.column_stack([np.full(n, 0.5) - gauss, np.zeros((n, 2))]))
    st_g, st_s = me.cells[0].stat("ay"), me.cells[0].stat("yaw_rate")
    assert st_g.p999 == pytest.approx(np.percentile(np.abs(gauss[50:]), 99.9))  # the first 0.5 s are left out
    assert st_g.sigma == pytest.approx(st_g.rms, rel=0.1)  # Gaussian: the tail says what the rms says
    assert st_s.sigma == pytest.approx(np.percentile(np.abs(spiky[50:]), 99.9) / 3.2905)
    assert st_s.sigma > 3 * st_s.rms  # 0.5 % spikes of 2: rms 0.15, tail 2
