"""Gauss map clustering (paper §3, "Clustering"), exact and vectorised over blocks.

Hierarchical agglomerative clustering with average linkage (eq. 4, the mean
line-angle distance between the members of two clusters), stopped when the
closest two clusters are more than σ apart. The result equals
``scipy.cluster.hierarchy.fcluster(linkage(d, 'average'), σ, 'distance')``
up to ties (tests check it).

A block of B neighbourhoods is clustered in rounds. Average linkage is
reducible: the Lance–Williams update d(r, a∪c) = (|a| d(r,a) + |c| d(r,c)) /
(|a|+|c|) never falls below min(d(r,a), d(r,c)). So a pair of reciprocal
nearest neighbours (each the other's nearest) stays reciprocal whatever other
pairs merge, and the greedy closest-pair order merges it before its members
take part in anything else (the argument behind the nearest-neighbour chain
algorithm). Each round therefore merges every reciprocal pair within σ of
every neighbourhood at once, and the clusters at the cut are those of the
one-pair-at-a-time algorithm (ties aside). A few dozen rounds of whole-array
numpy replace one Python step per merge.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from .gauss_map import line_distances


def _rows(A, index):
    """A[b, index[b, i], :] for every b, i: (b, M, cols), by one flat row gather."""
    b, m, cols = A.shape
    flat = (index + (np.arange(b) * m)[:, None]).ravel()
    return A.reshape(b * m, cols)[flat].reshape(b, index.shape[1], cols)


def average_linkage_labels(dist: np.ndarray, sigma: np.ndarray | float,
                           tick: Optional[Callable[[], None]] = None,
                           weights: Optional[np.ndarray] = None) -> np.ndarray:
    """Flat clusters of average linkage cut at σ, for a block of distance matrices.

    dist: (B, n, n) float64 symmetric, +inf on the diagonal and for items that
        take no part (they stay singletons). It may be overwritten.
    sigma: scalar or (B,) cut heights; pairs at distance <= σ are merged.
    tick: called once per merge round (for progress and cancellation).
    weights: (B, n) initial cluster sizes (items that stand for several equal
        lines); 1 where omitted.
    Returns (B, n) int labels: the smallest item index of each cluster.
    """
    B, n, _ = dist.shape
    if n == 0:
        return np.zeros((B, 0), dtype=np.int64)
    sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (B,))
    parent = np.tile(np.arange(n), (B, 1))
    D = dist
    S = np.ones((B, n)) if weights is None else np.asarray(weights, dtype=np.float64).copy()
    ids = np.tile(np.arange(n), (B, 1))
    live = np.arange(B)
    ok = np.ones((B, n), dtype=bool)
    while live.size:
        if tick is not None:
            tick()
        b, m, _ = D.shape
        if m == 0:
            break
        near = D.argmin(axis=2)
        dmin = np.take_along_axis(D, near[..., None], axis=2)[..., 0]
        mergeable = ok & (dmin <= sigma[live][:, None])
        ar = np.arange(m)
        first = mergeable & (np.take_along_axis(near, near, axis=1) == ar) & (ar < near)
        has = first.any(axis=1)
        if not has.all():
            keep = np.flatnonzero(has)
            if not keep.size:
                break
            live, D, S, ids = live[keep], D[keep], S[keep], ids[keep]
            near, mergeable, first = near[keep], mergeable[keep], first[keep]
            b = len(keep)
        fb, fi = np.nonzero(first)
        partner = near[fb, fi]
        second = np.zeros((b, m), dtype=bool)
        second[fb, partner] = True
        # Every merge points the larger representative at the smaller;
        # pointer jumping resolves the chains at the end.
        ra, rc = ids[fb, fi], ids[fb, partner]
        parent[live[fb], np.maximum(ra, rc)] = np.minimum(ra, rc)
        # Items that can't merge any more leave the matrix: an item whose
        # nearest is beyond σ stays so, as merged distances never fall below
        # the smaller of the two they replace.
        survive = mergeable & ~second
        count = survive.sum(axis=1)
        M = int(count.max())
        order = np.argsort(~survive, axis=1, kind="stable")[:, :M]
        new_ok = np.arange(M) < count[:, None]
        is_pair = np.take_along_axis(first, order, axis=1) & new_ok
        other = np.where(is_pair, np.take_along_axis(near, order, axis=1), order)
        s1 = np.take_along_axis(S, order, axis=1)
        s2 = np.take_along_axis(S, other, axis=1)
        tot = np.where(is_pair, s1 + s2, s1)
        pb, pi = np.nonzero(is_pair)
        w1 = (s1 / tot)[pb, pi][:, None]
        w2 = (s2 / tot)[pb, pi][:, None]
        # Lance–Williams for every merged pair at once: rows, then columns
        # (by symmetry, the rows of the transpose).
        R = _rows(D, order)                                   # (b, M, m)
        R[pb, pi] = w1 * R[pb, pi] + w2 * D[pb, other[pb, pi]]
        T = np.ascontiguousarray(R.transpose(0, 2, 1))        # (b, m, M)
        C = _rows(T, order)                                   # (b, M, M): symmetric
        C[pb, pi] = w1 * C[pb, pi] + w2 * T[pb, other[pb, pi]]
        C[~new_ok] = np.inf
        C.transpose(0, 2, 1)[~new_ok] = np.inf
        C[:, np.arange(M), np.arange(M)] = np.inf
        ids = np.minimum(np.take_along_axis(ids, order, axis=1), np.take_along_axis(ids, other, axis=1))
        D, S, ok = C, np.where(new_ok, tot, 1.0), new_ok
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2))))) + 1):
        parent = np.take_along_axis(parent, parent, axis=1)
    return parent


def cluster_sizes(labels: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(B, n) number of valid items whose label is each index (0 for non-roots)."""
    B, n = labels.shape
    flat = (labels + n * np.arange(B)[:, None])[valid]
    return np.bincount(flat, minlength=B * n).reshape(B, n)


