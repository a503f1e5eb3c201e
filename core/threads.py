"""Blocks of work on the machine's cores, with Python threads.

numpy, scipy and the compiled kernels (core/detect/numba_kernels.py) release
the GIL in their loops, so threads over blocks of points use every core. Each
block writes only its own slice of the output, so the results are the same
whatever the number of threads.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence


def worker_count() -> int:
    """Threads for block work: the machine's cores, at most 4."""
    return max(1, min(4, os.cpu_count() or 1))


def for_each_block(work: Callable, blocks: Sequence, workers: int | None = None) -> None:
    """work(block) for every block, on up to ``workers`` threads (default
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

    workers = min(worker_count() if workers is None else workers, len(blocks))
    if workers > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run, block) for block in blocks]
            for future in futures:
                future.result()  # re-raises Cancelled (or a bug) from a worker
    else:
        for block in blocks:
            run(block)
