"""Cluster analysis of a Gauss map (paper §3, "Analysis") and the feature's
kind and dihedral angle.

"All clusters containing only a few points are discarded ... If two, three or
four clusters remain, we decide that the point belongs to a sharp feature."
Our explicit, scale-free rule for "a few": a cluster counts when it holds at
least ``min_share`` of the point's valid lines, at least three lines, and at
least ``min_relative`` of the largest cluster (Parameters.min_cluster_share,
min_cluster_relative). Lines make opposite clusters one cluster by
construction.

A cluster that counts is a face only if at least three neighbours carry it
(:func:`face_members_ok`) and the other faces' neighbours lie on one side of
its plane (:func:`face_one_sided`; our addition, a ratio and so scale-free). A feature
point then lies near the line where two face planes meet
(:func:`edge_distance`). These keep the paper's aim, "a
relatively sparse set of points lying on the sharp feature" (§4.2), under
noise and at acute angles.

The kind is an edge for 2 faces and a corner for 3 or more that differ
(:func:`distinct_faces`).

The dihedral angle comes from the neighbours' positions, not from the lines
alone: the lines of two faces meet at the angle φ = min(α, 180° − α), so 45°
and 135° edges look alike on the Gauss sphere. Each neighbour is assigned to
the cluster holding most of its lines; for two faces with line directions
n_A and n_B, the edge runs along e = n_A × n_B, and each face's
direction away from the edge is the mean of its neighbours' offsets projected
into the face and across e. The dihedral angle α is the angle between those
two directions, in degrees from 0 to 180 (180 = flat). At a corner the
smallest angle over the pairs of its faces is reported.
"""

from __future__ import annotations

import numpy as np

from .clustering import cluster_sizes
from .flatness import principal_axes
from .gauss_map import pair_indices

KIND_NONE, KIND_EDGE, KIND_CORNER = 0, 1, 2


