"""The paper's method and the robust one side by side, on the same scenarios and noise seeds.

    python benchmarks/robust_vs_paper.py [--runs 5] [--speed-runs 1000]

Prints one table (false alarms, detection delay, isolation per scenario and
method) and, with ``--speed-runs N``, the time of a batch of N ten-second runs
with each method (the robust method may cost at most 3x the paper's).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import diagbench as db

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "fault_scenarios" / "robust_dlc_100kmh.yaml"

YAW5 = {"sensor": "yaw_rate", "kind": "bias", "start": "3 s", "magnitude": "5 deg/s"}
CASES = [
    ("DLC 100 km/h, sedan", {"speed": "100 km/h"}, []),
    ("DLC 110 km/h, sedan", {"speed": "110 km/h"}, []),
    ("DLC 120 km/h, sedan", {"speed": "120 km/h"}, []),
    ("DLC 95 km/h, SUV", {"speed": "95 km/h", "vehicle": "suv"}, []),
    ("DLC 110 km/h, SUV", {"speed": "110 km/h", "vehicle": "suv"}, []),
    ("sine with dwell 80 km/h 6 deg", {"maneuver": {"kind": "sine_with_dwell", "speed": "80 km/h", "amplitude": "6 deg"}}, []),
    ("step steer 100 km/h 3.5 deg", {"maneuver": {"kind": "step_steer", "speed": "100 km/h", "amplitude": "3.5 deg"}}, []),
    ("step steer 100 km/h 5 deg", {"maneuver": {"kind": "step_steer", "speed": "100 km/h", "amplitude": "5 deg"}}, []),
    ("DLC 120, yaw rate +5 deg/s at 3 s", {"speed": "120 km/h"}, [YAW5]),
    ("DLC 120, roll rate +3 deg/s at 3 s", {"speed": "120 km/h"},
     [{"sensor": "roll_rate", "kind": "bias", "start": "3 s", "magnitude": "3 deg/s"}]),
    ("DLC 120, a_y +1 m/s^2 at 3 s", {"speed": "120 km/h"},
     [{"sensor": "ay", "kind": "bias", "start": "3 s", "magnitude": "1 m/s^2"}]),
    ("DLC 120, yaw-rate drift 1 deg/s^2 from 1 s", {"speed": "120 km/h"},
     [{"sensor": "yaw_rate", "kind": "drift", "start": "1 s", "magnitude": "1 deg/s^2"}]),
    ("DLC 85 km/h, yaw rate +12 deg/s (paper)", {"speed": "85 km/h"},
     [{"sensor": "yaw_rate", "kind": "bias", "start": "3 s", "magnitude": "12 deg/s"}]),
]


def _cell(metrics) -> str:
    fa = sum(m["false_alarm"] for m in metrics)
    d = [m["detection_delay"] for m in metrics if m["detection_delay"] is not None]
    iso = [m["isolation_correct"] for m in metrics if m["isolation_correct"] is not None]
    delay = f"{np.median(d) * 1000:.0f} ms" if d else "-"
    return f"{fa}/{len(metrics)}, {delay}, {f'{sum(iso)}/{len(iso)}' if iso else '-'}"


def table(runs: int) -> None:
    base = db.load_scenario(BASE)
    print(f"{runs} noise seeds per row; cells: false-alarm runs, median detection delay, correctly isolated\n")
    print("| scenario | peak a_y [m/s²] | paper: FA, delay, iso | robust: FA, delay, iso |")
    print("|---|---|---|---|")
    for label, change, faults in CASES:
        sc = base.replace(faults=faults, seed=11, **change)
        cells = []
        for method in ("paper", "robust"):
            r = db.simulate(sc.replace(method=method), runs)
            cells.append(_cell(r.metrics))
        ay = max(m["max_lateral_accel"] for m in r.metrics)
        print(f"| {label} | {ay:.2f} | {cells[0]} | {cells[1]} |", flush=True)


def speed(n: int) -> None:
    sc = db.load_scenario(BASE).replace(duration="10 s")
    out = {}
    for method in ("paper", "robust"):
        t0 = time.perf_counter()
        db.simulate(sc.replace(method=method), n)
        out[method] = time.perf_counter() - t0
        print(f"{method}: a batch of {n} ten-second runs in {out[method]:.1f} s ({n / out[method]:.0f} runs/s)",
              flush=True)
    print(f"robust / paper: {out['robust'] / out['paper']:.2f}x (budget 3x)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--speed-runs", type=int, default=1000)
    a = ap.parse_args()
    table(a.runs)
    if a.speed_runs:
        speed(a.speed_runs)
