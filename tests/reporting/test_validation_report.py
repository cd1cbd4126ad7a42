"""compare / fit / explain reports from hand-built documents: severity order, units, labels, lags, new sections."""
import copy
import math
import re

import numpy as np
import pytest

from diagbench.reporting import validation as report
from diagbench.validation.metrics import compare_summary, failure_intervals, resid_correlation, severity_order
from diagbench.reporting.validation import compare_report, explain_report, fit_report
from diagbench.reporting.validation_sections import MAX_INTERVALS

DT = 0.02
DEG = 180.0 / math.pi
SIG = ("ay", "yaw_rate", "roll_rate")
#: columns that hold text, not a quantity (no unit expected)
LABELS = {"signal", "unit", "parameter", "effect", "kind", "model", "log", "segment", "rank", "reason",
          "significant", "evidence"}


# --------------------------------------------------------------------------- helpers
def _cells(line: str) -> list[str]:
    """Cells of a Markdown table line, split at unescaped pipes."""
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def _tables(md: str) -> list[tuple[list[str], list[list[str]]]]:
    lines = md.splitlines()
    out = []
    for i, line in enumerate(lines[:-1]):
        if line.startswith("|") and re.fullmatch(r"\|(---\|)+", lines[i + 1].strip()):
            rows = []
            for row in lines[i + 2:]:
                if not row.startswith("|"):
                    break
                rows.append(_cells(row))
            out.append((_cells(line), rows))
    return out


def _table_after(md: str, heading: str):
    """The first table after the line that starts with ``heading``."""
    rest = md[md.index(heading):]
    return _tables(rest)[0]


def _bump(t, at, height, width):
    """A triangular error bump of ``height`` centred at ``at``, half-width ``width``."""
    return height * np.clip(1.0 - np.abs(t - at) / width, 0.0, None)


def _arrays():
    t = np.arange(0.0, 20.0, DT)
    rng = np.random.default_rng(3)
    steer = 0.03 * np.sin(2 * np.pi * 0.3 * t)
    y = np.column_stack([20 * steer, 2 * steer, 0.3 * steer]) + 1e-4 * rng.standard_normal((t.size, 3))
    # yaw-rate error: eight bumps above a 0.01 rad/s tolerance, heights known in time order
    heights = [0.02, 0.03, 0.09, 0.05, 0.09, 0.015, 0.04, 0.07]
    widths = [0.2, 0.2, 0.2, 0.2, 0.5, 0.2, 0.2, 0.2]
    e_yaw = sum(_bump(t, 1.0 + 2.0 * i, h, w) for i, (h, w) in enumerate(zip(heights, widths)))
    err = np.column_stack([0.05 * np.sin(2 * np.pi * 0.5 * t), e_yaw, 0.002 * np.sin(2 * np.pi * t)])
    model = {k: y[:, i] - err[:, i] for i, k in enumerate(SIG)}
    base = {k: y[:, i] - 2 * err[:, i] for i, k in enumerate(SIG)}
    return t, y, steer, model, base, err


def _compare_doc(t, y, steer, model, base, **extra):
    inputs = {"steer": steer, "speed": np.full(t.size, 20.0)}
    meas = {k: y[:, i] for i, k in enumerate(SIG)}
    tol = {"ay": 0.3, "yaw_rate": 0.01, "roll_rate": 0.05}
    doc = {"vehicle_file": "cars/a/soft.yaml", "data_file": "logs/day1.csv", "vehicle": "sedan", "effects": [],
           **compare_summary(meas, model, t, inputs, tol, max_lag_samples=10)}
    doc["baseline"] = {"vehicle_file": "cars/b/stiff.yaml", "vehicle": "sedan", "effects": ["steering_lag"],
                       **compare_summary(meas, base, t, inputs, tol, max_lag_samples=10)}
    doc.update(extra)
    return doc


NEW = {
    "warnings": ["segment 2 is only 3 s long", "the datasheet vehicle oversteers"],
    "data": {"findings": ["cut 1.5 s at the start (standstill)", "speed held at 10 Hz: rebuilt"],
             "segments": [{"t0": 12.0, "t1": 31.5, "duration": 19.5}, {"t0": 40.25, "t1": 58.0, "duration": 17.75}],
             "dropped": [{"t0": 31.5, "t1": 40.25, "reason": "gap of 8.75 s"}]},
    "vehicle_info": {"understeer_gradient": -0.0012, "understeer_gradient_deg_per_g": -0.674,
                     "critical_speed": 42.0, "oversteer": True},
}


