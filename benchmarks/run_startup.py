"""Start-up of ``diagbench run``: wall time, process start to exit, against the bare import of numpy, scipy, matplotlib.

In one run, alternating so that the load of the machine weighs on every command alike, ``--repeat``
times each (median and min of the wall times, each a fresh process):

* ``bare``: ``python -c "import numpy, scipy, matplotlib"`` (the issue's reference: the ratio uses it);
* ``bare+pyplot``: ``python -c "import numpy, scipy, matplotlib.pyplot"`` (for information);
* ``run cold``: ``python -m diagbench.cli.main run SCENARIO --out TMP --force`` with an empty
  observer-bank cache (``DIAGBENCH_CACHE`` a new folder; numba's cache of the compiled plant is kept:
  it depends on the code only, and is built once per installation);
* ``run warm``: the same command again (the bank loaded from the cache);
* ``run warm, 1 worker``: the same with ``DIAGBENCH_FIGURE_WORKERS=1`` (the figures drawn by a forked
  worker that imports matplotlib while the run simulates; default 0);
* ``run no-cache``: with ``DIAGBENCH_CACHE=off``.

Byte code: the environment here may set ``PYTHONDONTWRITEBYTECODE`` (then every process compiles
diagbench's sources anew, which a user's installation does not); the commands run with
``PYTHONPYCACHEPREFIX`` a temporary folder instead, filled by one warm-up run of each.

With ``--others``, also the other commands on the shipped log ``examples/track_log.csv`` (sedan),
``--others-repeat`` times each, alternating with the bare import: ``compare``, ``fit`` of the two
cornering stiffnesses, ``explain --steps 3`` and ``diagnose``.

Then one ``python -X importtime`` of a warm run: the imports that cost most (cumulative, self) and
the time of the top-level packages.  Prints the ratios run / bare import::

    python benchmarks/run_startup.py [--scenario fault_scenarios/paper_yaw_rate_fault.yaml] [--repeat 7]
                                     [--top 15] [--others] [--others-repeat 3] [--nice N] [--json out.json]

``--nice N`` runs every timed command at that niceness (a negative one needs root): on a machine shared
with other jobs, a run then gets the cores as it would on an idle one.

Runs in this checkout (``PYTHONPATH`` is set to it) with the Python that runs the script.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BARE = "import numpy, scipy, matplotlib"
BARE_PYPLOT = "import numpy, scipy, matplotlib.pyplot"


NICE: list = []


def wall(argv, env) -> float:
    """Wall time [s] of one command, process start to exit (it must exit 0)."""
    argv = [*NICE, *argv]
    t0 = time.perf_counter()
    p = subprocess.run(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, argv))} exited {p.returncode}:\n{p.stderr[-2000:]}")
    return t


def importtime(argv, env, top: int) -> dict:
    """The ``-X importtime`` table of one command: the costliest imports and the top-level packages [s]."""
    p = subprocess.run([sys.executable, "-X", "importtime", *argv[1:]], cwd=ROOT, env=env,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=True)
    rows = []
    for line in p.stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        parts = line[len("import time:"):].split("|")
        self_us, cum_us, name = int(parts[0]), int(parts[1]), parts[2].rstrip()
        depth = (len(name) - len(name.lstrip())) // 2
        rows.append((name.strip(), depth, self_us / 1e6, cum_us / 1e6))
    tops: dict = {}  # the modules' own time, by top-level package
    for name, _, own, _ in rows:
        tops[name.split(".")[0]] = tops.get(name.split(".")[0], 0.0) + own
    by_cum = sorted(rows, key=lambda r: -r[3])[:top]
    return {"top_level": dict(sorted(tops.items(), key=lambda kv: -kv[1])),
            "costliest": [{"module": n, "depth": d, "self_s": s, "cumulative_s": c} for n, d, s, c in by_cum],
            "total_s": sum(v for v in tops.values())}


def machine() -> str:
    """A one-line description of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy
    versions = f"numpy {numpy.__version__}"
    for mod in ("scipy", "matplotlib", "numba"):
        try:
            versions += f", {mod} {__import__(mod).__version__}"
        except ImportError:
            versions += f", no {mod}"
    return f"{os.cpu_count()} x {cpu}, Python {platform.python_version()}, {versions}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fault_scenarios/paper_yaw_rate_fault.yaml")
    ap.add_argument("--repeat", type=int, default=7, help="runs of each command (default 7)")
    ap.add_argument("--top", type=int, default=15, help="rows of the import table (default 15)")
    ap.add_argument("--others", action="store_true", help="also compare, fit, explain, diagnose on the shipped log")
    ap.add_argument("--others-repeat", type=int, default=3)
    ap.add_argument("--nice", type=int, default=None, help="run the timed commands at this niceness")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.nice is not None:
        NICE[:] = ["nice", "-n", str(a.nice)]
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONPYCACHEPREFIX": str(Path(tmp) / "pycache")}
        for k in ("DIAGBENCH_KERNEL", "PYTHONDONTWRITEBYTECODE", "DIAGBENCH_FIGURE_WORKERS"):
            env.pop(k, None)
        out = str(Path(tmp) / "out")
        run = [py, "-m", "diagbench.cli.main", "run", a.scenario, "--out", out, "--force"]
        cache = Path(tmp) / "cache"
        env_cache = {**env, "DIAGBENCH_CACHE": str(cache)}
        env_off = {**env, "DIAGBENCH_CACHE": "off"}
        for cmd in ([py, "-c", BARE], [py, "-c", BARE_PYPLOT], run):  # numba's cache and the .pyc files, once
            wall(cmd, env_off)
        times: dict = {k: [] for k in ("bare", "bare+pyplot", "run cold", "run warm", "run warm, 1 worker",
                                       "run no-cache")}
        load = [os.getloadavg()[0]]
        for _ in range(max(1, a.repeat)):
            times["bare"].append(wall([py, "-c", BARE], env))
            shutil.rmtree(cache, ignore_errors=True)
            times["run cold"].append(wall(run, env_cache))
            times["bare+pyplot"].append(wall([py, "-c", BARE_PYPLOT], env))
            times["run warm"].append(wall(run, env_cache))
            times["run warm, 1 worker"].append(wall(run, {**env_cache, "DIAGBENCH_FIGURE_WORKERS": "1"}))
            times["run no-cache"].append(wall(run, env_off))
            load.append(os.getloadavg()[0])
        imports = importtime(run, env_cache, a.top)
        if a.others:
            log = ["--vehicle", "sedan", "--data", "examples/track_log.csv", "--force", "--out", out]
            others = {"compare": ["compare", *log],
                      "fit": ["fit", *log, "--params", "cornering_stiffness_front,cornering_stiffness_rear"],
                      "explain --steps 3": ["explain", *log, "--steps", "3"], "diagnose": ["diagnose", *log]}
            for argv in others.values():
                wall([py, "-m", "diagbench.cli.main", *argv], env_cache)  # .pyc files, numba, banks
            for k in others:
                times[k] = []
            for _ in range(max(1, a.others_repeat)):
                times["bare"].append(wall([py, "-c", BARE], env))
                for k, argv in others.items():
                    times[k].append(wall([py, "-m", "diagbench.cli.main", *argv], env_cache))
                load.append(os.getloadavg()[0])
    med = {k: statistics.median(v) for k, v in times.items()}
    res = {"machine": machine(), "scenario": a.scenario, "repeat": a.repeat, "nice": a.nice,
           "load_average_1min": {"min": min(load), "max": max(load)},
           "wall_s": {k: {"median": med[k], "min": min(v), "all": v} for k, v in times.items()},
           "ratio_to_bare_import": {k: med[k] / med["bare"] for k in times if not k.startswith("bare")},
           "importtime_warm_run": imports}
    print(f"machine: {res['machine']}")
    print(f"load average (1 min) during the run: {min(load):.2f} to {max(load):.2f}; {a.repeat} runs of each, "
          f"alternating" + ("" if a.nice is None else f"; niceness {a.nice}"))
    print(f"\n{'command':20s} {'median s':>9s} {'min s':>7s} {'/ bare':>7s}")
    for k, v in times.items():
        print(f"{k:20s} {med[k]:9.3f} {min(v):7.3f} {med[k] / med['bare']:7.2f}")
    print(f"\nbare = python -c \"{BARE}\" (the ratio's reference); run = python -m diagbench.cli.main run "
          f"{a.scenario} --out TMP --force")
    print(f"\n-X importtime of a warm run (one process; importtime inflates the times): "
          f"{imports['total_s']:.3f} s of imports")
    print("  own time by package: " + ", ".join(f"{k} {v:.3f}" for k, v in list(imports["top_level"].items())[:8]))
    print(f"  {'module':60s} {'cumul. s':>9s} {'self s':>7s}")
    for r in imports["costliest"]:
        print(f"  {'  ' * r['depth'] + r['module']:60s} {r['cumulative_s']:9.3f} {r['self_s']:7.3f}")
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
