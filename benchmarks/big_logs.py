"""Big logs (issue 20, item 4): a 2-million-row log loads in < 10 s, with memory < 3x the data's size.

Writes 2,000,000-row logs to a temporary folder -- a CSV with unit headers and a VBOX ``.vbo`` as
:meth:`diagbench.validation.tracklog.TrackLog.write` writes them, and an MDF4 file when asammdf is
installed -- of realistic signals: a 60-s random-steer log of the shipped sedan (steer held at 20 Hz,
error codes and spikes) repeated forwards and backwards (so the signals stay continuous) with fresh
noise.  Each load runs in a fresh subprocess (``load_measurement``, or ``diagbench compare`` end to
end with ``--compare``); it prints the wall time, rows/s, CPU seconds (less noisy on a shared machine),
the peak resident memory the load added (``ru_maxrss`` after the load minus the resident size after the
imports and numba's) and, in a run of its own, the peak of the allocations tracemalloc sees (numpy's
arrays included), against the data's size (rows x columns x 8 bytes) and the targets:

    python benchmarks/big_logs.py [--rows 2000000] [--formats csv,vbo,mdf] [--repeat 2] [--compare]
                                  [--profile csv] [--keep DIR]

``--profile FMT`` prints the 25 most expensive functions (cProfile, cumulative) of one load instead.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

TARGET_S, TARGET_MEMORY = 10.0, 3.0  #: the issue's targets: seconds for 2 M rows, peak memory / data size
BASE_S, RATE = 60.0, 100.0           #: the log repeated [s], its rate [Hz]
_CHILD = """
import json, resource, sys, time, tracemalloc
sys.path.insert(0, {root!r})
from diagbench.measurements.loader import load_measurement
try:
    import diagbench.measurements.rolling_kernel  # numba and the cached kernel: a fixed cost, not the data's
except ImportError:  # the code before the kernel
    pass
if {compare!r}:
    from diagbench.cli.main import main as cli
try:
    import asammdf
except ImportError:
    pass
with open("/proc/self/statm") as f:
    base = int(f.read().split()[1]) * resource.getpagesize() // 1024  # resident now [kB]
if {trace!r}:
    tracemalloc.start()
t0, c0 = time.perf_counter(), time.process_time()
if {compare!r}:
    code = cli(["compare", "--vehicle", "sedan", "--data", {path!r}, "--out", {out!r}])
    rows = None
else:
    m = load_measurement({path!r}, {mapping!r})
    code, rows = 0, int(m.time.size)
