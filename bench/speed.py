"""Speed benchmark: the detector against PCA surface variation, whole
processes on the same files, in the same run. Prints tables; not a timed test.

    .venv/bin/python bench/speed.py [--sizes 100000,300000,1000000]
                                    [--noise light,scanner] [--method adaptive|global]
                                    [--threads N] [--scaling N] [--agreement-up-to N]
                                    [--scales N] [--kernels built|jit]

The clouds: the cube with a cylindrical hole (core/evaluation/shapes.py),
grid-sampled to about N points, with one of two noises:

- light: the paper's 0.4 % jitter, uniform in a ball of 0.4 % of the
  paper's R = 34 spacings, so the noise per spacing (0.14) is the same at
  every size;
- scanner: uniform per axis, ±0.4 % of the bounding radius, fixed in the
  model's units as a scanner's is, so a denser cloud has more noise per
  spacing (0.41 spacings at 100k points, 1.3 at 1M).

Each row writes its cloud once as ASCII ``.xyz`` and times two whole
processes that read it: ``python -m core detect`` (imports, the kernels,
reading, detection, writing) and bench/pca_surface_variation.py (k = 16,
scipy cKDTree on every core), so that the ratio does not depend on the
machine; ``--repeat N`` keeps the fastest of N runs of each. Peak memory
is each process's own high-water mark (bench/child_peak.py). The kernels
are the ones compiled ahead of time where ``make kernels`` built them
(tools/build_kernels.py), or with ``--kernels jit`` numba's, compiled at
run time and read from numba's cache. Before the rows, numba's kernels are
compiled into a fresh cache folder, and that first run's extra time is
printed: what a first session pays once where they are not built.

``--scales N`` times the detector with its vote over N neighbourhood sizes
(core/detect/scale_vote.py; 1, the default, is the paper's single k).
``--scaling N`` times the detector at 1, 2 and every thread on the scanner
cloud of N points and checks that the flags are identical.
``--agreement-up-to N`` adds, up to N points, the in-process comparison of
the compiled path, the numpy path (SHARP_FEATURES_KERNELS=numpy) and the
straightforward reference (bench/reference.py): their flags must agree.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

NOISES = ("light", "scanner")
#: The scanner noise: uniform per axis, this share of the bounding radius.
SCANNER_NOISE = 0.004


def cloud(n: int, noise: str = "light") -> tuple[np.ndarray, float]:
    """(points, noise amplitude in grid spacings) of the size-n cloud."""
    from core.evaluation import shapes
    spacing = 0.25 * np.sqrt(16808 / n)
    points, _ = shapes.cube_with_hole(spacing=spacing)
    if noise == "light":
        radius = shapes.PAPER_RADIUS_IN_SPACINGS * spacing
        return shapes.jitter(points, 0.4, seed=0, radius=radius), 0.004 * radius / spacing
    amplitude = SCANNER_NOISE * shapes.bounding_radius(points)
    rng = np.random.default_rng(0)
    return points + rng.uniform(-amplitude, amplitude, size=points.shape), amplitude / spacing


def whole_process(args: list[str], env: dict | None = None, repeat: int = 1) -> tuple[float, float]:
    """(wall seconds, peak MiB) of a child process, python ``args`` run
    through bench/child_peak.py, which must succeed: the fastest of
    ``repeat`` runs (a shared machine's other load only ever adds time)."""
    best, peak = float("inf"), 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, os.path.join(REPO, "bench", "child_peak.py"), *args],
                              capture_output=True, text=True, env=env)
        seconds = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(args)} failed:\n{(proc.stdout + proc.stderr)[-2000:]}")
        kib = [int(line.split()[1]) for line in proc.stderr.splitlines() if line.startswith("PEAK_KIB ")]
        best, peak = min(best, seconds), max(peak, kib[-1] / 1024 if kib else 0.0)
    return best, peak


def ours(path: str, out: str, method: str, threads: int | None, env: dict,
         repeat: int = 1, scales: int = 1) -> tuple[float, float]:
    args = ["-m", "core", "detect", path, "--out", out, "--quiet", "--method", method]
    if scales != 1:
        args += ["--scales", str(scales)]
    if threads:
        args += ["--threads", str(threads)]
    return whole_process(args, env, repeat)


def pca(path: str, out: str, env: dict, repeat: int = 1) -> tuple[float, float]:
    return whole_process([os.path.join(REPO, "bench", "pca_surface_variation.py"), path,
                          "--out", out], env, repeat)


def write_cloud(tmp: str, n: int, noise: str) -> tuple[str, int, float]:
    from core.formats.points import write_points
    points, amplitude = cloud(n, noise)
    path = os.path.join(tmp, f"{noise}-{n}.xyz")
    write_points(path, points)
    return path, len(points), amplitude


def compile_time(tmp: str, env: dict, method: str) -> float:
    """Seconds a first session pays for compiling the kernels: a small run
    with an empty cache folder against the same run with the cache filled."""
    path, _, _ = write_cloud(tmp, 10000, "light")
    out = os.path.join(tmp, "warm.npy")
    cold, _ = ours(path, out, method, None, env)
    warm = min(ours(path, out, method, None, env)[0] for _ in range(2))
    return cold - warm


