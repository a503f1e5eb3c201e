"""Cluster analysis of a Gauss map (paper §3, "Analysis") and the feature's
kind and dihedral angle.

"All clusters containing only a few points are discarded ... If two, three or
four clusters remain, we decide that the point belongs to a sharp feature."
Our explicit, scale-free rule for "a few": a cluster counts when it holds at
least ``min_share`` of the point's valid lines (see Parameters.min_cluster_share).
Lines make opposite clusters one cluster by construction.

The kind is an edge for 2 clusters and a corner for 3 or more.

The dihedral angle comes from the neighbours' positions, not from the lines
alone: the lines of two faces meet at the angle φ = min(α, 180° − α), so 45°
and 135° edges look alike on the Gauss sphere. Each neighbour is assigned to
the cluster holding most of its lines; for the two largest clusters with line
directions n_A and n_B, the edge runs along e = n_A × n_B, and each face's
direction away from the edge is the mean of its neighbours' offsets projected
into the face and across e. The dihedral angle α is the angle between those
two directions, in degrees from 0 to 180 (180 = flat). At a corner the
smallest angle over the pairs of its largest faces is reported.
"""

from __future__ import annotations

import numpy as np

from .clustering import cluster_sizes
from .flatness import principal_axes
from .gauss_map import pair_indices

KIND_NONE, KIND_EDGE, KIND_CORNER = 0, 1, 2


def significant_clusters(labels: np.ndarray, valid: np.ndarray, min_share: float,
                         max_keep: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The clusters that count, largest first.

    Returns ``count`` (B,) the number of significant clusters, ``top`` (B, max_keep)
    the labels of the largest clusters and ``top_ok`` (B, max_keep) whether each
    of those is significant.
    """
    sizes = cluster_sizes(labels, valid)
    n_valid = valid.sum(axis=1)
    # A face needs at least three neighbours besides p, hence three lines.
    need = np.maximum(min_share * n_valid, 3.0)[:, None]
    significant = sizes >= need
    count = significant.sum(axis=1)
    m = min(max_keep, sizes.shape[1])
    top = np.argsort(-sizes, axis=1, kind="stable")[:, :m]
    top_ok = np.take_along_axis(significant, top, axis=1)
    return count, top, top_ok


def dihedral_angles(offsets: np.ndarray, lines: np.ndarray, valid: np.ndarray,
                    labels: np.ndarray, top: np.ndarray, top_ok: np.ndarray) -> np.ndarray:
    """(B,) float dihedral angle in degrees of the faces named by ``top``.

    offsets: (B, k, 3) neighbour positions relative to p; lines, valid, labels:
    the point's Gauss map (B, n, ...) at the same k; top/top_ok from
    :func:`significant_clusters`. 180 where fewer than two faces are found.
    """
    B, k, _ = offsets.shape
    I, J = pair_indices(k)
    member = (labels[:, :, None] == top[:, None, :]) & valid[:, :, None] & top_ok[:, None, :]
    member = member.astype(np.float64)                                     # (B, n, m)
    m = top.shape[1]
    votes = np.zeros((B, k, m))
    np.add.at(votes, (slice(None), I), member)
    np.add.at(votes, (slice(None), J), member)
    owner = votes.argmax(axis=2)                                           # (B, k)
    owned = votes.max(axis=2) > 0
    face_normals = np.stack([principal_axes(lines, member[:, :, c]) for c in range(m)], axis=1)

    angle = np.full(B, 180.0)
    for a in range(m):
        for b in range(a + 1, m):
            ok = top_ok[:, a] & top_ok[:, b]
            if not ok.any():
                continue
            na, nb = face_normals[:, a], face_normals[:, b]
            e = np.cross(na, nb)
            e_len = np.linalg.norm(e, axis=1)
            ok &= e_len > 1e-6
            e = e / np.where(e_len > 0, e_len, 1.0)[:, None]
            ta = _face_direction(offsets, owned & (owner == a), na, e)
            tb = _face_direction(offsets, owned & (owner == b), nb, e)
            ok &= (np.linalg.norm(ta, axis=1) > 0) & (np.linalg.norm(tb, axis=1) > 0)
            cos = np.clip(np.einsum("bd,bd->b", ta, tb), -1.0, 1.0)
            pair = np.degrees(np.arccos(cos))
            angle = np.where(ok, np.minimum(angle, pair), angle)
    return angle


def _face_direction(offsets: np.ndarray, mask: np.ndarray, normal: np.ndarray,
                    edge: np.ndarray) -> np.ndarray:
    """Unit mean direction, within the face and across the edge, of the face's
    neighbours (B, 3); zero where the face has none."""
    v = (offsets * mask[:, :, None]).sum(axis=1)
    v = v - np.einsum("bd,bd->b", v, edge)[:, None] * edge
    v = v - np.einsum("bd,bd->b", v, normal)[:, None] * normal
    length = np.linalg.norm(v, axis=1)
    return v / np.where(length > 1e-12, length, np.inf)[:, None]
