"""The validation loop on realistic test-track logs of the shipped sedan: compare, then explain --steps 3.

    python benchmarks/real_logs.py [--out DIR] [--scale 1.0] [--seed 0]

The logs come from diagbench.validation.tracklog (one car, one day): the sedan's true car
has a hidden 60 ms steering dead time, an accelerometer that reports 40 ms after the
gyros, a CAN steer held at 20 Hz, and tyres that saturate in the step steer.  Each log
also carries what the user's real logs had (a start mid-turn, a stray sample after a
gap, error codes, spikes, braking out of the manoeuvre, a deg/rad mix-up in a mapping).

Each log is written to a file and run through the CLI entry point (diagbench.cli.main.main)
as a user would: `diagbench compare` and `diagbench explain --steps 3`.  Printed per log:
the exit code and wall time of each command, the overall NRMSE of compare, explain's
overall NRMSE before (step 0) and after (last step) and the verdict of every step; a
command that fails prints its message instead (features not built yet show up here).
"""
import argparse
import contextlib
import io
import json
import tempfile
import time
import traceback
from pathlib import Path

TRUTH = {"hidden": {"steering_dead_time": {"dead_time": 0.06}}, "sensor_delay": {"ay": 0.04},
         "held_steer_hz": 20}
#: name -> (make_track_log arguments, file format, mapping error)
LOGS = {
    "random_vbo": (dict(maneuver="random_steer", duration=60.0, speed=(30 / 3.6, 70 / 3.6), start_in_turn=True,
                        stray_sample_after_gap=5.0, error_codes=2, spikes=2, steering_wheel=True), "vbo", None),
    "step_csv": (dict(maneuver="step_steer", duration=30.0, brake_from=23.0, error_codes=1), "csv", None),
    "sweep_csv": (dict(maneuver="sine_sweep", duration=40.0, stray_sample_after_gap=3.0), "csv", None),
    "mixup_vbo": (dict(maneuver="random_steer", duration=30.0, steering_wheel=True), "vbo", "deg_rad_mixup"),
}


def run_cli(argv):
    """``diagbench.cli.main.main(argv)`` -> (exit code, stdout, stderr, seconds); exceptions become code -1."""
    from diagbench.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(argv)
    except SystemExit as e:
        rc = e.code if isinstance(e.code, int) else 2
    except Exception:  # noqa: BLE001 - a crash of one command must not stop the others
        rc = -1
        err.write(traceback.format_exc(limit=3))
    return rc, out.getvalue(), err.getvalue(), time.perf_counter() - t0


def first_line(text):
    lines = [s for s in text.strip().splitlines() if s.strip()]
    return lines[-1].strip() if lines else ""


def one_log(name, log, fmt, mapping_error, folder):
    data, mapping = log.write(folder / f"{name}.{fmt}", fmt=fmt, mapping_error=mapping_error)
    common = ["--vehicle", "sedan", "--data", str(data)] + (["--mapping", str(mapping)] if mapping else [])
    truth = (f"truth: {log.maneuver}, {log.time.size} samples, hidden {log.hidden}, delays {log.delays}, "
             f"held {log.held_hz} Hz, stray {log.stray_time}, error codes {log.error_index.size} samples, "
             f"spikes {sum(v.size for v in log.spike_index.values())}, brake_from {log.brake_from}, "
             f"start_in_turn {log.start_in_turn}, mapping error {mapping_error}")
    print(f"\n== {name} ({data.name}{', ' + mapping.name if mapping else ''})\n   {truth}")
    rc, out, err, sec = run_cli(["compare", *common, "--out", str(folder / f"{name}_compare")])
    print(f"   compare: exit {rc}, {sec:.1f} s")
    if rc == 0:
        doc = json.loads((folder / f"{name}_compare" / "compare.json").read_text())
        fits = ", ".join(f"{k} {doc['signals'][k]['fit_percent']:.1f} %" for k in ("ay", "yaw_rate", "roll_rate"))
        print(f"     overall NRMSE {doc['overall_nrmse']:.3f} (fit {fits})")
    else:
        print(f"     {first_line(err) or first_line(out)}")
    rc, out, err, sec = run_cli(["explain", *common, "--steps", "3", "--out", str(folder / f"{name}_explain")])
    print(f"   explain --steps 3: exit {rc}, {sec:.1f} s")
    if rc != 0:
        print(f"     {first_line(err) or first_line(out)}")
        return
    doc = json.loads((folder / f"{name}_explain" / "explain.json").read_text())
    hist = doc["error_history"]
    print(f"     overall NRMSE before {hist[0]['overall_nrmse']:.3f} -> after {hist[-1]['overall_nrmse']:.3f} "
          f"(noise floor {doc.get('noise_floor', {}).get('overall_nrmse', float('nan')):.3f})")
    for i, h in enumerate(hist):
        print(f"     step {i}: {h['model']}: {h['overall_nrmse']:.3f}")
    for i, s in enumerate(doc.get("steps", [doc])):
        params = ", ".join(f"{k}={v:.4g}" for k, v in (s.get("verdict_params") or {}).items())
        print(f"     verdict {i + 1}: {s['verdict']}" + (f" ({params})" if params else ""))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="folder for the logs and the outputs (default: a temporary one)")
    ap.add_argument("--scale", type=float, default=1.0, help="factor on every log's duration")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    from diagbench.validation.tracklog import make_track_day
    from vehicle_models.params import load_vehicle

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(a.out or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        try:
            runs = [dict(opts, duration=opts["duration"] * a.scale) for opts, _, _ in LOGS.values()]
            day = make_track_day(load_vehicle("sedan"), runs, seed=a.seed, **TRUTH)
        except Exception:  # noqa: BLE001
            print(f"could not build the logs:\n{traceback.format_exc(limit=4)}")
            return
        print(f"built {len(day)} logs of the sedan in {time.perf_counter() - t0:.1f} s; the true car: {TRUTH}")
        for (name, (_, fmt, mapping_error)), log in zip(LOGS.items(), day):
            try:
                one_log(name, log, fmt, mapping_error, folder)
            except Exception:  # noqa: BLE001 - report and go on with the next log
                print(f"   {name} failed:\n{traceback.format_exc(limit=4)}")
        print(f"\ntotal {time.perf_counter() - t0:.1f} s" + (f"; outputs in {folder}" if a.out else ""))


if __name__ == "__main__":
    main()
