"""How often one scenario's path through the code changes module, and how often it goes back.

A reader following one scenario through ``diagbench.simulate`` moves from file
to file; this script counts those moves.  It measures two traces:

1. ``simulate(scenario, n_runs=1)`` on ``--scenario`` (default
   ``fault_scenarios/paper_yaw_rate_fault.yaml``) made ``--duration`` (default
   2) seconds long, over the project's modules (names starting with
   ``diagbench``, ``vehicle_models``, ``observers``);
2. the design of the one observer bank that run uses (the ``make_bank`` call
   inside ``preflight(scenario)``, with the arguments ``preflight`` gives it),
   over the ``observers.*`` modules only.

A fault that would start at or after the end of the shortened run (the
default scenario's bias starts at 3 s) is moved to start at half the duration,
keeping its kind, sensor, magnitude and length (the scenario would otherwise be
refused); the output says so.

Before either trace, ``simulate(scenario, n_runs=1)`` runs once untraced so
that imports done on first use and caches filled on the first call are not
counted.  ``DIAGBENCH_KERNEL=numpy`` is set before diagbench is imported: the
numba-compiled plant loop would run the plant's Python functions as machine
code, out of sight of the tracer.

How a trace is taken: ``sys.setprofile`` sees every Python-level function call
and return (calls into C functions are ignored).  After each event the
*current module* is the module (``frame.f_globals["__name__"]``) of the
innermost frame on the call stack that belongs to a kept module: on a call,
the called function's frame or, if that is outside the project (numpy, scipy,
the standard library), the nearest project frame below it; on a return, the
nearest project frame the return goes back to.  Each time the current module
changes, the new one is appended to the trace; consecutive repeats are
therefore collapsed (a module calling its own functions, or calling numpy,
stays one step).

From the collapsed sequence of modules:

* **modules entered**: how many distinct modules it contains;
* **stays**: its length (each element is one uninterrupted stay in a module);
* **returns**: stays in a module that already appeared earlier in the
  sequence (the reader comes back to a file already left); every stay is
  either a module's first or a return, so this is always stays minus modules
  entered;
* **climbs**: steps from a module of a lower layer to a module of a higher
  layer, whether by a return (back up the call stack) or by a call; the table
  also says how many of them were calls (a lower layer calling a higher one,
  the layering inverted).

Layers, lowest first (``LAYERS``): ``diagbench.core`` < ``vehicle_models`` <
``observers`` < ``diagbench.measurements`` < ``diagbench.diagnosis`` <
``diagbench.simulation`` < ``diagbench.validation`` < ``diagbench.studies`` <
``diagbench.reporting`` < ``diagbench.cli`` < ``diagbench`` (the top-level
package ``__init__``, the public API).  A module gets the layer of the longest
of these names that is a dotted prefix of its name (``diagbench.diagnosis.methods``
-> ``diagbench.diagnosis``).  The layout before the packages by stage (commit
510ffb9) had top-level modules instead; ``OLD_MODULES`` maps them:
errors, schema, units, signals -> core; scenario, maneuvers, driver, sensors,
faults, batch -> simulation; diagnosis, residuals, robust, metrics,
detectability, validity, diagnose -> diagnosis; report, report_robust,
outputs, diagnose_report -> reporting; cli -> cli (``diagbench.validation.*``,
``diagbench.measurements.*``, ``diagbench.studies.*`` by prefix as above).  A
``diagbench.X`` module matched by neither falls to the top layer and is listed
as unmapped.  In the bank trace every module is in the ``observers`` layer, so
its climbs are 0 by construction.

Loops: with the plant loop in Python, every plant step walks the same cycle of
modules (integrate > actuators > lti > ... > plant > kernel.rhs > tyres ...),
so the figures above grow with ``--duration``.  The same four figures are
therefore also given for the sequence with its loops folded ("repeats
removed"): reading it left to right, whenever the last L stays (L <= 64)
repeat the L stays just before them, the repetition is dropped, so each loop
body is kept once (nested loops fold from the inside out).  Those figures do
not depend on the duration; they count the path a reader follows, each loop
read once.

The script works on both layouts: the entry points are imported from the new
module paths first (``diagbench.simulation.pipeline``,
``diagbench.diagnosis.methods``), then from the old ones (``diagbench.batch``,
``diagbench.diagnosis``).  Run it from the repository root of the tree to
measure, with that tree first on the path::

    PYTHONPATH=. python benchmarks/call_path.py [--scenario fault_scenarios/paper_yaw_rate_fault.yaml]
                                                [--duration 2] [--json out.json]
"""
from __future__ import annotations

