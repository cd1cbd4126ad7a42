"""Command line: ``diagbench run SCENARIO.yaml --out DIR`` and friends.

User mistakes (bad files, keys, units, values) print one line ``diagbench:
error: ...`` and exit with code 2; a completed run exits 0 whether or not it
found faults.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys

from pathlib import Path

from diagbench.core.errors import ArgumentError, DiagbenchError

__all__ = ["main", "build_parser", "OPTIONS"]

#: library argument -> the CLI option that feeds it (for :class:`~diagbench.core.errors.ArgumentError`)
OPTIONS = {"names": "--params", "tolerance": "--tolerance", "steps": "--steps", "candidates": "--candidates",
           "start": "--start", "end": "--end", "out": "--out"}


def _cmd_run(args) -> int:
    from diagbench.reporting.figure_worker import draw_figures, start_workers, workers_wanted
    from diagbench.reporting.run import write_run_outputs
    from diagbench.simulation.scenario import load_scenario
    from diagbench.simulation.pipeline import simulate

    # DIAGBENCH_FIGURE_WORKERS: forked before the simulation (and numba's threads), they import matplotlib
    # meanwhile, then draw (off by default: no faster on a busy 2-core machine)
    workers = start_workers(workers_wanted())
    try:
        sc = load_scenario(args.scenario)
        result = simulate(sc, n_runs=1, with_linear=True)
        pngs = draw_figures(workers, result) if workers else None  # None: drawn by write_run_outputs
        s = write_run_outputs(result, args.out, force=args.force, pngs=pngs)
    finally:
        for w in workers:
            w.close()
    delay = "-" if s["detection_delay"] is None else f"{s['detection_delay']:.3f} s"
    first = s["first_alarm_time"]
    alarms = "no alarm" if first is None else f"{len(s['alarms'])} alarm(s), first at {first:.2f} s"
    print(f"{sc.name}: {alarms}, detection delay {delay}, "
          f"isolated {s['isolated_sensor'] or '-'}, false alarm {s['false_alarm']}, peak |a_y| "
          f"{s['max_lateral_accel']:.2f} m/s^2 -> {args.out}/report.md")
    return 0


#: ``check`` of a study designs the observers of at most this many of its designs (each takes ~0.3 s)
CHECK_DESIGNS = 20


def _is_study_file(path) -> bool:
    from diagbench.simulation.scenario import is_study_mapping
    from diagbench.core.schema import load_yaml

    try:
        return is_study_mapping(load_yaml(Path(path), "scenario file"))
    except DiagbenchError:
        return False  # reported by the scenario loader


def _check_study(args) -> int:
    """``check`` of a study file: what ``sweep`` checks before it simulates, and the observers of its designs."""
    from diagbench.simulation.pipeline import preflight
    from diagbench.studies import load_study

    study = load_study(args.scenario)
    designs = list(study.check().values())  # every run expanded, every design, fault and plant vehicle built
    if study.on_logs:  # one observer bank over the logs' speeds
        from diagbench.studies.logruns import log_bank

        log_bank(study, study.base.diagnosis)
        lo, hi = study.base.speed_range
        print(f"{args.scenario}: ok (study {study.name} on logs: {study.runs} runs, {study.base.describe()}; "
              f"method {study.base.diagnosis.method}; observers designed for {lo * 3.6:.0f}-{hi * 3.6:.0f} km/h)")
        return 0
    banks = [preflight(sc) for sc in designs[:CHECK_DESIGNS]]
    lo, hi = min(b.speed_range[0] for b in banks), max(b.speed_range[1] for b in banks)
    checked = "" if len(designs) <= CHECK_DESIGNS else f" (observers of the first {CHECK_DESIGNS} designed)"
    print(f"{args.scenario}: ok (study {study.name}: {study.runs} runs, {len(designs)} design(s){checked}; "
          f"base scenario {study.base.source}; method {study.base.diagnosis.method}; observers designed for "
          f"{lo * 3.6:.0f}-{hi * 3.6:.0f} km/h)")
    return 0


def _cmd_check(args) -> int:
    from diagbench.simulation.pipeline import preflight
    from diagbench.simulation.scenario import load_scenario

    from observers.bank import ObserverBank

    from diagbench.simulation.pipeline import noise_warnings

    if _is_study_file(args.scenario):  # checked as `sweep` would check it, without simulating
        return _check_study(args)
    sc = load_scenario(args.scenario)
    bank = preflight(sc)  # everything `run` checks, observers over the speeds the manoeuvre reaches included
    lo, hi = bank.speed_range
    if isinstance(bank, ObserverBank):  # the paper's fixed thresholds against the predicted residual noise
        for w in noise_warnings(sc, bank):
            print(f"warning: {w}", file=sys.stderr)
    print(f"{args.scenario}: ok ({sc.maneuver.kind}, vehicle {sc.vehicle.name}, {len(sc.faults)} fault(s); "
          f"method {sc.diagnosis.method}; observers designed for {lo * 3.6:.0f}-{hi * 3.6:.0f} km/h)")
    return 0


def _study_inputs(study) -> list:
    """The study file, its base scenario and the base scenario's vehicle (when they resolve)."""
    from diagbench.core.schema import load_yaml

    out = [study]
    try:
        ref = load_yaml(Path(study), "study file").get("scenario")
        base = Path(study).parent / str(ref)
        if base.is_file():
            out.append(base)
            from vehicle_models.params import resolve_vehicle_path

            out.append(resolve_vehicle_path(str(load_yaml(base, "scenario file").get("vehicle")), base.parent))
    except (DiagbenchError, AttributeError, TypeError):
        pass  # reported by the command itself
    return out


