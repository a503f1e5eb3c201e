"""The straightforward reference for bench/speed.py: the same detector, but
its Gauss map clustering done point by point in a Python loop with scipy's
``linkage(..., 'average')`` and ``fcluster(σ, 'distance')``, as a direct
reading of §3 would write it. Everything else is shared, so the two differ
only in how the clustering is computed (and the reference never uses the
compiled kernels), and their results should agree.
"""

from __future__ import annotations

import os

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage

from core.detect import classify, kernels


def cluster_lines_per_point(lines: np.ndarray, valid: np.ndarray, sigma, tick=None) -> np.ndarray:
    """Same contract as core.detect.clustering.cluster_lines: (B, n) labels, the
    smallest line index of each cluster, -1 for invalid lines."""
    B, n, _ = lines.shape
    sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (B,))
    out = np.full((B, n), -1, dtype=np.int64)
    for b in range(B):
        if tick is not None:
            tick()
        idx = np.flatnonzero(valid[b])
        if len(idx) == 0:
            continue
        if len(idx) == 1:
            out[b, idx] = idx
            continue
        u = lines[b, idx]
        # Condensed angle matrix (eq. 3), upper triangle in scipy's order.
        i, j = np.triu_indices(len(idx), 1)
        cos = np.abs((u[i] * u[j]).sum(axis=1))
        condensed = np.arccos(np.clip(cos, 0.0, 1.0))
        labels = fcluster(linkage(condensed, "average"), sigma[b], "distance")
        first = np.full(labels.max() + 1, n, dtype=np.int64)
        np.minimum.at(first, labels, idx)
        out[b, idx] = first[labels]
    return out


def install() -> None:
    """Make core's feature test use the per-point loop, and numpy for the
    rest, not the compiled kernels (for this process)."""
    os.environ[kernels.ENV] = "numpy"
    classify.cluster_lines = cluster_lines_per_point
