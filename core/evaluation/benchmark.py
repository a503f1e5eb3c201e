"""Evaluation on the PCEDNet benchmark clouds (``python -m core evaluate``).

The detector sees the coordinates only (read with :func:`read_points`, which
ignores normals and colours). The labels are read separately from the
colours, following pcednet-supp's ``scripts/utilsmodule.py``: (168,0,0) and
(255,0,0) are sharp; (255,255,255) flat; (255,196,93), (255,215,0), (0,0,0)
smooth. Only sharp counts as positive.
"""

from __future__ import annotations

import glob
import os
import sys
import time

import numpy as np

from ..detect.detector import detect
from ..detect.parameters import Parameters
from ..formats.points import read_ply_table, read_points
from .metrics import precision_recall_mcc

SETS = {
    "abc": "abc/GT",
    "shrec": "shrec/GT",
    "abc_noise": "abc_noise_0.04/gt",
    "default": "default/GT",
}
SHARP_COLOURS = ((168, 0, 0), (255, 0, 0))


def sharp_labels(path: str) -> np.ndarray:
    """(N,) bool ground truth of a PCEDNet PLY, from its vertex colours."""
    t = read_ply_table(path)
    rgb = np.stack([t["red"], t["green"], t["blue"]], axis=1).astype(int)
    return np.any([(rgb == c).all(axis=1) for c in SHARP_COLOURS], axis=0)


def benchmark_files(folder: str, name: str) -> list[str]:
    return sorted(glob.glob(os.path.join(folder, SETS[name], "*.ply")))


def evaluate_file(path: str, params: Parameters) -> dict:
    points = read_points(path)
    truth = sharp_labels(path)
    result = detect(points, params)
    precision, recall, mcc = precision_recall_mcc(result.is_feature, truth)
    return {"model": os.path.basename(path), "points": len(points), "truth": int(truth.sum()),
            "detected": int(result.is_feature.sum()), "precision": precision,
            "recall": recall, "mcc": mcc, "seconds": result.seconds}


def run_benchmark(folder: str, params: Parameters, sets: list[str], out=sys.stdout) -> int:
    unknown = [s for s in sets if s not in SETS]
    if unknown:
        print(f"error: unknown set(s) {', '.join(unknown)}; choose from {', '.join(SETS)}", file=sys.stderr)
        return 2
    if not os.path.isdir(folder):
        print(f"error: {folder}: no such folder", file=sys.stderr)
        return 2
    try:
        params = params.validated()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    means = {}
    t0 = time.perf_counter()
    print(f"{'set':10} {'model':22} {'points':>7} {'truth':>6} {'found':>6} "
          f"{'prec':>6} {'recall':>6} {'MCC':>6} {'s':>6}", file=out)
    for name in sets:
        files = benchmark_files(folder, name)
        if not files:
            print(f"{name:10} (no files under {os.path.join(folder, SETS[name])})", file=out)
            continue
        rows = []
        for path in files:
            r = evaluate_file(path, params)
            rows.append(r)
            print(f"{name:10} {r['model']:22} {r['points']:7d} {r['truth']:6d} {r['detected']:6d} "
                  f"{r['precision']:6.3f} {r['recall']:6.3f} {r['mcc']:6.3f} {r['seconds']:6.1f}",
                  file=out, flush=True)
        means[name] = {k: float(np.mean([r[k] for r in rows])) for k in ("precision", "recall", "mcc")}
    print(file=out)
    for name, m in means.items():
        print(f"mean {name:10} precision {m['precision']:.3f}  recall {m['recall']:.3f}  "
              f"MCC {m['mcc']:.3f}", file=out)
    print(f"total {time.perf_counter() - t0:.1f} s", file=out)
    return 0
