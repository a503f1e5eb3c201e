"""Runs a module (``-m name``) or a script as ``__main__`` and, at exit, writes
its own peak resident memory to stderr as ``PEAK_KIB <n>``: for
bench/speed.py, which times whole processes.

Why not the parent's ``wait4`` rusage: on Linux a child's ``ru_maxrss``
keeps the high-water mark of the memory it was forked from, so every child
of a bench that has held a 1M-point cloud reports at least that. VmHWM in
/proc/self/status belongs to the program's own address space. Where there
is no /proc (macOS), ``ru_maxrss`` of the process itself is the fallback.

    python bench/child_peak.py -m core detect cloud.xyz --out flags.npy
"""

from __future__ import annotations

import atexit
import resource
import runpy
import sys


def peak_kib() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak // 1024 if sys.platform == "darwin" else peak  # bytes on macOS, KiB on Linux


def _report() -> None:
    print(f"PEAK_KIB {peak_kib()}", file=sys.stderr, flush=True)


if __name__ == "__main__":
    atexit.register(_report)
    if sys.argv[1] == "-m":
        sys.argv = [sys.argv[2], *sys.argv[3:]]
        runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
    else:
        sys.argv = sys.argv[1:]
        runpy.run_path(sys.argv[0], run_name="__main__")