def _inputs(args) -> list:
    """Every file a command reads (an output folder must never hold one)."""
    from vehicle_models.params import resolve_vehicle_path

    out = [getattr(args, "scenario", None), *(getattr(args, "data", None) or []),
           *(getattr(args, "mapping", None) or []), getattr(args, "faults", None), getattr(args, "diagnosis", None)]
    if getattr(args, "study", None):
        out += _study_inputs(args.study)
    for key in ("vehicle", "baseline"):
        ref = getattr(args, key, None)
        if ref:
            try:
                out.append(resolve_vehicle_path(str(ref)))
            except DiagbenchError:
                pass  # reported by the command itself
    if getattr(args, "scenario", None):
        try:
            from diagbench.core.schema import load_yaml

            ref = load_yaml(Path(args.scenario), "scenario file").get("vehicle")
            out.append(resolve_vehicle_path(str(ref), Path(args.scenario).parent))
        except (DiagbenchError, AttributeError, TypeError):
            pass
    return [p for p in out if p]


def _sweep(args):
    """Load the study and run (or resume) its sweep with a progress bar.

    Returns (study, summary, seconds), or None after Ctrl-C (the finished batches are kept).
    """
    import time

    from diagbench.core.errors import ConfigError
    from diagbench.studies import load_study
    from diagbench.cli.progress import Progress
    from diagbench.studies.runner import run_sweep

    study = load_study(args.study, runs=args.runs)
    if args.scheduler is not None and args.workers is not None:
        raise ConfigError("--workers and --scheduler: give one of them (the cluster's workers run the batches)")
    workers = 1 if args.scheduler is not None else ("auto" if args.workers is None else args.workers)
    bar = Progress(study.runs)
    t0 = time.monotonic()
    try:
        summary = run_sweep(study, args.out, force=args.force, batch_size=args.batch_size, progress=bar,
                            workers=workers, scheduler=args.scheduler)
    except KeyboardInterrupt:
        bar.close()
        from diagbench.studies import load_sweep

        try:  # what is on disk: a batch may have finished after the bar counted
            done = len(load_sweep(args.out).rows)
        except (DiagbenchError, OSError, ValueError, KeyError):
            done = bar.done
        print(f"diagbench: interrupted after {done} of {study.runs} runs (kept in {args.out}); run the same "
              "command again to continue", file=sys.stderr)
        return None
    bar.close()
    return study, summary, time.monotonic() - t0


