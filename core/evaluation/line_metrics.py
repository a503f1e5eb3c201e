"""How well feature lines follow the true feature curves.

- coverage: the share of true feature points within ``tol`` of a line;
- precision: the share of line length within ``tol`` of a true feature.

Lines are measured through samples every ``step`` of arc length (default a
quarter of ``tol``), so the distance from a point to a line is
overestimated by at most ``step / 2``. Lengths in the unit of the points.
"""

from __future__ import annotations

from typing import Callable, Sequence, Union

import numpy as np
from scipy.spatial import cKDTree


def sample_polylines(polylines: Sequence[np.ndarray], step: float):
    """(samples (S, 3), weights (S,)): points every ``step`` or less along each
    (n_i, 3) polyline, each weighted by the arc length it stands for."""
    pts, wts = [], []
    for line in polylines:
        line = np.asarray(line, dtype=np.float64)
        if len(line) == 1:
            continue
        seg = np.diff(line, axis=0)
        length = np.linalg.norm(seg, axis=1)
        count = np.maximum(1, np.ceil(length / step).astype(np.int64))
        seg_of = np.repeat(np.arange(len(seg)), count)
        first = np.repeat(np.cumsum(count) - count, count)
        t = (np.arange(count.sum()) - first + 0.5) / count[seg_of]
        pts.append(line[seg_of] + t[:, None] * seg[seg_of])
        wts.append(length[seg_of] / count[seg_of])
    if not pts:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(pts), np.concatenate(wts)


def coverage(truth_points: np.ndarray, polylines: Sequence[np.ndarray], tol: float,
             step: float | None = None) -> float:
    """Share of the (T, 3) true feature points within ``tol`` of a line (0 without lines)."""
    truth_points = np.asarray(truth_points, dtype=np.float64).reshape(-1, 3)
    if len(truth_points) == 0:
        return 1.0
    samples, _ = sample_polylines(polylines, step or tol / 4)
    if len(samples) == 0:
        return 0.0
    d, _ = cKDTree(samples).query(truth_points, k=1, workers=-1)
    return float((d <= tol).mean())


def precision(polylines: Sequence[np.ndarray],
              truth: Union[np.ndarray, Callable[[np.ndarray], np.ndarray]], tol: float,
              step: float | None = None) -> float:
    """Share of line length within ``tol`` of the truth (1 without lines).

    truth: the (T, 3) true feature points (dense along the curves), or a
    function giving the exact distance (S,) of (S, 3) positions to the curves.
    """
    samples, weights = sample_polylines(polylines, step or tol / 4)
    if len(samples) == 0:
        return 1.0
    if callable(truth):
        d = truth(samples)
    else:
        d, _ = cKDTree(np.asarray(truth, dtype=np.float64)).query(samples, k=1, workers=-1)
    return float(weights[d <= tol].sum() / weights.sum())
