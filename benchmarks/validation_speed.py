"""Speed of the validation loop on a 60-s, 100 Hz realistic log (issue: explain < 30 s, fit of 4 parameters < 15 s).

Builds a random-steer log of the shipped sedan with the troubles of a real one (steer held at 20 Hz,
a_y 40 ms late, a hidden 60 ms steering dead time, a start in a turn, a stray sample after a gap, error
codes and spikes), writes it as a CSV and times the CLI commands in this process (imports excluded):

    python benchmarks/validation_speed.py [--duration 60] [--steps 1]

Prints each command's wall time and its ratio to the budget (< 1 is within budget).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

BUDGET = {"explain": 30.0, "fit": 15.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--steps", type=int, default=1, help="explain --steps")
    a = ap.parse_args()
    from diagbench.cli.main import main as cli
    from diagbench.validation.tracklog import make_track_log
    from vehicle_models.params import load_vehicle

    v = load_vehicle("sedan")
    log = make_track_log(v, "random_steer", duration=a.duration, seed=11, hidden={"steering_dead_time":
                         {"dead_time": 0.06}}, held_steer_hz=20, sensor_delay={"ay": 0.04}, start_in_turn=True,
                         stray_sample_after_gap=5.0, error_codes=3, spikes=2)
    with tempfile.TemporaryDirectory() as tmp:
        data, mapping = log.write(Path(tmp) / "log.csv")
        common = ["--vehicle", "sedan", "--data", str(data)] + (["--mapping", str(mapping)] if mapping else [])
        runs = {
            "compare": ["compare", *common, "--out", f"{tmp}/c"],
            "fit": ["fit", *common, "--params", "cornering_stiffness_front,cornering_stiffness_rear,izz,"
                    "roll_stiffness", "--out", f"{tmp}/f"],
            "explain": ["explain", *common, "--steps", str(a.steps), "--out", f"{tmp}/e"],
        }
        print(f"log: {a.duration:g} s at 100 Hz, {log.time.size} samples (sedan, 20 Hz held steer, a_y 40 ms late, "
              "60 ms dead time)")
        for name, argv in runs.items():
            out = io.StringIO()
            t0 = time.perf_counter()
            with contextlib.redirect_stdout(out):
                code = cli(argv)
            sec = time.perf_counter() - t0
            last = out.getvalue().strip().splitlines()[-1] if out.getvalue().strip() else ""
            budget = BUDGET.get(name)
            ratio = f"  {sec / budget:.2f} x budget ({budget:g} s)" if budget else ""
            print(f"{name:8s} exit {code}  {sec:6.1f} s{ratio}\n         {last[:150]}")


if __name__ == "__main__":
    main()