class _Captured:
    """Records the figures the report saves (the axes and the file name), then saves them."""

    def __init__(self, monkeypatch):
        self.figs = {}
        real = report._save

        def save(ax_or_axes, path):
            self.figs[path.name] = ax_or_axes if isinstance(ax_or_axes, (list, tuple)) else [ax_or_axes]
            real(ax_or_axes, path)

        monkeypatch.setattr(report, "_save", save)


@pytest.fixture(scope="module")
def arrays():
    return _arrays()


@pytest.fixture(scope="module")
def compare_out(tmp_path_factory, arrays):
    """One compare report (with a baseline and every new section): its folder, document and figures."""
    t, y, steer, model, base, err = arrays
    doc = _compare_doc(t, y, steer, model, base, **copy.deepcopy(NEW))
    out = tmp_path_factory.mktemp("compare")
    with pytest.MonkeyPatch.context() as mp:
        cap = _Captured(mp)
        compare_report(out, copy.deepcopy(doc), t, y, {"model": model, "baseline": base})
    return out, doc, cap


@pytest.fixture
def compare_md(compare_out):
    out, doc, cap = compare_out
    return (out / "report.md").read_text(encoding="utf-8"), doc, cap


def _fit_doc(**extra):
    p = {"izz": (2800.0, 3100.0, 25.0), "cornering_stiffness_front": (1e5, 1.1e5, 500.0),
         "steering_dead_time.dead_time": (0.0, 0.08, 0.002), "sensor_bias.yaw_rate": (0.0, 0.001, 1e-4)}
    return {"vehicle_file": "cars/sedan.yaml", "data_file": "log.csv",
            "parameters": {n: {"initial": a, "value": b, "std_error": s, "relative_std_error": s / b}
                           for n, (a, b, s) in p.items()},
            "nrmse_before": {k: 0.4 for k in SIG}, "nrmse_after": {k: 0.2 for k in SIG},
            "overall_nrmse_before": 0.4, "overall_nrmse_after": 0.2, "warnings": [], **extra}


def _row(effect, nrmse, **extra):
    return {"effect": effect, "category": "physics", "params": {"friction": 0.2} if effect == "tire_saturation"
            else {"dead_time": 0.08}, "overall_nrmse": nrmse, "nrmse": {k: nrmse for k in SIG},
            "error_reduction": 1 - nrmse / 0.4, "share_of_excess_removed": 0.5, "significant": True,
            "blocks_improved": "9/10", "evidence": {"signal": "yaw_rate", "lag_before": -0.08, "lag_after": 0.0,
                                                    "region": {"abs_ay_from": 0.6, "abs_ay_to": 2.1}}, **extra}


REGIMES = [{"abs_ay_from": 0.0, "abs_ay_to": 2.0, "nrmse_before": 0.30, "nrmse_after": 0.29, "samples": 900},
           {"abs_ay_from": 2.0, "abs_ay_to": 6.0, "nrmse_before": 0.55, "nrmse_after": 0.12, "samples": 240}]


def _explain_doc(verdict="steering_dead_time", **extra):
    rk = [_row("tire_saturation", 0.10, at_bound=["friction"], regimes=REGIMES[:1]),
          _row("steering_dead_time", 0.15, regimes=REGIMES)]
    return {"vehicle_file": "cars/sedan.yaml", "data_file": "log.csv",
            "baseline": {"overall_nrmse": 0.4, "signals": {k: {"nrmse": 0.4} for k in SIG}, "effects": []},
            "noise_floor": {"overall_nrmse": 0.05}, "excess_over_noise": 0.35, "ranking": rk, "verdict": verdict,
            "advice": "add it", "error_history": [{"model": "baseline", "overall_nrmse": 0.4,
                                                   "signals": {k: 0.4 for k in SIG}}], **extra}


