"""Where the time of ``diagbench run`` and of a batched ``simulate`` goes (CPU seconds per stage).

Three parts, each in a fresh Python process (so imports and numba's cache load count):

1. ``diagbench run SCENARIO --out TMP`` end to end, from process start to exit
   (wall clock, best of ``--repeat``), with the default plant loop and with
   ``DIAGBENCH_KERNEL=numpy``;
2. the same command's stages in one process: interpreter start, each import,
   loading the scenario, ``simulate(sc, 1, with_linear=True)`` (observer bank
   design, driver, actuator, steer path, plant loop, outputs, diagnosis, linear
   replay) and ``write_run_outputs`` (figures);
3. ``simulate(sc, --runs)`` (default 1000) by stage.

Stage times come from wrapping the functions named in the table (CPU time of
the process, all threads; nested stages are also counted in their parents).

Usage::

    python benchmarks/profile_run.py [--scenario fault_scenarios/paper_yaw_rate_fault.yaml] [--duration 10]
                                     [--runs 1000] [--repeat 3] [--json out.json]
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

# run in a child process: prints one JSON line {stage: cpu seconds}
CHILD = r'''
import sys, time, json
c_start = time.process_time()
stages = {"interpreter start (to the first line)": c_start}
def mark(name, c0):
    stages[name] = time.process_time() - c0
c0 = time.process_time(); import numpy; mark("import numpy", c0)
c0 = time.process_time(); import diagbench.cli.main, diagbench.simulation.scenario; mark("import diagbench.cli.main, scenario", c0)
c0 = time.process_time(); import diagbench.simulation.pipeline; mark("import diagbench.simulation.pipeline (observers, scipy)", c0)
c0 = time.process_time(); import diagbench.reporting.run; mark("import diagbench.reporting.run (matplotlib)", c0)
import diagbench.simulation.pipeline as B, diagbench.simulation.driver as D, diagbench.reporting.run as R
from vehicle_models.actuators import SteeringActuator
import vehicle_models.effects.chain as EC, vehicle_models.kernel as K, vehicle_models.integrate as I
from vehicle_models.plant import NonlinearPlant
def wrap(obj, name, key):
    orig = getattr(obj, name)
    def w(*a, **k):
        c0 = time.process_time(); out = orig(*a, **k)
        stages[key] = stages.get(key, 0.0) + time.process_time() - c0
        return out
    setattr(obj, name, w)
for obj, name, key in [(B, "preflight", "  observer bank design (preflight)"),
                       (B, "simulate_plant", "  simulate_plant (closed loop)"),
                       (D.PathFollower, "command", "    driver (PathFollower.command)"),
                       (SteeringActuator, "step", "    steering actuator (step)"),
                       (EC.SteerPath, "step", "    steer-path effects (SteerPath.step)"),
                       (K.PlantKernel, "advance", "    plant loop, compiled (PlantKernel.advance)"),
                       (K.PlantKernel, "advance_steer",
                        "    plant + actuator + steer path, compiled (PlantKernel.advance_steer)"),
                       (I, "rk4_step", "    plant loop, numpy (rk4_step)"),
                       (I, "_recorded_outputs", "    plant outputs at the ECU samples"),
                       (B, "run_diagnosis", "  sensors' diagnosis: observers, residuals (run_diagnosis)"),
                       (B, "replay_linear", "  linear model replay (with_linear)"),
                       (R, "save_figure", "  figures (fit_margins + savefig)")]:
    wrap(obj, name, key)
scenario, duration, n, out = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
c0 = time.process_time(); sc = diagbench.simulation.scenario.load_scenario(scenario).replace(duration=duration)
mark("load_scenario", c0)
c0 = time.process_time(); res = B.simulate(sc, n, with_linear=(n == 1)); mark("simulate", c0)
if n == 1:
    c0 = time.process_time(); R.write_run_outputs(res, out, force=True); mark("write_run_outputs", c0)
stages["total (process CPU)"] = time.process_time()
print(json.dumps(stages))
'''


def child(scenario, duration, n, out, env=None) -> dict:
    """Stage CPU times of one ``simulate`` (and, for ``n == 1``, the report) in a fresh process."""
    p = subprocess.run([sys.executable, "-c", CHILD, str(scenario), str(duration), str(n), str(out)],
                       capture_output=True, text=True, cwd=ROOT, env=env, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def cli_wall(scenario, duration, repeat, env) -> float:
    """Best wall time [s] of ``diagbench run`` (a ``duration``-long copy of the scenario), process start to exit.

    Only the scenario's ``vehicle`` path is rewritten for the copy (other relative file references are not).
    """
    import yaml

    best = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        data = yaml.safe_load(Path(scenario).read_text())
        data["duration"] = f"{duration} s"
        vehicle = Path(scenario).parent / str(data["vehicle"])
        if vehicle.exists():  # a path relative to the scenario (else a shipped vehicle's name)
            data["vehicle"] = str(vehicle.resolve())
        sc_path = Path(tmp) / "scenario.yaml"
        sc_path.write_text(yaml.safe_dump(data))
        exe = Path(sys.executable).with_name("diagbench")
        for _ in range(max(1, repeat)):
            t0 = time.perf_counter()
            subprocess.run([str(exe), "run", str(sc_path), "--out", str(Path(tmp) / "out"), "--force"],
                           capture_output=True, check=True, env=env, cwd=ROOT)
            best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "fault_scenarios" / "paper_yaw_rate_fault.yaml"))
    ap.add_argument("--duration", type=float, default=10.0, help="scenario length [s] (default 10)")
    ap.add_argument("--runs", type=int, default=1000, help="batch size of part 3 (default 1000; 0 skips it)")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many `diagbench run` calls")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    res: dict = {"load_average": list(os.getloadavg()), "duration_s": args.duration}
    loops = {"default": dict(os.environ), "numpy": {**os.environ, "DIAGBENCH_KERNEL": "numpy"}}
    loops["default"].pop("DIAGBENCH_KERNEL", None)
    print(f"load average {res['load_average'][0]:.2f}; {args.scenario} for {args.duration:g} s")
    for name, env in loops.items():
        res[f"diagbench run wall s ({name})"] = w = cli_wall(args.scenario, args.duration, args.repeat, env)
        print(f"diagbench run, process start to exit, plant loop {name}: {w:.3f} s (best of {args.repeat})")
    with tempfile.TemporaryDirectory() as tmp:
        for name, env in loops.items():
            child(args.scenario, args.duration, 1, Path(tmp) / "warm", env)  # numba cache, .pyc files
            st = res[f"stages run ({name})"] = child(args.scenario, args.duration, 1, Path(tmp) / "out", env)
            print(f"\nstages of `diagbench run`, plant loop {name} (CPU s):")
            for k, v in st.items():
                print(f"  {k:<62s} {v:8.3f}")
        if args.runs > 0:
            for name, env in loops.items():
                st = res[f"stages simulate {args.runs} ({name})"] = child(args.scenario, args.duration, args.runs,
                                                                           Path(tmp) / "x", env)
                print(f"\nstages of simulate(sc, {args.runs}), plant loop {name} (CPU s):")
                for k, v in st.items():
                    print(f"  {k:<62s} {v:8.3f}")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
