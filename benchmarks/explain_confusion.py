"""The confusion matrix of ``explain`` on logs from an independent vehicle simulator.

Every catalogue effect and "none" is hidden in logs of the reference car of
``tests/refsim`` (a two-track model with four tanh tyres, load transfer and its
own sensor chain, integrated by ``scipy.integrate.solve_ivp``; it imports
nothing of this project), started every way a real log starts (a steer step at
t = 0, mid-manoeuvre, in a steady turn, fading in from rest, braking), under
four excitations (random steer, sine sweep, steps, sine with dwell), two noise
levels and several seeds.  Each log is written as a CSV and explained with the
car's linear-equivalent vehicle file (``tests/refsim`` writes it from the
car's own parameters), through the public API, one step.

Per effect: the share of logs where it is named first, the wrong verdicts,
and the parameter error; for "none": the share given no verdict.  Targets
(issue 15): "none" gets no verdict in >= 97 % of logs; each effect is named
first in >= 90 %; its parameters within 15 % (or 1 % of the search range for a
parameter whose true value is 0).

    python benchmarks/explain_confusion.py                 # the full matrix (slow: hours of CPU)
    python benchmarks/explain_confusion.py --quick         # one log per effect and start (the CI set)
    python benchmarks/explain_confusion.py --workers 2 --out out/confusion --figure docs/img/explain_confusion.png

Writes ``confusion.json`` (every case with its verdict) into ``--out`` and,
with ``--figure``, the matrix as a PNG.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from tests.refsim.logs import EXCITATIONS, STARTS, make_log, write_csv  # noqa: E402
from tests.refsim.model import CARS, linear_equivalent_yaml  # noqa: E402

NONE = "none"
#: targets of issue 15
TARGET_NONE = 0.97
TARGET_NAMED = 0.90
TARGET_PARAM = 0.15


def _draw(rng, lo, hi, signed=False):
    x = float(rng.uniform(lo, hi))
    return x * (1 if not signed or rng.random() < 0.5 else -1)


def hidden_case(effect: str, seed: int) -> tuple[dict, dict]:
    """The hidden parameters (SI) of ``effect`` in the log of ``seed`` and the log options.

    Magnitudes are those of real cars and logs, drawn per seed so that no
    value is tuned to.  Returns ``(hidden, options)``; ``hidden`` is ``{}`` for "none".
    """
    rng = np.random.default_rng([seed, sum(map(ord, effect))])
    d = math.radians
    cases = {
        NONE: ({}, {}),
        "steering_dead_time": ({"dead_time": _draw(rng, 0.05, 0.10)}, {}),
        "steering_lag": ({"time_constant": _draw(rng, 0.05, 0.10)}, {}),
        # at the limit but not beyond: braking through a sine with dwell spins the car at 7.5 m/s^2 (a log no
        # single-track model can follow, and no real test keeps)
        "tire_saturation": ({"friction": _draw(rng, 0.7, 0.85)}, {"ay_peak": 7.0}),
        "tire_relaxation": ({"relaxation_length": _draw(rng, 0.6, 1.0)}, {"speed": 12.0}),
        "accel_lever_arm": ({"x": _draw(rng, 0.5, 1.0, True)}, {}),
        "roll_gravity": ({}, {"ay_peak": 4.0}),
        # 4 m/s^2, not 5: at 5 m/s^2 the reference car's own tanh tyres (and lateral load transfer) are already
        # nonlinear, so a log there holds two effects the linear-equivalent file lacks (measured: with nothing
        # hidden, explain names tire_saturation in 5 of 5 such logs, removing 79-99 % of the excess)
        "accel_height": ({"z": _draw(rng, 0.4, 0.8)}, {"ay_peak": 4.0}),
        "sensor_bias": ({"ay": _draw(rng, 0.1, 0.3, True), "yaw_rate": _draw(rng, d(0.3), d(0.6), True),
                         "roll_rate": _draw(rng, d(0.3), d(0.6), True)}, {}),
        "sensor_delay": ({"ay": _draw(rng, 0.03, 0.06), "yaw_rate": 0.0, "roll_rate": 0.0}, {}),
        "steering_compliance": ({"compliance": _draw(rng, 3e-6, 5e-6)}, {}),
        "cornering_stiffness_scale": ({"scale": _draw(rng, 0.75, 0.85)}, {}),
        "steer_offset": ({"offset": _draw(rng, d(0.2), d(0.5), True)}, {}),
        "imu_misalignment": ({"yaw": _draw(rng, d(2), d(4), True), "pitch": _draw(rng, d(2), d(4), True),
                              "roll": _draw(rng, d(1), d(3), True)}, {}),
    }
    hidden, opts = cases[effect]
    return ({effect: hidden} if effect != NONE else {}), opts


def effects_to_try() -> list:
    """Every catalogue effect the reference simulator can hide, and "none"."""
    from vehicle_models.effects import EFFECTS

    return [NONE] + [e for e in EFFECTS if _hideable(e)]


def _hideable(effect: str) -> bool:
    try:
        hidden_case(effect, 0)
    except KeyError:
        return False
    return True


def cases(quick: bool, seeds: int, noises=("low", "high"), effects=None) -> list:
    """The list of logs: dicts of ``effect, start, excitation, noise, seed``.

    ``quick``: one log per effect and start, the excitation and noise level
    rotating with the start (the CI set); otherwise every combination x ``seeds``.
    """
    effects = effects or effects_to_try()
    out = []
    for i, eff in enumerate(effects):
        if quick:
            for j, start in enumerate(STARTS):
                out.append({"effect": eff, "start": start, "excitation": EXCITATIONS[(i + j) % len(EXCITATIONS)],
                            "noise": noises[(i + j) % len(noises)], "seed": 100 + j})
            continue
        for start in STARTS:
            for exc in EXCITATIONS:
                for noise in noises:
                    for s in range(seeds):
                        out.append({"effect": eff, "start": start, "excitation": exc, "noise": noise, "seed": s})
    return out


def _param_error(effect: str, truth: dict, got: dict | None, unidentified=()) -> float | None:
    """Largest parameter error: relative, or in shares of the search range where the truth is 0.

    Parameters explain reports as not identifiable from the log (``unidentified``) are not fitted values
    and are left out (they are counted apart).
    """
    from vehicle_models.effects import EFFECTS

    if not truth or not got or effect not in EFFECTS:
        return None
    errs = []
    for p, true in truth.items():
        if p in EFFECTS[effect].explain_fixed or f"{effect}.{p}" in unidentified:
            continue
        if p not in got:
            return None
        spec = EFFECTS[effect].params[p]
        if abs(true) < 1e-12:
            errs.append(abs(got[p]) / (spec.upper - spec.lower) / 0.01 * TARGET_PARAM)
        else:
            errs.append(abs(got[p] - true) / abs(true))
    return max(errs) if errs else None


#: a reference car whose sideslip passes this [rad] has spun: the log is made again with less steer
SPIN_SIDESLIP = math.radians(12.0)
SPIN_FACTOR = 0.9
SPIN_RETRIES = 6


def _spun(log: dict) -> bool:
    """Whether the reference car left the road in this log (sideslip beyond :data:`SPIN_SIDESLIP`)."""
    beta = np.arctan2(np.asarray(log["true_vy"]), np.asarray(log["true_speed"]))
    return bool(np.max(np.abs(beta)) > SPIN_SIDESLIP)


def run_case(case: dict, car: str = "sedan", duration: float = 30.0) -> dict:
    """Make one log, explain it (one step) and say what was found."""
    import diagbench as db

    hidden, opts = hidden_case(case["effect"], case["seed"])
    if case["effect"] == "tire_saturation" and case["start"] == "braking":
        opts = dict(opts, ay_peak=5.0)  # braking at 4 m/s^2 uses grip: at 6-7 m/s^2 the reference car spins
    log = make_log(CARS[car], excitation=case["excitation"], start=case["start"], hidden=hidden,
                   duration=duration, noise=case["noise"], seed=case["seed"], **opts)
    lowered = 0
    while _spun(log) and lowered < SPIN_RETRIES:  # a log of a spinning car is no test log: ask for less
        opts = dict(opts, ay_peak=SPIN_FACTOR * opts.get("ay_peak", 3.0))
        lowered += 1
        log = make_log(CARS[car], excitation=case["excitation"], start=case["start"], hidden=hidden,
                       duration=duration, noise=case["noise"], seed=case["seed"], **opts)
    with tempfile.TemporaryDirectory() as tmp:
        veh = Path(tmp) / "car.yaml"
        veh.write_text(linear_equivalent_yaml(CARS[car]), encoding="utf-8")
        csv = write_csv(log, Path(tmp) / "log.csv")
        t0 = time.process_time()
        try:
            r = db.explain(str(veh), str(csv))
            verdict, err = r.verdict, None
        except Exception as exc:  # a benchmark records a failure and goes on
            verdict, err, r = "error", f"{type(exc).__name__}: {exc}", None
        cpu = time.process_time() - t0
    out = dict(case, verdict=verdict, cpu_s=round(cpu, 2), error=err)
    if lowered:
        out["ay_peak_lowered_to"] = round(opts["ay_peak"], 3)
    eff = case["effect"]
    if r is not None:
        row = next((x for x in r.ranking if x["effect"] == eff), None)
        if r.verdict and "+" in r.verdict and eff in r.verdict.split("+"):  # named in a pair: its joint fit
            pr = next((x for x in r.ranking if x["effect"] == r.verdict), None)
            if pr is not None:
                own = eff + "."
                row = dict(pr, params={k[len(own):]: v for k, v in pr["params"].items() if k.startswith(own)})
        truth = hidden.get(eff, {})
        out["truth"] = truth
        out["fitted"] = row["params"] if row else None
        out["not_identifiable"] = row.get("not_identifiable") if row else None
        out["param_error"] = (_param_error(eff, truth, row["params"], row.get("not_identifiable") or ())
                              if row and eff != NONE else None)
        out["top"] = r.ranking[0]["effect"] if r.ranking else None
        out["excess"] = r.excess_over_noise
        out["advice"] = r.advice
        out["ranking"] = [{k: x.get(k) for k in ("effect", "params", "significant", "share_of_excess_removed", "gain",
                                                 "harm", "scored_on", "not_identifiable")}
                          | {"by_signal": {s: {"excess": d["excess"], "gain": d["gain"]}
                                           for s, d in (x.get("by_signal") or {}).items()}}
                          for x in r.ranking[:6]]
    return out


def summarise(results: list) -> dict:
    """Per hidden effect: share named first, wrong verdicts, parameter error; "none": share with no verdict."""
    by = {}
    for r in results:
        by.setdefault(r["effect"], []).append(r)
    out = {}
    for eff, rows in by.items():
        n = len(rows)
        if eff == NONE:
            right = sum(r["verdict"] is None for r in rows)
            paired = 0
        else:  # named alone, or in a jointly fitted pair "a+b" with another effect the log also holds
            right = sum(r["verdict"] is not None and eff in r["verdict"].split("+") for r in rows)
            paired = sum(r["verdict"] is not None and r["verdict"] != eff and eff in r["verdict"].split("+")
                         for r in rows)
        wrong = {}
        for r in rows:
            v = r["verdict"] if r["verdict"] is not None else NONE
            if v != eff and eff not in v.split("+"):
                wrong[v] = wrong.get(v, 0) + 1
        perr = [r["param_error"] for r in rows if r.get("param_error") is not None and r["verdict"] is not None
                and eff in r["verdict"].split("+")]
        within = sum(e <= TARGET_PARAM for e in perr)
        out[eff] = {"logs": n, "right": right, "in_a_pair": paired, "share_right": round(right / n, 4),
                    "wrong_verdicts": wrong,
                    "param_error_median": round(float(np.median(perr)), 4) if perr else None,
                    "params_within_15pct": f"{within}/{len(perr)}" if perr else None,
                    "cpu_s_mean": round(float(np.mean([r["cpu_s"] for r in rows])), 2)}
    return out


def targets_met(summary: dict) -> dict:
    """Which targets hold: ``none`` and each effect's named-first share."""
    out = {}
    for eff, s in summary.items():
        out[eff] = s["share_right"] >= (TARGET_NONE if eff == NONE else TARGET_NAMED)
    return out


