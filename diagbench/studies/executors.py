"""Where a sweep's batches run: in this process, in local worker processes, or on a Dask cluster.

:func:`run_batches` hands the batches of a sweep to a pool of workers and
calls back, in this process, as each one finishes (in any order); the sweep
folder is only ever written by the caller.  Two pools:

* :class:`LocalPool`: ``n`` worker processes (``spawn``; one
  :class:`~concurrent.futures.ProcessPoolExecutor` of one process each, so
  that each batch can be sent to a chosen process).  Each worker gets the
  study once, limits its BLAS, OpenMP and numba threads to its share of the
  cores (:data:`THREAD_ENV`, unless a variable is already set) and ignores
  SIGINT: Ctrl-C reaches the parent, which cancels what is pending and ends
  the workers.  A worker ends by itself when the parent dies (a SIGKILL
  leaves nobody to end it; :func:`_die_with_parent`).  As with any ``spawn`` pool, a script that calls
  :func:`~diagbench.studies.run_sweep` with workers needs the
  ``if __name__ == "__main__":`` guard.
* :class:`~diagbench.studies.dask_pool.DaskPool`: the workers of a running
  ``dask.distributed`` scheduler (``tcp://host:8786``); the study is
  broadcast to them once.  Each worker needs diagbench installed (the same
  version).

A batch's first run of a design costs a plant simulation and an observer
design; later batches of that design in the same process reuse them.  So the
scheduler keeps a design's batches on the worker that already holds it, gives
an idle worker a design nobody has started, and only takes a batch of a
design that another worker holds when the measured costs say that finishes
sooner (:func:`run_batches`).  Which worker runs a batch never changes its
result: every run depends only on the study and its index.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
import statistics
import sys
import threading
import time
from collections import deque

from diagbench.core.errors import ConfigError, DiagbenchError

__all__ = ["resolve_workers", "check_workers", "LocalPool", "run_batches", "WorkerError", "SMALL_SWEEP_S"]

#: variables that size the thread pools of BLAS, OpenMP and numexpr in a worker process
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS",
              "NUMEXPR_NUM_THREADS", "NUMBA_NUM_THREADS")
#: ``workers="auto"`` stays in this process for sweeps that drive less than this [s] in total
#: (starting a worker process costs about a second of imports)
SMALL_SWEEP_S = 600.0


class WorkerError(DiagbenchError):
    """A worker process died, or the cluster lost a batch; the batches already written are kept."""


def cpu_count() -> int:
    """Cores this process may run on.

    Returns
    -------
    int
    """
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def check_workers(workers):
    """Validate a ``workers`` value.

    Parameters
    ----------
    workers : int, str or None
        An integer >= 1 (or its text), ``"auto"`` or None (= ``"auto"``).

    Returns
    -------
    int or str
        The integer, or ``"auto"``.

    Raises
    ------
    ConfigError
        Anything else (the message names ``--workers``).
    """
    if workers is None or workers == "auto":
        return "auto"
    value = workers
    if isinstance(workers, str):
        try:
            value = int(workers)
        except ValueError:
            value = None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"--workers: expected an integer >= 1 or 'auto', got {workers!r}")
    return value


def resolve_workers(workers, study, batches) -> int:
    """The number of worker processes for a sweep (1 = in this process).

    Parameters
    ----------
    workers : int or str
        From :func:`check_workers`.  ``"auto"``: ``min(cores, batches)``, but 1
        when there is one batch or the runs drive less than
        :data:`SMALL_SWEEP_S` in total.
    study : Study
    batches : list of list of RunSpec
        The batches still to run.

    Returns
    -------
    int
        Never more than the number of batches (at least 1).
    """
    workers = check_workers(workers)
    if workers == "auto":
        if len(batches) < 2:
            return 1
        driving = sum(len(b) * float(b[0].design.get("duration") or study.design_scenario(b[0]).duration)
                      for b in batches)
        workers = 1 if driving < SMALL_SWEEP_S else cpu_count()
    return max(1, min(workers, len(batches)))


# --------------------------------------------------------------------------- worker side
_STUDY = None


def _set_study(study, parent: int | None = None) -> None:
    """In a worker process: keep the study for the batches that follow; Ctrl-C is the parent's.

    With ``parent`` (the sweep's pid) the worker also ends when that process dies (:func:`_die_with_parent`).
    """
    global _STUDY
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent is not None:
        _die_with_parent(parent)
    _STUDY = study


#: how often a worker looks whether the sweep's process is still there [s]
PARENT_POLL_S = 0.5


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _die_with_parent(parent: int) -> None:
    """End this worker process as soon as the sweep's process ``parent`` dies.

    A sweep killed with SIGKILL (or by the out-of-memory killer) cannot stop
    its workers, which would otherwise wait for work forever (about 120 MB
    each).  On Linux the kernel sends the worker SIGKILL when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``); everywhere a daemon thread checks every
    :data:`PARENT_POLL_S` that the parent is still this process's parent and
    alive, and ends the process (``os._exit``) when it is not.

    Parameters
    ----------
    parent : int
        The pid of the process that started the pool.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover - no libc prctl: the thread below suffices
            pass
    first = os.getppid()

    def gone() -> bool:
        return os.getppid() != first or not _pid_alive(parent)

    if gone():  # it died before the prctl above took effect
        os._exit(1)

    def watch():
        while not gone():
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="diagbench-parent-watch", daemon=True).start()