sec, cpu = time.perf_counter() - t0, time.process_time() - c0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
traced = tracemalloc.get_traced_memory()[1] // 1024 if {trace!r} else None
print(json.dumps({{"s": sec, "cpu": cpu, "extra_kb": peak - base, "base_kb": base, "kept": rows, "code": code, "traced_kb": traced}}))
"""


def base_log():
    """The 60-s log that is repeated."""
    from diagbench.validation.tracklog import make_track_log
    from vehicle_models.params import load_vehicle

    return make_track_log(load_vehicle("sedan"), "random_steer", duration=BASE_S, seed=20, held_steer_hz=20,
                          error_codes=3, spikes=2)


def big_log(log, rows: int, seed: int = 0):
    """``log`` repeated forwards and backwards to ``rows`` samples, with fresh white noise each time."""
    n = log.time.size - 1  # the last sample of each pass is the first of the next
    rng = np.random.default_rng(seed)
    reps = -(-rows // n) + 1
    idx = np.concatenate([np.arange(n) if k % 2 == 0 else np.arange(n, 0, -1) for k in range(reps)])[:rows]
    sig = {k: v[idx] + (rng.normal(0.0, log.noise.get(k, 0.0), rows) if log.noise.get(k, 0.0) else 0.0)
           for k, v in log.signals.items()}
    errors = np.isin(idx, log.error_index)
    return replace(log, time=np.arange(rows) / RATE, signals=sig, error_index=np.flatnonzero(errors), clean={},
                   stray_time=None, stray_gap=None)


def write_mdf(log, path: Path) -> bool:
    """The log as MDF4 (file units like the CSV's); False when asammdf is not installed."""
    try:
        from asammdf import MDF, Signal
    except ImportError:
        return False
    s = log.signals
    st = np.rad2deg(s["steer"])
    st[log.error_index] = 27900.0
    chans = [("speed", s["speed"] * 3.6, "km/h"), ("steer", st, "deg"), ("ay", s["ay"], "m/s^2"),
             ("yaw_rate", np.rad2deg(s["yaw_rate"]), "deg/s"), ("roll_rate", np.rad2deg(s["roll_rate"]), "deg/s")]
    mdf = MDF(version="4.10")
    mdf.append([Signal(np.asarray(x, float), log.time, name=n, unit=u) for n, x, u in chans])
    mdf.save(str(path), overwrite=True)
    return True


def write_logs(folder: Path, rows: int, formats) -> dict:
    """Write the logs; format -> (path, mapping, columns)."""
    log = big_log(base_log(), rows)
    out = {}
    for fmt in formats:
        t0 = time.perf_counter()
        if fmt == "mdf":
            path = folder / "big.mf4"
            if not write_mdf(log, path):
                print("mdf: asammdf is not installed (pip install diagbench[mdf]): not measured")
                continue
            out[fmt] = (path, None, 6)
        else:
            path, mapping = log.write(folder / f"big.{fmt}")
            out[fmt] = (path, None if mapping is None else str(mapping), 6 if fmt == "csv" else 12)
        print(f"wrote {path.name}: {rows} rows, {path.stat().st_size / 2**20:.0f} MiB in "
              f"{time.perf_counter() - t0:.1f} s")
    return out


def measure(path: Path, mapping, compare: bool, out: Path, trace: bool = False) -> dict:
    """One load in a fresh interpreter: seconds and the peak memory it added (``trace``: the peak of the
    allocations tracemalloc sees, numpy's included, in a run of its own: it slows the load)."""
    root = str(Path(__file__).resolve().parents[1])
    code = _CHILD.format(root=root, path=str(path), mapping=mapping, compare=compare, out=str(out), trace=trace)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ))
    if res.returncode:
        raise SystemExit(f"{path.name}: the load failed:\n{res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def profile(path: Path, mapping) -> None:
    """cProfile of one load, the 25 most expensive functions."""
    import cProfile
    import pstats

    from diagbench.measurements.loader import load_measurement

    pr = cProfile.Profile()
    pr.enable()
    load_measurement(path, mapping)
    pr.disable()
    pstats.Stats(pr).sort_stats("cumulative").print_stats(25)


def report(fmt: str, rows: int, cols: int, runs: list, compare: bool, traced: dict) -> None:
    """Per format: best and all wall times, rows/s, peak memory over the data size (resident; traced)."""
    data = rows * cols * 8
    s = [r["s"] for r in runs]
    cpu = min(r["cpu"] for r in runs)
    mem = max(r["extra_kb"] for r in runs) * 1024
    tr = traced["traced_kb"] * 1024
    what = "compare" if compare else "load"
    print(f"{fmt:4s} {what}: {min(s):6.2f} s (runs {', '.join(f'{x:.2f}' for x in s)}; target < {TARGET_S:g} s for "
          f"2 M rows)  {rows / min(s) / 1e3:7.0f} k rows/s  peak +{mem / 2**20:5.0f} MiB = {mem / data:4.2f} x data "
          f"({rows} x {cols} x 8 B = {data / 2**20:.0f} MiB; target < {TARGET_MEMORY:g} x)  "
          f"[base {runs[0]['base_kb'] / 1024:.0f} MiB, {runs[0]['kept']} samples kept]\n"
          f"     CPU {cpu:.2f} s (the process's, all threads: less sensitive to a busy machine than wall time)\n"
          f"     traced peak (tracemalloc, numpy's arrays included) {tr / 2**20:5.0f} MiB = {tr / data:4.2f} x data")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=2_000_000)
    ap.add_argument("--formats", default="csv,vbo,mdf")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--compare", action="store_true", help="time `diagbench compare` end to end instead")
    ap.add_argument("--profile", metavar="FMT", help="cProfile one load of this format instead")
    ap.add_argument("--keep", metavar="DIR", help="write (or reuse) the logs in DIR instead of a temporary folder")
    a = ap.parse_args()
    formats = [a.profile] if a.profile else a.formats.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(a.keep or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        stamp = folder / f"rows_{a.rows}.json"
        if a.keep and stamp.exists():
            logs = {k: (Path(p), m, c) for k, (p, m, c) in json.loads(stamp.read_text()).items() if k in formats}
        else:
            logs = write_logs(folder, a.rows, formats)
            stamp.write_text(json.dumps({k: (str(p), m, c) for k, (p, m, c) in logs.items()}))
        print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {a.repeat} run(s) each, fresh "
              "interpreter each")
        for fmt, (path, mapping, cols) in logs.items():
            if a.profile:
                profile(path, mapping)
                continue
            runs = [measure(path, mapping, a.compare, folder / f"out_{fmt}") for _ in range(a.repeat)]
            report(fmt, a.rows, cols, runs, a.compare, measure(path, mapping, a.compare, folder / f"out_{fmt}", True))


if __name__ == "__main__":
    main()
