"""Markdown reports with figures for ``compare``, ``fit`` and ``explain`` (drawing only)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from diagbench.signals import SENSORS

from .plots import binned_error_plot, correlation_plot, error_plot, new_axes, overlay_plot

__all__ = ["compare_report", "fit_report", "explain_report"]


UNIT = {"ay": ("m/s²", 1.0), "yaw_rate": ("deg/s", 180 / np.pi), "roll_rate": ("deg/s", 180 / np.pi)}
META = {"Software": None}


def _save(ax_or_axes, path: Path):
    ax = ax_or_axes[0] if isinstance(ax_or_axes, (list, tuple)) else ax_or_axes
    ax.figure.savefig(path, dpi=100, metadata=META)


def _f(x, fmt=".3f"):
    return "-" if x is None else format(x, fmt)


def compare_report(out: Path, doc: dict, t, y, sims: dict, m) -> None:
    """report.md + figures of ``diagbench compare``."""
    def label(key):
        d = doc if key == "model" else doc["baseline"]
        return f"{key}: {d['vehicle']}" + (f" + {', '.join(d['effects'])}" if d["effects"] else "")

    # a 6 s window around the largest yaw-rate error, where differences are visible
    err = np.abs(y[:, 1] - sims["model"]["yaw_rate"])
    kmax = int(np.nanargmax(err)) if np.isfinite(err).any() else 0
    lo, hi = max(t[0], t[kmax] - 3.0), min(t[-1], t[kmax] + 3.0)
    win = (t >= lo) & (t <= hi)
    for name, sel in (("fig_overlay.png", slice(None)), ("fig_overlay_zoom.png", win)):
        axes = new_axes(3, figsize=(9, 2.6))
        for ax, (i, k) in zip(axes, enumerate(SENSORS)):
            u, sc = UNIT[k]
            overlay_plot(t[sel], y[sel, i] * sc, {label(lab): sim[k][sel] * sc for lab, sim in sims.items()}, ax=ax,
                         ylabel=f"{k} [{u}]")
        _save(axes, out / name)
    axes = new_axes(3, figsize=(9, 2.4))
    for ax, (i, k) in zip(axes, enumerate(SENSORS)):
        u, s = UNIT[k]
        w = doc["where_it_fails"][k]
        ivs = [{**iv, "peak_abs_error": (iv["peak_abs_error"] or 0) * s} for iv in w["intervals"]]
        error_plot(t, (y[:, i] - sims["model"][k]) * s, ivs, ax=ax, tolerance=w["tolerance"] * s,
                   ylabel=f"{k} error [{u}]")
    _save(axes, out / "fig_error.png")
    panels = ["auto", *doc["residual_analysis"][SENSORS[0]]["cross"]]
    axes = new_axes(3 * len(panels), figsize=(9, 1.9))
    for j, k in enumerate(SENSORS):
        for p, name in enumerate(panels):
            ax = axes[j * len(panels) + p]
            correlation_plot(doc["residual_analysis"][k], ax=ax, which=name)
            ax.set_title(f"{k}: {ax.get_title()} (99 % band dashed)", fontsize=8)
    _save(axes, out / "fig_correlation.png")
    axes = new_axes(3, figsize=(9, 2.4))
    for ax, k in zip(axes, SENSORS):
        binned_error_plot(doc["where_it_fails"][k]["by_operating_point"], ax=ax, name="abs_ay",
                          xlabel="|a_y| [m/s²]")
        ax.set_title(f"{k}: error by |a_y|", fontsize=9)
    _save(axes, out / "fig_binned.png")
    lines = [f"# diagbench compare: {doc['vehicle']} vs. {Path(doc['data_file']).name}", ""]
    effs = ", ".join(doc["effects"]) or "none"
    lines += [f"Model: linear 3-DOF + effects ({effs}); data: `{doc['data_file']}`.", "",
              "## Fit per signal", "",
              "| signal | fit % | NRMSE | RMSE | max abs error | bias | lag [s] |", "|---|---|---|---|---|---|---|"]
    for k in SENSORS:
        s = doc["signals"][k]
        lines.append(f"| {k} | {_f(s['fit_percent'], '.1f')} | {_f(s['nrmse'])} | {_f(s['rmse'], '.4g')} | "
                     f"{_f(s['max_abs_error'], '.4g')} | {_f(s['bias'], '.3g')} | {_f(s['lag'], '.3f')} |")
    lines += ["", f"Overall NRMSE (mean of the three): **{_f(doc['overall_nrmse'])}**", ""]
    if "baseline" in doc:
        b = doc["baseline"]
        lines += ["## Side by side", "", f"| signal | NRMSE {doc['vehicle']} | NRMSE baseline ({b['vehicle']}) |",
                  "|---|---|---|"]
        for k in SENSORS:
            lines.append(f"| {k} | {_f(doc['signals'][k]['nrmse'])} | {_f(b['signals'][k]['nrmse'])} |")
        lines += [f"| overall | {_f(doc['overall_nrmse'])} | {_f(b['overall_nrmse'])} |", ""]
    lines += ["## Where it fails", ""]
    for k in SENSORS:
        w = doc["where_it_fails"][k]
        iv = w["intervals"]
        u, s = UNIT[k]
        lines.append(f"- **{k}** (tolerance {w['tolerance'] * s:.3g} {u}): {len(iv)} interval(s) above tolerance"
                     + (": " + ", ".join(f"{x['start']:.2f}-{x['end']:.2f} s (peak {x['peak_abs_error'] * s:.3g} {u})"
                                         for x in iv[:6]) if iv else ""))
        bins = w["by_operating_point"].get("abs_ay", [])
        worst = max((b_ for b_ in bins if b_["count"]), key=lambda b_: b_["rmse"] or 0, default=None)
        if worst:
            lines.append(f"  - worst |a_y| bin {worst['lo']:.2f}-{worst['hi']:.2f} m/s²: RMSE "
                         f"{(worst['rmse'] or 0) * s:.3g} {u} ({worst['count']} samples)")
        bands = w["by_band"]["bands"]
        if bands:
            lines.append("  - error by frequency band: " + ", ".join(
                f"{b_['lo']:g}-{b_['hi']:g} Hz {(b_['rmse'] or 0) * s:.3g}" for b_ in bands) + f" {u} RMSE")
        spd = w["by_operating_point"].get("speed", [])
        worst_v = max((b_ for b_ in spd if b_["count"]), key=lambda b_: b_["rmse"] or 0, default=None)
        if worst_v:
            lines.append(f"  - worst speed bin {worst_v['lo'] * 3.6:.0f}-{worst_v['hi'] * 3.6:.0f} km/h: RMSE "
                         f"{(worst_v['rmse'] or 0) * s:.3g} {u}")
        ra = doc["residual_analysis"][k]
        lines.append(f"  - residual whiteness {'ok' if ra['whiteness_ok'] else 'FAILS'}, independence from inputs "
                     f"{'ok' if ra['independence_ok'] else 'FAILS (unmodelled dynamics from an input)'}")
    lines += ["", "## Figures", "", "![overlay](fig_overlay.png)", "",
              f"Zoom on {lo:.1f}-{hi:.1f} s (largest yaw-rate error):", "", "![overlay zoom](fig_overlay_zoom.png)", "",
              "![error](fig_error.png)", "",
              "![binned](fig_binned.png)", "", "![correlation](fig_correlation.png)", ""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")


def fit_report(out: Path, doc: dict) -> None:
    """report.md of ``diagbench fit``."""
    lines = ["# diagbench fit", "", f"Data: `{doc['data_file']}`; vehicle: `{doc['vehicle_file']}`.", "",
             "| parameter | initial | fitted | std. error | rel. std. error |", "|---|---|---|---|---|"]
    for n, p in doc["parameters"].items():
        lines.append(f"| {n} | {p['initial']:.5g} | {p['value']:.5g} | {_f(p['std_error'], '.3g')} | "
                     f"{_f(p['relative_std_error'], '.2%')} |")
    lines += ["", "| signal | NRMSE before | NRMSE after |", "|---|---|---|"]
    for k in SENSORS:
        lines.append(f"| {k} | {doc['nrmse_before'][k]:.4f} | {doc['nrmse_after'][k]:.4f} |")
    lines += [f"| overall | {doc['overall_nrmse_before']:.4f} | {doc['overall_nrmse_after']:.4f} |", ""]
    if doc["warnings"]:
        lines += ["## Warnings", ""] + [f"- {w}" for w in doc["warnings"]] + [""]
    lines += ["Standard errors assume white errors (Gauss-Newton covariance); treat them as a lower bound.",
              "The fitted vehicle is in `vehicle_fitted.yaml`.", ""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")


def explain_report(out: Path, doc: dict) -> None:
    """report.md + figures of ``diagbench explain``: ranking and the error after each added effect."""
    hist = doc["error_history"]
    ax = new_axes(1, figsize=(8, 3.5))
    x = np.arange(len(hist))
    for k in SENSORS:
        ax.plot(x, [h["signals"][k] for h in hist], "o-", label=k)
    ax.plot(x, [h["overall_nrmse"] for h in hist], "ks-", lw=2, label="overall")
    floor = doc["noise_floor"]["overall_nrmse"]
    ax.axhline(floor, color="0.5", ls="--", lw=1, label="noise floor (overall)")
    ax.set_xticks(x)
    ax.set_xticklabels([h["model"] for h in hist], fontsize=8)
    ax.set_ylabel("held-out NRMSE")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title("The error after each added effect", fontsize=9)
    _save(ax, out / "fig_error_steps.png")
    ax = new_axes(1, figsize=(8, 3.5))
    rk = doc["ranking"]
    ax.barh([r["effect"] for r in rk][::-1], [r["error_reduction"] for r in rk][::-1],
            color=["tab:green" if r["significant"] else "0.7" for r in rk][::-1])
    ax.set_xlabel("error reduction on held-out data (1 - NRMSE_with / NRMSE_baseline)")
    ax.grid(alpha=0.3)
    _save(ax, out / "fig_ranking.png")
    b = doc["baseline"]
    lines = ["# diagbench explain", "", f"Data: `{doc['data_file']}`; vehicle: `{doc['vehicle_file']}` "
             f"(effects: {', '.join(b['effects']) or 'none'}).", "",
             f"Baseline held-out NRMSE **{b['overall_nrmse']:.3f}**, noise floor estimate "
             f"{doc['noise_floor']['overall_nrmse']:.3f}, excess {doc['excess_over_noise']:.3f}.", "",
             f"**Verdict: {doc['verdict'] or 'none'}** — {doc['advice']}.", "",
             "## Ranking (step 1)", "",
             "| effect | kind | fitted parameters | NRMSE | error reduction | share of excess | blocks improved | "
             "significant | evidence |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rk:
        p = ", ".join(f"{k}={v:.4g}" for k, v in r["params"].items()) or "-"
        ev = r["evidence"]
        evs = f"{ev['signal']} (lag {ev['lag_before']:+.3f} → {ev['lag_after']:+.3f} s)"
        if "region" in ev:
            evs += f", most at |a_y| {ev['region']['abs_ay_from']:.1f}-{ev['region']['abs_ay_to']:.1f}"
        share = "-" if r["share_of_excess_removed"] is None else f"{r['share_of_excess_removed']:.0%}"
        lines.append(f"| {r['effect']} | {r['category']} | {p} | {r['overall_nrmse']:.3f} | "
                     f"{r['error_reduction']:.1%} | {share} | {r['blocks_improved']} | "
                     f"{'yes' if r['significant'] else 'no'} | {evs} |")
    lines += ["", "## The error after each added effect", "", "| model | " + " | ".join(SENSORS) + " | overall |",
              "|---|" + "---|" * (len(SENSORS) + 1)]
    for h in hist:
        lines.append(f"| {h['model']} | " + " | ".join(f"{h['signals'][k]:.3f}" for k in SENSORS)
                     + f" | {h['overall_nrmse']:.3f} |")
    lines += ["", "![error after each step](fig_error_steps.png)", "", "![ranking](fig_ranking.png)", "",
              "The extended vehicle (input + verdicts with their fitted parameters) is in `vehicle_extended.yaml`.",
              ""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")
