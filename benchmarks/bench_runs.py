"""Runs per second of diagbench, and of python-control on the same plant and inputs.

Measures, in one process:

1. the full pipeline ``diagbench.batch.simulate`` (closed-loop driver and
   steering actuator, nonlinear plant at 1 kHz, sensors, faults, observer bank,
   residuals, metrics) on ``fault_scenarios/paper_yaw_rate_fault.yaml`` for a
   batch of 1 and a batch of ``--runs`` (default 1000) runs in one call;
2. the plant alone, open loop: the road-wheel steer of one closed-loop run is
   recorded at the plant rate (``simulate_plant``) and replayed, with the
   scenario's speed, into the same ``NonlinearPlant`` of the sedan by

   * diagbench: ``vehicle_models.integrate.simulate`` (RK4, 1 kHz, input held
     over each step), batches of 1 and ``--runs``;
   * python-control: ``control.input_output_response`` on a
     ``control.nlsys`` whose ``updfcn(t, x, u, params)`` wraps
     ``plant.derivatives`` (one run per call; the default solver, which is
     ``solve_ivp`` RK45 with rtol 1e-3, atol 1e-6, and the same with
     ``solve_ivp_method='RK45'`` given explicitly).

It checks that the two plant integrations agree (max |yaw-rate difference| /
peak yaw rate), separating the solver-tolerance part (a tight-tolerance
python-control run) from the input-hold part (python-control interpolates the
input samples linearly, diagbench holds them; ``--zoh-check`` replays a
staircase input with tight tolerances to show the rest vanishes, ~100 s).

Usage::

    python benchmarks/bench_runs.py [--runs 1000] [--repeat 2] [--json out.json] [--zoh-check]

Times are the best of ``--repeat`` calls (python-control: best of
``max(3, repeat)``).  Ratios are diagbench runs/s over python-control runs/s.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "fault_scenarios" / "paper_yaw_rate_fault.yaml"


def best_time(fn, repeat: int):
    """Best wall time [s] of ``repeat`` calls of ``fn()`` and the last result."""
    best, out = np.inf, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def record_inputs(scenario):
    """Closed-loop steer and speed at the plant rate, the initial state and the yaw rate of one run."""
    from diagbench.batch import simulate_plant
    from vehicle_models.plant import NonlinearPlant

    if scenario.plant_model != "nonlinear":
        raise SystemExit(f"{scenario.source}: expected plant.model 'nonlinear', got {scenario.plant_model!r}")
    _, rec, steer_plant, speed_plant = simulate_plant(scenario, 1, record_every=1)
    plant = NonlinearPlant(scenario.vehicle)
    t = np.arange(steer_plant.shape[1]) / scenario.plant_rate
    x0 = plant.x0(1)[0]
    if scenario.maneuver.closed_loop:  # simulate_plant starts the plant on the path
        path, names = scenario.maneuver.path, plant.state_names
        x0[names.index("X")], x0[names.index("Y")] = path.X[0], path.Y[0]
        x0[names.index("yaw")] = path.heading[0]
    return plant, t, steer_plant[0], np.asarray(speed_plant, float), x0, rec["yaw_rate"][0]


def diagbench_replay(plant, t, steer, speed, x0, n: int) -> np.ndarray:
    """Open-loop RK4 replay of ``n`` identical runs; states (n, T, nx)."""
    from vehicle_models.integrate import simulate as rk4_simulate

    u = np.broadcast_to(np.stack([steer, speed], axis=-1), (n, t.size, 2))
    return rk4_simulate(plant.derivatives, np.tile(x0, (n, 1)), t, u)


def pc_system(plant):
    """``control.nlsys`` wrapping ``plant.derivatives`` (outputs = states)."""
    import control as ct

    def updfcn(t, x, u, params):
        return plant.derivatives(t, x[None, :], u[None, :])[0]

    return ct.nlsys(updfcn, None, inputs=list(plant.input_names), states=list(plant.state_names),
                    outputs=list(plant.state_names), name="sedan_nonlinear")


def pc_replay(sys_, t, steer, speed, x0, **kwargs) -> np.ndarray:
    """One python-control run; states (nx, T) at ``t``."""
    import control as ct

    resp = ct.input_output_response(sys_, t, np.stack([steer, speed]), x0, **kwargs)
    return np.asarray(resp.states)


def staircase(t, steer, speed, eps=1e-7):
    """Time points and inputs whose linear interpolation is the zero-order hold of the samples."""
    n = t.size
    t2 = np.empty(2 * n - 1)
    t2[0::2], t2[1::2] = t, t[1:] - eps
    u = np.stack([steer, speed])
    u2 = np.empty((2, 2 * n - 1))
    u2[:, 0::2], u2[:, 1::2] = u, u[:, :-1]
    return t2, u2


def run(n_runs: int = 1000, repeat: int = 2, zoh_check: bool = False, log=print) -> dict:
    """All measurements; returns a JSON-able mapping."""
    import control as ct
    import scipy

    from diagbench.scenario import load_scenario
    from diagbench.batch import simulate

    sc = load_scenario(SCENARIO)
    res: dict = {
        "date": _dt.date.today().isoformat(),
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
                    "control": ct.__version__},
        "scenario": str(SCENARIO.relative_to(ROOT)),
        "duration_s": sc.duration, "plant_rate_hz": sc.plant_rate, "ecu_rate_hz": sc.diagnosis.ecu_rate,
        "repeat": repeat, "rows": [],
    }

    def row(what, n, seconds):
        res["rows"].append({"what": what, "runs": n, "seconds": seconds, "runs_per_s": n / seconds})
        log(f"  {what:<64s} {n:>5d} {seconds:>9.3f} {n / seconds:>10.3f}")

    log(f"{res['scenario']}: {sc.duration:g} s at {sc.plant_rate:g} Hz plant / {sc.diagnosis.ecu_rate:g} Hz ECU")
    log(f"  {'what':<64s} {'runs':>5s} {'seconds':>9s} {'runs/s':>10s}")
    for n in (1, n_runs):
        sec, _ = best_time(lambda: simulate(sc, n), repeat)
        row("full pipeline, diagbench.batch.simulate", n, sec)
    full_n = res["rows"][-1]["runs_per_s"]

    plant, t, steer, speed, x0, yaw_closed = record_inputs(sc)
    for n in (1, n_runs):
        sec, xs = best_time(lambda: diagbench_replay(plant, t, steer, speed, x0, n), repeat)
        row("plant only, diagbench RK4 1 kHz (integrate.simulate)", n, sec)
        if n == 1:
            x_db = xs[0]
    db_1, db_n = res["rows"][-2]["runs_per_s"], res["rows"][-1]["runs_per_s"]
    del xs

    sys_ = pc_system(plant)
    pc_repeat = max(3, repeat)
    sec, x_pc = best_time(lambda: pc_replay(sys_, t, steer, speed, x0), pc_repeat)
    row("plant only, python-control default (RK45 rtol 1e-3 atol 1e-6)", 1, sec)
    pc_1 = res["rows"][-1]["runs_per_s"]
    sec, x_rk45 = best_time(lambda: pc_replay(sys_, t, steer, speed, x0, solve_ivp_method="RK45"), pc_repeat)
    row("plant only, python-control solve_ivp_method='RK45'", 1, sec)
    res["python_control_solver"] = ("control.input_output_response default: scipy solve_ivp RK45, rtol 1e-3, "
                                    "atol 1e-6, t_eval = the 1 kHz input grid, input linearly interpolated; "
                                    "ratios use this default run")

    res["ratios"] = {"plant_only_1_run": db_1 / pc_1, f"plant_only_{n_runs}_runs": db_n / pc_1,
                     f"full_pipeline_{n_runs}_runs": full_n / pc_1}
    log("ratios (diagbench runs/s / python-control runs/s, python-control = 1 run per call):")
    for k, v in res["ratios"].items():
        log(f"  {k:<44s} {v:10.3f}")

    iy = plant.state_names.index("yaw_rate")
    peak = float(np.max(np.abs(x_db[:, iy])))
    tight = dict(solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    x_tight = pc_replay(sys_, t, steer, speed, x0, **tight)
    agree = {
        "peak_yaw_rate_rad_s": peak,
        "closed_loop_vs_open_loop_replay": float(np.max(np.abs(x_db[:, iy] - yaw_closed))) / peak,
        "python_control_default_vs_diagbench": float(np.max(np.abs(x_pc[iy] - x_db[:, iy]))) / peak,
        "python_control_RK45_vs_default": float(np.max(np.abs(x_rk45[iy] - x_pc[iy]))) / peak,
        "python_control_rtol1e-10_vs_diagbench": float(np.max(np.abs(x_tight[iy] - x_db[:, iy]))) / peak,
        "python_control_default_vs_rtol1e-10": float(np.max(np.abs(x_pc[iy] - x_tight[iy]))) / peak,
    }
    if zoh_check:
        t2, u2 = staircase(t, steer, speed)
        x_zoh = np.asarray(ct.input_output_response(sys_, t2, u2, x0, evaluation_times=t, **tight).states)
        agree["python_control_zoh_rtol1e-10_vs_diagbench"] = float(np.max(np.abs(x_zoh[iy] - x_db[:, iy]))) / peak
    res["agreement_max_abs_yaw_rate_diff_over_peak"] = agree
    log(f"agreement: max |yaw-rate difference| / peak yaw rate ({peak:.4f} rad/s):")
    for k, v in agree.items():
        if k != "peak_yaw_rate_rad_s":
            log(f"  {k:<44s} {v:10.2e}")
    log("  (python-control interpolates the input samples linearly, diagbench holds each over its 1 ms step)")
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="batch size of the large batch (default 1000)")
    ap.add_argument("--repeat", type=int, default=2, help="time each diagbench call this many times, keep the best")
    ap.add_argument("--json", type=Path, default=None, help="also write the results to this JSON file")
    ap.add_argument("--zoh-check", action="store_true",
                    help="also replay a zero-order-hold input into python-control with tight tolerances (~100 s)")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.repeat < 1:
        ap.error("--runs and --repeat must be >= 1")
    t0 = time.perf_counter()
    res = run(args.runs, args.repeat, args.zoh_check)
    res["total_seconds"] = time.perf_counter() - t0
    print(f"total {res['total_seconds']:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
