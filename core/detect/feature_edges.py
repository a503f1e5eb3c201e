"""Which edges of a mesh lie along the detected features (for edge marks).

The paper stops at feature *points*. A mesh that has edges can carry the
result as edge marks (sharp, crease, seam, Freestyle), which Line Art and
Freestyle draw. An edge qualifies when both its vertices are feature points
and it runs along the feature, not across a band of feature points: its
direction is within ``max_angle_deg`` of the feature's tangent at each end.

The tangent of an edge point is the principal axis of the feature points
near it (within ``radius_in_spacings`` local spacings). Where those points
do not form a line (near a corner, where two or three feature lines meet, or
at a lone pair) no tangent is trusted and the end accepts any direction.

Arrays in, arrays out; positions in any unit (every test is scale-free).
"""

from __future__ import annotations

import numpy as np

from .analysis import KIND_EDGE
from .neighbourhoods import kd_tree

#: An edge may deviate this much from the feature's tangent (degrees). A
#: quad grid's diagonal across a band deviates 45°, a triangulated strip's
#: zig-zag edges about 30° to 60°; a curved feature sampled every spacing
#: bends far less than 30° per edge.
MAX_ANGLE_DEG = 35.0
#: The tangent is fitted to the feature points within this many spacings.
RADIUS_IN_SPACINGS = 2.5
#: A fit is a line when its second principal spread is at most this share of
#: the first (eigenvalue ratio); otherwise the end accepts any direction.
MAX_SPREAD_RATIO = 0.15


def feature_tangents(points: np.ndarray, is_feature: np.ndarray, kind: np.ndarray,
                     radius_in_spacings: float = RADIUS_IN_SPACINGS,
                     max_spread_ratio: float = MAX_SPREAD_RATIO) -> np.ndarray:
    """(N, 3) float64 unit tangents of the edge-kind feature points.

    points: (N, 3); is_feature: (N,) bool; kind: (N,) int (1 = edge). Rows
    are zero where no tangent is trusted: not a feature, a corner, or feature
    points nearby that do not lie along a line.
    """
    p = np.asarray(points, dtype=np.float64)
    tangents = np.zeros_like(p)
    feat = np.flatnonzero(is_feature)
    if len(feat) < 3:
        return tangents
    fp = p[feat]
    edge_rows = np.flatnonzero(kind[feat] == KIND_EDGE)
    if len(edge_rows) == 0:
        return tangents
    # One query serves both: the nearest other feature point (the spacing
    # of the feature points themselves: along a line of samples it is one
    # spacing away) and the edge points' neighbourhoods. A slider of live
    # tuning waits for this on every step (docs/results.md, Live tuning).
    k = min(len(feat), 16)
    dist, idx = kd_tree(fp).query(fp, k=k, workers=-1)
    spacing = float(np.median(dist[:, 1]))
    if spacing <= 0:
        return tangents
    dist, idx = dist[edge_rows], idx[edge_rows]
    near = dist <= radius_in_spacings * spacing
    offsets = fp[idx] - fp[edge_rows][:, None, :]
    w = near.astype(np.float64)
    count = w.sum(axis=1)
    mean = (offsets * w[..., None]).sum(axis=1) / np.maximum(count, 1)[:, None]
    centred = (offsets - mean[:, None, :]) * w[..., None]
    cov = np.matmul(centred.transpose(0, 2, 1), centred)
    vals, vecs = np.linalg.eigh(cov)
    axis = vecs[:, :, 2]
    line_like = (count >= 3) & (vals[:, 1] <= max_spread_ratio * np.maximum(vals[:, 2], 1e-300))
    rows = feat[edge_rows[line_like]]
    tangents[rows] = axis[line_like]
    return tangents


def edges_along_features(points: np.ndarray, edges: np.ndarray, is_feature: np.ndarray,
                         kind: np.ndarray, max_angle_deg: float = MAX_ANGLE_DEG) -> np.ndarray:
    """(E,) bool: the edges that follow a feature.

    points: (N, 3); edges: (E, 2) vertex indices; is_feature, kind: (N,) as
    in the detection result.
    """
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    out = np.zeros(len(e), dtype=bool)
    # Only an edge between two feature points can follow one: the others
    # need no test (a mesh has far more of them; a live-tuning slider waits
    # for this, docs/results.md, Live tuning).
    both = np.flatnonzero(is_feature[e[:, 0]] & is_feature[e[:, 1]])
    if not both.size:
        return out
    e = e[both]
    p = np.asarray(points, dtype=np.float64)
    tangents = feature_tangents(p, is_feature, kind)
    vec = p[e[:, 1]] - p[e[:, 0]]
    length = np.linalg.norm(vec, axis=1)
    unit = vec / np.maximum(length, 1e-300)[:, None]
    cos_min = np.cos(np.radians(max_angle_deg))
    ok = length > 0
    for end in (0, 1):
        t = tangents[e[:, end]]
        trusted = (t * t).sum(axis=1) > 0
        aligned = np.abs((unit * t).sum(axis=1)) >= cos_min
        ok &= ~trusted | aligned
    out[both] = ok
    return out
