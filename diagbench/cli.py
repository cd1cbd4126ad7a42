"""Command line: ``diagbench run SCENARIO.yaml --out DIR`` and friends.

User mistakes (bad files, keys, units, values) print one line ``diagbench:
error: ...`` and exit with code 2; a completed run exits 0 whether or not it
found faults.
"""
from __future__ import annotations

import argparse
import re
import sys

from pathlib import Path

from .errors import ArgumentError, DiagbenchError

__all__ = ["main", "build_parser", "OPTIONS"]

#: library argument -> the CLI option that feeds it (for :class:`~diagbench.errors.ArgumentError`)
OPTIONS = {"names": "--params", "tolerance": "--tolerance", "steps": "--steps", "candidates": "--candidates",
           "start": "--start", "end": "--end", "out": "--out"}


def _cmd_run(args) -> int:
    from .report import write_run_outputs
    from .scenario import load_scenario
    from .batch import simulate

    sc = load_scenario(args.scenario)
    result = simulate(sc, n_runs=1, with_linear=True)
    s = write_run_outputs(result, args.out, force=args.force)
    delay = "-" if s["detection_delay"] is None else f"{s['detection_delay']:.3f} s"
    first = s["first_alarm_time"]
    alarms = "no alarm" if first is None else f"{len(s['alarms'])} alarm(s), first at {first:.2f} s"
    print(f"{sc.name}: {alarms}, detection delay {delay}, "
          f"isolated {s['isolated_sensor'] or '-'}, false alarm {s['false_alarm']}, peak |a_y| "
          f"{s['max_lateral_accel']:.2f} m/s^2 -> {args.out}/report.md")
    return 0


def _cmd_check(args) -> int:
    from .batch import preflight
    from .scenario import load_scenario

    sc = load_scenario(args.scenario)
    bank = preflight(sc)  # everything `run` checks, observers over the speeds the manoeuvre reaches included
    lo, hi = bank.speed_range
    print(f"{args.scenario}: ok ({sc.maneuver.kind}, vehicle {sc.vehicle.name}, {len(sc.faults)} fault(s); "
          f"observers designed for {lo * 3.6:.0f}-{hi * 3.6:.0f} km/h)")
    return 0


def _inputs(args) -> list:
    """Every file a command reads (an output folder must never hold one)."""
    from vehicle_models.params import resolve_vehicle_path

    out = [getattr(args, "scenario", None), *(getattr(args, "data", None) or []),
           *(getattr(args, "mapping", None) or [])]
    for key in ("vehicle", "baseline"):
        ref = getattr(args, key, None)
        if ref:
            try:
                out.append(resolve_vehicle_path(str(ref)))
            except DiagbenchError:
                pass  # reported by the command itself
    if getattr(args, "scenario", None):
        try:
            from .schema import load_yaml

            ref = load_yaml(Path(args.scenario), "scenario file").get("vehicle")
            out.append(resolve_vehicle_path(str(ref), Path(args.scenario).parent))
        except (DiagbenchError, AttributeError, TypeError):
            pass
    return [p for p in out if p]


def _cmd_vehicles(args) -> int:
    from vehicle_models.params import load_vehicle, shipped_vehicles

    for name, path in shipped_vehicles().items():
        v = load_vehicle(path)
        print(f"{name:10s} {v.mass:7.0f} kg  L={v.wheelbase:.2f} m  K={v.understeer_gradient * 180 / 3.14159265:.3f} "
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


def build_parser() -> argparse.ArgumentParser:
    """The ``diagbench`` argument parser.

    Sub-commands ``run``, ``check`` and ``vehicles``, plus ``compare``, ``fit``
    and ``explain`` from :mod:`diagbench.validation.cli` when that package
    imports.  Each sub-command sets ``func``, the handler :func:`main` calls.

    Returns
    -------
    argparse.ArgumentParser
    """
    p = argparse.ArgumentParser(prog="diagbench", description=_plain(__doc__.splitlines()[0]))
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scenario and write summary.json, report.md, figures and signals.csv")
    r.add_argument("scenario", help="scenario YAML file")
    r.add_argument("--out", required=True, help="output folder (written whole or not at all)")
    r.add_argument("--force", action="store_true", help="replace an existing non-empty --out folder whole")
    r.set_defaults(func=_cmd_run)
    c = sub.add_parser("check", help="validate a scenario file without running it")
    c.add_argument("scenario")
    c.set_defaults(func=_cmd_check)
    v = sub.add_parser("vehicles", help="list the shipped vehicles")
    v.set_defaults(func=_cmd_vehicles)
    try:
        from .validation.cli import add_commands  # model vs. measurement (fit / compare / explain)
    except ImportError:
        pass
    else:
        add_commands(sub)
    return p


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
        found), 2 for a user error (:class:`~diagbench.errors.DiagbenchError`
        or :class:`OSError`), printed as one line ``diagbench: error: ...`` on
        stderr; an :class:`~diagbench.errors.ArgumentError` names the CLI
        option (:data:`OPTIONS`) instead of the library argument; 130 after
        Ctrl-C (``diagbench: interrupted; nothing written``).  ``--out`` is
        validated before any work (:func:`~diagbench.report.check_output`).

    Raises
    ------
    SystemExit
        From :mod:`argparse`: ``--help`` (code 0) or a bad command line
        (code 2).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if hasattr(args, "out"):  # validated before any work
            from .report import check_output

            check_output(args.out, _inputs(args), force=getattr(args, "force", False))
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
