"""Digest of every output the shipped examples produce: the check that a refactoring changed no number.

Runs a fixed set of commands (every shipped scenario, a short sweep and tune of both studies, compare,
fit, explain and diagnose on the shipped logs and on the real comma2k19 minute) into one folder and
writes ``digest.json``: for every file written, its SHA-256 (text files with volatile lines, such as
wall-clock timings, hashed without them).  Two digests are compared with ``--against``::

    python benchmarks/outputs_digest.py --out /tmp/digest_before        # on the old commit
    python benchmarks/outputs_digest.py --out /tmp/digest_after --against /tmp/digest_before/digest.json

It prints one line per file that differs and exits 1 if any does.  About 6 minutes on 2 cores.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
import os

COMMA = Path(os.environ.get("DIAGBENCH_SHARED", ROOT.parent / "shared")) / "data" / "comma2k19-example"

#: (name, arguments after ``diagbench``); OUT is replaced by the command's own folder
COMMANDS = [
    *[(p.stem, ["run", str(p.relative_to(ROOT)), "--out", "OUT"])
      for p in sorted((ROOT / "fault_scenarios").glob("*.yaml")) if not p.stem.startswith("study_")],
    ("tune_threshold", ["tune", "fault_scenarios/study_threshold_tuning.yaml", "--runs", "120",
                        "--batch-size", "40", "--workers", "1", "--out", "OUT"]),
    ("tune_robust", ["tune", "fault_scenarios/study_robust_tuning.yaml", "--runs", "60",
                     "--batch-size", "30", "--workers", "1", "--out", "OUT"]),
    ("sweep_threshold_2workers", ["sweep", "fault_scenarios/study_threshold_tuning.yaml", "--runs", "60",
                                  "--batch-size", "20", "--workers", "2", "--out", "OUT"]),
    ("compare_track", ["compare", "--vehicle", "sedan", "--data", "examples/track_log.csv", "--out", "OUT"]),
    ("fit_track", ["fit", "--vehicle", "sedan", "--data", "examples/track_log.csv", "--params",
                   "cornering_stiffness_front,cornering_stiffness_rear", "--out", "OUT"]),
    ("explain_track", ["explain", "--vehicle", "sedan", "--data", "examples/track_log.csv", "--steps", "2",
                       "--out", "OUT"]),
    ("diagnose_track", ["diagnose", "--vehicle", "sedan", "--data", "examples/track_log.csv", "--out", "OUT"]),
    ("diagnose_track_bias", ["diagnose", "--vehicle", "sedan", "--data", "examples/track_log.csv",
                             "--faults", "examples/faults_yaw_bias.yaml", "--out", "OUT"]),
    ("compare_comma", ["compare", "--vehicle", "suv", "--data", str(COMMA), "--mapping",
                       "examples/mappings/comma2k19.yaml", "--out", "OUT"]),
    ("diagnose_comma", ["diagnose", "--vehicle", "suv", "--data", str(COMMA), "--mapping",
                        "examples/mappings/comma2k19.yaml", "--out", "OUT"]),
]

#: lines that record the machine or the clock, not a result
VOLATILE = re.compile(r"(elapsed|wall|cpu_s|seconds_per|runs_per_s|duration_s\"|took|per second|"
                      r"created|written_at|timestamp|hostname|python_version|platform|git|\bin [0-9.]+ s\b)",
                      re.IGNORECASE)
TEXT = {".json", ".csv", ".md", ".yaml", ".txt", ".html"}


def digest_file(path: Path) -> str:
    """SHA-256 of a file; a text file without its volatile lines."""
    data = path.read_bytes()
    if path.suffix in TEXT:
        lines = data.decode("utf-8", "replace").splitlines()
        data = "\n".join(line for line in lines if not VOLATILE.search(line)).encode()
    return hashlib.sha256(data).hexdigest()


def run_all(out: Path, only: list[str] | None) -> dict:
    """Run the commands into ``out`` and return {relative path: digest}."""
    out.mkdir(parents=True, exist_ok=True)
    result = {}
    for name, args in COMMANDS:
        if only and name not in only:
            continue
        folder = out / name
        argv = [sys.executable, "-c", "import sys; from diagbench.cli.main import main; sys.exit(main())",
                *[str(folder) if a == "OUT" else a for a in args]]
        proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)
        result[f"{name}/exit"] = str(proc.returncode)
        print(f"{name}: exit {proc.returncode}", flush=True)
        if proc.returncode not in (0, 1):
            print(proc.stderr[-2000:], file=sys.stderr)
        if folder.exists():
            for f in sorted(folder.rglob("*")):
                if f.is_file() and not f.name.startswith(".diagbench"):
                    result[str(f.relative_to(out))] = digest_file(f)
    return result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, type=Path, help="folder for the outputs and digest.json (new)")
    p.add_argument("--against", type=Path, help="a digest.json to compare with")
    p.add_argument("--only", nargs="*", help="run only these commands (names as in digest.json)")
    a = p.parse_args(argv)
    digest = run_all(a.out, a.only)
    if a.only and (a.out / "digest.json").exists():  # the other commands' entries are kept
        digest = {**{k: v for k, v in json.loads((a.out / "digest.json").read_text()).items()
                     if k.split("/")[0] not in a.only}, **digest}
    (a.out / "digest.json").write_text(json.dumps(digest, indent=1, sort_keys=True) + "\n")
    print(f"{len(digest)} entries -> {a.out / 'digest.json'}")
    if a.against is None:
        return 0
    old = json.loads(a.against.read_text())
    keys = sorted(set(old) | set(digest)) if not a.only else sorted(k for k in set(old) | set(digest)
                                                                     if k.split("/")[0] in a.only)
    differ = [k for k in keys if old.get(k) != digest.get(k)]
    for k in differ:
        print(f"DIFFERS {k}: {old.get(k, 'missing')[:12]} -> {digest.get(k, 'missing')[:12]}")
    print(f"{len(keys) - len(differ)}/{len(keys)} identical")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
