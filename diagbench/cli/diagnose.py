"""``diagbench diagnose``: the command that runs the diagnosis on measured logs.

Its options, the checks of its arguments and the call of the library
(:mod:`diagbench.diagnosis.logs`) on the logs loaded by
:func:`diagbench.measurements.logs.load_logs`; outputs: :mod:`diagbench.reporting.diagnose`.
"""
from __future__ import annotations

from pathlib import Path

from diagbench.core.errors import ConfigError
from diagbench.diagnosis.logs import SETTLE

__all__ = ["add_parser", "command"]


def add_parser(subparsers):
    """Add the ``diagnose`` sub-command to the ``diagbench`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The subparsers of the ``diagbench`` parser.

    Returns
    -------
    argparse.ArgumentParser
        The sub-command's parser (``func`` is :func:`command`).
    """
    p = subparsers.add_parser("diagnose", help="run the diagnosis (observers, residuals, decision) on measured logs, "
                                                "optionally with faults injected; writes summary.json and report.md")
    opts = {
        "vehicle": dict(required=True, help="vehicle YAML file (or a shipped vehicle name): the observers' model, "
                                            "e.g. one calibrated by fit or explain"),
        "data": dict(required=True, action="append", help="measurement file (CSV, VBO, MAT, MDF); give it several "
                                                          "times for several logs (a fleet)"),
        "mapping": dict(action="append", help="column mapping YAML (names, units, signs, offsets): one for all logs "
                                              "or one per --data"),
        "method": dict(choices=("paper", "robust"), help="diagnosis method (default: the --diagnosis file's, else "
                                                         "paper)"),
        "diagnosis": dict(help="YAML with the scenario's diagnosis: settings (thresholds, poles, persistence, method, "
                               "robust, ecu_rate), or a scenario file"),
        "faults": dict(help="YAML list of faults in the scenario's faults: format, injected onto the logged signals "
                            "(times in s of log time)"),
        "seed": dict(type=int, default=0, help="seed of injected noise faults (default 0)"),
        "settle": dict(help="no decision this long after each (re)start of the observers (log start, each gap), "
                            f"seconds or e.g. '300 ms' (default {SETTLE:g} s)"),
        "start": dict(type=float, help="use the log from this time on [s of log time]"),
        "end": dict(type=float, help="use the log up to this time [s of log time]"),
        "keep-held": dict(action="store_true", help="keep sample-and-hold channels as logged (default: rebuild them)"),
        "out": dict(required=True, help="output folder (written whole or not at all)"),
        "force": dict(action="store_true", help="replace an existing non-empty --out folder whole"),
    }
    for name, kw in opts.items():
        p.add_argument(f"--{name}", **kw)
    p.set_defaults(func=command)
    return p


def _input_files(args) -> list:
    from vehicle_models.params import resolve_vehicle_path

    from diagbench.core.errors import DiagbenchError

    out = [*args.data, *(args.mapping or []), args.faults, args.diagnosis]
    try:
        out.append(resolve_vehicle_path(str(args.vehicle)))
    except DiagbenchError:
        pass  # reported when the vehicle loads
    return [p for p in out if p]


def _seconds(text: str, option: str) -> float:
    """A bare number (seconds, as ``--start``) or a time quantity such as ``'300 ms'``."""
    from diagbench.core.schema import quantity

    try:
        return float(text)
    except ValueError:
        return quantity(text, "time", option)


def command(args) -> int:
    """Run ``diagbench diagnose`` (parsed by :func:`add_parser`).

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        0 when the diagnosis ran (whether or not it raised alarms).

    Raises
    ------
    DiagbenchError
        A user mistake (bad file, key, value, log); the CLI prints it on one line.
    """
    from diagbench.cli.progress import Progress
    from diagbench.diagnosis.logs import check_faults, diagnose_inputs, read_diagnosis_file, read_faults_file
    from diagbench.measurements.logs import load_logs
    from diagbench.reporting.diagnose import data_doc, diagnose_summary, terminal_lines, write_diagnose_outputs
    from diagbench.reporting.outputs_check import check_output
    from diagbench.validation.loop import checks, model_outputs

    check_output(args.out, _input_files(args), force=args.force)  # before any work
    diagnosis = read_diagnosis_file(args.diagnosis, args.method)
    settle = SETTLE if args.settle is None else _seconds(args.settle, "--settle")
    if not 0 <= settle <= 60:
        raise ConfigError(f"--settle: expected 0 to 60 s, got {args.settle!r}")
    faults = read_faults_file(args.faults) if args.faults else []
    prog = Progress(stage="diagnose")
    v, ms, inps = load_logs(args.vehicle, args.data, args.mapping, args.start, args.end, args.keep_held, prog)
    notes = [n for inp in inps for n in check_faults(faults, inp, str(args.faults))]
    prog.say(f"diagnosing ({diagnosis.method})")
    res = diagnose_inputs(v, inps, diagnosis, faults, seed=args.seed, settle=settle)
    res.findings += notes
    prog.say("checking the model against the logs")
    pre = [f"{Path(m.source).name}: " if len(ms) > 1 else "" for m in ms]
    warnings = list(res.warnings) + [p + w for p, m, inp in zip(pre, ms, inps)
                for w in checks(v, inp, model_outputs(inp, v, v.effects), [m])]
    prog.close()
    files = {"vehicle_file": str(args.vehicle), "data_files": [str(d) for d in args.data],
             "mapping_files": [str(m) for m in args.mapping or []], "faults_file": args.faults,
             "diagnosis_file": args.diagnosis, "start": args.start, "end": args.end, "keep_held": bool(args.keep_held),
             "seed": int(args.seed), "settle": settle}
    s = diagnose_summary(res, files, data=data_doc(ms, inps), warnings=warnings)
    write_diagnose_outputs(res, s, args.out, force=args.force)
    print("\n".join(terminal_lines(s, args.out)))
    return 0