def _cmd_sweep(args) -> int:
    done = _sweep(args)
    if done is None:
        return 130
    study, s, dt = done
    rate = f", {s['simulated'] / dt:.0f} runs/s" if s["simulated"] and dt > 0 else ""
    print(f"{study.name}: {s['runs']} runs ({s['simulated']} simulated{rate}): {s['fault_free_runs']} fault-free, "
          f"{s['false_alarm_runs']} with a false alarm; {s['faulty_runs']} faulty, {s['detected_runs']} detected, "
          f"{s['isolated_correctly']} isolated correctly -> {args.out}/results.csv")
    return 0


def _tune_option(text, dimension, option):
    from diagbench.core.errors import ConfigError
    from diagbench.core.units import parse_quantity

    if text is None:
        return None
    v = parse_quantity(text, dimension, option)
    if not v > 0:
        raise ConfigError(f"{option}: must be > 0, got {text!r}")
    return v


def _cmd_tune(args) -> int:
    from diagbench.core.errors import ConfigError
    from diagbench.reporting.study import write_tune_outputs
    from diagbench.studies.runner import load_sweep
    from diagbench.studies.tune import tune

    opts = {"false_alarm_rate": _tune_option(args.false_alarm_rate, "frequency", "--false-alarm-rate"),
            "detect_within": _tune_option(args.detect_within, "time", "--detect-within"),
            "confidence": _tune_option(args.confidence, "dimensionless", "--confidence"),
            "detection_probability": _tune_option(args.detection_probability, "dimensionless",
                                                  "--detection-probability")}
    for key in ("confidence", "detection_probability"):
        if opts[key] is not None and not opts[key] < 1:
            raise ConfigError(f"--{key.replace('_', '-')}: expected a value below 1 (e.g. 0.95 or '95 %')")
    from diagbench.studies import load_study
    from diagbench.studies.tune import check_tunable

    first = load_study(args.study, runs=args.runs)
    check_tunable(first)  # before any run is simulated
    if args.cross_validate and not (first.on_logs and len(first.base.paths) >= 2):
        raise ConfigError(f"--cross-validate: {args.study} is not a study on two logs or more (base: logs)")
    done = _sweep(args)
    if done is None:
        return 130
    study = done[0]
    data = load_sweep(args.out, study.runs)
    r = tune(data, study, **opts)
    if study.on_logs and len(study.base.paths) >= 2:  # always on logs: leave-one-log-out
        from diagbench.studies.crossval import cross_validate

        r["cross_validation"] = cross_validate(data, study, **opts)
    write_tune_outputs(r, args.out)
    _print_tune(study, r, args.out)
    return 0


def _print_tune(study, r, out) -> None:
    thr = ", ".join(f"{k} {v['value']:g} {v['unit']}" for k, v in r["recommended"].items())
    sysr, t = r["system"], r["target"]
    what = "fault-free windows of the logs" if study.on_logs else "fault-free runs"
    verdict = "demonstrated" if r["demonstrated"] else f"not demonstrated: {r['runs_needed']} {what} needed"
    print(f"{study.name}: thresholds {thr}: {sysr['false_alarm_runs']} false alarm(s) in {r['fault_free_runs']} "
          f"{what} ({r['fault_free_hours'] * 60:.3g} min; upper bound {sysr['upper_bound_per_hour']:.3g} /h, target "
          f"{t['false_alarm_rate_per_hour']:g} /h: {verdict}) -> {out}/report.md" if study.on_logs else
          f"{study.name}: thresholds {thr}: {sysr['false_alarm_runs']} false alarm(s) in {r['fault_free_runs']} "
          f"fault-free runs (upper bound {sysr['upper_bound_per_hour']:.3g} /h, target "
          f"{t['false_alarm_rate_per_hour']:g} /h: {verdict}) -> {out}/report.md")
    cv = r.get("cross_validation")
    if cv:
        pl = cv["pooled"]
        print(f"cross-validated over {len(cv['folds'])} logs (leave one out): the bound holds on "
              f"{sum(f['holds'] for f in cv['folds'])} of {len(cv['folds'])} held-back logs; pooled "
              f"{pl['false_alarm_windows']} false alarm(s) in {pl['hours'] * 60:.3g} min of held-back driving, "
              f"{pl['rate_per_hour']:.3g} /h (bound {pl['bound_per_hour']:.3g} /h)")


