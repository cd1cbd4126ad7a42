"""Make examples/logs/: three short fault-free test-track logs of one car, the base of a study on logs.

The "car" is the shipped sedan's nonlinear plant with one effect its vehicle file lacks (the
accelerometer rolls with the body, ``roll_gravity``), driven with random steer at 54-90 km/h;
one seed per log.  fault_scenarios/study_tune_on_logs.yaml injects faults onto them and tunes
thresholds on them (docs/studies.md).

    python examples/make_study_logs.py
"""
from pathlib import Path

from diagbench.validation.tracklog import make_track_log

HIDDEN = {"roll_gravity": {}}
SEEDS = (11, 12, 13)
DURATION = 30.0

if __name__ == "__main__":
    out = Path(__file__).with_name("logs")
    out.mkdir(exist_ok=True)
    for i, seed in enumerate(SEEDS):
        log = make_track_log("sedan", duration=DURATION, seed=seed, hidden=HIDDEN, speed=(15.0, 25.0))
        path, _ = log.write(out / f"day1_run{i + 1}.csv")
        print(f"wrote {path} ({log.time.size} samples, hidden: {HIDDEN})")
