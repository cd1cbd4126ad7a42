"""Figures read at a glance (issue 17 item 9): what a user trial found hard to read, checked on the drawn artists.

* the study ROC: ticks at every decade, zero apart from the frame, room above P = 1, the recommended
  points visible and labelled, the legend off the curves;
* the compare zoom: legends outside the data;
* the explain ranking: a title and a legend of what the colours mean;
* the robust run's adaptive limits: the y range is that of the data after the start-up transient,
  the clipped transient named;
* the false alarms vs speed of a study: "no false alarm in N runs" said in the axes, a y range that
  shows zero and the confidence bounds.

Results are built by hand (the keys the drawing reads), so no simulation runs.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from diagbench.diagnosis.residuals import SUMS
from diagbench.core.signals import SENSORS

matplotlib = pytest.importorskip("matplotlib")


# ------------------------------------------------------------------ helpers
def _renderer(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _overlaps(a, b) -> bool:
    """Two display bounding boxes share an area (touching edges do not count)."""
    return a.x0 < b.x1 - 0.5 and b.x0 < a.x1 - 0.5 and a.y0 < b.y1 - 0.5 and b.y0 < a.y1 - 0.5


def _tune_result(false_alarm_runs=0, n_ff=319, run_time=10.0):
    """A :func:`~diagbench.studies.tune.tune` mapping with what the ROC and false-alarm figures read."""
    floor = 3600.0 / (n_ff * run_time)
    rates = [np.inf, 120.0 * floor, 60.0 * floor, 20.0 * floor, 5.0 * floor, floor, 0.0, 0.0, 0.0, 0.0]
    thr = list(np.linspace(0.1, 1.0, len(rates)))
    sensors, recommended = {}, {}
    for s in SENSORS:
        det = [{"kind": "bias", "magnitude": m, "runs": 50,
                "probability_within": [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, pmin, pmin * 0.5, 0.0],
                "median_delay": 0.03} for m, pmin in ((0.5, 0.3), (1.0, 0.8), (2.0, 1.0), (4.0, 1.0))]
        sensors[s] = {"thresholds": thr, "false_alarm_rate_per_hour": rates, "detection": det}
        recommended[s] = {"threshold": thr[7], "value": thr[7], "unit": "m/s^2"}
    bins = {}
    for col, centers in (("speed", [16.7, 19.4, 20.8, 22.2, 23.6]), ("max_lateral_accel", [2.8, 3.8, 4.5, 5.0, 5.5])):
        runs = [63, 68, 64, 58, 66]
        k = [0, 0, false_alarm_runs, 0, 0]
        p = [a / b for a, b in zip(k, runs)]
        e = {"column": col, "centers": centers, "runs": runs, "false_alarm_runs": k, "probability": p,
             "ci_low": [max(0.0, q - 0.02) for q in p], "ci_high": [q + 0.055 for q in p]}
        bins[col] = {"baseline": dict(e), "recommended": dict(e)}
    return {"fault_free_runs": n_ff, "run_time": run_time, "sensors": sensors, "recommended": recommended,
            "target": {"detect_within": 0.1, "false_alarm_rate_per_hour": 0.1, "confidence": 0.95},
            "false_alarms_by": bins}


# ------------------------------------------------------------------ 1. the study ROC
@pytest.fixture(scope="module")
def roc():
    from diagbench.reporting.study import roc_plot

    fig = roc_plot(_tune_result())
    _renderer(fig)
    yield fig
    matplotlib.pyplot.close(fig)


def test_roc_leaves_room_above_p_one_and_below_zero(roc):
    for ax in roc.axes:
        lo, hi = ax.get_ylim()
        assert hi >= 1.04 and lo <= -0.03  # a curve at P = 1 does not hide under the top frame
        assert 1.0 in [round(v, 9) for v in ax.get_yticks()]


def test_roc_rate_axis_has_a_tick_at_every_decade_and_zero_apart_from_the_frame(roc):
    floor = 3600.0 / (319 * 10.0)
    for ax in roc.axes:
        lo, hi = ax.get_xlim()
        assert lo < 0.0 < floor < hi  # zero drawn inside the frame, not on its edge
        decades = [10.0 ** e for e in range(int(np.ceil(np.log10(floor))), int(np.floor(np.log10(hi))) + 1)]
        ticks = [v for v in ax.get_xticks() if lo <= v <= hi]
        assert 0.0 in ticks and all(any(np.isclose(d, v) for v in ticks) for d in decades)
        assert len(ticks) >= 3
        assert len([v for v in ax.xaxis.get_minorticklocs() if lo <= v <= hi]) >= 8  # 2..9 of a decade at least


def test_roc_recommended_points_are_visible_and_labelled(roc):
    r = _tune_result()
    for ax, s in zip(roc.axes, SENSORS):
        rec = [ln for ln in ax.get_lines() if ln.get_label().startswith("recommended")]
        assert len(rec) == 1
        ln = rec[0]
        assert f"{r['recommended'][s]['value']:g}" in ln.get_label()  # the threshold is named
        assert ln.get_markersize() >= 5 and ln.get_zorder() > 2
        xs = ln.get_xdata()
        lo, hi = ax.get_xlim()
        assert all(lo < x < hi for x in xs)  # not squeezed onto the frame
        # each distinct probability at the recommended threshold is written next to its point
        texts = {t.get_text() for t in ax.texts}
        assert {f"{p:.2f}" for p in ln.get_ydata()} <= texts


def test_roc_legend_is_off_the_curves(roc):
    r = _renderer(roc)
    for ax in roc.axes:
        leg = ax.get_legend().get_window_extent(r)
        assert not _overlaps(leg, ax.get_window_extent(r))


# ------------------------------------------------------------------ 2. the compare zoom
def test_compare_zoom_legends_do_not_cover_the_data(tmp_path, monkeypatch):
    from diagbench.reporting import validation as vreport
    kept = []
    monkeypatch.setattr(vreport, "_save", lambda axes, path: kept.append(axes))
    t = np.arange(0.0, 40.0, 0.01)
    y = np.column_stack([np.sin(t), 5 * np.sin(1.3 * t), 4 * np.cos(0.9 * t)]) * (1 + 0.1 * np.sin(0.05 * t))[:, None]
    sims = {"model": {k: y[:, i] * 0.95 for i, k in enumerate(SENSORS)},
            "baseline": {k: y[:, i] * 0.8 for i, k in enumerate(SENSORS)}}
    doc = {"vehicle_file": "sedan.yaml", "vehicle": "sedan", "effects": ["steering_dead_time"],
           "baseline": {"vehicle_file": "base.yaml", "vehicle": "sedan"}}
    vreport._fig_overlay(tmp_path, doc, t, y, sims, (10.0, 16.0))
    assert len(kept) == 2  # the full record and the zoom
    for axes in kept:
        fig = axes[0].figure
        r = _renderer(fig)
        legends = [ax.get_legend() for ax in axes if ax.get_legend() is not None]
        assert len(legends) == 1  # one legend for the stacked panels: same measurement, same models
        assert [t.get_text() for t in legends[0].get_texts()] == ["measurement", *(vreport.legend_label(doc, k)
                                                                                   for k in sims)]
        lb = legends[0].get_window_extent(r)
        for ax in axes:
            for ln in ax.get_lines():
                pts = ax.transData.transform(np.column_stack([ln.get_xdata(), ln.get_ydata()]))
                inside = (pts[:, 0] >= lb.x0) & (pts[:, 0] <= lb.x1) & (pts[:, 1] >= lb.y0) & (pts[:, 1] <= lb.y1)
                assert not inside.any(), ln.get_label()
            assert not _overlaps(lb, ax.get_window_extent(r))
        assert fig.bbox.x0 - 1 <= lb.x0 and lb.x1 <= fig.bbox.x1 + 1 and lb.y1 <= fig.bbox.y1 + 1  # in the figure


def test_a_single_overlay_keeps_its_own_legend():
    from diagbench.reporting.validation_plots import overlay_plot

    t = np.linspace(0, 10, 200)
    ax = overlay_plot(t, np.sin(t), {"linear": np.sin(t - 0.1)})
    assert [x.get_text() for x in ax.get_legend().get_texts()] == ["measurement", "linear"]


# ------------------------------------------------------------------ 3. the explain ranking
RANKING = [{"effect": "steering_dead_time", "error_reduction": 0.8, "significant": True, "negligible": []},
           {"effect": "steering_lag", "error_reduction": 0.7, "significant": True, "negligible": []},
           {"effect": "roll_gravity", "error_reduction": 0.03, "significant": False, "negligible": []},
           {"effect": "sensor_bias", "error_reduction": -0.0005, "significant": False, "negligible": ["sensor_bias"]}]


def test_explain_ranking_has_a_title_and_a_legend_of_its_colours():
    from diagbench.reporting.validation_plots import RANK_COLORS, ranking_plot

    ax = ranking_plot(RANKING, verdict="steering_dead_time")
    assert "rank" in ax.get_title().lower() and "steering_dead_time" in ax.get_title()
    leg = ax.get_legend()
    assert leg is not None
    labels = [t.get_text() for t in leg.get_texts()]
    assert any(x.startswith("significant") for x in labels) and "not significant" in labels
    assert any("negligible" in x for x in labels) and any("verdict" in x for x in labels)
    # the colours the legend names are those of the bars
    faces = [tuple(np.round(p.get_facecolor(), 3)) for p in ax.patches]
    to = matplotlib.colors.to_rgba
    assert faces.count(tuple(np.round(to(RANK_COLORS["significant"]), 3))) == 2
    assert faces.count(tuple(np.round(to(RANK_COLORS["not significant"]), 3))) == 2
    assert [t.get_text() for t in ax.get_yticklabels()][-1] == "steering_dead_time"  # the best on top
    r = _renderer(ax.figure)
    assert not _overlaps(leg.get_window_extent(r), ax.get_window_extent(r))


def test_explain_ranking_without_a_verdict_says_so():
    from diagbench.reporting.validation_plots import ranking_plot

    ax = ranking_plot([dict(r, significant=False) for r in RANKING])
    assert "no verdict" in ax.get_title()


# ------------------------------------------------------------------ 4. the robust run's adaptive limits
def _robust_result(fault_at=None):
    t = np.arange(0.0, 8.0, 0.01)
    rng = np.random.default_rng(3)
    values, limits = {}, {}
    for s in SENSORS:
        for name in SUMS[s]:
            base = 0.01 * (1 + np.sin(t))  # ~0.6 deg/s or 0.02 m/s² after the start-up
            spike = 0.4 * np.exp(-t / 0.1)  # the filters' start-up: 20 times the rest
            v = base * rng.uniform(0.0, 1.0, t.size) + spike * 0.5
            if fault_at is not None:
                v = v + 0.05 * (t >= fault_at)
            values[name], limits[name] = v[None, :], (2.0 * base + spike)[None, :]
    return SimpleNamespace(t=t, residuals=SimpleNamespace(values=values, limits=limits), faults=[])


def _limits_axes(result):
    from diagbench.reporting.figures import new_figure
    from diagbench.reporting.robust import limits_plot

    fig, axes = new_figure(3, 1, figsize=(9, 7.5), sharex=True)
    limits_plot(result, 0, axes)
    return axes


def test_adaptive_limits_y_range_excludes_the_start_up_spike_and_says_so():
    from diagbench.core.signals import DISPLAY_UNITS
    from diagbench.reporting import robust as report_robust
    res = _robust_result()
    late = res.t >= getattr(report_robust, "SETTLE", 1.0)  # the start-up: the first second
    for ax, s in zip(_limits_axes(res), SENSORS):
        scale, unit = DISPLAY_UNITS[s].scale, DISPLAY_UNITS[s].unit
        curves = [res.residuals.values[n][0] * scale for n in SUMS[s]] + [res.residuals.limits[n][0] * scale
                                                                          for n in SUMS[s]]
        after = max(c[late].max() for c in curves)
        spike = max(c.max() for c in curves)
        lo, hi = ax.get_ylim()
        assert after <= hi < 0.3 * spike  # everything after the start-up is in view, the spike is not
        assert lo < 0.0 <= min(c.min() for c in curves)
        note = [x.get_text() for x in ax.texts if "start-up" in x.get_text()]
        assert len(note) == 1 and "clipped" in note[0] and f"{spike:.3g}" in note[0]


def test_adaptive_limits_keep_a_fault_in_view_and_add_no_note_without_a_spike():
    res = _robust_result(fault_at=4.0)
    for name in res.residuals.values:  # no start-up transient: nothing is clipped
        res.residuals.values[name] = res.residuals.values[name] * (res.t >= 0.5)
        res.residuals.limits[name] = np.minimum(res.residuals.limits[name], 0.02)
    from diagbench.core.signals import DISPLAY_UNITS

    for ax, s in zip(_limits_axes(res), SENSORS):
        scale = DISPLAY_UNITS[s].scale
        peak = max(res.residuals.values[n][0].max() for n in SUMS[s]) * scale
        assert ax.get_ylim()[1] >= peak  # the fault's residual is not clipped
        assert not [x for x in ax.texts if "start-up" in x.get_text()]


# ------------------------------------------------------------------ 5. false alarms vs speed
@pytest.mark.parametrize("column", ["speed", "max_lateral_accel"])
def test_false_alarm_plot_without_false_alarms_says_so_and_shows_zero(column):
    from diagbench.reporting.study import false_alarms_plot

    r = _tune_result(false_alarm_runs=0)
    fig = false_alarms_plot(r, column)
    ax = fig.axes[0]
    texts = [t.get_text() for t in ax.texts]
    assert any(f"no false alarm in {r['fault_free_runs']}" in t for t in texts)
    lo, hi = ax.get_ylim()
    ci = max(r["false_alarms_by"][column]["baseline"]["ci_high"])
    assert lo < 0.0 and ci < hi < 3 * ci  # the zeros are off the frame; the range is that of the bounds
    rend = _renderer(fig)
    assert not _overlaps(ax.get_legend().get_window_extent(rend), ax.get_window_extent(rend))
    matplotlib.pyplot.close(fig)


def test_false_alarm_plot_with_false_alarms_has_no_such_note():
    from diagbench.reporting.study import false_alarms_plot

    fig = false_alarms_plot(_tune_result(false_alarm_runs=3), "speed")
    ax = fig.axes[0]
    assert not [t for t in ax.texts if "no false alarm" in t.get_text()]
    assert ax.get_ylim()[1] >= 3 / 64 + 0.055
    matplotlib.pyplot.close(fig)
