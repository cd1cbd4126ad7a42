"""Start-up of ``diagbench run``: what each import loads, the outputs it writes, figures that fit.

Heavy modules are imported where they are used: ``scipy.signal`` for pole
placement and filtering, matplotlib when figures are drawn, the ``diagnose``
and ``validation`` commands' modules only for those commands.  What is loaded
is read from ``sys.modules`` of a fresh interpreter (no timing).  The figures'
margins (``diagbench.reporting.figures.fit_margins``) are checked against matplotlib's
own extents of what a draw shows.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from tests.paths import ROOT

SCEN = ROOT / "fault_scenarios"
FIGURES = {  # file -> figure size [inches] in write_run_outputs
    "fig_sensors_observers.png": (9, 7.5), "fig_signatures.png": (9, 7), "fig_plant_vs_linear.png": (9, 7.5),
    "fig_residual_margins.png": (9, 3.5), "fig_trajectory.png": (8, 3),
}
DPI = 110


def _loaded(code: str, *prefixes: str) -> set:
    """The modules among ``prefixes`` (and their submodules) that a fresh interpreter has loaded after ``code``."""
    tops = sorted({p.split(".")[0] for p in prefixes})
    probe = f"{code}\nimport sys, json\nprint(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {tops!r})))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, check=True)
    mods = json.loads(out.stdout.strip().splitlines()[-1])
    return {p for p in prefixes if any(m == p or m.startswith(p + ".") for m in mods)}


def _short_scenario(tmp_path, name="paper_yaw_rate_fault.yaml", duration="4 s") -> Path:
    """A copy of a shipped scenario, ``duration`` long, its vehicle path made absolute."""
    data = yaml.safe_load((SCEN / name).read_text())
    data["duration"] = duration
    vehicle = SCEN / str(data["vehicle"])
    if vehicle.exists():
        data["vehicle"] = str(vehicle.resolve())
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize("module", ["diagbench.simulation.scenario", "diagbench.cli.main", "diagbench.reporting.run", "vehicle_models",
                                    "vehicle_models.lti", "observers.design", "diagbench.simulation.pipeline"])
def test_import_loads_neither_scipy_signal_nor_matplotlib(module):
    heavy = _loaded(f"import {module}", "scipy.signal", "scipy.stats", "matplotlib", "diagbench.validation",
                    "diagbench.diagnosis.logs")
    assert not heavy, f"import {module} loads {sorted(heavy)}"


def test_a_core_command_does_not_import_the_other_commands_modules(tmp_path):
    sc = _short_scenario(tmp_path, "paper_dlc_85kmh.yaml", "1 s")
    code = f"from diagbench.cli.main import main\nassert main(['check', {str(sc)!r}]) == 0"
    assert not _loaded(code, "diagbench.validation", "diagbench.diagnosis.logs", "matplotlib")


def test_the_full_parser_still_has_every_command(capsys):
    from diagbench.cli.main import build_parser, main

    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert {"run", "check", "vehicles", "sweep", "tune", "diagnose", "compare", "fit", "explain"} <= set(sub.choices)
    with pytest.raises(SystemExit) as ex:  # an unknown command: argparse lists them all
        main(["no-such-command"])
    assert ex.value.code == 2
    err = capsys.readouterr().err
    assert all(c in err for c in ("run", "diagnose", "compare", "explain")), err


@pytest.mark.parametrize("worker", ["1", "0"])
def test_run_writes_every_output_outside_pyplot(tmp_path, monkeypatch, worker):
    """``diagbench run``: the same files as always, figures of the same pixel size, pyplot never imported;
    with a figure worker (``DIAGBENCH_FIGURE_WORKERS=1``, 2 cores) the process that simulates imports no
    matplotlib at all."""
    monkeypatch.setenv("DIAGBENCH_FIGURE_WORKERS", worker)
    sc = _short_scenario(tmp_path)
    out = tmp_path / "out"
    code = (f"from diagbench.cli.main import main\nassert main(['run', {str(sc)!r}, '--out', {str(out)!r}]) == 0")
    loaded = _loaded(code, "matplotlib", "matplotlib.pyplot", "matplotlib.figure", "diagbench.validation",
                     "diagbench.diagnosis.logs")
    forked = worker == "1" and (os.cpu_count() or 1) >= 2
    assert loaded == (set() if forked else {"matplotlib", "matplotlib.figure"}), loaded
    assert {p.name for p in out.iterdir()} == {"summary.json", "report.md", "signals.csv", ".diagbench-output", *FIGURES}
    md = (out / "report.md").read_text()
    from PIL import Image

    for name, (w, h) in FIGURES.items():
        assert f"]({name})" in md
        with Image.open(out / name) as im:
            assert im.format == "PNG" and im.size == (round(w * DPI), round(h * DPI))
            assert "Software" not in im.info  # no matplotlib version stamp: reproducible files
    s = json.loads((out / "summary.json").read_text())
    assert s["isolated_sensor"] == "yaw_rate"  # a 12 deg/s bias from 3 s, thresholds 4 deg/s


# ------------------------------------------------------------------ margins
def _drawn_extents(fig):
    """Space [inches] between the figure's edges and what a draw shows (left, right, bottom, top), and the gaps
    between vertically neighbouring axes and the suptitle (matplotlib's own extents: labels, titles, legends)."""
    import matplotlib.artist as martist

    fig.draw_without_rendering()
    r = fig.canvas.get_renderer()
    boxes = [martist._get_tightbbox_for_layout_only(ax, r) for ax in fig.axes]
    boxes += [t.get_window_extent(r) for t in fig.texts if t.get_text()]
    W, H = fig.bbox.width, fig.bbox.height
    edges = np.array([min(b.x0 for b in boxes), W - max(b.x1 for b in boxes),
                      min(b.y0 for b in boxes), H - max(b.y1 for b in boxes)]) / fig.dpi
    order = sorted(boxes, key=lambda b: -b.y1)
    gaps = [(a.y0 - b.y1) / fig.dpi for a, b in zip(order, order[1:])]
    return edges, gaps


@pytest.mark.parametrize("data", ["large", "offset", "decimals", "log"])
@pytest.mark.parametrize("rows", [1, 3])
def test_fit_margins_keeps_every_label_inside_the_figure(data, rows):
    from diagbench.reporting.figures import fit_margins, new_figure
    from diagbench.reporting.run_plots import OUTSIDE

    fig, axes = new_figure(rows, 1, figsize=(9, 2.5 * rows), sharex=True)
    axes = np.atleast_1d(axes)
    x = np.linspace(0.0, 600.0, 50)
    for i, ax in enumerate(axes):
        y = {"large": -12000.0 + 1300.0 * x * (i + 1), "offset": 1000.0 + 1e-6 * x, "decimals": 0.013 * np.sin(x),
             "log": 10.0 ** (x / 100.0)}[data]
        ax.plot(x, y, label="a rather long legend label")
        if data == "log":
            ax.set_yscale("log")
        ax.set_ylabel("quantity [unit]")
        ax.set_title(f"axes {i}", fontsize=9)
        ax.legend(**OUTSIDE)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("suptitle", fontsize=9)
    fit_margins(fig)
    edges, gaps = _drawn_extents(fig)
    pad = 1.08 * 10 / 72  # tight_layout's space at the edges and between axes [in]
    assert np.all(edges[:3] > 0.8 * pad) and np.all(edges[:3] < 2.5 * pad), edges  # nothing clipped, no waste
    assert edges[3] > 0.0, edges  # the suptitle, at 98 % of the height
    assert all(g > 0.8 * pad for g in gaps), gaps  # no overlap between neighbouring axes and the suptitle


def test_run_figures_fit_as_tight_layout_would(tmp_path):
    """Each run figure, laid out by fit_margins, keeps tight_layout's pad from every edge once drawn."""
    from diagbench.simulation.pipeline import simulate
    from diagbench.reporting.figures import fit_margins, new_figure
    from diagbench.reporting.run_plots import plant_vs_linear_plot, residual_margin_plot, sensors_plot, \
        signatures_plot, trajectory_plot
    from diagbench.simulation.scenario import load_scenario

    res = simulate(load_scenario(SCEN / "paper_yaw_rate_fault.yaml").replace(duration=4.0), 1, with_linear=True)
    pad = 1.08 * 10 / 72
    for plot, grid, size in ((sensors_plot, 3, (9, 7.5)), (signatures_plot, 4, (9, 7)),
                             (plant_vs_linear_plot, 3, (9, 7.5)), (residual_margin_plot, 1, (9, 3.5)),
                             (trajectory_plot, 1, (8, 3))):
        fig, axes = new_figure(grid, 1, figsize=size, sharex=True)
        plot(res, 0, axes)
        fit_margins(fig)
        edges, gaps = _drawn_extents(fig)
        np.testing.assert_allclose(edges, pad, atol=0.02, err_msg=plot.__name__)
        assert all(g > pad - 0.01 for g in gaps), (plot.__name__, gaps)


def _blas_env_after_main(env_value):
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                                             "BLIS_NUM_THREADS")}
    if env_value is not None:
        env["OPENBLAS_NUM_THREADS"] = env_value
    code = ("import os, sys\nfrom diagbench.cli.main import main\n"
            "code = main(['vehicles'])\n"
            "print('numpy' in sys.modules, os.environ.get('OPENBLAS_NUM_THREADS'), os.environ.get('MKL_NUM_THREADS'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, check=True)
    return out.stdout.strip().splitlines()[-1].split()


def test_the_cli_uses_one_blas_thread_unless_the_user_chose():
    assert _blas_env_after_main(None) == ["True", "1", "1"]  # set before numpy was imported
    assert _blas_env_after_main("3")[1] == "3"


def test_the_blas_limit_is_not_set_once_numpy_is_loaded(monkeypatch):
    import os

    from diagbench.cli import main as cli
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    cli._one_blas_thread()  # numpy is loaded in this process: too late, so nothing is changed
    assert "OPENBLAS_NUM_THREADS" not in os.environ