def _cmd_vehicles(args) -> int:
    from vehicle_models.params import load_vehicle, shipped_vehicles

    for name, path in shipped_vehicles().items():
        v = load_vehicle(path)
        print(f"{name:10s} {v.mass:7.0f} kg  L={v.wheelbase:.2f} m  K={math.degrees(v.understeer_gradient):.3f} "
              f"deg/(m/s^2)  {path}")
    return 0


_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`~?([^`]+)`")


def _plain(text: str) -> str:
    """``text`` with its reST markup removed, for ``--help``.

    Roles such as ``:func:`~pkg.mod.name``` become ``name`` (the full path
    without ``~``), literals in double backquotes lose their backquotes.

    Parameters
    ----------
    text : str

    Returns
    -------
    str
    """
    def role(m):
        target = m.group(1)
        return target.rsplit(".", 1)[-1] if m.group(0).split("`", 1)[1].startswith("~") else target

    text = _ROLE.sub(role, text)
    return text.replace("``", "")


#: the sub-commands defined here: for these, :func:`main` does not import the other commands' modules
_CORE_COMMANDS = ("run", "check", "vehicles", "sweep", "tune")


def build_parser() -> argparse.ArgumentParser:
    """The ``diagbench`` argument parser.

    Sub-commands ``run``, ``check``, ``vehicles``, ``sweep`` and ``tune``, plus ``diagnose``
    (:mod:`diagbench.cli.diagnose`), ``isolability`` (:mod:`diagbench.cli.isolability`) and ``compare``, ``fit`` and ``explain`` from
    :mod:`diagbench.cli.validation` when that package imports.  Each
    sub-command sets ``func``, the handler :func:`main` calls.

    Returns
    -------
    argparse.ArgumentParser
    """
    return _build_parser(extras=True)


def _build_parser(extras: bool) -> argparse.ArgumentParser:
    """The parser with the sub-commands defined here, and with ``extras`` the others too.

    The other sub-commands' modules (``diagnose``, ``validation``) take about a
    second to import (scipy.stats and more), so a core command does not load them.

    Parameters
    ----------
    extras : bool
        Add ``diagnose``, ``compare``, ``fit`` and ``explain``.

    Returns
    -------
    argparse.ArgumentParser
    """
    p = argparse.ArgumentParser(prog="diagbench", description=_plain(__doc__.splitlines()[0]))
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scenario and write summary.json, report.md, figures and signals.csv")
    r.add_argument("scenario", help="scenario YAML file")
    r.add_argument("--out", required=True, help="output folder (written whole or not at all)")
    r.add_argument("--force", action="store_true",
                   help="replace an existing --out folder whole (only one diagbench wrote: it holds .diagbench-output)")
    r.set_defaults(func=_cmd_run)
    c = sub.add_parser("check", help="validate a scenario or study file without running it")
    c.add_argument("scenario", help="scenario YAML file, or a study file (checked as sweep and tune would)")
    c.set_defaults(func=_cmd_check)
    v = sub.add_parser("vehicles", help="list the shipped vehicles")
    v.set_defaults(func=_cmd_vehicles)
    for name, func, text in (
            ("sweep", _cmd_sweep, "run a study's runs in batches into DIR/results.csv (resumable)"),
            ("tune", _cmd_tune, "sweep a study, then recommend thresholds and write tune.json, "
                                "thresholds.yaml and report.md")):
        w = sub.add_parser(name, help=text)
        w.add_argument("study", help="study YAML file (a base scenario or fault-free logs, plus axes)")
        w.add_argument("--out", required=True,
                       help="sweep folder: new, or one holding this study's sweep (it is continued)")
        w.add_argument("--runs", type=int, default=None, help="number of runs (overrides the study's runs)")
        w.add_argument("--batch-size", type=int, default=None,
                       help="runs simulated at once (default the study's batch_size; results do not depend on it)")
        w.add_argument("--force", action="store_true",
                       help="start again in a folder that holds something else (only one diagbench wrote)")
        w.add_argument("--workers", default=None, metavar="N",
                       help="local worker processes (default auto: one per core, one process for a small sweep; "
                            "1 = in this process; results do not depend on it)")
        w.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run the batches on a dask.distributed scheduler, e.g. tcp://host:8786 "
                            '(pip install "diagbench[dask]")')
        if name == "tune":
            w.add_argument("--false-alarm-rate", default=None,
                           help="target false alarms per time of fault-free driving, e.g. '0.1 /h'")
            w.add_argument("--detect-within", default=None, help="detection deadline after a fault start, e.g. '100 ms'")
            w.add_argument("--confidence", default=None, help="confidence level, e.g. 0.95")
            w.add_argument("--detection-probability", default=None,
                           help="detection probability of the minimal detectable fault, e.g. 0.95")
            w.add_argument("--cross-validate", action="store_true",
                           help="leave-one-log-out cross-validation of a study on logs (done anyway with 2+ logs; "
                                "this flag refuses a study that has no logs to cross-validate)")
        w.set_defaults(func=func)
    if not extras:
        return p
    from diagbench.cli.diagnose import add_parser as add_diagnose

    add_diagnose(sub)
    from diagbench.cli.isolability import add_parser as add_isolability

    add_isolability(sub)
    try:
        from diagbench.cli.validation import add_commands  # model vs. measurement (fit / compare / explain)
    except ImportError:
        pass
    else:
        add_commands(sub)
    return p