def significant_clusters(labels: np.ndarray, valid: np.ndarray, min_share: float,
                         max_keep: int, min_relative: float = 0.0
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The clusters that count, largest first.

    Returns ``count`` (B,) the number of significant clusters, ``top`` (B, max_keep)
    the labels of the largest clusters and ``top_ok`` (B, max_keep) whether each
    of those is significant.
    """
    sizes = cluster_sizes(labels, valid)
    significant = counted_sizes(sizes, valid, min_share, min_relative)
    count = significant.sum(axis=1)
    m = min(max_keep, sizes.shape[1])
    top = np.argsort(-sizes, axis=1, kind="stable")[:, :m]
    top_ok = np.take_along_axis(significant, top, axis=1)
    return count, top, top_ok


def counted_sizes(sizes: np.ndarray, valid: np.ndarray, min_share: float,
                  min_relative: float) -> np.ndarray:
    """(B, n) whether each cluster of size ``sizes`` (B, n; cluster_sizes)
    counts, by the rule of :func:`significant_clusters`."""
    # A face needs at least three neighbours besides p, hence three lines.
    need = np.maximum(min_share * valid.sum(axis=1), 3.0)
    need = np.maximum(need, min_relative * sizes.max(axis=1))[:, None]
    return sizes >= need


def face_votes(labels: np.ndarray, valid: np.ndarray, top: np.ndarray,
               top_ok: np.ndarray, k: int, pairs=None) -> np.ndarray:
    """(B, k, m) how many of each neighbour's lines fall in each of the top
    clusters; pairs: (I, J) of the lines, None for all of
    gauss_map.pair_indices(k)."""
    B = labels.shape[0]
    I, J = pair_indices(k) if pairs is None else pairs
    member = (labels[:, :, None] == top[:, None, :]) & valid[:, :, None] & top_ok[:, None, :]
    member = member.astype(np.float64)                                     # (B, n, m)
    votes = np.zeros((B, k, top.shape[1]))
    np.add.at(votes, (slice(None), I), member)
    np.add.at(votes, (slice(None), J), member)
    return votes


def face_members_ok(votes: np.ndarray, min_votes: int) -> np.ndarray:
    """(B, m) whether each cluster is carried by at least 3 neighbours (those
    with at least ``min_votes`` lines in it): fewer fit no plane."""
    return (votes >= min_votes).sum(axis=1) >= 3


def face_normals(lines: np.ndarray, valid: np.ndarray, labels: np.ndarray,
                 top: np.ndarray) -> np.ndarray:
    """(B, m, 3) the principal line direction of each top cluster."""
    member = ((labels[:, :, None] == top[:, None, :]) & valid[:, :, None]).astype(np.float64)
    return np.stack([principal_axes(lines, member[:, :, c]) for c in range(top.shape[1])], axis=1)


def face_one_sided(offsets: np.ndarray, votes: np.ndarray, normals: np.ndarray,
                   faces: np.ndarray, min_votes: int, max_mix: float) -> np.ndarray:
    """(B, m) whether each face has the other faces' points on one side of its plane.

    At a sharp edge or corner each face's plane has the rest of the surface on
    one side, convex or concave alike. A plane that cuts the wedge, such as
    the plane through p's own row and the nearest row of the other face beside
    an acute edge, has the other faces' points on both sides. The measure is
    the smaller of the positive and negative sums of the signed distances of
    the other faces' points to the plane, over their absolute sum; a face
    passes at most ``max_mix``. Scale-free: a ratio of distances.
    """
    member = (votes >= min_votes) & faces[:, None, :]                      # (B, k, m)
    signed = np.einsum("bkd,bmd->bkm", offsets, normals)                   # (B, k, m)
    ok = faces.copy()
    for c in range(faces.shape[1]):
        others = member.any(axis=2) & ~member[:, :, c]                   # (B, k)
        d = signed[:, :, c] * others
        pos = np.clip(d, 0, None).sum(axis=1)
        neg = np.clip(-d, 0, None).sum(axis=1)
        total = pos + neg
        with np.errstate(invalid="ignore", divide="ignore"):
            mix = np.where(total > 0, np.minimum(pos, neg) / total, 0.0)
        ok[:, c] &= mix <= max_mix
    return ok


def face_planes(offsets: np.ndarray, votes: np.ndarray, faces: np.ndarray,
                min_votes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares planes of the faces, through their neighbours.

    A face's neighbours are those with at least ``min_votes`` lines in its
    cluster; p itself is left out, so that noise on p does not pull the
    planes towards it. Returns ``member`` (B, k, m) bool, ``normal`` (B, m, 3),
    ``offset`` (B, m) with the plane n·x = offset (p at the origin), and
    ``usable`` (B, m): faces with at least three neighbours.
    """
    member = (votes >= min_votes) & faces[:, None, :]                      # (B, k, m)
    w = member.astype(np.float64)
    count = w.sum(axis=1)                                                   # (B, m)
    centroid = np.einsum("bkm,bkd->bmd", w, offsets) / np.maximum(count, 1)[:, :, None]
    centred = offsets[:, None, :, :] - centroid[:, :, None, :]              # (B, m, k, 3)
    cov = np.einsum("bkm,bmki,bmkj->bmij", w, centred, centred)
    _, vec = np.linalg.eigh(cov)
    normal = vec[..., 0]                                                    # (B, m, 3)
    offset = np.einsum("bmd,bmd->bm", normal, centroid)
    return member, normal, offset, faces & (count >= 3)


def edge_distance(normal: np.ndarray, offset: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """(B,) distance from p (the origin) to the nearest line where two face
    planes meet; +inf where fewer than two faces are usable.

    With the planes n_a·x = d_a and n_b·x = d_b, the squared distance from the
    origin to their line of intersection is rᵀ G⁻¹ r, with r = (d_a, d_b) and
    G the Gram matrix of the two normals.
    """
    B, m = usable.shape
    best = np.full(B, np.inf)
    for a in range(m):
        for b in range(a + 1, m):
            ok = usable[:, a] & usable[:, b]
            if not ok.any():
                continue
            c = np.einsum("bd,bd->b", normal[:, a], normal[:, b])
            det = 1.0 - c * c
            ok &= det > 1e-6
            da, db = offset[:, a], offset[:, b]
            with np.errstate(invalid="ignore", divide="ignore"):
                q = (da * da - 2 * c * da * db + db * db) / det
            best = np.where(ok, np.minimum(best, np.sqrt(np.maximum(q, 0.0))), best)
    return best


def distinct_faces(normals: np.ndarray, faces: np.ndarray, min_angle: float) -> np.ndarray:
    """(B,) the number of faces left when a face whose normal is within
    ``min_angle`` (radians, as lines) of a larger face's is counted with it.

    A curved face (the wall of a hole) seen at a small σ splits into
    neighbouring clusters; they are one surface, so a rim stays an edge and
    only a meeting of truly different faces is a corner.
    """
    return distinct_face_mask(normals, faces, min_angle).sum(axis=1)


def distinct_face_mask(normals: np.ndarray, faces: np.ndarray, min_angle: float) -> np.ndarray:
    """(B, m) the faces that :func:`distinct_faces` counts: each face but
    those within ``min_angle`` of a larger counted one."""
    m = faces.shape[1]
    duplicate = np.zeros_like(faces)
    for b in range(1, m):
        for a in range(b):
            close = line_angle(normals[:, a], normals[:, b]) < min_angle
            duplicate[:, b] |= faces[:, a] & ~duplicate[:, a] & faces[:, b] & close
    return faces & ~duplicate


def line_angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(B,) the angle (radians, 0 to π/2) between the lines along the unit
    vectors u and v (B, 3) each."""
    cos = np.abs(np.einsum("bd,bd->b", u, v))
    return np.arccos(np.clip(cos, 0.0, 1.0))


def dihedral_angles(offsets: np.ndarray, normals: np.ndarray, top_ok: np.ndarray,
                    votes: np.ndarray) -> np.ndarray:
    """(B,) float dihedral angle in degrees between the faces.

    offsets: (B, k, 3) neighbour positions relative to p; normals: (B, m, 3)
    the faces' line directions (:func:`face_normals`); top_ok: (B, m) which
    faces count; votes: (B, k, m) from :func:`face_votes`. 180 where fewer
    than two faces are found.
    """
    B = offsets.shape[0]
    m = top_ok.shape[1]
    # A neighbour belongs to the counted face it votes for most; votes for a
    # cluster that failed the face tests do not take it away from one.
    counted = np.where(top_ok[:, None, :], votes, 0.0)
    owner = counted.argmax(axis=2)                                         # (B, k)
    owned = counted.max(axis=2) > 0

    angle = np.full(B, 180.0)
    for a in range(m):
        for b in range(a + 1, m):
            ok = top_ok[:, a] & top_ok[:, b]
            if not ok.any():
                continue
            na, nb = normals[:, a], normals[:, b]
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
