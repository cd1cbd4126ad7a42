"""500 Monte Carlo runs of the 100 km/h lane change, re-evaluated at four threshold settings (public API only).

Run: python examples/monte_carlo_thresholds.py [N_RUNS]
"""
import sys

import diagbench as db

n = int(sys.argv[1]) if len(sys.argv) > 1 else 500
scenario = db.load_scenario("fault_scenarios/paper_dlc_100kmh.yaml")
runs = db.simulate(scenario, n_runs=n)                       # one batch; run i has its own noise seed
settings = {"paper": {}, "x1.5": 1.5, "x2": 2.0, "x3": 3.0}  # factors on the scenario's thresholds
print(f"{'thresholds':10s} {'a_y [m/s2]':>10s} {'yaw [deg/s]':>11s} {'false-alarm runs':>17s} {'alarms/run':>10s}")
for label, factor in settings.items():
    thr = {s: v * (factor or 1.0) for s, v in scenario.diagnosis.thresholds.items()}
    rows = runs.reevaluate(thresholds=thr).table()            # residuals only, no new simulation
    rows = rows.to_dict("records") if hasattr(rows, "to_dict") else rows
    fa = sum(r["false_alarm"] for r in rows)
    alarms = sum(r["n_alarms"] for r in rows) / len(rows)
    print(f"{label:10s} {thr['ay']:10.2f} {thr['yaw_rate'] * 57.2958:11.2f} {fa:>8d} / {len(rows):<6d} {alarms:10.2f}")
