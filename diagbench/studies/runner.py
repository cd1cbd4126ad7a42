"""A resumable sweep: a study's runs stepped as batches into an output folder.

The folder (``--out DIR``)::

    study.json     the study, its base scenario and vehicle (written first; a resume must match it)
    .diagbench-output  the marker of a folder diagbench wrote (``--force`` replaces nothing else)
    .lock          held while a sweep runs (a second sweep into the folder is refused)
    parts/         one file per finished batch: its runs' CSV rows and reduced arrays (atomic)
    results.csv    one row per run (appended as batches finish; sorted by run when the sweep completes)
    sweep.json     written when every run is done: counts of runs, faults, false alarms

Resumption: running the same sweep again on its folder reads ``parts/``,
skips the runs already done and continues; the batches in flight when the
process stopped (Ctrl-C, a crash; one per worker) are simply run again.  Each
run's result depends only on the study and its index, and ``results.csv`` is rewritten in
run order at the end, so an interrupted-and-resumed sweep gives the same
bytes as an uninterrupted one, whatever the batch size.  ``--runs`` may change
between calls (runs already done are reused); a call that adds runs removes
the older ``tune`` outputs (:data:`TUNE_OUTPUTS`).  A folder that holds anything
else (or a sweep of another study) is refused unless ``force``, which starts
from nothing, and only in a folder diagbench wrote (:mod:`diagbench.reporting.outputs`).
While a sweep runs, its folder is claimed (:class:`~diagbench.reporting.outputs_claim.claim_output`):
a second process is refused before it writes anything.

Where the batches run (``workers``, ``scheduler``; :mod:`~diagbench.studies.executors`):
in this process, in local worker processes, or on a ``dask.distributed``
cluster.  Only this process writes the folder, each batch as it arrives.
"""
from __future__ import annotations

import csv
import io
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.reporting.outputs_check import check_output
from diagbench.reporting.outputs_claim import claim_output
from diagbench.reporting.outputs_marker import MARKER, is_diagbench_output, write_marker
from diagbench.reporting.outputs_write import write_atomic
from diagbench.studies.batches import batch_result, columns
from diagbench.studies.executors import LocalPool, check_workers, resolve_workers, run_batches

__all__ = ["sweep", "run_sweep", "load_sweep", "plan_batches", "SweepData"]

MANIFEST, PARTS, RESULTS, SUMMARY, LOCK = "study.json", "parts", "results.csv", "sweep.json", ".lock"
#: files ``tune`` writes into a sweep folder; a sweep that adds runs removes them (they would be stale)
TUNE_OUTPUTS = ("tune.json", "thresholds.yaml", "report.md", "fig_roc.png", "fig_delay_vs_magnitude.png",
                "fig_false_alarms_vs_speed.png", "fig_false_alarms_vs_lateral_accel.png")


def plan_batches(study, todo, batch_size: int | None = None) -> list:
    """Group runs into batches of one design, at most ``batch_size`` runs each.

    Parameters
    ----------
    study : Study
    todo : iterable of int
        Run indices to simulate.
    batch_size : int, optional
        Default ``study.batch_size``.

    Returns
    -------
    list of list of RunSpec
        Designs in the order of their first run; runs in index order.
    """
    size = batch_size or study.batch_size
    groups: dict = {}
    for i in todo:
        spec = study.run(i)
        groups.setdefault(spec.design_key, []).append(spec)
    return [g[a:a + size] for g in groups.values() for a in range(0, len(g), size)]


def _prepare(study, out: Path, force: bool, write: bool = True) -> None:
    """Refuse a folder the sweep must not use; with ``write``, make (or start again) the sweep folder."""
    manifest = json.dumps(study.manifest(), sort_keys=True, default=str)
    mpath = out / MANIFEST
    inputs = [study.source, getattr(study.base, "source", None), *getattr(study.base, "paths", ())]
    check_output(out, [p for p in inputs if p and Path(p).is_file()], force=force, resumable=True)
    if out.is_dir() and any(out.iterdir()):
        same = False
        if mpath.is_file():
            old = json.loads(mpath.read_text(encoding="utf-8"))
            old.pop("runs", None)
            new = json.loads(manifest)
            new.pop("runs", None)
            same = old == new
        if force:
            if not is_diagbench_output(out):  # a folder with a study.json that diagbench did not write
                raise ConfigError(f"{out} was not written by diagbench (no {MARKER}); refusing to replace it: "
                                  "move or delete it yourself, or choose another --out")
            if not write:
                return
            shutil.rmtree(out)
        elif not mpath.is_file():  # pragma: no cover - refused by check_output
            raise ConfigError(f"{out}: --out exists and is not empty and holds no sweep; choose a new folder, "
                              "or --force to start again")
        elif not same:
            raise ConfigError(f"{out}: --out holds a sweep of another study (the study or its base scenario "
                              "changed); choose a new folder, or --force to start again")
        else:  # the same study: continued
            if write and mpath.read_text(encoding="utf-8") != manifest + "\n":  # another --runs
                write_atomic(mpath, (manifest + "\n").encode())
            if write and not (out / MARKER).is_file():  # a sweep folder of an older diagbench
                write_marker(out)
            return
    if not write:
        return
    (out / PARTS).mkdir(parents=True, exist_ok=True)
    write_marker(out)
    write_atomic(mpath, (manifest + "\n").encode())