# --------------------------------------------------------------------------- severity
WORST_FIRST = [4, 2, 7, 3, 6, 1, 0, 5]  # by hand: heights 0.09 (wider), 0.09, 0.07, 0.05, 0.04, 0.03, 0.02, 0.015


def test_failure_intervals_keep_time_order_and_carry_their_rank(arrays):
    t, y, steer, model, base, err = arrays
    iv = failure_intervals(t, err[:, 1], 0.01)
    assert len(iv) == 8
    assert [i["start"] for i in iv] == sorted(i["start"] for i in iv)
    assert severity_order(iv) == WORST_FIRST
    assert [iv[i]["rank"] for i in WORST_FIRST] == list(range(1, 9))
    doc = _compare_doc(t, y, steer, model, base)
    assert doc["where_it_fails"]["yaw_rate"]["worst_intervals"] == WORST_FIRST


def test_report_lists_intervals_worst_first_and_says_how_many_more(compare_md, arrays):
    md, doc, _ = compare_md
    t = arrays[0]
    header, rows = _table_after(md, "### Failure intervals")
    yaw = [dict(zip(header, r)) for r in rows if r[0] == "yaw_rate"]
    assert len(yaw) == MAX_INTERVALS == 6
    centres = [1.0 + 2.0 * i for i in WORST_FIRST[:6]]
    assert [float(r["peak time [s]"]) for r in yaw] == pytest.approx(centres, abs=DT)
    assert [int(r["rank"]) for r in yaw] == [1, 2, 3, 4, 5, 6]
    heights = [0.09, 0.09, 0.07, 0.05, 0.04, 0.03]
    assert [float(r["peak abs error [unit]"]) for r in yaw] == pytest.approx([h * DEG for h in heights], rel=0.02)
    assert "yaw_rate 2 more" in md
    assert t[-1] > centres[0]


def test_old_doc_without_severity_keys_is_sorted_too(tmp_path, arrays):
    t, y, steer, model, base, err = arrays
    doc = _compare_doc(t, y, steer, model, base)
    for w in doc["where_it_fails"].values():
        w.pop("worst_intervals")
        for iv in w["intervals"]:
            iv.pop("rank")
    compare_report(tmp_path, doc, t, y, {"model": model})
    header, rows = _table_after((tmp_path / "report.md").read_text(), "### Failure intervals")
    times = [float(r[header.index("peak time [s]")]) for r in rows if r[0] == "yaw_rate"]
    assert times == pytest.approx([1.0 + 2.0 * i for i in WORST_FIRST[:6]], abs=DT)


# --------------------------------------------------------------------------- units
def _check_headers(md: str):
    tables = _tables(md)
    assert tables
    for header, rows in tables:
        for h in header:
            assert re.search(r"\[[^\]]+\]", h) or h in LABELS, f"no unit in column {h!r} of {header}"
        if any("[unit]" in h for h in header):
            assert "unit" in header, header
            assert all(r[header.index("unit")] for r in rows)


def test_every_table_column_has_a_unit(tmp_path, compare_md):
    md, doc, _ = compare_md
    _check_headers(md)
    fit_report(tmp_path, _fit_doc(**copy.deepcopy(NEW)))
    _check_headers((tmp_path / "report.md").read_text())
    explain_report(tmp_path, _explain_doc(**copy.deepcopy(NEW), logs=["a.csv", "b.csv"],
                                          validation={"b.csv": {"data_file": "b.csv", "nrmse_before": 0.5,
                                                                "nrmse_after": 0.2}}))
    _check_headers((tmp_path / "report.md").read_text())


def test_compare_table_values_are_in_display_units(compare_md, arrays):
    md, doc, _ = compare_md
    err = arrays[5]
    header, rows = _table_after(md, "## Fit per signal")
    got = {r[0]: dict(zip(header, r)) for r in rows}
    assert got["yaw_rate"]["unit"] == "deg/s" and got["ay"]["unit"] == "m/s²"
    assert float(got["yaw_rate"]["RMSE [unit]"]) == pytest.approx(np.sqrt(np.mean(err[:, 1] ** 2)) * DEG, rel=2e-3)
    assert float(got["ay"]["max abs error [unit]"]) == pytest.approx(np.max(np.abs(err[:, 0])), rel=2e-3)


