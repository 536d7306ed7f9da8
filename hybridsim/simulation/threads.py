"""Run a batch on ranges of its tasks, one thread per range, the GIL released by its kernels.

The batches (:func:`hybridsim.kernels.batch.run_lock_batch`, a Python loop of GIL-free lock
kernel calls; :func:`hybridsim.kernels.peers.run_peer_batch`, a serial ``nogil`` kernel) take a
task range ``[first, end)`` and write only that range's outputs, so ranges can run at once.
Threads, not numba's ``parallel=True``: numba's
parallel lowering links the whole serial kernel into its gufunc and optimises it again on a cold
start, and its worker threads' waiting costs CPU in every fit.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np

from hybridsim.errors import InputError

_POOLS = {}
# a pool's threads do not survive a fork, but its count of idle threads does: a forked child
# (a process-pool sweep, multiprocessing) would wait forever on a submitted range
os.register_at_fork(after_in_child=_POOLS.clear)


def _pool(workers):
    """A pool of ``workers`` threads, kept for the process's life (a batch often takes milliseconds)."""
    if workers not in _POOLS:
        _POOLS[workers] = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="hybridsim-batch")
    return _POOLS[workers]


def thread_count(threads):
    """``threads``, or numba's thread count (``NUMBA_NUM_THREADS``, all cores unless set) for ``None``.

    Read from numba's configuration, not ``numba.get_num_threads()``: that would start numba's
    threading layer (OpenMP here), which no kernel uses any more, and a process forked after GNU
    OpenMP has run fails.
    """
    import numba

    count = numba.config.NUMBA_NUM_THREADS if threads is None else int(threads)
    if count < 1:
        raise InputError(f"threads must be at least 1, got {threads}", key="threads")
    return count


def run_in_ranges(kernel, n_tasks, arguments, *, threads=None, ranges_per_thread=1):
    """Call ``kernel(first, end, *arguments)`` on contiguous ranges that cover ``range(n_tasks)``.

    Parameters
    ----------
    kernel : callable
        A ``nogil`` numba kernel, or a Python loop of such kernels' calls; it writes only its
        range's outputs.
    n_tasks : int
    arguments : tuple
        The kernel's other arguments.
    threads : int, optional
        Threads (default :func:`thread_count`).
    ranges_per_thread : int
        More, shorter ranges than threads, handed out as threads free up: for tasks of unequal
        length (recordings).  With one range per thread the calling thread runs the first.
    """
    workers = min(n_tasks, thread_count(threads))
    if workers <= 1:
        if n_tasks:
            kernel(0, n_tasks, *arguments)
        return
    n_ranges = min(n_tasks, workers * max(1, int(ranges_per_thread)))
    edges = [int(edge) for edge in np.linspace(0, n_tasks, n_ranges + 1).round()]
    pairs = list(zip(edges[:-1], edges[1:]))
    if n_ranges == workers:
        pending = [_pool(workers - 1).submit(kernel, first, end, *arguments) for first, end in pairs[1:]]
        try:
            kernel(pairs[0][0], pairs[0][1], *arguments)
        finally:
            wait(pending)  # nothing writes into the caller's arrays after this returns or raises
    else:
        pending = [_pool(workers).submit(kernel, first, end, *arguments) for first, end in pairs]
        wait(pending)
    for future in pending:
        future.result()
