"""How the default observer poles (``observers.poles.DEFAULT_POLES``) were chosen, repeated.

The fault-free ISO 3888-1 double lane changes of the shipped sedan at 85 and
100 km/h (``fault_scenarios/paper_dlc_85kmh.yaml``, ``paper_dlc_100kmh.yaml``)
are simulated once (closed-loop nonlinear plant, true signals at the ECU
rate).  Then, for many candidate sets of four continuous poles (seeded random:
four real poles, one complex pair and two real poles, two complex pairs; plus
the two shipped default sets), an ``ObserverBank`` is built exactly as
``diagbench.simulation.pipeline`` builds it (the scenario's ECU period and speed range)
with the candidate for every observer, and run over each scenario.

Score of observer ``i`` at a speed: the worst, over the two *other* outputs
``j``, of ``max_t |y_hat_ij - y_j| / threshold_j`` with
``diagbench.simulation.scenario.DEFAULT_THRESHOLDS`` (1 = the residual reaches its
threshold: a false alarm).  By default the observers see the noise-free true
signals and the error is taken against them (pure model mismatch and observer
transients); ``--measured`` feeds the scenario's seeded sensor models instead
and takes the error against the measurements (the pipeline's residuals).

A candidate whose speed-scheduled observer is unstable (``ObservabilityError``)
is skipped for that observer.  The study ranks the candidates per observer by
the 85 km/h score (``--rank-by``), prints the best few and where the defaults
rank.  Deterministic for a given ``--seed`` (the result does not depend on
``--workers``).

Usage::

    python benchmarks/pole_study.py [--per-family 60] [--seed 0] [--top 5] [--workers 2]
                                    [--rank-by 85|100|max] [--measured] [--json out.json]
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices; the workers use the cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import datetime as _dt
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = (("85 km/h", ROOT / "fault_scenarios" / "paper_dlc_85kmh.yaml"),
             ("100 km/h", ROOT / "fault_scenarios" / "paper_dlc_100kmh.yaml"))
FAMILIES = ("real", "one_pair", "two_pairs")
#: pole magnitudes are drawn log-uniformly in this range [1/s]; imaginary parts uniformly in IMAG
REAL_RANGE = (2.0, 60.0)
IMAG = (0.5, 15.0)
_CASES: list = []  # filled in the parent before the workers fork


def _log_uniform(rng, lo, hi, size=None):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size))


def _distinct(poles, tol=0.3) -> bool:
    p = np.asarray(poles, complex)
    d = np.abs(p[:, None] - p[None, :]) + np.eye(p.size) * 1e9
    return bool(d.min() > tol)


def random_poles(rng: np.random.Generator, family: str) -> tuple:
    """Four distinct stable continuous poles of ``family`` (rounded to 0.1 1/s)."""
    while True:
        if family == "real":
            p = [-x for x in _log_uniform(rng, *REAL_RANGE, 4)]
        elif family == "one_pair":
            s, w = _log_uniform(rng, REAL_RANGE[0], 30.0), rng.uniform(*IMAG)
            p = [complex(-s, w), complex(-s, -w)] + [-x for x in _log_uniform(rng, *REAL_RANGE, 2)]
        elif family == "two_pairs":
            p = []
            for _ in range(2):
                s, w = _log_uniform(rng, REAL_RANGE[0], 30.0), rng.uniform(*IMAG)
                p += [complex(-s, w), complex(-s, -w)]
        else:
            raise ValueError(f"unknown pole family {family!r}; expected one of {FAMILIES}")
        p = [complex(round(c.real, 1), round(c.imag, 1)) for c in map(complex, p)]
        if _distinct(p):
            return tuple(sorted(p, key=lambda c: (-c.real, -c.imag)))


def candidates(per_family: int, seed: int) -> list[tuple[str, tuple]]:
    """The shipped default sets first, then ``per_family`` seeded random sets of each family."""
    from observers.poles import DEFAULT_POLES

    out = [("default(ay,yaw_rate)", tuple(DEFAULT_POLES["ay"])), ("default(roll_rate)", tuple(DEFAULT_POLES["roll_rate"]))]
    if tuple(DEFAULT_POLES["yaw_rate"]) != tuple(DEFAULT_POLES["ay"]):
        out.insert(1, ("default(yaw_rate)", tuple(DEFAULT_POLES["yaw_rate"])))
    rng = np.random.default_rng(seed)
    for fam in FAMILIES:
        out += [(fam, random_poles(rng, fam)) for _ in range(per_family)]
    return out


def prepare_cases(measured: bool = False) -> list[dict]:
    """Simulate each scenario once (public API); what the observer bank needs, at the ECU rate."""
    import diagbench as db

    cases = []
    for label, path in SCENARIOS:
        sc = db.load_scenario(path).replace(faults=[])
        res = db.simulate(sc, 1)
        y = res.measured_array() if measured else np.stack([res.true[s] for s in db.SENSORS], axis=-1)
        cases.append({"label": label, "name": sc.name, "vehicle": sc.vehicle, "dt": 1.0 / sc.diagnosis.ecu_rate,
                      "speed_range": (float(res.speed.min()), float(res.speed.max())),
                      "y": y, "ref": y, "steer": res.steer, "speed": res.speed})
    return cases


def cross_scores(est: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(3 observers,) worst peak cross-estimation error / threshold; ``est`` (1, T, 3, 3), ``ref`` (1, T, 3)."""
    from diagbench.simulation.scenario import DEFAULT_THRESHOLDS
    from observers.bank import SENSORS

    thr = np.array([DEFAULT_THRESHOLDS[s] for s in SENSORS])
    peak = np.abs(est[0] - ref[0][:, None, :]).max(axis=0) / thr  # (observer, output)
    np.fill_diagonal(peak, -np.inf)
    return peak.max(axis=1)


