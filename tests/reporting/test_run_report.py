"""Run report figures, signals.csv, ``--help`` text and the run line (issue 7, item 11)."""
import csv
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402

from diagbench.simulation.pipeline import simulate  # noqa: E402
from diagbench.cli.main import build_parser, main  # noqa: E402
from diagbench.reporting.run import write_run_outputs  # noqa: E402
from diagbench.reporting.run_plots import residual_margin_plot, sensors_plot  # noqa: E402
from diagbench.diagnosis.residuals import DECISIONS  # noqa: E402
from diagbench.simulation.scenario import load_scenario  # noqa: E402
from tests.paths import SCENARIOS as SCEN



@pytest.fixture(scope="module")
def fault_free():
    sc = load_scenario(SCEN / "paper_dlc_85kmh.yaml").replace(duration=3.0)
    return simulate(sc, n_runs=1, with_linear=True)


@pytest.fixture(scope="module")
def faulted():
    # 12 deg/s yaw-rate bias against a 4 deg/s threshold: residuals at about 3x the threshold
    sc = load_scenario(SCEN / "paper_yaw_rate_fault.yaml").replace(duration=4.0)
    return simulate(sc, n_runs=1, with_linear=True)


def _tick_values(ax):
    ax.figure.canvas.draw()
    lo, hi = ax.get_ylim()
    out = []
    for t in ax.get_yticklabels():
        y = t.get_position()[1]
        if lo <= y <= hi and t.get_text():
            out.append((y, t.get_text()))
    return out


def test_margin_plot_ticks_readable_above_threshold(faulted):
    ax = residual_margin_plot(faulted)
    try:
        ticks = _tick_values(ax)
        texts = [s for _, s in ticks]
        # plain numbers (no 10^x mathtext), several of them above the threshold 1
        assert all("$" not in s and "10^" not in s for s in texts), texts
        values = [float(s.replace("\u2212", "-")) for s in texts]
        assert 1.0 in values
        assert len([v for v in values if v > 1.0]) >= 2, texts
        assert len([v for v in values if v < 1.0]) >= 1, texts
        assert ax.get_ylim()[1] > 3.0  # the fault's residuals are visible
        assert ax.get_title()
        labels = ax.get_legend_handles_labels()[1]
        assert "threshold = 1" in labels
    finally:
        plt.close(ax.figure)


def test_margin_plot_legend_does_not_cover_traces(faulted):
    ax = residual_margin_plot(faulted)
    try:
        fig = ax.figure
        fig.canvas.draw()
        leg = ax.get_legend()
        assert leg is not None
        lb = leg.get_window_extent()
        ab = ax.get_window_extent()
        # the legend sits outside the plotting area (no overlap with the axes box)
        assert lb.x0 >= ab.x1 - 1 or lb.x1 <= ab.x0 + 1 or lb.y0 >= ab.y1 - 1 or lb.y1 <= ab.y0 + 1
    finally:
        plt.close(ax.figure)


@pytest.mark.parametrize("plot", [residual_margin_plot, sensors_plot])
def test_fault_window_has_legend_entry(faulted, plot):
    drawn = plot(faulted)
    axes = drawn if not hasattr(drawn, "get_legend_handles_labels") else [drawn]
    try:
        handles, labels = axes[0].get_legend_handles_labels()
        assert "fault active" in labels
        patch = handles[labels.index("fault active")]
        assert isinstance(patch, matplotlib.patches.Patch)
        assert "fault active" in [t.get_text() for t in axes[0].get_legend().get_texts()]
    finally:
        plt.close(axes[0].figure)


def test_fault_free_margin_plot_has_no_fault_entry(fault_free):
    ax = residual_margin_plot(fault_free)
    try:
        assert "fault active" not in ax.get_legend_handles_labels()[1]
    finally:
        plt.close(ax.figure)


def test_signals_csv_decision_is_a_name(faulted, tmp_path):
    write_run_outputs(faulted, tmp_path / "o")
    with open(tmp_path / "o" / "signals.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    decisions = [r["decision"] for r in rows]
    assert set(decisions) <= set(DECISIONS)
    assert decisions[0] == "none" and "yaw_rate" in decisions
    assert {r["fault_active"] for r in rows} == {"0", "1"}


def test_report_thresholds_honest(fault_free, tmp_path):
    write_run_outputs(fault_free, tmp_path / "o")
    md = (tmp_path / "o" / "report.md").read_text()
    # the default 0.07 rad/s is 4.01 deg/s: shown as what it is, not as a bare "4.01 deg/s"
    assert "yaw_rate 0.07 rad/s (4.01 deg/s)" in md
    assert "roll_rate 0.07 rad/s (4.01 deg/s)" in md
    assert "ay 1.2 m/s²" in md


def test_report_thresholds_as_given_in_deg_s(tmp_path):
    sc = load_scenario(SCEN / "paper_dlc_85kmh.yaml").replace(duration=1.0, thresholds={"yaw_rate": "4 deg/s"})
    write_run_outputs(simulate(sc, n_runs=1, with_linear=True), tmp_path / "o")
    md = (tmp_path / "o" / "report.md").read_text()
    assert "yaw_rate 0.0698 rad/s (4 deg/s)" in md


def _subcommands():
    p = build_parser()
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    return sorted(sub.choices)


RST = re.compile(r"``|:(func|mod|class|data|meth|attr|obj|exc|ref):|`~")


@pytest.mark.parametrize("cmd", [None] + _subcommands())
def test_help_has_no_rst_markup(cmd, capsys):
    with pytest.raises(SystemExit) as ex:
        main(["--help"] if cmd is None else [cmd, "--help"])
    assert ex.value.code == 0
    out = capsys.readouterr().out
    assert out.strip()
    assert not RST.search(out), out


def test_help_lists_every_subcommand():
    assert {"run", "check", "vehicles"} <= set(_subcommands())


def _scenario_file(tmp_path, **changes):
    d = yaml.safe_load((SCEN / "paper_dlc_85kmh.yaml").read_text())
    d.update(changes)
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def test_run_line_says_no_alarm(tmp_path, capsys):
    code = main(["run", str(_scenario_file(tmp_path, duration="3 s")), "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert code == 0
    assert "None" not in out
    assert "no alarm" in out and "first at" not in out


def test_run_line_first_alarm_in_seconds(tmp_path, capsys):
    d = yaml.safe_load((SCEN / "paper_yaw_rate_fault.yaml").read_text())
    d["duration"] = "4 s"
    p = tmp_path / "f.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    code = main(["run", str(p), "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert code == 0
    assert re.search(r"\d+ alarm\(s\), first at 3\.0\d s,", out), out
    assert "None" not in out