def run_one(n: int, impl: str, method: str, out: str) -> None:
    """In a child process: detect on the size-n light cloud, save the flags."""
    if impl == "reference":
        sys.path.insert(0, os.path.join(REPO, "bench"))
        import reference
        reference.install()
    from core import Parameters, detect
    from core.detect import kernels
    if impl == "numpy":
        os.environ[kernels.ENV] = "numpy"  # read at each kernels.load: the numpy path
    points, _ = cloud(n)
    t0 = time.perf_counter()
    result = detect(points, Parameters(method=method))
    seconds = time.perf_counter() - t0
    np.save(out, result.is_feature)
    print(json.dumps({"points": len(points), "seconds": seconds,
                      "features": int(result.is_feature.sum()), "backend": kernels.backend()}))


def in_process(n: int, impl: str, method: str, tmp: str, env: dict) -> dict:
    out = os.path.join(tmp, f"{impl}-{n}.npy")
    proc = subprocess.run([sys.executable, __file__, "--one", str(n), impl, method, out],
                          capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise SystemExit(f"{impl} at {n} failed:\n{proc.stderr[-2000:]}")
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    info["flags"] = np.load(out)
    return info


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100000,300000,1000000")
    parser.add_argument("--noise", default=",".join(NOISES), help="light, scanner or both")
    parser.add_argument("--method", default="adaptive", choices=("adaptive", "global"))
    parser.add_argument("--threads", type=int, default=None, help="the detector's threads "
                        "(default: every core)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="time each process this many times and keep the fastest")
    parser.add_argument("--scaling", type=int, default=0, metavar="N",
                        help="time 1, 2 and every thread on the scanner cloud of N points")
    parser.add_argument("--agreement-up-to", type=int, default=0, metavar="N",
                        help="compare compiled, numpy and reference flags up to N points")
    parser.add_argument("--scales", type=int, default=1,
                        help="neighbourhood sizes that vote (Parameters.scales; 1)")
    parser.add_argument("--kernels", default="built", choices=("built", "jit"),
                        help="built: the kernels compiled ahead of time where make kernels "
                        "built them (else numba's); jit: numba's compile at run time, cached")
    parser.add_argument("--one", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        n, impl, method, out = args.one
        run_one(int(n), impl, method, out)
        return 0
    sizes = [int(s) for s in args.sizes.split(",") if s]
    noises = [s for s in args.noise.split(",") if s]
    unknown = set(noises) - set(NOISES)
    if unknown:
        raise SystemExit(f"error: unknown noise {', '.join(sorted(unknown))}")
    from core.detect import kernels
    from core.threads import available_cores
    print(f"# {platform.processor() or platform.machine()}, {available_cores()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}, method {args.method}, "
          f"threads {args.threads or 'all'}, scales {args.scales}")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, PYTHONPATH=REPO)
        env[kernels.CACHE_ENV] = os.path.join(tmp, "kernels")
        jit = dict(env, **{kernels.ENV: "jit"})
        if args.kernels == "jit":
            env = jit
        backend = subprocess.run([sys.executable, "-c", "from core.detect import kernels; "
                                  "print(kernels.backend())"], env=env, capture_output=True,
                                 text=True).stdout.strip()
        print(f"# kernels: {backend}; numba's first compile in a session without them built: "
              f"{compile_time(tmp, jit, args.method):.1f} s (then cached)", flush=True)
        print("| noise | points | noise (spacings) | ours s | PCA s | ratio | ours MiB | PCA MiB |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|", flush=True)
        for noise in noises:
            for n in sizes:
                path, count, amplitude = write_cloud(tmp, n, noise)
                t_ours, m_ours = ours(path, os.path.join(tmp, "ours.npy"), args.method,
                                      args.threads, env, args.repeat, args.scales)
                t_pca, m_pca = pca(path, os.path.join(tmp, "pca.npy"), env, args.repeat)
                print(f"| {noise} | {count:,} | {amplitude:.2f} | {t_ours:.2f} | {t_pca:.2f} | "
                      f"{t_ours / t_pca:.1f}× | {m_ours:,.0f} | {m_pca:,.0f} |", flush=True)
                os.remove(path)
        if args.scaling:
            path, count, _ = write_cloud(tmp, args.scaling, "scanner")
            print(f"\n# thread scaling, scanner noise, {count:,} points")
            base, flags = None, None
            for threads in sorted({1, 2, available_cores()}):
                out = os.path.join(tmp, f"threads-{threads}.npy")
                seconds, _ = ours(path, out, args.method, threads, env, args.repeat)
                base = base or seconds
                these = np.load(out)
                flags = these if flags is None else flags
                same = np.array_equal(flags, these)
                print(f"threads {threads:>3}: {seconds:7.2f} s, speed-up {base / seconds:4.2f}×, "
                      f"flags {'identical' if same else 'DIFFERENT'}", flush=True)
        if args.agreement_up_to:
            print("\n# light noise, in process: compiled, numpy and reference paths")
            for n in [s for s in sizes if s <= args.agreement_up_to]:
                fast = in_process(n, "fast", args.method, tmp, env)
                plain = in_process(n, "numpy", args.method, tmp, env)
                ref = in_process(n, "reference", args.method, tmp, env)
                same = (ref["flags"] == fast["flags"]) & (plain["flags"] == fast["flags"])
                print(f"{fast['points']:>9} points: compiled {fast['seconds']:.2f} s, numpy "
                      f"{plain['seconds']:.2f} s, reference {ref['seconds']:.2f} s, "
                      f"agree {float(same.mean()):.5f}, features {fast['features']}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
