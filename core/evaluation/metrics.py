"""Quality measures for detections against per-point ground truth:
precision, recall and the Matthews correlation coefficient (MCC), the
PCEDNet benchmark's measure.
"""

from __future__ import annotations

import numpy as np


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