import os

os.environ["DIAGBENCH_KERNEL"] = "numpy"  # before diagbench is imported: keep the plant loop in Python

import argparse  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

#: layers, lowest first; a module belongs to the longest of these that is a dotted prefix of its name
LAYERS = ["diagbench.core", "vehicle_models", "observers", "diagbench.measurements", "diagbench.diagnosis",
          "diagbench.simulation", "diagbench.validation", "diagbench.studies", "diagbench.reporting",
          "diagbench.cli", "diagbench"]

#: the layout before the packages by stage (510ffb9): top-level module diagbench.X -> its layer
OLD_MODULES = {
    **dict.fromkeys(["errors", "schema", "units", "signals"], "diagbench.core"),
    **dict.fromkeys(["scenario", "maneuvers", "driver", "sensors", "faults", "batch"], "diagbench.simulation"),
    **dict.fromkeys(["diagnosis", "residuals", "robust", "metrics", "detectability", "validity", "diagnose"],
                    "diagbench.diagnosis"),
    **dict.fromkeys(["report", "report_robust", "outputs", "diagnose_report"], "diagbench.reporting"),
    "cli": "diagbench.cli",
}

PROJECT = ("diagbench", "vehicle_models", "observers")


def _under(module: str, prefix: str) -> bool:
    """Whether ``module`` is ``prefix`` or inside it (dotted prefix)."""
    return module == prefix or module.startswith(prefix + ".")


def in_project(module: str) -> bool:
    return any(_under(module, p) for p in PROJECT)


def in_observers(module: str) -> bool:
    return _under(module, "observers")


def layer_of(module: str) -> tuple[str, bool]:
    """The layer of ``module`` and whether it was mapped (False: a ``diagbench.X`` matched by no rule)."""
    best = max((p for p in LAYERS if p != "diagbench" and _under(module, p)), key=len, default=None)
    if best is not None:
        return best, True
    parts = module.split(".")
    if parts[0] == "diagbench" and len(parts) > 1 and parts[1] in OLD_MODULES:
        return OLD_MODULES[parts[1]], True
    if module == "diagbench":
        return "diagbench", True
    return "diagbench", False


def trace(fn, keep) -> tuple[list, list, int]:
    """Call ``fn()`` under ``sys.setprofile``; the collapsed sequence of current modules (see the docstring).

    Returns the sequence, for each of its steps whether it was a ``"call"`` or a
    ``"return"``, and the number of Python call events seen.
    """
    seq: list = []
    how: list = []
    last = [None]
    calls = [0]

    def nearest(frame):
        while frame is not None:
            m = frame.f_globals.get("__name__")
            if m is not None and keep(m):
                return m
            frame = frame.f_back
        return None

    def profiler(frame, event, arg):
        if event == "call":
            calls[0] += 1
            m = nearest(frame)
        elif event == "return":
            m = nearest(frame.f_back)
        else:  # c_call, c_return, c_exception: C functions are not followed
            return
        if m is not None and m != last[0]:
            seq.append(m)
            how.append(event)
            last[0] = m

    sys.setprofile(profiler)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return seq, how, calls[0]


