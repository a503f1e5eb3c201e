"""k-nearest-neighbour graph (paper §3.1: "As neighborhood we use the k-nearest").

One kd-tree query for the largest k in use; every smaller k is a slice of the
same sorted rows, so the adaptive method (§4.3), which lowers k step by step,
never queries again.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def normalised_frame(points: np.ndarray) -> np.ndarray:
    """Points moved to their centroid and scaled to unit RMS radius, float64.

    All the detector's tests are scale-free; this frame keeps the arithmetic
    well conditioned for georeferenced coordinates (1e6 offsets) and for
    millimetre or kilometre units alike.
    """
    p = np.asarray(points, dtype=np.float64)
    centred = p - p.mean(axis=0)
    radius = float(np.sqrt((centred ** 2).sum(axis=1).mean()))
    return centred / radius if radius > 0 else centred


def nearest_neighbours(points: np.ndarray, k: int) -> np.ndarray:
    """(N, k) int64 indices of each point's k nearest other points, nearest first.

    The point itself is never among its neighbours, even where duplicates make
    the tree return a copy first.
    """
    n = len(points)
    tree = cKDTree(points)
    _, idx = tree.query(points, k=k + 1, workers=-1)
    idx = np.asarray(idx, dtype=np.int64).reshape(n, k + 1)
    is_self = idx == np.arange(n)[:, None]
    # With duplicates the point itself may fall outside the k+1 returned; then
    # the farthest entry is the one to drop.
    no_self = ~is_self.any(axis=1)
    is_self[no_self, -1] = True
    first_self = is_self.argmax(axis=1)
    keep = np.ones_like(is_self)
    keep[np.arange(n), first_self] = False
    return idx[keep].reshape(n, k)


def local_spacing(points: np.ndarray, neighbours: np.ndarray, around: int = 8) -> np.ndarray:
    """(N,) the local sample spacing: the median, over a point and its
    ``around`` nearest neighbours, of their distances to their nearest other
    point. Same unit as ``points``; robust to duplicates and to a few outliers."""
    nearest = np.linalg.norm(points[neighbours[:, 0]] - points, axis=1)
    ring = np.concatenate([nearest[:, None], nearest[neighbours[:, :around]]], axis=1)
    # Exact duplicates have a nearest distance of 0; they say nothing of the spacing.
    ring = np.where(ring > 0, ring, np.nan)
    with np.errstate(all="ignore"):
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            spacing = np.nanmedian(ring, axis=1)
    return np.where(np.isfinite(spacing), spacing, 0.0)
