"""Plant steps per second of diagbench (compiled kernel and numpy), python-control and scipy, one process.

Measures, in one process, on ``fault_scenarios/paper_yaw_rate_fault.yaml`` made
``--duration`` (default 10) seconds long:

1. the full pipeline ``diagbench.simulate(scenario, n)`` (closed-loop driver and
   steering actuator, nonlinear plant at 1 kHz, sensors, faults, observer bank,
   residuals, metrics) for n = 1 and n = ``--runs`` (default 1000), with the
   default plant loop (the numba kernel where numba is installed) and with
   ``DIAGBENCH_KERNEL=numpy``;
2. the plant alone, open loop: the road-wheel steer of one closed-loop run is
   recorded at the plant rate (``simulate_plant``) and replayed, with the
   scenario's speed and initial state, into the same ``NonlinearPlant``:

   * diagbench: ``vehicle_models.integrate.run_plant`` (RK4, 1 kHz, input held
     over each step, outputs recorded at the ECU rate), batches of 1, 200 and
     ``--runs``, ``kernel='numba'`` and ``kernel='numpy'``; the largest batch
     also on one numba thread;
   * python-control: ``control.input_output_response`` on a ``control.nlsys``
     wrapping ``plant.derivatives`` (one run per call; its default solver,
     scipy ``solve_ivp`` RK45 with rtol 1e-3, atol 1e-6, input interpolated
     linearly), evaluated on the 1 kHz grid;
   * scipy: ``solve_ivp`` (RK45, default tolerances, ``t_eval`` the 1 kHz
     grid) on the same ``plant.derivatives`` with the input held (ZOH) as in
     diagbench.

"Per core" divides by the CPU time of the process (all threads), so it does
not depend on how many threads ran; "runs/s" is wall clock.  Ratios are
diagbench runs/s (wall) over python-control's (scipy's) runs/s for one run;
neither has a batch axis, so n runs cost them n calls.  It also checks that
the integrations agree (max |yaw-rate difference| / peak yaw rate), separating
the solver-tolerance part (a tight-tolerance python-control run) from the
input-hold part (``--zoh-check``: a staircase input with tight tolerances,
~100 s).

Usage::

    python benchmarks/bench_runs.py [--runs 1000] [--repeat 2] [--duration 10] [--json out.json]
                                    [--zoh-check] [--no-numpy-pipeline]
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
    """Best wall time [s] of ``repeat`` calls of ``fn()``, the CPU time [s] of that call, and its result."""
    best, cpu, out = np.inf, np.nan, None
    for _ in range(max(1, repeat)):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        wall, c = time.perf_counter() - t0, time.process_time() - c0
        if wall < best:
            best, cpu = wall, c
    return best, cpu, out


class kernel_env:
    """``DIAGBENCH_KERNEL`` set to ``value`` inside the block (``None``: unset)."""

    def __init__(self, value):
        self.value = value

    def __enter__(self):
        self.saved = os.environ.get("DIAGBENCH_KERNEL")
        os.environ.pop("DIAGBENCH_KERNEL", None)
        if self.value is not None:
            os.environ["DIAGBENCH_KERNEL"] = self.value

    def __exit__(self, *exc):
        os.environ.pop("DIAGBENCH_KERNEL", None)
        if self.saved is not None:
            os.environ["DIAGBENCH_KERNEL"] = self.saved


def record_inputs(scenario):
    """Closed-loop steer and speed at the plant rate, the initial state and the yaw rate of one run."""
    from diagbench.simulation.pipeline import simulate_plant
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


def diagbench_replay(plant, t, steer, speed, x0, n: int, kernel: str, every: int) -> dict:
    """Open-loop RK4 replay of ``n`` identical runs through ``run_plant``; signals (n, R) at every ``every`` steps."""
    from vehicle_models.integrate import run_plant

    return run_plant(plant, t, speed, np.broadcast_to(steer, (n, t.size)), x0=np.tile(x0, (n, 1)),
                     record=np.arange(0, t.size, every), kernel=kernel)[1]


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


def scipy_replay(plant, t, steer, speed, x0) -> np.ndarray:
    """One ``solve_ivp`` run (RK45, default tolerances), input held as in diagbench; states (nx, T)."""
    from scipy.integrate import solve_ivp

    u = np.stack([steer, speed], axis=-1)

    def fun(tt, x):
        k = min(max(int(np.searchsorted(t, tt, side="right")) - 1, 0), t.size - 1)
        return plant.derivatives(tt, x[None, :], u[k][None, :])[0]

    return solve_ivp(fun, (t[0], t[-1]), x0, method="RK45", t_eval=t).y


def staircase(t, steer, speed, eps=1e-7):
    """Time points and inputs whose linear interpolation is the zero-order hold of the samples."""
    n = t.size
    t2 = np.empty(2 * n - 1)
    t2[0::2], t2[1::2] = t, t[1:] - eps
    u = np.stack([steer, speed])
    u2 = np.empty((2, 2 * n - 1))
    u2[:, 0::2], u2[:, 1::2] = u, u[:, :-1]
    return t2, u2


def _numba_info():
    try:
        import numba
    except ImportError:
        return None, 1
    return numba.__version__, numba.get_num_threads()


def run(n_runs: int = 1000, repeat: int = 2, duration: float = 10.0, zoh_check: bool = False,
        numpy_pipeline: bool = True, log=print) -> dict:
    """All measurements; returns a JSON-able mapping."""
    import control as ct
    import scipy

    from diagbench import load_scenario, simulate
    from vehicle_models.kernel import loop as kernel
    sc = load_scenario(SCENARIO).replace(duration=duration)
    nb_version, threads = _numba_info()
    have_kernel = kernel.available()
    steps_per_run = int(round(sc.duration * sc.plant_rate))
    every = int(round(sc.plant_rate / sc.diagnosis.ecu_rate))
    res: dict = {
        "date": _dt.date.today().isoformat(),
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
                    "control": ct.__version__, "numba": nb_version, "numba_threads": threads,
                    "load_average": list(os.getloadavg())},
        "scenario": str(SCENARIO.relative_to(ROOT)), "duration_s": sc.duration, "plant_rate_hz": sc.plant_rate,
        "ecu_rate_hz": sc.diagnosis.ecu_rate, "plant_steps_per_run": steps_per_run, "repeat": repeat, "rows": [],
    }

    def row(what, loop, n, wall, cpu):
        r = {"what": what, "loop": loop, "runs": n, "wall_s": wall, "cpu_s": cpu, "runs_per_s": n / wall,
             "msteps_per_s_per_core": n * steps_per_run / cpu / 1e6}
        res["rows"].append(r)
        log(f"  {what:<46s} {loop:<12s} {n:>5d} {wall:>8.3f} {cpu:>8.3f} {n / wall:>9.2f} "
            f"{r['msteps_per_s_per_core']:>9.3f}")
        return r

    def rate(what, loop, n):
        return next(r["runs_per_s"] for r in res["rows"] if (r["what"], r["loop"], r["runs"]) == (what, loop, n))

    log(f"{res['scenario']} for {sc.duration:g} s: {steps_per_run} plant steps per run at {sc.plant_rate:g} Hz, "
        f"ECU {sc.diagnosis.ecu_rate:g} Hz; numba {nb_version or 'not installed'}, {threads} thread(s), "
        f"load average {res['machine']['load_average'][0]:.2f}")
    log(f"  {'what':<46s} {'loop':<12s} {'runs':>5s} {'wall s':>8s} {'cpu s':>8s} {'runs/s':>9s} {'Msteps/s/core':>9s}")
    pipeline_loops = (["numba"] if have_kernel else []) + (["numpy"] if numpy_pipeline or not have_kernel else [])
    for loop in pipeline_loops:
        with kernel_env(None if loop == "numba" else "numpy"):
            simulate(sc, 1)  # warm: numba's cache loaded, observer design caches filled
            for n in (1, n_runs):
                wall, cpu, _ = best_time(lambda: simulate(sc, n), repeat if n == 1 else 1)
                row("full pipeline, diagbench.simulate", loop, n, wall, cpu)

    plant, t, steer, speed, x0, yaw_closed = record_inputs(sc)
    x_db = None
    sizes = sorted({1, 200, n_runs})
    for loop in (["numba"] if have_kernel else []) + ["numpy"]:
        diagbench_replay(plant, t[:50], steer[:50], speed[:50], x0, 1, loop, every)  # warm
        for n in sizes:
            wall, cpu, out = best_time(lambda: diagbench_replay(plant, t, steer, speed, x0, n, loop, every),
                                       repeat if n < n_runs else 1)
            row("plant only, run_plant RK4 1 kHz", loop, n, wall, cpu)
            if n == 1 and x_db is None:
                x_db = out["yaw_rate"][0]
            del out
    if have_kernel and threads > 1:
        import numba

        numba.set_num_threads(1)
        try:
            wall, cpu, _ = best_time(lambda: diagbench_replay(plant, t, steer, speed, x0, n_runs, "numba", every), 1)
        finally:
            numba.set_num_threads(threads)
        row("plant only, run_plant RK4 1 kHz", "numba 1 thr", n_runs, wall, cpu)

    sys_ = pc_system(plant)
    pc_repeat = max(3, repeat)
    wall, cpu, x_pc = best_time(lambda: pc_replay(sys_, t, steer, speed, x0), pc_repeat)
    row("plant only, python-control (RK45 1e-3/1e-6)", "scipy RK45", 1, wall, cpu)
    wall, cpu, x_sp = best_time(lambda: scipy_replay(plant, t, steer, speed, x0), pc_repeat)
    row("plant only, scipy solve_ivp (RK45 1e-3/1e-6)", "scipy RK45", 1, wall, cpu)
    res["python_control_solver"] = ("control.input_output_response default: scipy solve_ivp RK45, rtol 1e-3, "
                                    "atol 1e-6, t_eval = the 1 kHz grid, input linearly interpolated")

    pc_1 = rate("plant only, python-control (RK45 1e-3/1e-6)", "scipy RK45", 1)
    sp_1 = rate("plant only, scipy solve_ivp (RK45 1e-3/1e-6)", "scipy RK45", 1)
    ratios = {}
    for loop in (["numba"] if have_kernel else []) + ["numpy"]:
        for n in (1, n_runs):
            r = rate("plant only, run_plant RK4 1 kHz", loop, n)
            ratios[f"plant {loop} {n} run(s) / python-control"] = r / pc_1
            ratios[f"plant {loop} {n} run(s) / solve_ivp"] = r / sp_1
    for loop in pipeline_loops:
        ratios[f"full pipeline {loop} {n_runs} runs / python-control plant"] = (
            rate("full pipeline, diagbench.simulate", loop, n_runs) / pc_1)
    res["ratios"] = ratios
    log("ratios (runs/s, wall; python-control and solve_ivp: one run per call):")
    for k, v in ratios.items():
        log(f"  {k:<58s} {v:10.2f}")

    iy = plant.state_names.index("yaw_rate")
    peak = float(np.max(np.abs(x_db)))
    tight = dict(solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    x_tight = pc_replay(sys_, t, steer, speed, x0, **tight)
    idx = np.arange(0, t.size, every)  # diagbench recorded the ECU samples
    agree = {
        "peak_yaw_rate_rad_s": peak,
        "closed_loop_vs_open_loop_replay": float(np.max(np.abs(x_db - yaw_closed[idx]))) / peak,
        "python_control_default_vs_diagbench": float(np.max(np.abs(x_pc[iy, idx] - x_db))) / peak,
        "scipy_solve_ivp_zoh_vs_diagbench": float(np.max(np.abs(x_sp[iy, idx] - x_db))) / peak,
        "python_control_rtol1e-10_vs_diagbench": float(np.max(np.abs(x_tight[iy, idx] - x_db))) / peak,
        "python_control_default_vs_rtol1e-10": float(np.max(np.abs(x_pc[iy] - x_tight[iy]))) / peak,
    }
    if zoh_check:
        t2, u2 = staircase(t, steer, speed)
        x_zoh = np.asarray(ct.input_output_response(sys_, t2, u2, x0, evaluation_times=t, **tight).states)
        agree["python_control_zoh_rtol1e-10_vs_diagbench"] = float(np.max(np.abs(x_zoh[iy, idx] - x_db))) / peak
    res["agreement_max_abs_yaw_rate_diff_over_peak"] = agree
    log(f"agreement: max |yaw-rate difference| / peak yaw rate ({peak:.4f} rad/s):")
    for k, v in agree.items():
        if k != "peak_yaw_rate_rad_s":
            log(f"  {k:<44s} {v:10.2e}")
    log("  (python-control interpolates the input samples linearly; diagbench and the solve_ivp run hold each "
        "over its 1 ms step)")
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="batch size of the large batch (default 1000)")
    ap.add_argument("--repeat", type=int, default=2, help="time each small call this many times, keep the best")
    ap.add_argument("--duration", type=float, default=10.0, help="scenario length [s] (default 10)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results to this JSON file")
    ap.add_argument("--zoh-check", action="store_true",
                    help="also replay a zero-order-hold input into python-control with tight tolerances (~100 s)")
    ap.add_argument("--no-numpy-pipeline", action="store_true",
                    help="skip the full pipeline with DIAGBENCH_KERNEL=numpy (the slowest part)")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.repeat < 1 or not args.duration > 0:
        ap.error("--runs and --repeat must be >= 1, --duration > 0")
    t0 = time.perf_counter()
    res = run(args.runs, args.repeat, args.duration, args.zoh_check, not args.no_numpy_pipeline)
    res["total_seconds"] = time.perf_counter() - t0
    print(f"total {res['total_seconds']:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