def without_repeats(seq: list, longest: int = 64) -> list:
    """``seq`` with immediately repeated blocks of up to ``longest`` stays kept once (loop iterations folded)."""
    out: list = []
    for m in seq:
        out.append(m)
        n = len(out)
        for L in range(2, min(longest, n // 2) + 1):  # L = 1 cannot repeat: the sequence has no consecutive repeats
            if out[n - 1 - L] == m and out[n - L:] == out[n - 2 * L:n - L]:
                del out[n - L:]
                break
    return out


def shortened(scenario, duration: float):
    """``scenario`` made ``duration`` seconds long; faults starting at or after the end moved to half of it.

    Returns the scenario and a list of notes on the faults moved.
    """
    moved, faults = [], []
    for f in scenario.faults:
        d = dict(f.to_dict())
        if d["start"] >= duration:
            start = duration / 2
            if d.get("end") is not None:
                end = start + (d["end"] - d["start"])
                d["end"] = end if end < duration else None
            moved.append(f"{d['kind']} fault on {d['sensor']} moved from {d['start']:g} s to {start:g} s")
            d["start"] = start
        faults.append({k: v for k, v in d.items() if v is not None})
    if moved:
        return scenario.replace(duration=f"{duration:g} s", faults=faults), moved
    return scenario.replace(duration=f"{duration:g} s"), moved


def figures(seq: list, how: list | None = None) -> dict:
    """Modules entered, stays, returns to a module already left, climbs of a collapsed sequence.

    With ``how`` (call or return for each step), also the climbs made by a call
    (a lower layer calling a higher one) rather than by a return.
    """
    layer = {m: LAYERS.index(layer_of(m)[0]) for m in set(seq)}
    seen, returns = set(), 0
    for m in seq:
        returns += m in seen
        seen.add(m)
    climbs = sum(layer[b] > layer[a] for a, b in zip(seq, seq[1:]))
    out = {"modules_entered": len(set(seq)), "stays": len(seq), "returns": returns, "climbs": climbs}
    if how is not None:
        out["climbs_by_call"] = sum(layer[b] > layer[a] and h == "call" for a, b, h in zip(seq, seq[1:], how[1:]))
    return out


def _import_first(*names):
    """The first of the modules ``names`` that imports (new layout first, then the old one)."""
    errors = []
    for name in names:
        try:
            return importlib.import_module(name)
        except ImportError as e:
            errors.append(f"{name}: {e}")
    raise ImportError("none of the entry points imports: " + "; ".join(errors))


def bank_call(scenario, pipeline, methods):
    """A function that runs ``preflight(scenario)`` and traces only its ``make_bank`` call, over observers.*.

    ``preflight`` imports ``make_bank`` from its module when it runs, so the
    module's attribute is replaced for that one call by a wrapper that traces
    the original with the arguments ``preflight`` passes.
    """
    original = methods.make_bank
    got = {}

    def traced_make_bank(*args, **kwargs):
        out = {}
        got["seq"], got["how"], got["calls"] = trace(lambda: out.setdefault("bank", original(*args, **kwargs)), in_observers)
        got["bank"] = out["bank"]
        got["speed_range"] = args[2] if len(args) > 2 else kwargs.get("speed_range")
        return out["bank"]

    def run():
        patched = [m for m in (methods, pipeline) if getattr(m, "make_bank", None) is original]
        for m in patched:
            m.make_bank = traced_make_bank
        try:
            pipeline.preflight(scenario)
        finally:
            for m in patched:
                m.make_bank = original
        if "seq" not in got:
            raise RuntimeError(f"{pipeline.__name__}.preflight did not call {methods.__name__}.make_bank")
        return got

    return run


def short(module: str) -> str:
    return module[len("observers."):] if module.startswith("observers.") else module


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fault_scenarios/paper_yaw_rate_fault.yaml")
    ap.add_argument("--duration", type=float, default=2.0, help="seconds of the scenario to simulate")
    ap.add_argument("--json", type=Path, default=None, help="write the figures and both sequences here")
    args = ap.parse_args(argv)

    import diagbench

    pipeline = _import_first("diagbench.simulation.pipeline", "diagbench.batch")
    methods = _import_first("diagbench.diagnosis.methods", "diagbench.diagnosis")
    try:
        from vehicle_models.kernel.loop import available as compiled_kernel
    except ImportError:
        from vehicle_models.kernel import available as compiled_kernel

    sc, moved = shortened(diagbench.load_scenario(args.scenario), args.duration)
    simulate = pipeline.simulate
    simulate(sc, n_runs=1)  # warm-up: imports on first use, caches

    sim_seq, sim_how, sim_calls = trace(lambda: simulate(sc, n_runs=1), in_project)
    bank = bank_call(sc, pipeline, methods)()
    bank_seq = bank["seq"]

    sim_folded, bank_folded = without_repeats(sim_seq), without_repeats(bank_seq)
    rows = [("simulate (project modules)", figures(sim_seq, sim_how), sim_calls),
            ("  repeats removed", figures(sim_folded), None),
            ("observer bank design (observers.* only)", figures(bank_seq, bank["how"]), bank["calls"]),
            ("  repeats removed", figures(bank_folded), None)]
    layers = {m: layer_of(m) for m in sorted(set(sim_seq))}
    unmapped = [m for m, (_, ok) in layers.items() if not ok]
    speed_range = [float(v) for v in bank["speed_range"]] if bank["speed_range"] is not None else None

    def chain(seq, layered=False):
        return " > ".join(f"{m}[{LAYERS.index(layers[m][0])}]" if layered else short(m) for m in seq)

    print(f"diagbench from {Path(diagbench.__file__).resolve().parent}; entry points "
          f"{pipeline.__name__}.simulate / .preflight, {methods.__name__}.make_bank")
    print(f"scenario {args.scenario}, duration {args.duration:g} s, n_runs=1, after one untraced warm-up run; "
          f"DIAGBENCH_KERNEL=numpy (compiled plant loop in use: {'yes' if compiled_kernel() else 'no'}), "
          f"so the plant loop's Python calls are traced")
    for note in moved:
        print(f"the {note} (it would start after the end of the run)")
    print(f"bank: {type(bank['bank']).__name__} over {speed_range} m/s")
    print()
    head = (f"{'trace':<42} {'modules entered':>15} {'stays':>7} {'climbs':>7} {'(by call)':>9} {'returns':>8} "
            f"{'calls':>8}")
    print(head)
    print("-" * len(head))
    for name, fig, calls in rows:
        print(f"{name:<42} {fig['modules_entered']:>15} {fig['stays']:>7} {fig['climbs']:>7} "
              f"{fig.get('climbs_by_call', ''):>9} {fig['returns']:>8} {'' if calls is None else calls:>8}")
    print()
    print("stays: length of the collapsed module sequence; returns: stays in a module already left; climbs: steps "
          "to a higher layer (by call: of them, a call rather than a return); calls: Python call events traced; "
          "repeats removed: loop iterations kept once")
    print()
    print(f"bank sequence ({len(bank_seq)} stays): {chain(bank_seq)}")
    print()
    print(f"bank sequence, repeats removed ({len(bank_folded)} stays): {chain(bank_folded)}")
    print()
    if len(sim_seq) <= 300:
        print(f"simulate sequence (layer index in brackets, 0 = diagbench.core): {chain(sim_seq, True)}")
    else:
        print(f"simulate sequence: {len(sim_seq)} stays, not printed (in the --json output)")
    print()
    print(f"simulate sequence, repeats removed ({len(sim_folded)} stays; layer index in brackets, "
          f"0 = diagbench.core): {chain(sim_folded, True)}")
    if unmapped:
        print(f"\nunmapped modules (counted in the top layer): {', '.join(unmapped)}")

    if args.json:
        def entry(fig, calls, seq, how, folded):
            return {**fig, "calls": calls, "repeats_removed": {**figures(folded), "sequence": folded},
                    "sequence": seq, "step_events": how}

        out = {
            "scenario": args.scenario, "duration_s": args.duration, "n_runs": 1, "kernel": "numpy",
            "faults_moved": moved,
            "diagbench_path": str(Path(diagbench.__file__).resolve().parent),
            "entry_points": {"simulate": f"{pipeline.__name__}.simulate", "preflight": f"{pipeline.__name__}.preflight",
                             "make_bank": f"{methods.__name__}.make_bank"},
            "layers": LAYERS,
            "simulate": {**entry(rows[0][1], sim_calls, sim_seq, sim_how, sim_folded),
                         "module_layers": {m: layers[m][0] for m in layers}, "unmapped": unmapped},
            "bank": {**entry(rows[2][1], bank["calls"], bank_seq, bank["how"], bank_folded),
                     "type": type(bank["bank"]).__name__, "speed_range": speed_range},
        }
        args.json.write_text(json.dumps(out, indent=1) + "\n")
        print(f"\nwrote {args.json}")
    return 0

if __name__ == "__main__":
    sys.exit(main())
