"""The per-process caches of designed banks and plant simulations are safe with threads (Dask --nthreads > 1)."""
from __future__ import annotations

import threading
import time
from collections import OrderedDict

from diagbench.studies import batches


def test_threads_asking_for_one_design_get_one_object_and_the_cache_stays_bounded():
    cache = OrderedDict()
    made = []

    def make(key):
        def f():
            time.sleep(0.01)  # long enough for the threads to overlap
            obj = object()
            made.append((key, obj))
            return obj
        return f

    got = [None] * 16
    barrier = threading.Barrier(16)

    def worker(i):
        barrier.wait()
        got[i] = batches._cached(cache, "design-a", make("design-a"))

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len({id(g) for g in got}) == 1 and got[0] is cache["design-a"]
    assert any(obj is got[0] for _, obj in made)
    keys = [f"k{i}" for i in range(3 * batches._BANK_CACHE)]
    threads = [threading.Thread(target=batches._cached, args=(cache, k, make(k))) for k in keys]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(cache) == batches._BANK_CACHE
