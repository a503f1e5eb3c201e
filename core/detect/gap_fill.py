"""Filling the gaps of a feature line on a noisy cloud.

Our addition to the paper. On a noisy cloud each point's test is decided by
the noise as much as by the surface: along a feature the accepted points
form a dotted line, and the points in its holes failed by chance, not
because they lie off the feature. So a point is taken as well when its
accepted neighbours form a line (one principal direction), it lies within
``distance`` local spacings of that line, between their ends along it (so
lines are not extended past their ends), and within ``reach`` of one of
them, so a hole closes that far from each of its ends. One pass: three
rounds, as until issue 17, changed the fold scores by 0.002 only
(docs/results.md, Parameter ablations of issue 17).

It runs on every cloud that is not exact (Parameters.exact_line_share). The
bound on the reach keeps points midway between two parallel lines out,
which a first version without it took. Exact clouds keep their holes: there
no sample lies close enough to the feature (the ABC labels have the same
holes), and filling them only adds points beside the line. What it gains
on the benchmark, and the settings tried: docs/results.md, gap_distance.
"""

from __future__ import annotations

import numpy as np

#: A neighbourhood's accepted points form a line when their second principal
#: variance is at most this share of the first.
LINE_RATIO = 0.2
#: The fewest accepted neighbours that make a line. Until issue 17 this was a
#: parameter, 3; 2 changes no cloud of the development corpus by more than
#: 0.004 MCC (docs/results.md, Parameter ablations of issue 17).
MIN_SUPPORT = 2


def fill_gaps(points: np.ndarray, features: np.ndarray, neighbours: np.ndarray,
              spacing: np.ndarray, distance: float, reach: float) -> np.ndarray:
    """(N,) bool: ``features`` with the gaps of its lines filled.

    points (N, 3); features (N,) bool; neighbours (N, K) int, each row the K
    nearest other points; spacing (N,) the local sample spacing; distance:
    how far from the line of its accepted neighbours a point may lie, in
    spacings (its accepted neighbours are MIN_SUPPORT at least); reach: how
    far, in local spacings, its nearest accepted neighbour may be (a hole
    closes from its ends; nothing is taken midway between two parallel
    lines, whose detections also form "a line" across them).
    """
    out = features.copy()
    q = np.flatnonzero(~out & (out[neighbours].sum(axis=1) >= MIN_SUPPORT))
    if not q.size:
        return out
    out[q[fills(points, q, neighbours[q], out[neighbours[q]], spacing, distance, reach)]] = True
    return out


def fills(points: np.ndarray, q: np.ndarray, nb: np.ndarray, detected: np.ndarray,
          spacing: np.ndarray, distance: float, reach: float) -> np.ndarray:
    """(Q,) bool: whether each point q (Q,), not detected itself, is taken
    by :func:`fill_gaps` when its neighbours nb (Q, K) are detected where
    ``detected`` (Q, K) says; for the live-tuning sweep, which asks this of
    many detected sets (core/detect/detector.py)."""
    m = detected.astype(np.float64)                                       # (Q, K)
    pos = points[nb]
    count = m.sum(axis=1)
    enough = count >= MIN_SUPPORT
    count = np.maximum(count, 1.0)
    centre = np.einsum("qk,qkd->qd", m, pos) / count[:, None]
    centred = (pos - centre[:, None, :]) * m[:, :, None]
    var, vec = np.linalg.eigh(np.einsum("qki,qkj->qij", centred, centred) / count[:, None, None])
    direction = vec[:, :, 2]
    line_like = var[:, 1] <= LINE_RATIO * var[:, 2]
    rel = points[q] - centre
    along = np.einsum("qd,qd->q", rel, direction)
    off = np.linalg.norm(rel - along[:, None] * direction, axis=1)
    ts = np.einsum("qkd,qd->qk", pos - centre[:, None, :], direction)
    lo = np.where(m > 0, ts, np.inf).min(axis=1)
    hi = np.where(m > 0, ts, -np.inf).max(axis=1)
    gap = np.where(m > 0, np.linalg.norm(pos - points[q][:, None, :], axis=2), np.inf)
    near = gap.min(axis=1) <= reach * spacing[q]
    return enough & near & line_like & (along > lo) & (along < hi) & (off <= distance * spacing[q])
