"""Prints how often a run polls the caller's cancel check (the API promises at
least every 0.2 s of work) and how long the run takes, on a noisy cube with a
hole at several densities, with the paper's 0.4 % jitter and, on the densest,
3 % (noise so heavy that the run takes the projection and the widest strided
neighbourhoods of core/detect/noise.py). ``--tuning``: the runs find the
answer for live tuning too, as Blender's Detect does by default
(core/detect/tuning.py). A benchmark that prints figures, not a test.

    .venv/bin/python bench/cancel_gaps.py [--tuning] [SPACING ...]
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from core import detect  # noqa: E402
from core.evaluation import shapes  # noqa: E402


def main(runs, tuning=False):
    print(f"{'points':>8} {'noise %':>7} {'seconds':>8} {'polls':>6} {'max gap s':>9} "
          f"{'p99 gap s':>9}")
    for spacing, percent in runs:
        points, _ = shapes.cube_with_hole(spacing=spacing)
        points = shapes.jitter(points, percent, seed=2,
                               radius=shapes.PAPER_RADIUS_IN_SPACINGS * spacing)
        stamps = []

        def cancel(stamps=stamps):
            stamps.append(time.perf_counter())
            return False

        t0 = time.perf_counter()
        detect(points, cancel=cancel, tuning=tuning)
        t1 = time.perf_counter()
        gaps = np.diff([t0, *stamps, t1])
        print(f"{len(points):8d} {percent:7.1f} {t1 - t0:8.2f} {len(stamps):6d} {gaps.max():9.3f} "
              f"{np.percentile(gaps, 99):9.3f}", flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spacing", nargs="*", type=float,
                        help="sample spacings of the cube with a hole (0.4 %% jitter each); "
                             "default: 0.25, 0.12, 0.08 and 0.08 at 3 %%")
    parser.add_argument("--tuning", action="store_true", help="find live tuning's answer too")
    args = parser.parse_args()
    given = [(s, 0.4) for s in args.spacing]
    main(given or [(0.25, 0.4), (0.12, 0.4), (0.08, 0.4), (0.08, 3.0)], args.tuning)