def matrix(results: list, effects: list) -> tuple[np.ndarray, list]:
    """Counts ``M[i, j]``: logs with hidden effect ``effects[i]`` given verdict ``cols[j]``."""
    cols = list(effects)
    extra = sorted({r["verdict"] if r["verdict"] is not None else NONE for r in results} - set(cols))
    cols += extra
    M = np.zeros((len(effects), len(cols)), int)
    for r in results:
        v = r["verdict"] if r["verdict"] is not None else NONE
        M[effects.index(r["effect"]), cols.index(v)] += 1
    return M, cols


def plot(results: list, effects: list, path) -> None:
    """The matrix as a figure: rows the hidden effect, columns the verdict, cells the share of the row's logs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    M, cols = matrix(results, effects)
    share = M / np.maximum(M.sum(axis=1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(cols), 1.2 + 0.45 * len(effects)), dpi=110)
    im = ax.imshow(share, cmap="Blues", vmin=0, vmax=1, aspect="auto")
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            if M[i, j]:
                ax.text(j, i, f"{share[i, j]:.0%}" if share[i, j] >= 0.005 else "<1%", ha="center", va="center",
                        fontsize=7, color="white" if share[i, j] > 0.6 else "black")
    ax.set_xticks(range(len(cols)), cols, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(effects)), [f"{e} ({M[i].sum()})" for i, e in enumerate(effects)], fontsize=8)
    ax.set_xlabel("verdict of explain (first step)")
    ax.set_ylabel("hidden effect (logs)")
    ax.set_title("explain on logs of an independent simulator: share of each row's logs", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.03, pad=0.02, label="share of logs [-]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _one(case):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    return run_case(case)


def run(case_list: list, workers: int = 1, progress: bool = True, log=None) -> list:
    """Run every case (in ``workers`` processes); results in the order of ``case_list``.

    ``log``: a path; every result is appended to it as one JSON line as soon as it is known.
    """
    def done(i, r):
        if log is not None:
            with open(log, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(r) + "\n")
        if progress:
            print(f"[{i + 1}/{len(case_list)}] {r['effect']:27s} {r['start']:9s} {r['excitation']:6s} "
                  f"{r['noise']:4s} -> {r['verdict']}", flush=True)

    out = []
    if workers <= 1:
        for i, c in enumerate(case_list):
            out.append(_one(c))
            done(i, out[-1])
        return out
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(workers) as pool:
        for i, r in enumerate(pool.imap(_one, case_list)):
            out.append(r)
            done(i, r)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one log per effect and start (the CI set)")
    ap.add_argument("--seeds", type=int, default=2, help="seeds per combination (full run)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--effects", default=None, help="comma-separated subset of effects (and 'none')")
    ap.add_argument("--out", default="out/explain_confusion")
    ap.add_argument("--figure", default=None, help="write the matrix as a PNG here")
    args = ap.parse_args(argv)
    effects = args.effects.split(",") if args.effects else effects_to_try()
    cl = cases(args.quick, args.seeds, effects=effects)
    t0 = time.time()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = run(cl, args.workers, log=out / "cases.jsonl")
    summary = summarise(results)
    met = targets_met(summary)
    (out / "confusion.json").write_text(json.dumps({"summary": summary, "targets_met": met, "cases": results},
                                                   indent=1) + "\n", encoding="utf-8")
    if args.figure:
        plot(results, effects, args.figure)
    print(f"\n{len(results)} logs in {time.time() - t0:.0f} s wall")
    print(f"{'hidden effect':28s} {'logs':>5s} {'right':>6s}  {'param err (median)':>18s}  wrong verdicts")
    for eff in effects:
        s = summary.get(eff)
        if not s:
            continue
        pe = "-" if s["param_error_median"] is None else f"{s['param_error_median']:.3f} ({s['params_within_15pct']})"
        flag = "ok" if met[eff] else "MISSED"
        print(f"{eff:28s} {s['logs']:5d} {s['share_right']:6.0%}  {pe:>18s}  {s['wrong_verdicts'] or '-'} {flag}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
