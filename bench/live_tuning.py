"""Live tuning (issue 19): how fast the sliders rewrite an object's results,
and how close their answer is to a fresh run. A benchmark that prints
figures, not a test.

    .venv/bin/python bench/live_tuning.py agreement [--quick]
    .venv/bin/python bench/live_tuning.py latency [--sets N]

``agreement`` (core only, no Blender): for each cloud and for methods Global
and Adaptive, one run with ``tuning=True`` at the default σ, then for s in
{0.5, 0.7, 0.9, 1.1, 1.4, 2.0} × σ the intersection over union of
``Tuning.live(s)`` with a fresh run at σ = s (and the two feature counts).
The clouds: the paper's shapes and a random box (core/evaluation/shapes.py),
and, when the development corpus is built (``.cache/corpus``,
bench/corpus.py), two ABC models, clean and noisy. ``--quick``: the shapes only.

``agreement`` is core's answer; ``latency`` is the Blender side, with the
bpy module and the extension installed in a temporary user folder: a clean
corrugated sheet of 100k points (tests/blender_scenes.ridged_sheet: 39
ridges, 12.4k feature points, turning by 35° to 120°), as a vertex-only
cloud with the display on, then as a quad mesh with Mark Edges: Sharp. A
Detect run each (Global) without and with Live Tuning, then N property sets alternating
between the two sliders; each set's seconds from the assignment to its
return (the data written), the median and the max, and where the time
goes (each step's share, summed over the sets). The viewport display's
re-evaluation (Geometry Nodes, on the next redraw) is timed apart.
"""

import argparse
import dataclasses
import os
import statistics
import sys
import time
from collections import defaultdict

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [REPO, os.path.join(REPO, "tests")]

from core import detect  # noqa: E402
from core.detect.parameters import Parameters  # noqa: E402
from core.evaluation import shapes  # noqa: E402

FACTORS = (0.5, 0.7, 0.9, 1.1, 1.4, 2.0)
CORPUS = os.path.join(REPO, ".cache", "corpus", "abc")
#: Two ABC models of the corpus at half density, clean and at 0.4 % noise.
CORPUS_CLOUDS = ("0133_n0.0s0_d50", "0133_n0.4s0_d50", "7030_n0.0s0_d50", "7030_n0.4s0_d50")


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = int((a | b).sum())
    return 1.0 if union == 0 else int((a & b).sum()) / union


def agreement_clouds(quick: bool):
    """(name, (N, 3) points) of the agreement table."""
    hole, _ = shapes.cube_with_hole()
    yield "random box 20k, clean", shapes.random_box(20000, seed=1)[0]
    yield "cube with hole, clean", hole
    yield "cube with hole, 0.4 % jitter", shapes.jitter(hole, 0.4, seed=2)
    if quick:
        return
    for name in CORPUS_CLOUDS:
        path = os.path.join(CORPUS, name + ".npz")
        if os.path.exists(path):
            with np.load(path) as z:
                yield f"ABC {name}", z["points"]


def agreement(quick: bool) -> None:
    header = " ".join(f"{f:>5}σ" for f in FACTORS)
    print(f"{'cloud':34} {'method':8} {'points':>6} {'tuned s':>7} {'plain s':>7} | IoU of live with a "
          f"fresh run at s: {header} | features live/fresh at 0.5σ and 2σ")
    for name, points in agreement_clouds(quick):
        for method in ("global", "adaptive"):
            params = Parameters(method=method)
            t0 = time.perf_counter()
            tuned = detect(points, params, tuning=True)
            tuned_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            detect(points, params)
            plain_s = time.perf_counter() - t0
            cells, counts = [], []
            for factor in FACTORS:
                s = factor * params.sigma
                fresh = detect(points, dataclasses.replace(params, sigma=s)).is_feature
                live = tuned.tuning.live(s)[0]
                cells.append(f"{iou(live, fresh):6.3f}")
                if factor in (FACTORS[0], FACTORS[-1]):
                    counts.append(f"{live.sum()}/{fresh.sum()}")
            print(f"{name:34} {method:8} {len(points):6d} {tuned_s:7.1f} {plain_s:7.1f} | "
                  f"{' ' * 35}{' '.join(cells)} | {', '.join(counts)}", flush=True)


