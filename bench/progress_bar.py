"""Prints how closely the progress bar follows the time on bench/speed.py's
clouds (the cube with a hole, light and scanner noise): for each run, the
most that the reported fraction is ahead of and behind the share of the
run's time gone, and their mean distance. The stages' shares are
core/detect/detector.py's STAGES_AS_GIVEN and STAGES_PROJECTED. A benchmark
that prints figures, not a test.

    .venv/bin/python bench/progress_bar.py [--sizes 100000,300000,1000000]
"""

import argparse
import os
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [REPO, os.path.join(REPO, "bench")]

import speed  # noqa: E402

from core import Parameters, detect  # noqa: E402
from core.detect import kernels  # noqa: E402


def follow(points) -> tuple[float, float, float, float]:
    """(seconds, most ahead, most behind, mean distance) of one run's bar."""
    reports = []
    start = time.perf_counter()
    detect(points, Parameters(), progress=lambda f: reports.append((time.perf_counter(), f)))
    seconds = time.perf_counter() - start
    lead = [f - (t - start) / seconds for t, f in reports]
    return seconds, max(lead), min(lead), sum(abs(d) for d in lead) / len(lead)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100000,300000,1000000")
    args = parser.parse_args(argv)
    # A first session's compile and a process's first loads of the kernels
    # are not the bar's business: one run of each kind first.
    kernels.load()
    for noise in ("light", "scanner"):
        detect(speed.cloud(20000, noise)[0])
    print("| noise | points | seconds | most ahead | most behind | mean distance |")
    print("|---|---:|---:|---:|---:|---:|")
    for noise in ("light", "scanner"):
        for n in (int(s) for s in args.sizes.split(",")):
            points, _ = speed.cloud(n, noise)
            seconds, ahead, behind, mean = follow(points)
            print(f"| {noise} | {len(points):,} | {seconds:.2f} | {ahead:+.2f} | {behind:+.2f} "
                  f"| {mean:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
