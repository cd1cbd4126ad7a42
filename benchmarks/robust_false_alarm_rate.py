"""Monte Carlo false-alarm rate of the robust method over mixed driving, with a Clopper-Pearson bound.

    python benchmarks/robust_false_alarm_rate.py [--hours 30] [--batch 500]

Mixed driving = equal shares of ten-second runs of these designs, sedan and
SUV alternating: straight at 5-40 m/s, steady cornering up to 7 m/s²,
ISO 3888-1 lane changes at 60-120 km/h, sine-with-dwell at 80 km/h (4 and 6
deg) and step steers at 100 km/h (2 and 3.5 deg); every run has its own noise
seed.  A run with any alarm is a false-alarm run (no fault is injected).
The rate per hour comes from the per-run probability (one-sided 95 %
Clopper-Pearson bound, then ``rate = -ln(1 - p) / T``).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import diagbench as db
from diagbench.studies.confidence import rate_per_hour, upper_bound

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = [
    {"kind": "straight", "speed": "5 m/s"},
    {"kind": "straight", "speed": "15 m/s"},
    {"kind": "straight", "speed": "40 m/s"},
    {"kind": "steady_state", "speed": "15 m/s", "radius": "40 m"},
    {"kind": "steady_state", "speed": "25 m/s", "radius": "90 m"},
    {"kind": "double_lane_change", "speed": "60 km/h"},
    {"kind": "double_lane_change", "speed": "85 km/h"},
    {"kind": "double_lane_change", "speed": "100 km/h"},
    {"kind": "double_lane_change", "speed": "120 km/h"},
    {"kind": "sine_with_dwell", "speed": "80 km/h", "amplitude": "4 deg"},
    {"kind": "sine_with_dwell", "speed": "80 km/h", "amplitude": "6 deg"},
    {"kind": "step_steer", "speed": "100 km/h", "amplitude": "2 deg"},
    {"kind": "step_steer", "speed": "100 km/h", "amplitude": "3.5 deg"},
]
RUN_TIME = 10.0


def main(hours: float, batch: int) -> None:
    base = db.load_scenario(ROOT / "fault_scenarios" / "robust_dlc_100kmh.yaml").replace(duration=f"{RUN_TIME:g} s")
    total = int(round(hours * 3600 / RUN_TIME))
    per = max(1, total // (2 * len(DESIGNS)))
    runs = alarms = 0
    t0 = time.perf_counter()
    for d, man in enumerate(DESIGNS):
        for v, vehicle in enumerate(("sedan", "suv")):
            done = 0
            while done < per:
                n = min(batch, per - done)
                seed = 1000 * (2 * d + v) + done  # distinct seeds per batch: every run its own noise
                r = db.simulate(base.replace(maneuver=man, vehicle=vehicle, seed=seed), n)
                k = sum(bool(m["alarms"]) for m in r.metrics)
                alarms += k
                runs += n
                done += n
                if k:
                    print(f"  {k} false-alarm run(s): {vehicle} {man}", flush=True)
            print(f"{vehicle:5s} {man}: {per} runs; total {runs} runs, {alarms} with an alarm "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    h = runs * RUN_TIME / 3600
    p_up = float(upper_bound(alarms, runs, 0.95))
    print(f"\n{alarms} false-alarm runs in {runs} fault-free ten-second runs ({h:.1f} h of driving): "
          f"rate {alarms / h:.3g} /h, 95 % upper bound {rate_per_hour(p_up, RUN_TIME):.3g} /h "
          f"(target < 0.1 /h); {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=30.0)
    ap.add_argument("--batch", type=int, default=500)
    a = ap.parse_args()
    main(a.hours, a.batch)
