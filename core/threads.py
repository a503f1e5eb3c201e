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
from concurrent.futures import ThreadPoolExecutor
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
    :func:`worker_count`). The first exception (a Cancelled, or a bug) stops
    new blocks from starting and is raised here."""
    failed = threading.Event()

    def run(block):
        if failed.is_set():  # a cancel or an error elsewhere: no new work
            return
        try:
            work(block)
        except BaseException:
            failed.set()
            raise

    workers = min(worker_count(workers), len(blocks))
    if workers > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run, block) for block in blocks]
            for future in futures:
                future.result()  # re-raises Cancelled (or a bug) from a worker
    else:
        for block in blocks:
            run(block)