#: BLAS thread pools limited to one thread by the CLI (unless the user set them)
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


def _one_blas_thread() -> None:
    """One BLAS thread for this process, set before numpy is imported (a user's setting is kept).

    diagbench's matrices are tiny (at most 10 x 10: ZOH discretisation,
    pole placement); OpenBLAS still wakes its thread pool for them, and the
    idle worker spinning on the other core cost about 0.09 CPU-s of a
    0.15 s ten-second run.  The sweep's worker processes are limited the same way.
    """
    if "numpy" in sys.modules:  # too late to take effect (an embedding program); leave it alone
        return
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def main(argv=None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``None`` (default) reads
        ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit code: 0 for a completed command (whether or not faults were
        found), 2 for a user error (:class:`~diagbench.core.errors.DiagbenchError`
        or :class:`OSError`), printed as one line ``diagbench: error: ...`` on
        stderr; an :class:`~diagbench.core.errors.ArgumentError` names the CLI
        option (:data:`OPTIONS`) instead of the library argument; 130 after
        Ctrl-C (``diagbench: interrupted; nothing written``).  ``--out`` is
        validated before any work (:func:`~diagbench.reporting.outputs_check.check_output`) and
        claimed for this process until the command ends
        (:class:`~diagbench.reporting.outputs_claim.claim_output`).

    Raises
    ------
    SystemExit
        From :mod:`argparse`: ``--help`` (code 0) or a bad command line
        (code 2).
    """
    if argv is None:
        argv = sys.argv[1:]
    _one_blas_thread()
    # the command is the first argument (the main parser has no option but --help): a core command's
    # parse never needs the other sub-commands, whose modules are slow to import
    parser = _build_parser(extras=False) if argv and argv[0] in _CORE_COMMANDS else build_parser()
    args = parser.parse_args(argv)
    claim = None
    try:
        if getattr(args, "out", None) is not None:  # validated and claimed before any work (isolability's is optional)
            from diagbench.reporting.outputs_check import check_output
            from diagbench.reporting.outputs_claim import claim_output
            from diagbench.reporting.outputs_marker import set_command

            set_command(argv)
            # a sweep folder may already hold the same study's sweep (it is continued): run_sweep decides
            check = dict(inputs=_inputs(args), force=getattr(args, "force", False),
                         resumable=args.command in ("sweep", "tune"))
            check_output(args.out, **check)
            claim = claim_output(args.out).acquire()  # a second process writing the same --out is refused
            check_output(args.out, **check)  # as the folder is now that it is ours
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("diagbench: interrupted; nothing written", file=sys.stderr)
        return 130
    except DiagbenchError as err:
        text = err.as_option(OPTIONS) if isinstance(err, ArgumentError) else str(err)
        msg = " ".join(text.split())
        print(f"diagbench: error: {msg}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"diagbench: error: {err.filename or ''}: {err.strerror}", file=sys.stderr)
        return 2
    finally:
        if claim is not None:
            claim.release()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