def _local_task(batch):
    from diagbench.studies.batches import batch_result

    if _STUDY is None:  # pragma: no cover - _set_study failed (its future says why)
        raise WorkerError("the worker process did not receive the study")
    return batch_result(_STUDY, batch)


@contextlib.contextmanager
def _spawn_env(threads: int):
    """Environment and SIGINT disposition that a process spawned inside inherits (restored after)."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    for k, v in saved.items():
        if v is None:  # a user's own setting wins
            os.environ[k] = str(threads)
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None  # inherited across exec
    try:
        yield
    finally:
        if main and old is not None:
            signal.signal(signal.SIGINT, old)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class LocalPool:
    """``n`` local worker processes, each one a single-process executor.

    Parameters
    ----------
    study : Study
        Sent to each worker once.
    n : int
        Worker processes (>= 1).
    """

    def __init__(self, study, n: int):
        ctx = multiprocessing.get_context("spawn")
        self._ex, self._ready = [], []
        threads = max(1, cpu_count() // n)
        for _ in range(n):
            ex = cf.ProcessPoolExecutor(1, mp_context=ctx)
            self._ex.append(ex)
            with _spawn_env(threads):  # the process starts in submit (a few ms with SIGINT ignored)
                self._ready.append(ex.submit(_set_study, study, os.getpid()))  # workers die with this process

    def slots(self) -> dict:
        """Batches each worker runs at once.

        Returns
        -------
        dict
            Worker id -> 1.
        """
        return dict.fromkeys(range(len(self._ex)), 1)

    def submit(self, worker, batch):
        """Run one batch on a worker.

        Parameters
        ----------
        worker : int
        batch : list of RunSpec

        Returns
        -------
        concurrent.futures.Future
        """
        return self._ex[worker].submit(_local_task, batch)

    def wait(self, futures) -> set:
        """Block until at least one future is done.

        Parameters
        ----------
        futures : iterable of Future

        Returns
        -------
        set of Future
            The done ones.
        """
        return cf.wait(futures, return_when=cf.FIRST_COMPLETED).done

    def result(self, future):
        """A finished batch's result (re-raises the worker's exception).

        Parameters
        ----------
        future : Future

        Returns
        -------
        object
        """
        try:
            for ready in self._ready:  # the study could not be sent (a failure here is the cause)
                if ready.done():
                    ready.result()
            return future.result()
        except cf.process.BrokenProcessPool:
            raise WorkerError("a worker process died (killed, out of memory, or a script without "
                              "'if __name__ == \"__main__\":'); the finished batches are kept, run the same "
                              "command again to continue") from None

    def close(self, abort: bool = False, futures=()) -> None:
        """Stop the workers: after their work, or at once (``abort``: pending batches are dropped).

        Parameters
        ----------
        abort : bool
        futures : iterable of Future
            Unused (the executors cancel their own).
        """
        for ex in self._ex:
            if abort:  # a batch in flight is lost anyway: do not wait for it
                for p in list((getattr(ex, "_processes", None) or {}).values()):
                    p.terminate()
            ex.shutdown(wait=True, cancel_futures=True)


def run_batches(pool, batches, key, on_done) -> None:
    """Run batches on a pool, keeping each design on the workers that hold it.

    An idle worker takes, in this order: a batch of a design it holds; the
    largest design nobody holds; a batch of a design another worker holds,
    if the measured costs (the first batch of a design on a worker against
    later ones) say it then finishes sooner than waiting for that worker
    (taken at once while nothing has been measured).  Results are passed to
    ``on_done`` after the freed workers have been given new work.

    Parameters
    ----------
    pool : LocalPool or DaskPool
        Anything with ``slots``, ``submit``, ``wait``, ``result`` and ``close``.
    batches : list of list of RunSpec
    key : callable
        ``key(batch)``: the design a batch needs (its plant and observers).
    on_done : callable
        ``on_done(batch, result)``, in this process, as each batch finishes.

    Raises
    ------
    Exception
        The first batch's exception (KeyboardInterrupt included); the pool is
        then closed at once and pending batches are cancelled.
    """
    pending: dict = {}
    for b in batches:
        pending.setdefault(key(b), deque()).append(b)
    holds: dict = {}  # worker -> designs it holds (or will once its batch finishes)
    busy: dict = {}  # future -> (worker, design, batch, start, first)
    first, later = [], []  # (seconds, runs) of finished batches

    def cost(n, is_first):
        c = statistics.median(t / r for t, r in later)
        s = statistics.median(max(0.0, t - c * r) for t, r in first)
        return (s if is_first else 0.0) + c * n

    def steal(worker, now, live):
        k = max(pending, key=lambda d: sum(map(len, pending[d])))
        if not (first and later):
            return k
        b = pending[k][0]
        owners = [w for w in live if k in holds.get(w, ()) and w != worker]
        rem = min((max(0.0, cost(len(bb), f) - (now - t0)) for w, d, bb, t0, f in busy.values() if w in owners),
                  default=0.0)
        return k if cost(len(b), True) < rem + cost(len(b), False) * len(pending[k]) else None

    def pick(worker, now, live):
        mine = [k for k in pending if k in holds.get(worker, ())]
        if mine:
            return mine[0]
        taken = set().union(*(holds.get(w, ()) for w in live))  # a worker that left holds nothing
        fresh = [k for k in pending if k not in taken]
        if fresh:
            return max(fresh, key=lambda d: sum(map(len, pending[d])))
        return steal(worker, now, live)

    def fill():
        now = time.monotonic()
        live = pool.slots()
        for worker, n in live.items():
            while pending and sum(v[0] == worker for v in busy.values()) < n:
                k = pick(worker, now, live)
                if k is None:
                    break
                b = pending[k].popleft()
                if not pending[k]:
                    del pending[k]
                is_first = k not in holds.setdefault(worker, set())
                holds[worker].add(k)
                busy[pool.submit(worker, b)] = (worker, k, b, time.monotonic(), is_first)

    try:
        fill()
        while busy:
            done = pool.wait(list(busy))
            finished = []
            for f in done:
                worker, k, b, t0, is_first = busy.pop(f)
                finished.append((b, pool.result(f)))
                (first if is_first else later).append((time.monotonic() - t0, len(b)))
            fill()
            for b, res in finished:
                on_done(b, res)
            if pending and not busy:  # pragma: no cover - a cluster without workers
                raise WorkerError("the dask cluster has no worker left; the finished batches are kept, "
                                  "run the same command again to continue")
    except BaseException:
        pool.close(abort=True, futures=list(busy))
        raise
    pool.close()
