"""Thresholds tuned on logs, cross-validated over logs: false alarms per hour on held-back logs vs the bound.

Makes ``--logs`` fault-free test-track logs of one car (the sedan's nonlinear plant with a
rolling accelerometer its vehicle file lacks; random steer at 54-90 km/h; one seed per log)
in a temporary folder, writes a study on them (``base: logs``, biases on every sensor at drawn
times), sweeps it, tunes it and cross-validates leave-one-log-out
(:func:`diagbench.studies.crossval.cross_validate`).  Prints one row per held-back log: the
thresholds recommended from the other logs, their false-alarm upper bound per hour (the
bound), the held-back log's alarming windows and rate per hour, the Poisson p of that many
at the bound, whether the bound holds (p >= 1 - confidence), and the held-back faults detected
in time; then the pooled figures.  ``--study FILE`` runs a study file on logs instead
(e.g. ``fault_scenarios/study_tune_on_logs.yaml``).

Usage::

    python benchmarks/tune_on_logs.py [--logs 6] [--duration 120] [--rate "30 /h"] [--study FILE]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import yaml

from diagbench.core.signals import SENSORS
from diagbench.studies import load_study, load_sweep, run_sweep
from diagbench.studies.crossval import cross_validate
from diagbench.studies.tune import tune
from diagbench.validation.tracklog import make_track_log


def make_study(folder: Path, n: int, duration: float, rate: str) -> Path:
    (folder / "logs").mkdir()
    for i in range(n):
        make_track_log("sedan", duration=duration, seed=500 + i, hidden={"roll_gravity": {}},
                       speed=(15.0, 25.0)).write(folder / "logs" / f"log{i:02d}.csv")
    study = {"name": "bench_tune_on_logs", "base": {"logs": ["logs/*.csv"], "vehicle": "sedan", "window": "10 s"},
             "runs": 30 * n, "seed": 7,
             "axes": {"fault.sensor": {"choice": ["ay", "yaw_rate", "roll_rate"]}, "fault.kind": ["bias"],
                      "fault.magnitude": {"ay": {"choice": ["0.5 m/s^2", "1 m/s^2", "2 m/s^2"]},
                                          "yaw_rate": {"choice": ["1 deg/s", "2 deg/s", "5 deg/s"]},
                                          "roll_rate": {"choice": ["2 deg/s", "3 deg/s", "5 deg/s"]}}},
             "tune": {"false_alarm_rate": rate, "horizon": "1 s", "detect_within": "100 ms"}}
    path = folder / "study.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--logs", type=int, default=6)
    ap.add_argument("--duration", type=float, default=120.0, help="seconds per log")
    ap.add_argument("--rate", default="30 /h", help="target false-alarm rate")
    ap.add_argument("--study", default=None, help="a study file on logs instead of the generated one")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = Path(args.study) if args.study else make_study(tmp, args.logs, args.duration, args.rate)
        st = load_study(path)
        t0 = time.perf_counter()
        run_sweep(st, tmp / "out")
        t1 = time.perf_counter()
        data = load_sweep(tmp / "out")
        r = tune(data, st)
        cv = cross_validate(data, st)
        t2 = time.perf_counter()
    units = r["threshold_units"]
    print(f"study {st.name}: {st.base.describe()}; {st.runs} runs; sweep {t1 - t0:.1f} s, tune + CV {t2 - t1:.1f} s")
    rec = ", ".join(f"{s} {r['recommended'][s]['value']:g} {units[s]}" for s in SENSORS)
    print(f"all logs: thresholds {rec}; "
          f"{r['system']['false_alarm_runs']} of {r['fault_free_runs']} windows alarm; upper bound "
          f"{r['system']['upper_bound_per_hour']:.3g} /h (target {r['target']['false_alarm_rate_per_hour']:g} /h, "
          f"{'demonstrated' if r['demonstrated'] else 'not demonstrated'})")
    print(f"{'held-back log':<14} {'thresholds':<30} {'bound/h':>8} {'min':>5} {'FA':>3} {'rate/h':>7} {'p':>6} "
          f"{'holds':>5} {'detected':>9}")
    for f in cv["folds"]:
        thr = "/".join(f"{f['values'][s]:g}" for s in SENSORS)
        print(f"{f['log']:<14} {thr:<30} {f['bound_per_hour']:>8.3g} {f['hours'] * 60:>5.1f} "
              f"{f['false_alarm_windows']:>3} {f['rate_per_hour']:>7.3g} {f['p_value']:>6.3g} "
              f"{'yes' if f['holds'] else 'NO':>5} {f['detected_within']:>4}/{f['faulty_runs']:<4}")
    pl = cv["pooled"]
    print(f"pooled: {pl['false_alarm_windows']} false alarm(s) in {pl['hours'] * 60:.1f} min of held-back driving = "
          f"{pl['rate_per_hour']:.3g} /h; largest bound {pl['bound_per_hour']:.3g} /h; bound holds on "
          f"{sum(f['holds'] for f in cv['folds'])} of {len(cv['folds'])} held-back logs")


if __name__ == "__main__":
    main()