#: Lines closer than this (radians) are one item with a weight: merging them
#: first is what average linkage does anyway, so the result is unchanged.
#: CAD faces are exactly planar, so their many triangles give equal lines.
DUPLICATE_ANGLE = 1e-9


def cluster_lines(lines: np.ndarray, valid: np.ndarray, sigma: np.ndarray | float,
                  tick: Optional[Callable[[], None]] = None) -> np.ndarray:
    """Average-linkage clusters of each point's lines, cut at σ.

    lines: (B, n, 3) unit vectors; valid: (B, n) bool. Returns (B, n) labels;
    two valid lines share a label exactly when they are in one cluster.
    Equal lines are merged into weighted items first, and points are grouped
    by their number of distinct lines, so the distance matrices stay small.
    """
    B, n, _ = lines.shape
    sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (B,))
    # Canonical sign, then a grid of cell DUPLICATE_ANGLE: lines in one cell are
    # within that angle. Lines that straddle a cell border stay apart, which
    # costs a little speed and nothing else.
    flip = np.where(lines[..., 2:3] < 0, -1.0, 1.0)
    key = np.round(lines * flip / DUPLICATE_ANGLE).astype(np.int64)
    block = np.broadcast_to(np.arange(B)[:, None], (B, n))
    rows = np.concatenate([block[valid][:, None], key[valid]], axis=1)
    uniq, inverse, counts = np.unique(rows, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    owner = uniq[:, 0]
    first = np.searchsorted(owner, np.arange(B))
    groups = np.bincount(owner, minlength=B)
    slot = np.arange(len(uniq)) - first[owner]           # item index within its point

    # One representative line per item, and its weight.
    rep = np.zeros((len(uniq), 3))
    rep_valid_idx = np.flatnonzero(valid.ravel())
    rep[inverse] = lines.reshape(-1, 3)[rep_valid_idx]
    item_of_line = np.full(B * n, -1, dtype=np.int64)
    item_of_line[rep_valid_idx] = slot[inverse]
    item_of_line = item_of_line.reshape(B, n)

    labels_items = np.full((B, n), -1, dtype=np.int64)
    order = np.argsort(groups, kind="stable")
    start = 0
    while start < B:
        g = groups[order[start]]
        # Points with similar item counts share a padded block.
        stop = np.searchsorted(groups[order], max(g, 1) * 1.25, side="right")
        stop = max(stop, start + 1)
        pts = order[start:stop]
        m = max(int(groups[pts].max()), 1)
        item_lines = np.zeros((len(pts), m, 3))
        item_w = np.zeros((len(pts), m))
        item_ok = np.zeros((len(pts), m), dtype=bool)
        sel = np.isin(owner, pts)
        pos = np.empty(B, dtype=np.int64)
        pos[pts] = np.arange(len(pts))
        u_idx = np.flatnonzero(sel)
        item_lines[pos[owner[u_idx]], slot[u_idx]] = rep[u_idx]
        item_w[pos[owner[u_idx]], slot[u_idx]] = counts[u_idx]
        item_ok[pos[owner[u_idx]], slot[u_idx]] = True
        dist = line_distances(item_lines, item_ok)
        lab = average_linkage_labels(dist, sigma[pts], tick=tick, weights=np.maximum(item_w, 1.0))
        labels_items[pts, :m] = lab
        start = stop
    out = np.take_along_axis(labels_items, np.maximum(item_of_line, 0), axis=1)
    return np.where(valid, out, -1)