def _run_case(poles: dict, case: dict) -> np.ndarray:
    from observers.bank import ObserverBank

    bank = ObserverBank(case["vehicle"], poles, case["dt"], speed_range=case["speed_range"])
    return cross_scores(bank.run(case["y"], case["steer"], case["speed"]), case["ref"])


def evaluate(poles: tuple, cases=None) -> np.ndarray:
    """Scores (n_cases, 3 observers) of one pole set used by all observers; NaN = unstable, skipped."""
    from diagbench.core.errors import ObservabilityError
    from observers.bank import SENSORS

    cases = _CASES if cases is None else cases
    out = np.full((len(cases), len(SENSORS)), np.nan)
    for c, case in enumerate(cases):
        try:
            out[c] = _run_case({s: poles for s in SENSORS}, case)
        except ObservabilityError:  # find which observers are fine on their own
            for i, s in enumerate(SENSORS):
                try:
                    out[c, i] = _run_case({s: poles}, case)[i]
                except ObservabilityError:
                    pass
    return out


def fmt_poles(poles) -> str:
    seen, parts = set(), []
    for p in poles:
        p = complex(p)
        if p.imag == 0:
            parts.append(f"{p.real:g}")
        elif (p.real, abs(p.imag)) not in seen:
            seen.add((p.real, abs(p.imag)))
            parts.append(f"{p.real:g}±{abs(p.imag):g}j")
    return ", ".join(parts)


def _key(scores: np.ndarray, rank_by: str) -> np.ndarray:
    """(n_candidates,) ranking value of one observer from scores (n_candidates, n_cases)."""
    if rank_by == "85":
        k = scores[:, 0]
    elif rank_by == "100":
        k = scores[:, 1]
    else:
        k = scores.max(axis=1)
    return np.where(np.isnan(scores).any(axis=1), np.inf, k)


def rank_of(keys: np.ndarray, idx: int) -> int:
    """1-based rank of candidate ``idx`` (ties share the better rank)."""
    return int(np.sum(keys < keys[idx])) + 1


def study(per_family: int = 60, seed: int = 0, workers: int = 2, measured: bool = False, log=print) -> dict:
    """Run the study; returns the candidates and their scores (n_candidates, n_cases, 3)."""
    global _CASES
    _CASES = prepare_cases(measured)
    cands = candidates(per_family, seed)
    poles = [p for _, p in cands]
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            scores = list(ex.map(evaluate, poles, chunksize=4))
    else:
        scores = [evaluate(p) for p in poles]
    return {"cases": _CASES, "candidates": cands, "scores": np.stack(scores)}


