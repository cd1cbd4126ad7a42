"""The calibrated diagnosis on realistic logs: no false alarm on a real car, faults found and isolated.

For each car and seed, ``tests/refsim/realistic.py`` makes a true car 10-15 % off its datasheet, its
datasheet file, a calibration log (random steer 1-5 m/s^2, 50-80 km/h, accelerating and braking) and
two test logs of the same car (a curve exit, the straight accelerating 37 -> 80 km/h, a sine with
dwell scaled to 1.25 g, braking; a lane change then a step steer to 1 g, trail-braking), all with a
crowned and banked road, a steer zero offset, a body-mounted vibrating IMU.  Then, as a user would,
through the CLI (``python -m diagbench.cli.main``):

    fit --vehicle DATASHEET --data CAL.csv --params P --out FIT             (P: --params)
    explain --vehicle FIT/vehicle_fitted.yaml --data CAL.csv --steps 2 ...   (with --explain)
    diagnose --vehicle V --data TEST.csv --method robust [--faults F.yaml] --out ...

for V = the datasheet, the fitted vehicle (and the extended one with --explain): fault-free, and with
a 5 deg/s yaw-rate bias, a 3 deg/s roll-rate bias, a 1 m/s^2 ay bias, each from a time drawn (seeded)
inside the test manoeuvre.  Targets (the issue): calibrated -> no false alarm; the yaw bias detected
within 0.2 s and isolated; roll-rate and ay biases within 0.5 s.  The numbers are measured, not tuned.

    python benchmarks/calibrated_diagnosis.py --quick                 # sedan, seed 0
    python benchmarks/calibrated_diagnosis.py                         # sedan, suv x seeds 0, 1
    python benchmarks/calibrated_diagnosis.py --cars suv --seeds 3 --explain --out out/calib

Columns: ``FA`` alarms on the fault-free log (count, from the first one's log time), ``peak`` the largest fault-free residual /
limit, then per fault ``delay [s] sensor`` (``-`` not detected; ``!`` the run also false-alarmed,
i.e. ``false_alarm`` in summary.json).  ``results.json`` in ``--out`` keeps every figure.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from tests.refsim.realistic import realistic_pair, write_csv  # noqa: E402

PARAMS = "cornering_stiffness_front,cornering_stiffness_rear,izz,roll_stiffness,roll_damping"
FAULTS = {"yaw_rate": "5 deg/s", "roll_rate": "3 deg/s", "ay": "1 m/s^2"}
TARGET_DELAY = {"yaw_rate": 0.2, "roll_rate": 0.5, "ay": 0.5}


def cli(*args) -> subprocess.CompletedProcess:
    """Run ``python -m diagbench.cli.main ARGS`` from the checkout; a failure stops with its message."""
    cmd = [sys.executable, "-m", "diagbench.cli.main", *map(str, args)]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    if out.returncode:
        raise RuntimeError(f"{' '.join(cmd[2:])} failed ({out.returncode}): {out.stderr.strip()[-800:]}")
    return out


def write_case(pair: dict, d: Path) -> dict:
    """The datasheet, the calibration log and the test logs as files; returns their paths."""
    (d / "datasheet.yaml").write_text(pair["datasheet_yaml"])
    paths = {"datasheet": d / "datasheet.yaml", "calibration": write_csv(pair["calibration"], d / "calibration.csv")}
    for name, log in pair["tests"].items():
        paths[name] = write_csv(log, d / f"{name}.csv", comment=f"refsim realistic {pair['car']} seed {pair['seed']}")
    return paths


#: catalogue effects added (at their defaults) to the datasheet file that fit starts from (--effects)
FIT_EFFECTS = {"names": ()}


def calibrate(paths: dict, d: Path, params: str, explain: bool) -> dict:
    """{label: vehicle file}: the datasheet, fitted (and extended); fit's and explain's stdout tails."""
    vehicles = {"datasheet": paths["datasheet"]}
    start = paths["datasheet"]
    if FIT_EFFECTS["names"]:  # fit fits only effects the file lists: start from the datasheet plus them
        import yaml

        data = yaml.safe_load(start.read_text())
        defaults = {"steer_offset": {"offset": 0.0}, "tire_saturation": {"friction": float(data["friction"])}}
        data["effects"] = {e: defaults.get(e, {}) for e in FIT_EFFECTS["names"]}
        start = d / "datasheet_with_effects.yaml"
        start.write_text(yaml.safe_dump(data, sort_keys=False))
    out = cli("fit", "--vehicle", start, "--data", paths["calibration"], "--params", params,
              "--out", d / "fit")
    print("   ", out.stdout.strip().splitlines()[-1][:220])
    vehicles["fitted"] = d / "fit" / "vehicle_fitted.yaml"
    if explain:
        out = cli("explain", "--vehicle", vehicles["fitted"], "--data", paths["calibration"], "--steps", 2,
                  "--out", d / "explain")
        print("   ", " | ".join(out.stdout.strip().splitlines()[-2:])[:300])
        vehicles["extended"] = d / "explain" / "vehicle_extended.yaml"
    return vehicles


#: robust.beyond_calibration of the diagnoses (--beyond)
BEYOND = {"policy": "widen"}


def diagnose(vehicle: Path, data: Path, out: Path, fault: dict | None = None) -> dict:
    args = ["diagnose", "--vehicle", vehicle, "--data", data, "--method", "robust", "--out", out]
    diag = out.parent / f"diagnosis_{BEYOND['policy']}.yaml"
    diag.write_text(f"method: robust\nrobust: {{beyond_calibration: {BEYOND['policy']}}}\n")
    args += ["--diagnosis", diag]
    if fault:
        f = out.with_suffix(".faults.yaml")
        f.write_text(f"- {{sensor: {fault['sensor']}, kind: bias, start: {fault['start']:.2f} s, "
                     f"magnitude: {fault['magnitude']}}}\n")
        args += ["--faults", f]
    cli(*args)
    s = json.loads((out / "summary.json").read_text())
    peaks = s.get("residual_peaks_fault_free") or {}
    return {"alarms": len(s["alarms"]), "first_alarm": s["first_alarm_time"], "delay": s["detection_delay"],
            "isolated": s["isolated_sensor"], "isolation_correct": s["isolation_correct"],
            "false_alarm": s["false_alarm"], "peak": max(peaks.values()) if peaks else None,
            "peak_ay": s["max_lateral_accel"]}


def run_case(car: str, seed: int, params: str, explain: bool, root: Path, calibration: str = "calibration") -> list[dict]:
    d = root / f"{car}_seed{seed}"
    d.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pair = realistic_pair(car, seed, calibration=calibration)
    paths = write_case(pair, d)
    f = pair["true_params"]["factors"]
    print(f"{car} seed {seed}: true/datasheet " + ", ".join(f"{k} {v:.3f}" for k, v in f.items())
          + f"; steer offset {np.degrees(pair['true_params']['sensors']['steer_offset']):+.2f} deg"
          + f" (logs made in {time.perf_counter() - t0:.1f} s)")
    vehicles = calibrate(paths, d, params, explain)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 99]))
    rows = []
    for test, log in pair["tests"].items():
        lo, hi = log["meta"]["window"]
        starts = {s: float(rng.uniform(lo, hi - 1.0)) for s in FAULTS}
        for label, vf in vehicles.items():
            row = {"car": car, "seed": seed, "test": test, "vehicle": label, "peak_ay_true": log["meta"]["peak_ay"],
                   "free": diagnose(vf, paths[test], d / f"diag_{test}_{label}")}
            for sensor, mag in FAULTS.items():
                fault = {"sensor": sensor, "start": starts[sensor], "magnitude": mag}
                row[sensor] = {**diagnose(vf, paths[test], d / f"diag_{test}_{label}_{sensor}", fault), **fault}
            rows.append(row)
            print(format_row(row))
    return rows


def _fault_cell(r: dict, sensor: str) -> str:
    delay = "-" if r["delay"] is None else f"{r['delay']:.3f}"
    return f"{delay} {r['isolated'] or '-'}{' !' if r['false_alarm'] else ''}"


def format_row(row: dict) -> str:
    fr = row["free"]
    peak = "-" if fr["peak"] is None else f"{fr['peak']:.2f}"
    cells = [f"{row['car']:5s} {row['seed']:2d} {row['test']:5s} {row['vehicle']:9s}",
             f"ay {row['peak_ay_true'] / 9.80665:.2f} g", f"FA {fr['alarms']:3d}" + ("" if fr["first_alarm"] is None else f" from {fr['first_alarm']:5.2f} s"),
             f"peak {peak:>6s}"]
    cells += [f"{s}: {_fault_cell(row[s], s):22s}" for s in FAULTS]
    return " | ".join(cells)


def summary(rows: list[dict]) -> list[str]:
    """Per vehicle label: logs without false alarm, faults within their target delay and isolated."""
    out = []
    for label in sorted({r["vehicle"] for r in rows}):
        rs = [r for r in rows if r["vehicle"] == label]
        clean = sum(r["free"]["alarms"] == 0 for r in rs)
        line = f"{label:9s}: fault-free logs without alarm {clean}/{len(rs)}"
        for s in FAULTS:
            ok = sum(r[s]["delay"] is not None and r[s]["delay"] <= TARGET_DELAY[s] and r[s]["isolated"] == s
                     and not r[s]["false_alarm"] for r in rs)
            line += f"; {s} bias found <= {TARGET_DELAY[s]} s, isolated, no false alarm {ok}/{len(rs)}"
        out.append(line)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one car (sedan), one seed (0)")
    ap.add_argument("--cars", default="sedan,suv")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--params", default=PARAMS, help=f"fit --params (default {PARAMS})")
    ap.add_argument("--explain", action="store_true", help="also explain --steps 2 and diagnose with its vehicle")
    ap.add_argument("--calibration", default="calibration", choices=("calibration", "slalom"),
                    help="the calibration manoeuvre: random steer to 1-5 m/s^2, or a slalom growing to 0.9 g")
    ap.add_argument("--effects", default="", help="catalogue effects to add to the datasheet before fit, e.g. "
                    "steer_offset,tire_saturation (then fit their parameters: steer_offset.offset, ...)")
    ap.add_argument("--beyond", default="widen", choices=("widen", "suspend", "extrapolate"),
                    help="robust.beyond_calibration of the diagnoses (default widen, the library's default)")
    ap.add_argument("--out", default=None, help="keep the files and results.json here (default: a temp dir)")
    a = ap.parse_args(argv)
    BEYOND["policy"] = a.beyond
    FIT_EFFECTS["names"] = tuple(e for e in a.effects.split(",") if e)
    cars, seeds = (["sedan"], [0]) if a.quick else (a.cars.split(","), [int(s) for s in a.seeds.split(",")])
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(a.out) if a.out else Path(tmp)
        rows = [r for car in cars for seed in seeds for r in run_case(car, seed, a.params, a.explain, root, a.calibration)]
        if a.out:
            (root / "results.json").write_text(json.dumps(rows, indent=1, default=str))
    print("\n".join(["", *summary(rows), f"({time.perf_counter() - t0:.0f} s)"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