def _read_parts(out: Path) -> list:
    parts = []
    for p in sorted((out / PARTS).glob("part-*.npz")):
        with np.load(p, allow_pickle=False) as z:
            parts.append({k: z[k] for k in z.files})
    return parts


def _write_results(out: Path, cols, parts, n_runs: int) -> None:
    lines = {}
    for p in parts:
        for i, line in zip(p["run"], p["rows"]):
            if i < n_runs:
                lines[int(i)] = str(line)
    text = ",".join(cols) + "\n" + "".join(lines[i] for i in sorted(lines))
    write_atomic(out / RESULTS, text.encode())


def sweep(study, out, force: bool = False, batch_size: int | None = None, progress=None, workers=1,
              scheduler=None) -> dict:
    """Run (or resume) a study's sweep into ``out``.

    Parameters
    ----------
    study : Study
        From :func:`~diagbench.studies.load_study`.
    out : str or Path
        The sweep folder (module docstring); a new or empty folder, or one
        holding a sweep of the same study (resumed).
    force : bool
        Start from nothing in a folder that holds something else.
    batch_size : int, optional
        Runs simulated at once; default ``study.batch_size``.  The results do
        not depend on it.
    progress : callable, optional
        Called as ``progress(done)`` (runs done) before the first batch and after each one
        (the CLI's :class:`~diagbench.cli.progress.Progress`).
    workers : int or "auto"
        Local worker processes (:class:`~diagbench.studies.executors.LocalPool`);
        1 (default) simulates in this process; ``"auto"``:
        :func:`~diagbench.studies.executors.resolve_workers`.  The results do
        not depend on it.
    scheduler : str or distributed.Client, optional
        Run the batches on a ``dask.distributed`` cluster instead
        (``tcp://host:8786``, or a connected client); ``workers`` must then be 1.

    Returns
    -------
    dict
        The ``sweep.json`` mapping: ``study``, ``runs``, ``simulated`` (runs
        simulated by this call), ``fault_free_runs``, ``false_alarm_runs``,
        ``faulty_runs``, ``detected_runs``, ``isolated_correctly``.

    Raises
    ------
    ConfigError
        A bad folder (see above), a bad study value, bad ``workers``, or a
        scheduler that cannot be reached (or dask is not installed).
    WorkerError
        A worker process died (the finished batches are kept).
    """
    out = Path(out)
    workers = check_workers(workers)
    if scheduler is not None and workers != 1:
        raise ConfigError("--workers and --scheduler: give one of them (the cluster's workers run the batches)")
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1):
        raise ConfigError(f"--batch-size: expected an integer >= 1, got {batch_size!r}")
    with claim_output(out):  # a second process is refused before anything is written
        _prepare(study, out, force, write=False)  # a folder it must not use is refused before the study's checks
        study.check()
        pool = None
        if scheduler is not None:  # reached before anything is written
            from diagbench.studies.dask_pool import DaskPool

            pool = DaskPool(study, scheduler)
        try:
            _prepare(study, out, force)
            with _locked(out):
                return _sweep(study, out, batch_size, progress, workers, pool)
        finally:
            if pool is not None:
                pool.close()


class _locked:
    """An exclusive lock on the sweep folder for the process's lifetime (released if it dies)."""

    def __init__(self, out: Path):
        self.path = out / LOCK

    def __enter__(self):
        self.fh = open(self.path, "a+")
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return self
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.close()
            raise ConfigError(f"{self.path.parent}: another sweep is running in this folder") from None
        return self

    def __exit__(self, *exc):
        self.fh.close()
        return False


#: :func:`sweep` under the name the CLI and earlier scripts use
run_sweep = sweep


