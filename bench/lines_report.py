"""Prints the feature lines' figures: line counts, coverage and precision
(within 1.5 sample spacings, core/evaluation/line_metrics.py) and timings, on the
shapes with exact features and on the ABC meshes used as vertex-only clouds
(../shared/data; skipped when absent). A benchmark that prints, not a test.

    .venv/bin/python bench/lines_report.py
"""

import glob
import os
import sys

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from scipy.spatial import cKDTree  # noqa: E402

from core import Parameters, detect  # noqa: E402
from core.detect.neighbourhoods import typical_spacing  # noqa: E402
from core.evaluation import curve_truth, shapes  # noqa: E402
from core.evaluation.benchmark import sharp_labels  # noqa: E402
from core.evaluation.line_metrics import coverage, precision  # noqa: E402
from core.formats.points import read_points  # noqa: E402
from core.lines.chaining import feature_lines, lines_from_result  # noqa: E402

DATA = os.path.join(os.path.dirname(REPO), "shared", "data")
TOL = 1.5


def _row(name, points, truth_points, truth_for_precision, true_curves, params=Parameters()):
    result = detect(points, params)
    lines = lines_from_result(points, result)
    h = lines.spacing
    cov = coverage(truth_points, lines.polylines(), TOL * h)
    prec = precision(lines.polylines(), truth_for_precision, TOL * h)
    _print_row(name, points, true_curves, lines, cov, prec, f"{result.seconds:.1f}")
    return result, lines


def _print_row(name, points, true_curves, lines, cov, prec, detect_seconds: str) -> None:
    print(f"| {name} | {len(points):,} | {true_curves} | {len(lines.lines)} "
          f"({int(lines.closed.sum())} closed) | {len(lines.corners)} | {cov:.3f} | {prec:.3f} "
          f"| {detect_seconds} | {lines.seconds:.2f} |", flush=True)


def main() -> int:
    print("| cloud | points | true curves | lines | corners | coverage | precision "
          "| detect s | lines s |")
    print("|---|---|---|---|---|---|---|---|---|")
    points, truth = shapes.cube()
    _row("cube (42 per edge)", points, points[truth], points[truth], 12)
    points, truth = shapes.cube_with_hole()
    _row("cube with a hole", points, points[truth], shapes.distance_to_cube_with_hole_features, 14)
    for seed in (0, 1, 2):
        noisy = shapes.jitter(points, 0.8, seed=seed)
        _row(f"cube with a hole, 0.8 % noise (seed {seed})", noisy, points[truth],
             shapes.distance_to_cube_with_hole_features, 14)
    points, truth, _ = shapes.planes()
    _row("planes 45° to 140°", points, points[truth], points[truth], 1)
    for seed in (0, 1, 2):
        points, truth = shapes.random_box(20000, seed=seed)
        _row(f"box, 20,000 uniform random samples (seed {seed})", points, points[truth],
             shapes.distance_to_box_edges, 12)
    objs = glob.glob(os.path.join(DATA, "abc_nef", "*_trimesh_*.obj"))
    ymls = glob.glob(os.path.join(DATA, "abc_nef", "*_features_*.yml"))
    if objs and ymls:
        points = read_points(objs[0])
        segments = curve_truth.abc_sharp_segments(ymls[0])
        dense = curve_truth.segment_samples(points, segments, typical_spacing(points) / 4)
        _row("ABC 00000006 (abc_nef)", points, points[np.unique(segments)], dense,
             curve_truth.sharp_curve_count(ymls[0]))
    base = os.path.join(DATA, "nhrep", "00007974_5")
    if os.path.exists(base + ".obj"):
        points = read_points(base + ".obj")
        faces = curve_truth.read_obj_faces(base + ".obj")
        segments = curve_truth.fea_sharp_segments(points, faces,
                                                  curve_truth.read_fea(base + ".fea"))
        dense = curve_truth.segment_samples(points, segments, typical_spacing(points) / 4)
        count = curve_truth.sharp_curve_count(base + ".yml")
        truth = np.unique(segments)
        runs = [_row(f"NH-Rep 00007974_5, {label}", points, points[truth], dense, count, params)
                for label, params in (("defaults", Parameters()), ("k = 12", Parameters(k=12)))]
        _chained_truth_row(points, truth, dense, count)
        _nhrep_places(points, truth, base + ".yml", *runs[0])
    _labelled_clouds()
    return 0


