"""How much memory a run will take, and refusing one that can't fit.

Everything per block is bounded (core/detect/classify.py, core/detect/clustering.py);
what grows with the cloud is per point: the kd-tree, the neighbour lists
(int64, k+1 per point), the normalised copy, and the results of every
refinement level. The estimate is linear in the points, a per-point
part (scaled with k above 20) plus a fixed part for blocks, libraries and
threads, both taken from the peak that bench/speed.py measures on the
cube-with-hole cloud (docs/results.md, Memory).
"""

from __future__ import annotations

import os

#: Bytes a point takes at k = 20, and the fixed part (from the measured peak, see above).
BYTES_PER_POINT_K20 = 2700
FIXED_BYTES = 400 * 2 ** 20


def estimated_bytes(n: int, k: int) -> int:
    """Peak bytes of a run on n points at neighbourhood size k (upper estimate)."""
    per_point = BYTES_PER_POINT_K20 * max(k + 1, 21) / 21
    return int(FIXED_BYTES + n * per_point)


def available_bytes() -> int | None:
    """Memory the run may take: MemAvailable on Linux, else physical memory;
    None when the system does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_fits(n: int, k: int, available: int | None = None) -> None:
    """Raise ValueError, with the sizes, when a run would not fit in memory."""
    need = estimated_bytes(n, k)
    have = available_bytes() if available is None else available
    if have is not None and need > have:
        raise ValueError(f"the cloud has {n:,} points: detection needs about "
                         f"{need / 2 ** 30:.1f} GiB of memory and {have / 2 ** 30:.1f} GiB "
                         f"is available (use fewer points, or free memory)")
