"""Blocks of work on the machine's cores, with Python threads.

numpy, scipy and the compiled kernels (core/detect/numba_kernels.py) release
the GIL in their loops, so threads over blocks of points use every core. Each
block writes only its own slice of the output, so the results are the same
whatever the number of threads (tests/test_core_robustness.py runs 1, 2 and
8 threads and compares).

A run's thread count is the ``workers`` argument of core.detect: None
for every core the process may use (the command line's default), a number
to leave cores to other work (Blender leaves one to its interface).
"""

from __future__ import annotations

import os
import threading
from typing import Callable, Sequence


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system
    says, else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # macOS and Windows have no affinity call
        return max(1, os.cpu_count() or 1)


def worker_count(requested: int | None = None) -> int:
    """Threads for a run: ``requested`` when it is a positive number, else
    every available core."""
    if requested is None or requested < 1:
        return available_cores()
    return int(requested)


def for_each_block(work: Callable, blocks: Sequence, workers: int | None = None) -> None:
    """work(block) for every block, on up to ``workers`` threads (see
    :func:`worker_count`): the calling thread and ``workers - 1`` helpers,
    each taking the next block not yet taken. The first exception (a
    Cancelled, or a bug) stops new blocks from starting and is raised here,
    once every thread has stopped.

    A run calls this about a hundred times, most of them on a few hundred
    points, so the threads are started here rather than by a pool: a
    ThreadPoolExecutor started one thread per worker per call and waited
    for each to be scheduled, which on a busy machine took 1.5 ms a thread
    (docs/results.md, Speed), and the calling thread sat idle."""
    count = min(worker_count(workers), len(blocks))
    if count <= 1:
        for block in blocks:
            work(block)
        return
    taken = iter(range(len(blocks)))
    lock = threading.Lock()
    failures: list[BaseException] = []

    def drain():
        while not failures:
            with lock:
                i = next(taken, None)
            if i is None:
                return
            try:
                work(blocks[i])
            except BaseException as failure:  # a Cancelled, or a bug: no new work anywhere
                failures.append(failure)
                return

    helpers = [threading.Thread(target=drain, name="sharp-features-block", daemon=True)
               for _ in range(count - 1)]
    for helper in helpers:
        helper.start()
    drain()
    for helper in helpers:
        helper.join()
    if failures:
        raise failures[0]
