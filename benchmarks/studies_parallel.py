"""Wall time, runs per second and peak memory of a study sweep in one process, local workers and a Dask cluster.

Runs ``diagbench.studies.run_sweep`` on the same study (default the shipped
``fault_scenarios/study_threshold_tuning.yaml``, 10,000 runs of 10 s) once per
mode, each in a fresh child process:

* ``1``: ``workers=1``, in the child process itself;
* ``2`` (or any N): ``workers=N`` local worker processes;
* ``dask``: a ``dask.distributed.LocalCluster(n_workers=2, threads_per_worker=1)``
  started in the child (its start is timed apart), ``scheduler=`` its address;
* ``dask-notrim``: the same, without the ``MALLOC_TRIM_THRESHOLD_=65536`` that
  dask's nanny sets in its workers by default (``distributed.nanny.pre-spawn-environ``):
  it makes glibc hand every large array back to the system, which costs this
  workload a good part of its speed.

Peak memory is the largest sum of the resident memory of the child and all its
descendants (workers, nanny processes), sampled every 50 ms with psutil.
Every mode must write the same ``results.csv`` (its SHA-256 is compared).
Prints one table with the ratios to one process; ``--json`` writes the numbers.
On a shared machine, ``--repeat N`` runs the modes N times in turn and keeps
each mode's fastest sweep (the load average is printed with it).

Usage::

    python benchmarks/studies_parallel.py [--runs 10000] [--batch-size N] [--modes 1,2,dask,dask-notrim] [--repeat 1] [--json out.json]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _child(study: str, runs: int, batch: int | None, mode: str, out: str) -> dict:
    from diagbench.studies import load_study, load_sweep, run_sweep
    from diagbench.studies.tune import tune

    t0 = time.perf_counter()
    st = load_study(study, runs=runs)
    st.check()
    t1 = time.perf_counter()
    cluster, cluster_s, kw = None, 0.0, {"workers": 1}
    if mode.startswith("dask"):
        import dask
        from distributed import LocalCluster

        if mode == "dask-notrim":
            dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None})
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        cluster_s = time.perf_counter() - t1
        kw = {"scheduler": cluster.scheduler_address}
    elif mode != "1":
        kw = {"workers": int(mode)}
    t2 = time.perf_counter()
    run_sweep(st, out, batch_size=batch, **kw)
    t3 = time.perf_counter()
    if cluster is not None:
        cluster.close()
    t4 = time.perf_counter()
    res = tune(load_sweep(out, st.runs), st)
    t5 = time.perf_counter()
    return {"mode": mode, "runs": st.runs, "batch_size": batch or st.batch_size, "check_s": t1 - t0,
            "cluster_s": cluster_s, "sweep_s": t3 - t2, "runs_per_s": st.runs / (t3 - t2), "tune_s": t5 - t4,
            "total_s": (t1 - t0) + cluster_s + (t3 - t2) + (t5 - t4),
            "results_sha256": hashlib.sha256((Path(out) / "results.csv").read_bytes()).hexdigest(),
            "recommended": {k: f"{v['value']:g} {v['unit']}" for k, v in res["recommended"].items()}}


def _tree_rss(pid: int) -> int:
    import psutil

    try:
        p = psutil.Process(pid)
        procs = [p] + p.children(recursive=True)
    except psutil.Error:
        return 0
    total = 0
    for q in procs:
        try:
            total += q.memory_info().rss
        except psutil.Error:
            pass
    return total


def _run_mode(a, mode: str, tmp: str) -> dict:
    cmd = [sys.executable, __file__, "--study", a.study, "--runs", str(a.runs), "--child", mode,
           "--out", str(Path(tmp) / f"out-{mode}")]
    if a.batch_size:
        cmd += ["--batch-size", str(a.batch_size)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    peak, stop = [0], threading.Event()

    def sample():
        while not stop.wait(0.05):
            peak[0] = max(peak[0], _tree_rss(proc.pid))

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    out, err = proc.communicate()
    stop.set()
    th.join()
    if proc.returncode:
        raise SystemExit(f"mode {mode} failed:\n{err}")
    r = json.loads(out.strip().splitlines()[-1])
    r["peak_rss_mb"] = peak[0] / 2**20
    return r


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study", default=str(ROOT / "fault_scenarios" / "study_threshold_tuning.yaml"))
    p.add_argument("--runs", type=int, default=10000)
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--modes", default="1,2,dask,dask-notrim",
                   help="comma-separated: 1, N (local workers), dask, dask-notrim")
    p.add_argument("--repeat", type=int, default=1, help="run the modes this often in turn; keep the fastest")
    p.add_argument("--json", default=None)
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    p.add_argument("--out", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        print(json.dumps(_child(a.study, a.runs, a.batch_size, a.child, a.out)))
        return 0
    modes = [m.strip() for m in a.modes.split(",")]
    best, hashes = {}, set()
    for k in range(max(1, a.repeat)):
        for mode in modes:
            with tempfile.TemporaryDirectory() as tmp:
                r = _run_mode(a, mode, tmp)
            r["load_average"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
            hashes.add(r["results_sha256"])
            if mode not in best or r["sweep_s"] < best[mode]["sweep_s"]:
                best[mode] = r
            print(f"  run {k + 1}, mode {mode}: sweep {r['sweep_s']:.1f} s (load average {r['load_average']:.1f})",
                  file=sys.stderr, flush=True)
    rows = [best[m] for m in modes]
    base = rows[0]
    same = len(hashes) == 1
    print(f"study {Path(a.study).name}: {base['runs']} runs, batch size {base['batch_size']}, "
          f"{os.cpu_count()} cores, python {platform.python_version()}, best of {max(1, a.repeat)}")
    print(f"{'mode':>24s} {'sweep':>8s} {'runs/s':>8s} {'speed-up':>9s} {'check+tune':>11s} {'cluster':>8s} "
          f"{'total':>8s} {'peak RSS':>9s} {'load':>5s}")
    names = {"1": "1 process", "dask": "LocalCluster(2)", "dask-notrim": "LocalCluster(2), no trim"}
    for r in rows:
        print(f"{names.get(r['mode'], r['mode'] + ' local workers'):>24s} {r['sweep_s']:7.1f}s {r['runs_per_s']:8.0f} "
              f"{base['sweep_s'] / r['sweep_s']:8.2f}x {r['check_s'] + r['tune_s']:10.1f}s {r['cluster_s']:7.1f}s "
              f"{r['total_s']:7.1f}s {r['peak_rss_mb']:6.0f} MB {r['load_average']:5.1f}")
    print(f"{'results.csv':>24s} {'identical in every mode' if same else 'DIFFERS between modes'} "
          f"(sha256 {base['results_sha256'][:12]}...)")
    if a.json:
        Path(a.json).write_text(json.dumps({"rows": rows, "identical": same, "cpus": os.cpu_count(),
                                            "python": platform.python_version()}, indent=2) + "\n")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
