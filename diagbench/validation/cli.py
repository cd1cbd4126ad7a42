"""``diagbench compare | fit | explain``: the model-validation loop on measurements."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import yaml

from diagbench.errors import ConfigError, DataError

__all__ = ["add_commands", "load_inputs", "DEFAULT_TOLERANCE"]

#: error tolerances of the "where it fails" intervals, SI
DEFAULT_TOLERANCE = {"ay": 0.5, "yaw_rate": np.deg2rad(1.5), "roll_rate": np.deg2rad(1.5)}
_DIMS = {"ay": "acceleration", "yaw_rate": "angular_rate", "roll_rate": "angular_rate"}


def _parse_tolerance(text: str | None) -> dict:
    from diagbench.units import parse_quantity

    tol = dict(DEFAULT_TOLERANCE)
    if not text:
        return tol
    for item in text.split(","):
        if "=" not in item:
            raise ConfigError(f"--tolerance: expected name=value pairs such as 'ay=0.3 m/s^2', got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in tol:
            from diagbench.errors import closest

            raise ConfigError(f"--tolerance: unknown signal '{k}'{closest(k, tol)}; expected {sorted(tol)}")
        tol[k] = parse_quantity(v, _DIMS[k], f"--tolerance {k}")
        if tol[k] <= 0:
            raise ConfigError(f"--tolerance {k}: must be > 0")
    return tol


def load_inputs(vehicle_path, data_path, mapping=None):
    """Vehicle + measurement, checked for what the model needs (uniform sampling, complete inputs)."""
    from diagbench.measurements import load_measurement
    from vehicle_models.params import load_vehicle

    v = load_vehicle(vehicle_path)
    m = load_measurement(data_path, mapping=mapping, vehicle=v)
    t = np.asarray(m.time, float) - float(m.time[0])
    dt = np.diff(t)
    med = float(np.median(dt))
    bad = np.flatnonzero(np.abs(dt - med) > 0.01 * med)
    if bad.size:
        raise DataError(f"{data_path}: time: sampling is not uniform ({bad.size} irregular interval(s), the first at "
                        f"t = {t[bad[0]]:.3f} s, median step {med:g} s); the model is simulated on a uniform grid: "
                        "resample the log or cut it at the gap")
    for k in ("steer", "speed"):
        x = np.asarray(m.signals[k], float)
        if not np.all(np.isfinite(x)):
            i = int(np.flatnonzero(~np.isfinite(x))[0])
            raise DataError(f"{data_path}: column '{k}': {int((~np.isfinite(x)).sum())} missing value(s), the first at "
                            f"t = {t[i]:.3f} s; the model needs a complete input signal")
    if float(np.min(m.signals["speed"])) < 1.0:
        raise DataError(f"{data_path}: column 'speed' drops below 1 m/s (min {float(np.min(m.signals['speed'])):.2f}); "
                        "the 3-DOF model is not defined near standstill: cut the log to the driving part")
    y = np.stack([np.asarray(m.signals[k], float) for k in ("ay", "yaw_rate", "roll_rate")], axis=-1)
    return v, m, t, y


def _write_vehicle(v, path: Path, header: str) -> None:
    text = "# " + "\n# ".join(header.splitlines()) + "\n" + yaml.safe_dump(v.to_dict(), sort_keys=False)
    path.write_text(text, encoding="utf-8")


def _quality(m) -> dict:
    q = m.quality.to_dict() if hasattr(m.quality, "to_dict") else {}
    return q


# ------------------------------------------------------------------ compare
def compare_run(v, m, t, y, tolerance, baseline=None):
    """compare.json for ``v`` (and optionally ``baseline``) on one measurement."""
    from .metrics import compare_summary
    from vehicle_models.response import simulate_model

    inputs = {"steer": m.signals["steer"], "speed": m.signals["speed"]}
    meas = {k: y[:, i] for i, k in enumerate(("ay", "yaw_rate", "roll_rate"))}
    models = {"model": (v, simulate_model(v, t, inputs["steer"], inputs["speed"]))}
    if baseline is not None:
        models["baseline"] = (baseline, simulate_model(baseline, t, inputs["steer"], inputs["speed"]))
    out = {}
    for label, (veh, sim) in models.items():
        s = compare_summary(meas, sim, t, inputs, tolerance, min_duration=0.05, merge_gap=0.2)
        s["vehicle"] = veh.name
        s["effects"] = {k: dict(p) for k, p in veh.effects.items()}
        out[label] = (s, sim)
    return out


def _cmd_compare(args) -> int:
    from diagbench.report import atomic_output_dir
    from vehicle_models.params import load_vehicle

    from .report import compare_report

    tol = _parse_tolerance(args.tolerance)
    v, m, t, y = load_inputs(args.vehicle, args.data, args.mapping)
    base = load_vehicle(args.baseline) if args.baseline else None
    res = compare_run(v, m, t, y, tol, base)
    main, sim = res["model"]
    doc = {"vehicle_file": str(args.vehicle), "data_file": str(args.data), **main,
           "data_quality": _quality(m)}
    if base is not None:
        b, _ = res["baseline"]
        doc["baseline"] = {"vehicle_file": str(args.baseline), **b}
    with atomic_output_dir(args.out) as tmp:
        (tmp / "compare.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        compare_report(tmp, doc, t, y, {k: s for k, (_, s) in res.items()}, m)
    line = ", ".join(f"{k} fit {main['signals'][k]['fit_percent']:.1f} %" for k in ("ay", "yaw_rate", "roll_rate"))
    extra = ""
    if base is not None:
        extra = f" (baseline overall NRMSE {doc['baseline']['overall_nrmse']:.3f})"
    print(f"compare: {line}; overall NRMSE {main['overall_nrmse']:.3f}{extra} -> {args.out}/report.md")
    return 0


# ------------------------------------------------------------------ fit
def _cmd_fit(args) -> int:
    from diagbench.report import atomic_output_dir

    from .fit import fit_parameters
    from .report import fit_report

    names = [n.strip() for n in args.params.split(",") if n.strip()]
    v, m, t, y = load_inputs(args.vehicle, args.data, args.mapping)
    fr = fit_parameters(v, v.effects, names, t, m.signals["steer"], m.signals["speed"], y)
    doc = {"vehicle_file": str(args.vehicle), "data_file": str(args.data), **fr.to_dict()}
    vf = dataclasses.replace(fr.vehicle_, effects=fr.effects_)
    with atomic_output_dir(args.out) as tmp:
        (tmp / "fit.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        _write_vehicle(vf, tmp / "vehicle_fitted.yaml",
                       f"{v.name} fitted by diagbench fit on {Path(args.data).name}\nparameters: {', '.join(names)}")
        fit_report(tmp, doc)
    vals = ", ".join(f"{n} = {p['value']:.4g} ± {p['std_error']:.2g}" if p["std_error"] is not None
                     else f"{n} = {p['value']:.4g}" for n, p in doc["parameters"].items())
    print(f"fit: {vals}; overall NRMSE {doc['overall_nrmse_before']:.3f} -> {doc['overall_nrmse_after']:.3f} "
          f"-> {args.out}/fit.json")
    for w in fr.warnings:
        print(f"warning: {w}")
    return 0


# ------------------------------------------------------------------ explain
def _cmd_explain(args) -> int:
    from diagbench.report import atomic_output_dir

    from .explain import explain_steps
    from .report import explain_report

    if args.steps < 1:
        raise ConfigError("--steps: expected an integer >= 1")
    v, m, t, y = load_inputs(args.vehicle, args.data, args.mapping)
    steps = explain_steps(v, t, m.signals["steer"], m.signals["speed"], y, steps=args.steps)
    first = steps[0]
    doc = {"vehicle_file": str(args.vehicle), "data_file": str(args.data), **first}
    if args.steps > 1:
        doc["steps"] = [{"verdict": s["verdict"], "verdict_params": s["verdict_params"],
                         "baseline": s["baseline"], "advice": s["advice"],
                         "ranking": s["ranking"]} for s in steps]
    final_effects = dict(v.effects)
    history = [("baseline", first["baseline"])]
    for s in steps:
        if s["verdict"] is None:
            break
        final_effects = {k: dict(p) for k, p in s["verdict_all_params"].items()}
        best = next(r for r in s["ranking"] if r["effect"] == s["verdict"])
        history.append((f"+ {s['verdict']}", {"signals": {k: {"nrmse": best["nrmse"][k]} for k in best["nrmse"]},
                                              "overall_nrmse": best["overall_nrmse"]}))
    doc["error_history"] = [{"model": lab, "overall_nrmse": h["overall_nrmse"],
                             "signals": {k: h["signals"][k]["nrmse"] for k in h["signals"]}} for lab, h in history]
    vx = dataclasses.replace(v, effects=final_effects)
    with atomic_output_dir(args.out) as tmp:
        (tmp / "explain.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        _write_vehicle(vx, tmp / "vehicle_extended.yaml",
                       f"{v.name} extended by diagbench explain on {Path(args.data).name}\n"
                       f"added effects: {', '.join(k for k in final_effects if k not in v.effects) or 'none'}")
        explain_report(tmp, doc)
    for i, h in enumerate(doc["error_history"]):
        sig = ", ".join(f"{k} {x:.3f}" for k, x in h["signals"].items())
        print(f"step {i}: {h['model']:<28s} overall NRMSE {h['overall_nrmse']:.3f} ({sig})")
    print(f"verdict: {first['verdict']}; {first['advice']} -> {args.out}/report.md")
    return 0


def add_commands(sub) -> None:
    """Register ``compare``, ``fit`` and ``explain`` on the CLI's subparsers."""
    common = dict(vehicle=dict(required=True, help="vehicle YAML file (or a shipped vehicle name)"),
                  data=dict(required=True, help="measurement file (CSV, VBO, MAT, MDF)"),
                  mapping=dict(default=None, help="column mapping YAML (names, units, signs, offsets)"),
                  out=dict(required=True, help="output folder (written whole or not at all)"))

    def add(p):
        for k, kw in common.items():
            p.add_argument(f"--{k}", **kw)

    c = sub.add_parser("compare", help="compare the model with a measurement: where it fails")
    add(c)
    c.add_argument("--baseline", default=None, help="second vehicle file, shown side by side")
    c.add_argument("--tolerance", default=None, help="error tolerances, e.g. 'ay=0.3 m/s^2,yaw_rate=1 deg/s'")
    c.set_defaults(func=_cmd_compare)
    f = sub.add_parser("fit", help="estimate vehicle parameters by simulation-error minimisation")
    add(f)
    f.add_argument("--params", required=True, help="comma-separated names, e.g. cornering_stiffness_front,izz")
    f.set_defaults(func=_cmd_fit)
    e = sub.add_parser("explain", help="rank candidate missing effects")
    add(e)
    e.add_argument("--steps", type=int, default=1, help="add the verdict and explain again, N times")
    e.set_defaults(func=_cmd_explain)
