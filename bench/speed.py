"""Speed benchmark: the fast path against the straightforward reference, on
the same clouds, in the same run. Prints a table; not a timed test.

    .venv/bin/python bench/speed.py [--sizes 10000,100000,300000,1000000]
                                    [--reference-up-to N] [--method adaptive|global]

The clouds: the cube with a cylindrical hole (core/evaluation/shapes.py), grid-sampled
to about N points, with the paper's 0.4 % jitter (uniform in a ball of 0.4 %
of the paper's R = 34 spacings, so the noise per spacing is the same at
every size). Every run is its own process, so its peak memory (max RSS) is
its own. "agree" is the share of points whose feature flag is the same in
all three runs: the default path (the compiled kernels of core/detect/kernels.py
where numba imports), the numpy path (the same algorithm with
SHARP_FEATURES_KERNELS=numpy, what a Blender without numba runs) and the
reference.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)


def cloud(n: int) -> np.ndarray:
    from core.evaluation import shapes
    spacing = 0.25 * np.sqrt(16808 / n)
    points, _ = shapes.cube_with_hole(spacing=spacing)
    return shapes.jitter(points, 0.4, seed=0, radius=shapes.PAPER_RADIUS_IN_SPACINGS * spacing)


def run_one(n: int, impl: str, method: str, out: str) -> None:
    """In a child process: detect on the size-n cloud, save the flags."""
    if impl == "reference":
        sys.path.insert(0, os.path.join(REPO, "bench"))
        import reference
        reference.install()
    from core import Parameters, detect
    from core.detect import kernels
    if impl == "numpy":
        os.environ[kernels.ENV] = "numpy"  # read at each kernels.load: the numpy path
    points = cloud(n)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    result = detect(points, Parameters(method=method))
    seconds = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    np.save(out, result.is_feature)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB -> MiB
    print(json.dumps({"points": len(points), "seconds": seconds, "cpu": cpu, "peak_mib": peak,
                      "features": int(result.is_feature.sum()), "backend": kernels.backend()}))


def measure(n: int, impl: str, method: str, tmp: str) -> dict:
    out = os.path.join(tmp, f"{impl}-{n}.npy")
    proc = subprocess.run([sys.executable, __file__, "--one", str(n), impl, method, out],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{impl} at {n} failed:\n{proc.stderr[-2000:]}")
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    info["flags"] = np.load(out)
    return info


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,100000,300000,1000000")
    parser.add_argument("--reference-up-to", type=int, default=10 ** 9,
                        help="skip the reference above this many points")
    parser.add_argument("--method", default="adaptive", choices=("adaptive", "global"))
    parser.add_argument("--one", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        n, impl, method, out = args.one
        run_one(int(n), impl, method, out)
        return 0
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}, method {args.method}")
    print("# fast: the default path (compiled kernels where numba imports); numpy: the same "
          "algorithm with numba turned off; ref: the straightforward reference (bench/reference.py)")
    print(f"{'points':>9} {'fast s':>8} {'µs/pt':>7} {'cpu s':>7} {'peak MiB':>9} | "
          f"{'numpy s':>8} {'µs/pt':>7} | {'ref s':>8} {'µs/pt':>7} {'peak MiB':>9} | "
          f"{'speed-up':>8} {'agree':>8} {'features':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            fast = measure(n, "fast", args.method, tmp)
            if n == sizes[0]:
                print(f"# fast path: {fast['backend']}", flush=True)
            row = (f"{fast['points']:>9} {fast['seconds']:>8.2f} "
                   f"{1e6 * fast['seconds'] / fast['points']:>7.1f} {fast['cpu']:>7.1f} "
                   f"{fast['peak_mib']:>9.0f} | ")
            if n <= args.reference_up_to:
                plain = measure(n, "numpy", args.method, tmp)
                ref = measure(n, "reference", args.method, tmp)
                same = (ref["flags"] == fast["flags"]) & (plain["flags"] == fast["flags"])
                row += (f"{plain['seconds']:>8.2f} {1e6 * plain['seconds'] / plain['points']:>7.1f} | "
                        f"{ref['seconds']:>8.2f} {1e6 * ref['seconds'] / ref['points']:>7.1f} "
                        f"{ref['peak_mib']:>9.0f} | {ref['seconds'] / fast['seconds']:>8.1f} "
                        f"{float(same.mean()):>8.5f} ")
            else:
                row += f"{'-':>8} {'-':>7} | {'-':>8} {'-':>7} {'-':>9} | {'-':>8} {'-':>8} "
            print(row + f"{fast['features']:>9}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
