"""``diagbench isolability SCENARIO.yaml``: which faults each residual sees and which it tells apart, before any run.

The structural analysis (:mod:`diagbench.diagnosis.isolability`) needs only
the scenario's faults; beside it, the minimal detectable bias of each sensor
per regime comes from a few fault-free runs of the scenario's vehicle and
diagnosis (:mod:`diagbench.studies.regimes`; ``--structure-only`` skips them).
"""
from __future__ import annotations

import json
import sys

from diagbench.core.errors import ConfigError

__all__ = ["add_parser", "command"]


def add_parser(subparsers):
    """Add the ``isolability`` sub-command to the ``diagbench`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The subparsers of the ``diagbench`` parser.

    Returns
    -------
    argparse.ArgumentParser
        The sub-command's parser (``func`` is :func:`command`).
    """
    p = subparsers.add_parser("isolability", help="which faults each residual can detect and which pairs it tells "
                                                  "apart, from the model's structure, beside the minimal detectable "
                                                  "fault per sensor and regime")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--out", help="also write isolability.json and isolability.md here (written whole or not at all)")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder diagbench wrote")
    p.add_argument("--json", action="store_true", help="print the JSON (as isolability.json) instead of the tables")
    p.add_argument("--ay", default=None,
                   help="lateral accelerations of the regimes, comma-separated, e.g. '0, 4, 8 m/s^2' "
                        "(default 0, 2, 4, 6, 8 m/s^2)")
    p.add_argument("--speed", default=None, help="speed of the regimes, e.g. '100 km/h' (default the scenario's)")
    p.add_argument("--structure-only", action="store_true",
                   help="only the structural analysis (no fault-free runs for the minimal detectable fault)")
    p.set_defaults(func=command)
    return p


def _ays(text):
    """The ``--ay`` list in SI (a unit after the last number applies to all; none: m/s^2)."""
    from diagbench.core.units import parse_quantity

    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise ConfigError(f"--ay: expected comma-separated lateral accelerations, e.g. '0, 4, 8 m/s^2', got {text!r}")
    last = parts[-1].split(None, 1)
    unit = last[1] if len(last) == 2 else "m/s^2"
    out = []
    for p in parts:
        v = parse_quantity(p if len(p.split()) > 1 else f"{p} {unit}", "acceleration", "--ay")
        if v < 0:
            raise ConfigError(f"--ay: expected values >= 0 (|a_y| of steady cornering), got {p!r}")
        out.append(v)
    return out


def command(args) -> int:
    """Run ``diagbench isolability``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of the sub-command.

    Returns
    -------
    int
        0.
    """
    from diagbench.core.units import parse_quantity
    from diagbench.diagnosis.isolability import isolability_analysis
    from diagbench.reporting.isolability import isolability_text, write_isolability_outputs
    from diagbench.simulation.scenario import load_scenario

    sc = load_scenario(args.scenario)
    ays = None if args.ay is None else _ays(args.ay)
    speed = None if args.speed is None else parse_quantity(args.speed, "speed", "--speed")
    if speed is not None and not speed > 0:
        raise ConfigError(f"--speed: expected a speed > 0, got {args.speed!r}")
    analysis = isolability_analysis([f.sensor for f in sc.faults])
    regimes = None
    if not args.structure_only:
        from diagbench.studies.regimes import DEFAULT_AYS, minimal_detectable_regimes

        regimes = minimal_detectable_regimes(sc, DEFAULT_AYS if ays is None else ays, speed=speed)
    if args.json:
        json.dump({"scenario": sc.name, **analysis, "minimal_detectable": regimes}, sys.stdout, indent=2)
        print()
    else:
        print(isolability_text(analysis, sc.name, regimes), end="")
    if args.out:
        write_isolability_outputs(analysis, sc.name, args.out, regimes, force=args.force)
        print(f"-> {args.out}/isolability.md", file=sys.stderr if args.json else sys.stdout)
    return 0