def report(res: dict, top: int = 5, rank_by: str = "85", log=print) -> dict:
    """Print the best ``top`` candidates per observer and the defaults' ranks; JSON-able summary."""
    from observers.bank import SENSORS
    from observers.model import vehicle_modes
    from observers.poles import DEFAULT_POLES

    cands, scores, cases = res["candidates"], res["scores"], res["cases"]
    labels = [c["label"] for c in cases]
    for c in cases:
        modes = vehicle_modes(c["vehicle"], c["speed_range"][1])
        log(f"{c['name']}: speed {c['speed_range'][0]:.1f}-{c['speed_range'][1]:.1f} m/s, "
            f"vehicle modes at {c['speed_range'][1]:.1f} m/s: {fmt_poles(np.round(modes, 1))}")
    fam_counts = {f: sum(1 for n, _ in cands if n == f) for f in FAMILIES}
    log(f"{len(cands)} candidate pole sets ({', '.join(f'{k} {v}' for k, v in fam_counts.items())}, "
        f"{len(cands) - sum(fam_counts.values())} shipped defaults); score = max over the two cross "
        f"estimates of peak |error| / threshold (1 = false alarm); ranked by "
        f"{'the ' + rank_by + ' km/h score' if rank_by != 'max' else 'the worse of both speeds'}")
    summary = {"rank_by": rank_by, "n_candidates": len(cands), "observers": {}}
    for i, s in enumerate(SENSORS):
        sc = scores[:, :, i]
        keys = _key(sc, rank_by)
        skipped = int(np.isnan(sc).any(axis=1).sum())
        order = np.argsort(keys, kind="stable")
        dflt = next(k for k, (_, p) in enumerate(cands) if p == tuple(DEFAULT_POLES[s]))
        log(f"\nobserver '{s}' ({skipped} candidates skipped: unstable when scheduled)")
        log(f"  {'rank':>4s}  {'family':<20s} {'poles [1/s]':<36s} " + " ".join(f"{lab:>9s}" for lab in labels))
        shown = list(order[:top]) + ([dflt] if dflt not in order[:top] else [])
        best = []
        for k in shown:
            name, p = cands[k]
            mark = "  <- default" if k == dflt else ""
            log(f"  {rank_of(keys, k):>4d}  {name:<20s} {fmt_poles(p):<36s} "
                + " ".join(f"{v:9.3f}" for v in sc[k]) + mark)
            best.append({"rank": rank_of(keys, k), "family": name, "poles": [str(complex(q)) for q in p],
                         "scores": dict(zip(labels, map(float, sc[k])))})
        ranks = {rb: rank_of(_key(sc, rb), dflt) for rb in ("85", "100", "max")}
        n_ok = len(cands) - skipped
        log(f"  default rank: {ranks['85']} of {n_ok} by 85 km/h, {ranks['100']} by 100 km/h, "
            f"{ranks['max']} by the worse of both")
        summary["observers"][s] = {"shown": best, "default_ranks": ranks, "skipped": skipped,
                                   "default_scores": dict(zip(labels, map(float, sc[dflt])))}
    return summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-family", type=int, default=60, help="random pole sets per family (default 60)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the candidate generator (default 0)")
    ap.add_argument("--top", type=int, default=5, help="best candidates shown per observer (default 5)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    ap.add_argument("--rank-by", choices=("85", "100", "max"), default="85",
                    help="rank by the 85 km/h score (default), the 100 km/h score or the worse of both")
    ap.add_argument("--measured", action="store_true",
                    help="feed the seeded sensor models (noise, resolution) instead of the true signals")
    ap.add_argument("--json", type=Path, default=None, help="also write the summary to this JSON file")
    args = ap.parse_args(argv)
    if args.per_family < 0 or args.top < 1 or args.workers < 1:
        ap.error("--per-family must be >= 0, --top and --workers >= 1")
    t0 = time.perf_counter()
    res = study(args.per_family, args.seed, args.workers, args.measured)
    summary = report(res, args.top, args.rank_by)
    summary.update(date=_dt.date.today().isoformat(), seed=args.seed, per_family=args.per_family,
                   measured=args.measured, seconds=time.perf_counter() - t0)
    print(f"\ntotal {summary['seconds']:.1f} s ({args.workers} workers)")
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
