"""Run a sweep's batches on a ``dask.distributed`` cluster (``--scheduler ADDRESS``, extra ``diagbench[dask]``).

The pool connects to a running scheduler (or takes a connected client, e.g.
of a ``LocalCluster``), broadcasts the study to its workers once and submits
each batch to the worker that :func:`~diagbench.studies.executors.run_batches`
chose (a preference: the scheduler may move it if that worker goes away).
Each worker needs diagbench installed, the same version as here.
"""
from __future__ import annotations

import contextlib
import uuid

from diagbench.core.errors import ConfigError, DiagbenchError, one_line
from diagbench.studies.executors import WorkerError

__all__ = ["DaskPool", "DASK_HINT"]

DASK_HINT = 'pip install "diagbench[dask]"'


def _dask_task(study, batch):
    from diagbench.studies.batches import batch_result

    return batch_result(study, batch)


class DaskPool:
    """The workers of a running ``dask.distributed`` scheduler.

    Parameters
    ----------
    study : Study
        Broadcast to every worker once.
    scheduler : str or distributed.Client
        The scheduler's address (``tcp://host:8786``), or a connected client
        (left open by :meth:`close`).

    Raises
    ------
    ConfigError
        dask.distributed is not installed, the scheduler cannot be reached,
        or it has no worker.
    """

    def __init__(self, study, scheduler):
        try:
            import dask
            import distributed
        except ImportError:
            raise ConfigError(f"--scheduler: dask.distributed is not installed; {DASK_HINT}") from None
        self._wait = distributed.wait
        timeout = dask.config.get("distributed.comm.timeouts.connect")
        self._own = not isinstance(scheduler, distributed.Client)
        try:
            self.client = (distributed.Client(scheduler, timeout=timeout, set_as_default=False) if self._own
                           else scheduler)
        except Exception as err:  # OSError (timeout, refused), ValueError (a bad address), ...
            raise ConfigError(f"--scheduler {scheduler}: cannot reach a dask scheduler ({one_line(str(err))})") \
                from None
        for step, what in (("no worker is ready", lambda: self.client.wait_for_workers(1, timeout=timeout)),
                           ("the study could not be sent to the workers (is diagbench installed there?)",
                            lambda: setattr(self, "_study", self.client.scatter(study, broadcast=True, hash=False)))):
            try:
                what()
            except Exception as err:
                self.close()
                raise ConfigError(f"--scheduler {scheduler}: {step} ({one_line(str(err)) or type(err).__name__})") \
                    from None

    def slots(self) -> dict:
        """Batches each worker runs at once (its threads).

        Returns
        -------
        dict
            Worker address -> threads.
        """
        try:
            info = self.client.scheduler_info(n_workers=-1)
        except TypeError:  # pragma: no cover - older distributed
            info = self.client.scheduler_info()
        return {a: max(1, int(w.get("nthreads", 1))) for a, w in info["workers"].items()}

    def submit(self, worker, batch):
        """Run one batch, preferably on ``worker``.

        Parameters
        ----------
        worker : str
        batch : list of RunSpec

        Returns
        -------
        distributed.Future
        """
        return self.client.submit(_dask_task, self._study, batch, key=f"diagbench-batch-{batch[0].index}-"
                                  f"{uuid.uuid4().hex[:8]}", workers=[worker], allow_other_workers=True, pure=False)

    def wait(self, futures) -> set:
        """Block until at least one future is done.

        Parameters
        ----------
        futures : iterable of distributed.Future

        Returns
        -------
        set of distributed.Future
        """
        with self.client.as_current():
            return set(self._wait(list(futures), return_when="FIRST_COMPLETED").done)

    @staticmethod
    def result(future):
        """A finished batch's result (re-raises the task's exception).

        Parameters
        ----------
        future : distributed.Future

        Returns
        -------
        object
        """
        try:
            return future.result()
        except DiagbenchError:
            raise
        except ImportError as err:
            raise WorkerError(f"a dask worker cannot run diagbench ({one_line(str(err))}); install diagbench, "
                              "the same version, where the workers run") from None
        except Exception as err:
            if type(err).__name__ in ("KilledWorker", "CancelledError", "FutureCancelledError"):
                raise WorkerError(f"the dask cluster lost a batch ({type(err).__name__}); the finished batches are "
                                  "kept, run the same command again to continue") from None
            raise

    def close(self, abort: bool = False, futures=()) -> None:
        """Cancel ``futures`` (``abort``) and disconnect (if the pool opened the client).

        Parameters
        ----------
        abort : bool
        futures : iterable of distributed.Future
            The batches in flight.
        """
        with contextlib.suppress(Exception):
            if abort and futures:
                self.client.cancel(list(futures))
        self.__dict__.pop("_study", None)
        if self._own and not getattr(self, "_closed", False):
            self._closed = True
            with contextlib.suppress(Exception):
                self.client.close()