def _chained_truth_row(points, truth, dense, true_curves):
    """The chaining alone: NH-Rep's lines made from its true feature points
    (every one flagged, as an edge) instead of the detector's."""
    flags = np.zeros(len(points), dtype=bool)
    flags[truth] = True
    lines = feature_lines(points, flags, flags.astype(np.int8))
    h = lines.spacing
    cov = coverage(points[truth], lines.polylines(), TOL * h)
    prec = precision(lines.polylines(), dense, TOL * h)
    _print_row("NH-Rep 00007974_5, chained from its true feature points", points, true_curves,
               lines, cov, prec, "")


def _labelled_clouds():
    """The lines of the PCEDNet clouds (ABC and SHREC), against their
    per-point sharp labels: coverage of the labelled points, precision
    against them, and, as the detector's bound on the coverage, the share
    of labelled points within 1.5 spacings of a detected one."""
    sets = (("ABC", "abc/GT"), ("SHREC", "shrec/GT"))
    files = [(name, f) for name, sub in sets
             for f in sorted(glob.glob(os.path.join(DATA, "pcednet", sub, "*.ply")))]
    if not files:
        return
    print()
    print("| PCEDNet cloud | points | labelled sharp | lines | detections' coverage "
          "| coverage | precision |")
    print("|---|---|---|---|---|---|---|")
    means = {}
    for name, path in files:
        points = read_points(path)
        truth = points[sharp_labels(path)]
        result = detect(points)
        lines = lines_from_result(points, result)
        h = lines.spacing
        found = points[result.is_feature]
        near = (cKDTree(found).query(truth)[0] <= TOL * h).mean() if len(found) else 0.0
        cov = coverage(truth, lines.polylines(), TOL * h)
        prec = precision(lines.polylines(), truth, TOL * h)
        means.setdefault(name, []).append((near, cov, prec))
        print(f"| {name} {os.path.basename(path)[:-4]} | {len(points):,} | {len(truth):,} "
              f"| {len(lines.lines)} | {near:.3f} | {cov:.3f} | {prec:.3f} |", flush=True)
    for name, rows in means.items():
        near, cov, prec = np.mean(rows, axis=0)
        print(f"| {name} mean | | | | {near:.3f} | {cov:.3f} | {prec:.3f} |")


def _nhrep_places(points, truth, yml, result, lines):
    """The NH-Rep figures by place, for the default run's ``result`` and
    ``lines``. The part's two beads each hold a channel, a sharp circle
    smaller than one spacing; the truth is split by the distance to the
    nearest channel's axis: inside the channel (under 1 spacing), on the
    bead around it (1 to 2 spacings) and elsewhere."""
    h = lines.spacing
    channels = [c for c in curve_truth.abc_circles(yml) if c["sharp"] and c["radius"] < h]
    r = curve_truth.distance_to_axes(points[truth], channels) / h
    print()
    print("| NH-Rep place | true feature points | found | coverage |")
    print("|---|---|---|---|")
    for name, inside in (("in a bead's channel (under 1 spacing from its axis)", r < 1),
                         ("on a bead (1 to 2 spacings)", (r >= 1) & (r < 2)),
                         ("elsewhere", r >= 2)):
        cov = coverage(points[truth[inside]], lines.polylines(), TOL * h)
        print(f"| {name} | {int(inside.sum())} | {result.is_feature[truth[inside]].mean():.3f} "
              f"| {cov:.3f} |", flush=True)


if __name__ == "__main__":
    sys.exit(main())