class Stopwatch:
    """Wraps named functions of modules (or classes) to sum their seconds."""

    def __init__(self):
        self.seconds = defaultdict(float)

    def wrap(self, owner, name: str, label: str) -> None:
        inner = getattr(owner, name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds[label] += time.perf_counter() - t0

        setattr(owner, name, timed)


def latency(sets: int) -> None:
    from tools.blender_harness import install_from_source, use_temporary_resources
    resources = use_temporary_resources("sharp-features-live-")
    import bpy

    from blender_scenes import cloud_object, grid_mesh, ridged_sheet

    addon = sys.modules[install_from_source(resources)]
    live_results = addon.operators.blender_data.live_results
    edge_marks = addon.operators.blender_data.edge_marks
    watch = Stopwatch()
    watch.wrap(addon.operators.live_tuning, "state", "state check")
    watch.wrap(live_results, "stored", "read the stored answer")
    watch.wrap(live_results.Tuning, "live", "Tuning.live")
    watch.wrap(edge_marks, "feature_edges", "edges along the features")
    watch.wrap(live_results, "_current_features", "read the old features")
    watch.wrap(live_results, "_set_point_attribute", "write 3 attributes")
    watch.wrap(live_results, "_rewrite_group", "vertex group")
    watch.wrap(edge_marks, "remark_feature_edges", "rewrite the marks")

    columns = rows = 316
    points, truth, _ = ridged_sheet(columns, rows)
    sigma = Parameters().sigma
    settings = [("sensitivity", 0.6 * sigma), ("min_sharpness", 60.0), ("sensitivity", 1.8 * sigma),
                ("min_sharpness", 100.0), ("sensitivity", sigma), ("min_sharpness", 0.0)]
    for kind in ("cloud", "mesh"):
        bpy.ops.wm.read_homefile(use_empty=True)
        if kind == "cloud":
            obj = cloud_object(bpy, "Sheet", points)
            options = {}
        else:
            obj = grid_mesh(bpy, "Sheet", points, columns, rows)
            options = {"mark_edges": "SHARP"}
        seconds = {}
        for tuning in (False, True):
            t0 = time.perf_counter()
            assert bpy.ops.object.detect_sharp_features(method="GLOBAL", live_tuning=tuning,
                                                        **options) == {"FINISHED"}
            seconds[tuning] = time.perf_counter() - t0
        if kind == "cloud":
            bpy.ops.object.sharp_features_display()
        bpy.context.view_layer.update()
        watch.seconds.clear()
        times, display, counts = [], [], set()
        for i in range(sets):
            name, value = settings[i % len(settings)]
            t0 = time.perf_counter()
            setattr(obj.sharp_features, name, value)
            times.append(time.perf_counter() - t0)
            counts.add(obj.data["sharp_features_summary"]["features"])
            t0 = time.perf_counter()
            bpy.context.view_layer.update()  # the display's re-evaluation, as a redraw makes it
            display.append(time.perf_counter() - t0)
        total = sum(times)
        mesh = obj.data
        print(f"{kind}: {len(mesh.vertices)} points, {len(mesh.edges)} edges, {len(mesh.polygons)} faces, "
              f"{truth.sum()} on ridges; Detect {seconds[False]:.1f} s, with Live Tuning "
              f"{seconds[True]:.1f} s; feature counts seen {sorted(counts)}")
        print(f"  {sets} sets: median {1000 * statistics.median(times):.1f} ms, "
              f"max {1000 * max(times):.1f} ms (property set to data written)")
        for label, seconds in sorted(watch.seconds.items(), key=lambda item: -item[1]):
            print(f"    {label:28} {1000 * seconds / sets:6.2f} ms a set ({100 * seconds / total:4.1f} %)")
        rest = total - sum(watch.seconds.values())
        print(f"    {'the rest (summary, tags)':28} {1000 * rest / sets:6.2f} ms a set")
        if kind == "cloud":
            print(f"  display re-evaluation after a set: median {1000 * statistics.median(display):.0f} ms, "
                  f"max {1000 * max(display):.0f} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    a = sub.add_parser("agreement", help="core only: IoU of the live answer with fresh runs")
    a.add_argument("--quick", action="store_true", help="the shapes only, no corpus clouds")
    lat = sub.add_parser("latency", help="in Blender: seconds from a slider set to the data written")
    lat.add_argument("--sets", type=int, default=24, help="property sets per object")
    args = parser.parse_args()
    if args.what == "agreement":
        agreement(args.quick)
    else:
        latency(args.sets)
    return 0


if __name__ == "__main__":
    sys.exit(main())