def _sweep(study, out: Path, batch_size, progress, workers, pool) -> dict:
    cols = columns(study)
    parts = _read_parts(out)
    done = {int(i) for p in parts for i in p["run"]}
    todo = [i for i in range(study.runs) if i not in done]
    _write_results(out, cols, parts, study.runs)  # a clean file to append to (drops a torn last batch)
    n_done = study.runs - len(todo)
    if todo:
        for name in TUNE_OUTPUTS:
            (out / name).unlink(missing_ok=True)
    if progress:
        progress(n_done)
    batches = plan_batches(study, todo, batch_size)
    n = 1 if pool is not None else resolve_workers(workers, study, batches)
    with open(out / RESULTS, "a", encoding="utf-8", newline="") as fh:
        def keep(batch, result):  # in this process, as each batch finishes (in any order)
            nonlocal n_done
            lines, res = result
            part = out / PARTS / f"part-{batch[0].index:09d}-{len(batch):06d}.npz"
            buf = io.BytesIO()
            np.savez(buf, rows=np.array(lines), **res)
            write_atomic(part, buf.getvalue())
            fh.write("".join(lines))
            fh.flush()
            parts.append({"rows": np.array(lines), **res})
            n_done += len(batch)
            if progress:
                progress(n_done)

        if pool is None and n == 1:
            for batch in batches:
                keep(batch, batch_result(study, batch, cols))
        elif batches:
            run_batches(pool or LocalPool(study, n), batches, lambda b: study.cache_key(b[0]), keep)
    _write_results(out, cols, parts, study.runs)
    summary = _summary(study, load_sweep(out, study.runs), len(todo))
    write_atomic(out / SUMMARY, (json.dumps(summary, indent=2, sort_keys=False) + "\n").encode())
    summary["simulated"] = len(todo)
    return summary


def _summary(study, data, simulated) -> dict:
    rows = data.rows
    ff = [r for r in rows if not r["fault_sensor"]]
    faulty = [r for r in rows if r["fault_sensor"]]
    return {"study": study.name, "runs": len(rows), "fault_free_runs": len(ff),
            "false_alarm_runs": sum(r["false_alarm"] == "True" for r in ff),
            "faulty_runs": len(faulty), "detected_runs": sum(r["detection_delay"] != "" for r in faulty),
            "isolated_correctly": sum(r["isolation_correct"] == "True" for r in faulty)}


@dataclass
class SweepData:
    """A sweep read back: CSV rows and the reduced arrays, in run order.

    Parameters
    ----------
    rows : list of dict
        ``results.csv`` rows (strings, as written).
    run : (n,) int array
    ff_peak : (n, 6) array
        Fault-free peak of each residual (:data:`~diagbench.studies.batches.RESIDUAL_NAMES` order).
    ff_time : (n,) array
        Fault-free time of each run [s].
    det, iso : (n, H) arrays
        Running maxima after the fault start (module :mod:`~diagbench.studies.batches`).
    """

    rows: list
    run: np.ndarray
    ff_peak: np.ndarray
    ff_time: np.ndarray
    det: np.ndarray
    iso: np.ndarray

    def column(self, name: str, numeric: bool = True) -> np.ndarray:
        """One CSV column as an array (empty cells are NaN when numeric).

        Parameters
        ----------
        name : str
        numeric : bool

        Returns
        -------
        ndarray
        """
        vals = [r[name] for r in self.rows]
        if not numeric:
            return np.array(vals, dtype=object)
        return np.array([float(v) if v not in ("", None) else np.nan for v in vals])


def load_sweep(out, runs: int | None = None) -> SweepData:
    """Read a sweep folder written by :func:`run_sweep`.

    Parameters
    ----------
    out : str or Path
    runs : int, optional
        Keep runs ``< runs`` only.

    Returns
    -------
    SweepData

    Raises
    ------
    ConfigError
        No sweep in the folder.
    """
    out = Path(out)
    if not (out / MANIFEST).is_file():
        raise ConfigError(f"{out}: no sweep here (no {MANIFEST})")
    parts = _read_parts(out)
    if not parts:
        raise ConfigError(f"{out}: the sweep has no finished batch yet")
    cat = {k: np.concatenate([p[k] for p in parts]) for k in ("run", "ff_peak", "ff_time", "det", "iso", "rows")}
    keep = np.ones(cat["run"].size, bool) if runs is None else cat["run"] < runs
    order = np.argsort(cat["run"][keep], kind="stable")
    sel = {k: v[keep][order] for k, v in cat.items()}
    with open(out / RESULTS, encoding="utf-8", newline="") as fh:
        header = next(csv.reader(fh))
    rows = [dict(zip(header, next(csv.reader([str(line)])))) for line in sel["rows"]]
    return SweepData(rows, sel["run"], sel["ff_peak"], sel["ff_time"], sel["det"], sel["iso"])