def test_fit_parameters_carry_their_si_unit(tmp_path):
    fit_report(tmp_path, _fit_doc())
    header, rows = _table_after((tmp_path / "report.md").read_text(), "## Parameters")
    units = {r[0]: r[header.index("unit")] for r in rows}
    assert units == {"izz": "kg m²", "cornering_stiffness_front": "N/rad", "steering_dead_time.dead_time": "s",
                     "sensor_bias.yaw_rate": "rad/s"}
    rel = {r[0]: float(r[header.index("rel. std. error [%]")]) for r in rows}
    assert rel["izz"] == pytest.approx(100 * 25 / 3100, abs=0.01)


# --------------------------------------------------------------------------- labels by file
def test_same_vehicle_name_told_apart_by_file(compare_md):
    md, doc, cap = compare_md
    header, _ = _table_after(md, "## Side by side")
    nrmse = [h for h in header if "NRMSE" in h]
    assert len(nrmse) == 2 and nrmse[0] != nrmse[1]
    assert "soft.yaml (sedan)" in nrmse[0] and "stiff.yaml (sedan)" in nrmse[1]
    legend = [tx.get_text() for tx in cap.figs["fig_overlay.png"][0].get_legend().get_texts()]
    assert any("soft.yaml (sedan)" in s and s.startswith("model") for s in legend)
    assert any("stiff.yaml (sedan)" in s and s.startswith("baseline") for s in legend)


def test_same_file_name_in_two_folders_is_labelled_by_path():
    doc = {"vehicle_file": "a/car.yaml", "vehicle": "sedan", "baseline": {"vehicle_file": "b/car.yaml",
                                                                           "vehicle": "sedan"}}
    lab = report.vehicle_labels(doc)
    assert lab["model"] != lab["baseline"] and "a/car.yaml" in lab["model"] and "b/car.yaml" in lab["baseline"]


# --------------------------------------------------------------------------- lags in seconds, figure units
def test_resid_correlation_lags_in_seconds():
    e = np.random.default_rng(1).standard_normal(500)
    res = resid_correlation(e, {"u": np.sin(np.arange(500) * 0.1)}, dt=0.004, max_lag_samples=7)
    assert res["lags"] == list(range(-7, 8))
    assert res["lags_s"] == pytest.approx(0.004 * np.arange(-7, 8))
    assert res["cross_outside"]["u"]["peak_lag_s"] == pytest.approx(0.004 * res["cross_outside"]["u"]["peak_lag"])


def test_correlation_figure_axis_in_seconds(compare_md):
    md, doc, cap = compare_md
    lags = np.arange(-10, 11)
    assert doc["residual_analysis"]["ay"]["lags_s"] == pytest.approx(DT * lags)
    for ax in cap.figs["fig_correlation.png"]:
        assert ax.get_xlabel() == "lag [s]"
        marker = [ln for ln in ax.lines if ln.get_marker() == "o"][0]
        assert marker.get_xdata() == pytest.approx(DT * lags)


def test_correlation_figure_of_an_old_doc_uses_the_time_step(tmp_path, arrays, monkeypatch):
    t, y, steer, model, base, err = arrays
    doc = _compare_doc(t, y, steer, model, base)
    for ra in doc["residual_analysis"].values():
        ra.pop("lags_s")
    cap = _Captured(monkeypatch)
    compare_report(tmp_path, doc, t, y, {"model": model})
    ax = cap.figs["fig_correlation.png"][0]
    assert ax.get_xlabel() == "lag [s]"
    assert [ln for ln in ax.lines if ln.get_marker() == "o"][0].get_xdata() == pytest.approx(DT * np.arange(-10, 11))


def test_figures_use_display_units(compare_md, arrays):
    md, doc, cap = compare_md
    t, y = arrays[0], arrays[1]
    ov = cap.figs["fig_overlay.png"]
    assert [a.get_ylabel() for a in ov] == ["ay [m/s²]", "yaw_rate [deg/s]", "roll_rate [deg/s]"]
    assert all(a.get_xlabel() == "time [s]" for a in ov)
    assert ov[1].lines[0].get_ydata() == pytest.approx(y[:, 1] * DEG)
    assert [a.get_ylabel() for a in cap.figs["fig_error.png"]] == ["ay error [m/s²]", "yaw_rate error [deg/s]",
                                                                   "roll_rate error [deg/s]"]
    binned = cap.figs["fig_binned.png"]
    assert binned[1].get_ylabel() == "RMSE [deg/s]"
    rms = [b["rmse"] for b in doc["where_it_fails"]["yaw_rate"]["by_operating_point"]["abs_ay"]]
    assert [p.get_height() for p in binned[1].patches] == pytest.approx(np.nan_to_num(np.array(rms, float)) * DEG)


