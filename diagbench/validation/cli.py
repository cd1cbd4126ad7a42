"""``diagbench compare | fit | explain``: the model-validation loop on measurements."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import yaml

from diagbench.errors import ConfigError
from diagbench.signals import SENSOR_DIMENSIONS, SENSORS

from .loop import DEFAULT_TOLERANCE

__all__ = ["add_commands", "load_inputs"]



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
        tol[k] = parse_quantity(v, SENSOR_DIMENSIONS[k], f"--tolerance {k}")
        if tol[k] <= 0:
            raise ConfigError(f"--tolerance {k}: must be > 0")
    return tol


def load_inputs(vehicle_path, data_path, mapping=None):
    """Vehicle, measurement and the checked model inputs of a CLI call.

    Parameters
    ----------
    vehicle_path : str or Path
        Vehicle file or shipped name.
    data_path : str or Path
        Measurement file.
    mapping : str or Path, optional
        Column mapping file.

    Returns
    -------
    tuple
        ``(VehicleParams, Measurement, ModelInputs)``.
    """
    from diagbench.measurements import load_measurement
    from vehicle_models.params import load_vehicle

    from .loop import model_inputs

    v = load_vehicle(vehicle_path)
    m = load_measurement(data_path, mapping=mapping, vehicle=v)
    return v, m, model_inputs(m)


def _write_vehicle(v, path: Path, header: str) -> None:
    text = "# " + "\n# ".join(header.splitlines()) + "\n" + yaml.safe_dump(v.to_dict(), sort_keys=False)
    path.write_text(text, encoding="utf-8")


def _quality(m) -> dict:
    q = m.quality.to_dict() if hasattr(m.quality, "to_dict") else {}
    return q


def _num(x, fmt: str = ".3f") -> str:
    """A figure for the terminal; ``n/a`` where it is undefined (a signal without spread)."""
    return "n/a" if x is None or not np.isfinite(x) else format(x, fmt)


# ------------------------------------------------------------------ compare
def _cmd_compare(args) -> int:
    from diagbench.report import atomic_output_dir

    from .loop import compare
    from .report import compare_report

    tol = _parse_tolerance(args.tolerance)
    v, m, inp = load_inputs(args.vehicle, args.data, args.mapping)
    res = compare(v, inp, tolerance=tol, baseline=args.baseline)
    main = res.summary
    doc = {"vehicle_file": str(args.vehicle), "data_file": str(args.data), **main,
           "data_quality": _quality(m)}
    sims = {"model": res.simulated}
    if res.baseline is not None:
        doc["baseline"] = {"vehicle_file": str(args.baseline), **res.baseline}
        sims["baseline"] = res.baseline_simulated
    with atomic_output_dir(args.out) as tmp:
        (tmp / "compare.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        compare_report(tmp, doc, inp.t, inp.y, sims, m)
    line = ", ".join(f"{k} fit {_num(main['signals'][k]['fit_percent'], '.1f')} %" for k in SENSORS)
    extra = ""
    if res.baseline is not None:
        extra = f" (baseline overall NRMSE {_num(doc['baseline']['overall_nrmse'])})"
    print(f"compare: {line}; overall NRMSE {_num(main['overall_nrmse'])}{extra} -> {args.out}/report.md")
    return 0


# ------------------------------------------------------------------ fit
def _cmd_fit(args) -> int:
    from diagbench.report import atomic_output_dir

    from .loop import fit
    from .report import fit_report

    names = [n.strip() for n in args.params.split(",") if n.strip()]
    v, m, inp = load_inputs(args.vehicle, args.data, args.mapping)
    fr = fit(v, inp, names)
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

    from .loop import explain
    from .report import explain_report

    v, m, inp = load_inputs(args.vehicle, args.data, args.mapping)
    res = explain(v, inp, steps=args.steps)
    doc = {"vehicle_file": str(args.vehicle), "data_file": str(args.data), **res.to_dict()}
    final_effects = res.final_effects()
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
    print(f"verdict: {res.verdict}; {res.advice} -> {args.out}/report.md")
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
