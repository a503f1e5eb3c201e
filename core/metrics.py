"""Quality measures for detections against ground truth.

Per-point labels: precision, recall and the Matthews correlation coefficient
(MCC), the PCEDNet benchmark's measure. Distances (Table 2 of the paper):
δ∞ and δavg, the largest and mean distance from a detected point to its
nearest true feature point, and the coverage, the share of true feature
points that have a detected point within a given distance.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def confusion(detected: np.ndarray, truth: np.ndarray) -> tuple[int, int, int, int]:
    d, t = np.asarray(detected, bool), np.asarray(truth, bool)
    tp = int((d & t).sum())
    fp = int((d & ~t).sum())
    fn = int((~d & t).sum())
    tn = int((~d & ~t).sum())
    return tp, fp, fn, tn


def precision_recall_mcc(detected: np.ndarray, truth: np.ndarray) -> tuple[float, float, float]:
    """(precision, recall, MCC); 0 where undefined (no detection, or no truth)."""
    tp, fp, fn, tn = confusion(detected, truth)
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    denom = np.sqrt(float(tp + fp) * (tp + fn) * (tn + fp) * (tn + fn))
    mcc = (tp * tn - fp * fn) / denom if denom > 0 else 0.0
    return precision, recall, float(mcc)


def feature_distances(detected_points: np.ndarray, true_points: np.ndarray,
                      radius: float) -> tuple[float, float, float]:
    """(δ∞, δavg, coverage): distances from detected points to the nearest true
    feature point, and the share of true points with a detection within ``radius``.
    δ∞ and δavg are +inf when nothing is detected."""
    if len(detected_points) == 0:
        return float("inf"), float("inf"), 0.0
    d, _ = cKDTree(true_points).query(detected_points, workers=-1)
    back, _ = cKDTree(detected_points).query(true_points, workers=-1)
    return float(d.max()), float(d.mean()), float((back <= radius).mean())


def median_spacing(points: np.ndarray) -> float:
    """The median distance from a point to its nearest other point."""
    d, _ = cKDTree(points).query(points, k=2, workers=-1)
    return float(np.median(d[:, 1]))
