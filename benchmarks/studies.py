"""Runs per second and peak memory of a study sweep (and the time of ``tune`` on it).

Runs ``diagbench.studies.run_sweep`` on a study (default the shipped
``fault_scenarios/study_threshold_tuning.yaml``: 10 s double lane changes at
five speeds, random faults, half fault-free) in a fresh child process, so
that the peak resident memory is the sweep's own, then ``tune`` on the
result.  Prints one table; ``--json`` writes the same numbers.

Usage::

    python benchmarks/studies.py [--study FILE] [--runs 10000] [--batch-size 1000] [--json out.json]

What one sweep costs: each design (speed x maneuver x poles) simulates its
plant once (about 2.3 s for a 10 s run at 1 kHz) and designs its observer bank
once (about 0.4 s); every run then costs about 0.6 ms (sensors, faults,
observers, residuals, metrics and reductions, batched).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _child(study: str, runs: int, batch: int | None, out: str) -> dict:
    from diagbench.studies import load_study, load_sweep, run_sweep
    from diagbench.studies.tune import tune

    t0 = time.perf_counter()
    st = load_study(study, runs=runs)
    st.check()
    t1 = time.perf_counter()
    summary = run_sweep(st, out, batch_size=batch)
    t2 = time.perf_counter()
    res = tune(load_sweep(out, st.runs), st)
    t3 = time.perf_counter()
    designs = len({st.run(i).design_key for i in range(st.runs)})
    return {"runs": st.runs, "designs": designs, "batch_size": batch or st.batch_size, "check_s": t1 - t0,
            "sweep_s": t2 - t1, "runs_per_s": st.runs / (t2 - t1), "tune_s": t3 - t2,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "fault_free_runs": summary["fault_free_runs"], "demonstrated": res["demonstrated"],
            "recommended": {k: f"{v['value']:g} {v['unit']}" for k, v in res["recommended"].items()},
            "out_mb": sum(f.stat().st_size for f in Path(out).rglob("*") if f.is_file()) / 2**20}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study", default=str(ROOT / "fault_scenarios" / "study_threshold_tuning.yaml"))
    p.add_argument("--runs", type=int, default=10000)
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--json", default=None)
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        print(json.dumps(_child(a.study, a.runs, a.batch_size, a.child)))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, __file__, "--study", a.study, "--runs", str(a.runs), "--child", str(Path(tmp) / "out")]
        if a.batch_size:
            cmd += ["--batch-size", str(a.batch_size)]
        r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT).stdout)
    r.update({"python": platform.python_version(), "cpus": os.cpu_count(), "study": a.study})
    print(f"study {Path(a.study).name}: {r['runs']} runs, {r['designs']} designs, batch size {r['batch_size']}")
    print(f"{'check':>22s} {r['check_s']:8.1f} s")
    print(f"{'sweep':>22s} {r['sweep_s']:8.1f} s   {r['runs_per_s']:.0f} runs/s (one process)")
    print(f"{'tune':>22s} {r['tune_s']:8.1f} s")
    print(f"{'peak resident memory':>22s} {r['peak_rss_mb']:8.0f} MB")
    print(f"{'sweep folder':>22s} {r['out_mb']:8.1f} MB")
    print(f"{'recommended':>22s} {r['recommended']} (demonstrated: {r['demonstrated']}, "
          f"{r['fault_free_runs']} fault-free runs)")
    if a.json:
        Path(a.json).write_text(json.dumps(r, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