def test_figures_are_deterministic(tmp_path, arrays, compare_out):
    t, y, steer, model, base, err = arrays
    first, doc, _ = compare_out
    compare_report(tmp_path, copy.deepcopy(doc), t, y, {"model": model, "baseline": base})
    for f in ("fig_overlay.png", "fig_correlation.png", "report.md"):
        assert (tmp_path / f).read_bytes() == (first / f).read_bytes()


# --------------------------------------------------------------------------- new sections and old docs
def test_new_sections_render(compare_md):
    md, doc, _ = compare_md
    assert md.index("## Warnings") < md.index("## Fit per signal")
    for w in NEW["warnings"] + NEW["data"]["findings"]:
        assert f"- {w}" in md
    header, rows = _table_after(md, "## What was done to the data")
    assert header == ["segment", "t0 [s]", "t1 [s]", "duration [s]"]
    assert [[float(x) for x in r[1:]] for r in rows] == [[12.0, 31.5, 19.5], [40.25, 58.0, 17.75]]
    assert "gap of 8.75 s" in md
    vehicle = md[md.index("## Vehicle"):md.index("## Fit per signal")]
    assert "-0.0012 rad/(m/s²)" in vehicle and "-0.674 deg/g" in vehicle and "oversteer" in vehicle
    assert f"{42.0 * 3.6:.0f} km/h" in vehicle


def test_explain_sections_render(tmp_path):
    doc = _explain_doc(logs=["logs/a.csv", "logs/b.csv"],
                       validation={"b": {"data_file": "logs/b.csv", "nrmse_before": 0.5, "nrmse_after": 0.2}})
    explain_report(tmp_path, doc)
    md = (tmp_path / "report.md").read_text()
    header, rows = _table_after(md, "## Ranking")
    first = dict(zip(header, rows[0]))
    assert first["effect"] == "tire_saturation (on bound: friction)"
    assert "on bound" not in rows[1][0]
    assert "2 logs" in md and "`logs/b.csv`" in md
    # evidence per regime is that of the verdict, not of the top row
    header, rows = _table_after(md, "### Evidence per |a_y| regime: steering_dead_time")
    assert header[0] == "|a_y| from [m/s²]"
    assert [[float(x) for x in r] for r in rows] == [[g[k] for k in ("abs_ay_from", "abs_ay_to", "nrmse_before",
                                                                     "nrmse_after", "samples")] for g in REGIMES]
    header, rows = _table_after(md, "## Validation per log")
    assert rows == [["b.csv", "0.500", "0.200"]]


def test_regimes_of_the_top_candidate_without_verdict(tmp_path):
    explain_report(tmp_path, _explain_doc(verdict=None))
    md = (tmp_path / "report.md").read_text()
    assert "### Evidence per |a_y| regime: tire_saturation (the top candidate)" in md


def test_old_docs_still_render(tmp_path, arrays):
    t, y, steer, model, base, err = arrays
    doc = _compare_doc(t, y, steer, model, base)
    del doc["baseline"]
    compare_report(tmp_path, doc, t, y, {"model": model})
    md = (tmp_path / "report.md").read_text()
    for s in ("## Warnings", "## What was done to the data", "## Vehicle", "## Side by side"):
        assert s not in md
    assert "## Fit per signal" in md and "## Where it fails" in md
    fit_report(tmp_path, {k: v for k, v in _fit_doc().items() if k != "warnings"})
    assert "## Warnings" not in (tmp_path / "report.md").read_text()
    old = _explain_doc()
    for r in old["ranking"]:
        r.pop("at_bound", None)
        r.pop("regimes")
    explain_report(tmp_path, old)
    md = (tmp_path / "report.md").read_text()
    assert "on bound" not in md and "regime" not in md and "Validation per log" not in md
