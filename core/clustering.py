"""Gauss map clustering (paper §3, "Clustering"), exact and vectorised over blocks.

Hierarchical agglomerative clustering with average linkage (eq. 4, the mean
line-angle distance between the members of two clusters), stopped when the
closest two clusters are more than σ apart. The result equals
``scipy.cluster.hierarchy.fcluster(linkage(d, 'average'), σ, 'distance')``
up to ties (tests check it).

A block of B neighbourhoods is clustered in lock step: each step merges the
closest pair of every neighbourhood still below its σ. The Lance–Williams
update of average linkage, d(r, a∪c) = (|a| d(r,a) + |c| d(r,c)) / (|a|+|c|),
never falls below min(d(r,a), d(r,c)); so a row's nearest-neighbour cache
stays right unless its nearest was a or c, and only those rows are rescanned.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from .gauss_map import line_distances


def average_linkage_labels(dist: np.ndarray, sigma: np.ndarray | float,
                           tick: Optional[Callable[[], None]] = None,
                           weights: Optional[np.ndarray] = None) -> np.ndarray:
    """Flat clusters of average linkage cut at σ, for a block of distance matrices.

    dist: (B, n, n) float64 symmetric, +inf on the diagonal and for items that
        take no part (they stay singletons). It is overwritten.
    sigma: scalar or (B,) cut heights; pairs at distance <= σ are merged.
    tick: called once per merge step (for progress and cancellation).
    weights: (B, n) initial cluster sizes (items that stand for several equal
        lines); 1 where omitted.
    Returns (B, n) int labels: the smallest item index of each cluster.
    """
    B, n, _ = dist.shape
    sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (B,))
    size = np.ones((B, n)) if weights is None else np.asarray(weights, dtype=np.float64).copy()
    parent = np.tile(np.arange(n), (B, 1))
    rowmin = dist.min(axis=2)
    nearest = dist.argmin(axis=2)
    alive = np.arange(B)
    while alive.size:
        if tick is not None:
            tick()
        rm = rowmin[alive]
        i = rm.argmin(axis=1)
        best = rm[np.arange(alive.size), i]
        going = best <= sigma[alive]
        if not going.all():
            alive, i = alive[going], i[going]
            if not alive.size:
                break
        j = nearest[alive, i]
        a, c = np.minimum(i, j), np.maximum(i, j)
        sa, sc = size[alive, a], size[alive, c]
        merged = (sa[:, None] * dist[alive, a] + sc[:, None] * dist[alive, c]) / (sa + sc)[:, None]
        rows = np.arange(alive.size)
        merged[rows, a] = np.inf
        merged[rows, c] = np.inf
        dist[alive, a, :] = merged
        dist[alive, :, a] = merged
        dist[alive, c, :] = np.inf
        dist[alive, :, c] = np.inf
        size[alive, a] = sa + sc
        parent[alive, c] = a
        rowmin[alive, c] = np.inf
        near = nearest[alive]
        stale = (near == a[:, None]) | (near == c[:, None])
        stale[rows, a] = True
        stale[rows, c] = False
        sb, sr = np.nonzero(stale)
        blocks = alive[sb]
        scan = dist[blocks, sr]
        rowmin[blocks, sr] = scan.min(axis=1)
        nearest[blocks, sr] = scan.argmin(axis=1)
    # Every merge points the larger index at the smaller one; pointer jumping
    # resolves the chains in log2(n) rounds.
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
