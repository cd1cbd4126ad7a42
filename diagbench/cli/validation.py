"""``diagbench compare | fit | explain``: the model-validation loop on measurements.

Thin layers over :mod:`diagbench.validation.loop`: load the vehicle and the
log(s) (:func:`diagbench.measurements.logs.load_inputs`; ``--data`` may be given
several times; ``--start``/``--end`` cut each log in seconds of log time), say
on the terminal what was done to the data and every warning, run the library
call, write the JSON, the report and (``fit``, ``explain``) the new vehicle
file.  Long runs show their progress on a terminal (quiet when not a TTY).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from diagbench.cli.progress import Progress
from diagbench.core.errors import ConfigError
from diagbench.core.signals import SENSOR_DIMENSIONS, SENSORS
from diagbench.reporting.loader_doc import loader_doc

from diagbench.validation.loop import DEFAULT_TOLERANCE

__all__ = ["add_commands"]


def _parse_tolerance(text: str | None) -> dict:
    from diagbench.core.units import parse_quantity

    tol = dict(DEFAULT_TOLERANCE)
    if not text:
        return tol
    for item in text.split(","):
        if "=" not in item:
            raise ConfigError(f"--tolerance: expected name=value pairs such as 'ay=0.3 m/s^2', got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in tol:
            from diagbench.core.errors import closest

            raise ConfigError(f"--tolerance: unknown signal '{k}'{closest(k, tol)}; expected {sorted(tol)}")
        tol[k] = parse_quantity(v, SENSOR_DIMENSIONS[k], f"--tolerance {k}")
        if tol[k] <= 0:
            raise ConfigError(f"--tolerance {k}: must be > 0")
    return tol




def _write_vehicle(v, path: Path, header: str) -> None:
    text = "# " + "\n# ".join(header.splitlines()) + "\n" + yaml.safe_dump(v.to_dict(), sort_keys=False)
    path.write_text(text, encoding="utf-8")


def _say(doc: dict) -> None:
    """Print what was done to the data and every warning (terminal; also in report.md)."""
    for f in doc.get("data", {}).get("findings", []):
        print(f"note: {f}")
    for w in doc.get("warnings", []):
        print(f"warning: {w}")


def _num(x, fmt: str = ".3f") -> str:
    """A figure for the terminal; ``n/a`` where it is undefined (a signal without spread)."""
    return "n/a" if x is None or not np.isfinite(x) else format(x, fmt)


def _files(args) -> dict:
    data = [str(d) for d in args.data]
    out = {"vehicle_file": str(args.vehicle), "data_file": data[0] if len(data) == 1 else ", ".join(data)}
    if len(data) > 1:
        out["logs"] = data
    return out


def _load(args, stage: str):
    prog = Progress(stage=stage)
    from dataclasses import replace

    from diagbench.measurements.logs import load_inputs

    v, ms, inp = load_inputs(args.vehicle, args.data, args.mapping, args.start, args.end, args.keep_held, prog)
    return v, ms, replace(inp, intersample=args.intersample), prog


# ------------------------------------------------------------------ compare
def _cmd_compare(args) -> int:
    from diagbench.reporting.outputs import atomic_output_dir

    from diagbench.validation.loop import compare
    from diagbench.reporting.validation import compare_report
    from diagbench.validation.sanity import vehicle_info

    tol = _parse_tolerance(args.tolerance)
    v, ms, _, prog = _load(args, "compare")
    prog.say("simulating")
    res = compare(v, ms, tolerance=tol, baseline=args.baseline, initial=args.initial, intersample=args.intersample)
    inp = res.inputs
    prog.close()
    main = res.summary
    doc = {**_files(args), **main, "data_quality": ms[0].quality.to_dict() if len(ms) == 1 else None,
           "data": loader_doc(ms, inp), "warnings": res.warnings, "vehicle_info": vehicle_info(v)}
    sims = {"model": res.simulated}
    if res.baseline is not None:
        doc["baseline"] = {"vehicle_file": str(args.baseline), **res.baseline}
        sims["baseline"] = res.baseline_simulated
    with atomic_output_dir(args.out, force=args.force) as tmp:
        (tmp / "compare.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        compare_report(tmp, doc, inp.log_time, inp.y, sims, ms[0])
    _say(doc)
    line = ", ".join(f"{k} fit {_num(main['signals'][k]['fit_percent'], '.1f')} %" for k in SENSORS)
    extra = ""
    if res.baseline is not None:
        extra = f" (baseline overall NRMSE {_num(doc['baseline']['overall_nrmse'])})"
    print(f"compare: {line}; overall NRMSE {_num(main['overall_nrmse'])}{extra} -> {args.out}/report.md")
    return 0


# ------------------------------------------------------------------ fit
def _cmd_fit(args) -> int:
    from diagbench.reporting.outputs import atomic_output_dir

    from diagbench.validation.loop import checks, fit, model_outputs
    from diagbench.reporting.validation import fit_report

    names = [n.strip() for n in args.params.split(",") if n.strip()]
    v, ms, inp, prog = _load(args, "fit")
    prog.say(f"fitting {', '.join(names)}")
    fr = fit(v, inp, names, initial=args.initial, intersample=args.intersample)
    prog.close()
    from diagbench.validation.excitation import excitation

    doc = {**_files(args), **fr.to_dict(), "data": loader_doc(ms, inp),
           "excitation": excitation(inp.t, inp.steer, inp.speed, inp.y, inp.segments)}
    doc["warnings"] = checks(fr.vehicle_, inp, model_outputs(inp, fr.vehicle_, fr.effects_), ms) + list(fr.warnings)
    from diagbench.validation.model_error import with_model_error

    prog.say("measuring the model error out of sample")
    vf = with_model_error(fr.vehicle_.replace(effects=fr.effects_), inp, names,
                          source=f"fit on {', '.join(Path(d).name for d in args.data)}")
    prog.close()
    doc["model_error"] = None if vf.model_error is None else vf.model_error.to_dict()
    with atomic_output_dir(args.out, force=args.force) as tmp:
        (tmp / "fit.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        _write_vehicle(vf, tmp / "vehicle_fitted.yaml",
                       f"{v.name} fitted by diagbench fit on {', '.join(Path(d).name for d in args.data)}\n"
                       f"parameters: {', '.join(names)}")
        fit_report(tmp, doc)
    _say(doc)
    vals = ", ".join(f"{n} = {p['value']:.4g} ± {p['std_error']:.2g}" if p["std_error"] is not None
                     else f"{n} = {p['value']:.4g}" for n, p in doc["parameters"].items())
    print(f"fit: {vals}; overall NRMSE {doc['overall_nrmse_before']:.3f} -> {doc['overall_nrmse_after']:.3f} "
          f"-> {args.out}/fit.json")
    return 0


# ------------------------------------------------------------------ explain
def _names(text):
    return [n.strip() for n in (text or "").split(",") if n.strip()]


def _cmd_explain(args) -> int:
    from diagbench.reporting.outputs import atomic_output_dir

    from diagbench.validation.loop import checks, explain, model_outputs
    from diagbench.reporting.validation import explain_report
    from diagbench.validation.sanity import vehicle_info

    v, ms, inp, prog = _load(args, "explain")
    warnings = checks(v, inp, model_outputs(inp, v, v.effects), ms)
    res = explain(v, inp, candidates=_names(args.candidates) or None, steps=args.steps, fit=_names(args.fit),
                  progress=prog, initial=args.initial, intersample=args.intersample)
    prog.close()
    doc = {**_files(args), **res.to_dict(), "data": loader_doc(ms, inp), "warnings": warnings,
           "vehicle_info": vehicle_info(v)}
    final = res.final_vehicle() or v
    added = [k for k in final.effects if k not in v.effects]
    refit = sorted({n for s in res.steps for n in s.refitted} | {n for n in _names(args.fit) if "." not in n})
    from diagbench.validation.model_error import with_model_error

    prog.say("measuring the model error out of sample")
    fitted = sorted(set(res.final.get("names") or ()) | set(refit))
    final = with_model_error(final, inp, fitted,
                             source=f"explain on {', '.join(Path(d).name for d in args.data)}")
    prog.close()
    doc["model_error"] = None if final.model_error is None else final.model_error.to_dict()
    with atomic_output_dir(args.out, force=args.force) as tmp:
        (tmp / "explain.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        _write_vehicle(final, tmp / "vehicle_extended.yaml",
                       f"{v.name} extended by diagbench explain on {', '.join(Path(d).name for d in args.data)}\n"
                       f"added effects: {', '.join(added) or 'none'}\n"
                       f"re-fitted parameters: {', '.join(refit) or 'none'}")
        explain_report(tmp, doc)
    _say(doc)
    for i, h in enumerate(doc["error_history"]):
        sig = ", ".join(f"{k} {x:.3f}" for k, x in h["signals"].items())
        print(f"step {i}: {h['model']:<28s} overall NRMSE {h['overall_nrmse']:.3f} ({sig})")
    for s in res.steps:
        b = s.best
        if b is not None and b["at_bound"]:
            print(f"warning: {s.verdict}: {', '.join(b['at_bound'])} ended on its search bound (not a fitted value)")
    print(f"verdict: {res.verdict}; {res.advice} -> {args.out}/report.md")
    return 0


def add_commands(sub) -> None:
    """Register ``compare``, ``fit`` and ``explain`` on the CLI's subparsers.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subparsers of the ``diagbench`` parser.
    """
    common = dict(vehicle=dict(required=True, help="vehicle YAML file (or a shipped vehicle name)"),
                  data=dict(required=True, action="append",
                            help="measurement file (CSV, VBO, MAT, MDF); give it several times for several logs "
                                 "of one car"),
                  mapping=dict(default=None, action="append",
                               help="column mapping YAML (names, units, signs, offsets): one for all logs or one "
                                    "per --data"),
                  start=dict(type=float, default=None, help="use the log from this time on [s of log time]"),
                  end=dict(type=float, default=None, help="use the log up to this time [s of log time]"),
                  out=dict(required=True, help="output folder (written whole or not at all)"))

    def add(p):
        for k, kw in common.items():
            p.add_argument(f"--{k}", **kw)
        p.add_argument("--keep-held", action="store_true",
                       help="keep sample-and-hold channels as logged (default: rebuild them)")
        p.add_argument("--force", action="store_true", help="replace an existing non-empty --out folder whole")
        p.add_argument("--initial", choices=("estimate", "steady", "zero"), default="estimate",
                       help="each piece's initial state: fitted to its first seconds (default), matched to its "
                            "first samples near steady state, or rest")
        p.add_argument("--intersample", choices=("foh", "zoh"), default="foh",
                       help="the logged steer and speed vary linearly between samples (default: a sampled "
                            "continuous signal) or are held until the next one (a stepped command)")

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
    e.add_argument("--fit", default=None,
                   help="vehicle parameters fitted jointly with every candidate, e.g. "
                        "cornering_stiffness_front,cornering_stiffness_rear")
    e.add_argument("--candidates", default=None, help="comma-separated effect names to try (default: all)")
    e.set_defaults(func=_cmd_explain)
