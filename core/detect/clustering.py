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

from . import kernels
from .gauss_map import COSINE_SLACK, line_distances

#: Points per call of the compiled clustering between two ticks.
COMPILED_CHUNK = 32

#: Bytes one block of distance matrices may take (B·m²·8).
BLOCK_BYTES = 16 * 2 ** 20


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
        rb = np.arange(b)[:, None]
        ar = np.arange(m)
        near = D.argmin(axis=2)
        dmin = D[rb, ar, near]
        mergeable = ok & (dmin <= sigma[live][:, None])
        first = mergeable & (near[rb, near] == ar) & (ar < near)
        has = first.any(axis=1)
        if not has.all():
            keep = np.flatnonzero(has)
            if not keep.size:
                break
            live, D, S, ids = live[keep], D[keep], S[keep], ids[keep]
            near, mergeable, first = near[keep], mergeable[keep], first[keep]
            b = len(keep)
            rb = rb[:b]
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
        is_pair = first[rb, order] & new_ok
        other = np.where(is_pair, near[rb, order], order)
        s1 = S[rb, order]
        s2 = S[rb, other]
        tot = np.where(is_pair, s1 + s2, s1)
        pb, pi = np.nonzero(is_pair)
        w1 = (s1[pb, pi] / tot[pb, pi])[:, None]
        w2 = (s2[pb, pi] / tot[pb, pi])[:, None]
        # Lance–Williams for every merged pair at once: rows, then columns
        # (by symmetry, the rows of the transpose).
        R = _rows(D, order)                                   # (b, M, m)
        po = other[pb, pi]
        R[pb, pi] = w1 * R[pb, pi] + w2 * D[pb, po]
        T = np.ascontiguousarray(R.transpose(0, 2, 1))        # (b, m, M)
        C = _rows(T, order)                                   # (b, M, M): symmetric
        C[pb, pi] = w1 * C[pb, pi] + w2 * T[pb, po]
        C[~new_ok] = np.inf
        C.transpose(0, 2, 1)[~new_ok] = np.inf
        C[:, np.arange(M), np.arange(M)] = np.inf
        ids = np.minimum(ids[rb, order], ids[rb, other])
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



def threshold_components(rep, owner, slot, first, groups, sigma,
                         tick=None) -> tuple[np.ndarray, np.ndarray]:
    """(U,) component id of each item: connected components, per point, of
    the graph whose edges join items within σ (single linkage cut at σ); and
    per component id whether it is a clique of that graph.

    Items are sorted by owner point: those of points [a, b) are the slice
    first[a]:first[b] (``first`` has the start of each point)."""
    B = len(groups)
    G = max(int(groups.max()) if B else 0, 1)
    step = max(1, BLOCK_BYTES // (8 * G * G))
    limit = np.cos(np.minimum(sigma, np.pi / 2)) - COSINE_SLACK
    U = len(rep)
    pieces = []
    for start in range(0, B, step):
        if tick is not None:
            tick()
        stop = min(start + step, B)
        mine = slice(first[start], first[stop] if stop < B else U)
        padded = np.zeros((stop - start, G, 3))
        padded[owner[mine] - start, slot[mine]] = rep[mine]
        cos = np.abs(np.matmul(padded, padded.transpose(0, 2, 1)))
        edge = cos >= limit[start:stop, None, None]
        ok = np.arange(G)[None, :] < groups[start:stop, None]
        edge &= ok[:, :, None] & ok[:, None, :]
        edge = np.triu(edge, 1)
        pb, pi, pj = np.nonzero(edge)
        pieces.append((first[pb + start] + pi, first[pb + start] + pj))
    ia = np.concatenate([p[0] for p in pieces]) if pieces else np.zeros(0, dtype=np.int64)
    ja = np.concatenate([p[1] for p in pieces]) if pieces else np.zeros(0, dtype=np.int64)
    # Imported here: only this numpy path needs scipy.sparse (0.07 s of a start).
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(ia), dtype=np.int8), (ia, ja)), shape=(U, U)).tocsr()
    _, component = connected_components(graph, directed=False)
    # A component whose every pair is within σ (a clique of the graph) is one
    # cluster: every mean of its distances is within σ too.
    size = np.bincount(component, minlength=len(component))
    edges = np.bincount(component[ia], minlength=len(component)) if len(ia) else np.zeros_like(size)
    clique = edges == size * (size - 1) // 2
    return component, clique


def _cluster_components(component, clique, rep, owner, slot, counts, sigma, labels_items,
                        tick) -> None:
    """Average linkage within every component; writes each item's cluster
    root (its point's smallest item index in the cluster) into labels_items.
    clique: (U,) per component id, True where all its pairs are within σ."""
    order = np.argsort(component, kind="stable")          # items of a component, by slot
    comp_sorted = component[order]
    starts = np.flatnonzero(np.r_[True, comp_sorted[1:] != comp_sorted[:-1]])
    sizes = np.diff(np.r_[starts, len(order)])
    # Cliques (pairs among them) are one cluster each: every member's root
    # is the component's first, smallest, item.
    whole = clique[comp_sorted[starts]] & (sizes >= 2)
    if whole.any():
        head = np.repeat(order[starts], sizes)
        member = np.repeat(whole, sizes)
        items, heads = order[member], head[member]
        labels_items[owner[items], slot[items]] = slot[heads]
    big = np.flatnonzero((sizes >= 3) & ~whole)
    if not len(big):
        return
    big = big[np.argsort(sizes[big], kind="stable")]
    at = 0
    while at < len(big):
        m0 = sizes[big[at]]
        # Components of similar size share a padded block of bounded bytes.
        stop = at + 1
        limit = max(1, BLOCK_BYTES // (8 * m0 * m0))
        while stop < len(big) and stop - at < limit and sizes[big[stop]] <= 1.25 * m0:
            stop += 1
        chunk = big[at:stop]
        m = int(sizes[chunk].max())
        local = np.arange(m)
        take = local[None, :] < sizes[chunk][:, None]                     # (k, m)
        members = np.where(take, starts[chunk][:, None] + local[None, :], 0)
        items = order[members]                                            # (k, m)
        block_lines = np.where(take[..., None], rep[items], 0.0)
        weights = np.where(take, counts[items], 1.0).astype(np.float64)
        point = owner[items[:, 0]]
        lab = average_linkage_labels(line_distances(block_lines, take), sigma[point],
                                     tick=tick, weights=weights)
        root = np.take_along_axis(items, lab, axis=1)
        rows, cols = np.nonzero(take)
        labels_items[owner[items[rows, cols]], slot[items[rows, cols]]] = slot[root[rows, cols]]
        at = stop


def cluster_lines(lines: np.ndarray, valid: np.ndarray, sigma: np.ndarray | float,
                  tick: Optional[Callable[[], None]] = None) -> np.ndarray:
    """Average-linkage clusters of each point's lines, cut at σ.

    lines: (B, n, 3) unit vectors; valid: (B, n) bool. Returns (B, n) labels;
    two valid lines share a label exactly when they are in one cluster, and
    the label is the cluster's smallest line index. The compiled kernel
    (core/detect/kernels.py) computes the same where numba is available.
    Equal lines are merged into weighted items first. Then each point's items
    are split into the connected components of their graph with an edge
    wherever two items are within σ: an average-linkage cluster at the cut
    never spans two components (two clusters merge only when their mean
    distance is within σ, so some pair of their items is), and so each
    component is clustered on its own, exactly. Components of one or two
    items need no clustering at all; the others are clustered in blocks of
    similar size, so the distance matrices stay small.
    """
    B, n, _ = lines.shape
    sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (B,))
    compiled = kernels.load(tick)
    if compiled is not None and B:
        out = np.empty((B, n), dtype=np.int64)
        lines = np.ascontiguousarray(lines, dtype=np.float64)
        valid = np.ascontiguousarray(valid)
        sigma = kernels.writable(sigma)
        # A noisy neighbourhood can take a millisecond: small chunks keep
        # the ticks (progress, cancel) frequent.
        for start in range(0, B, COMPILED_CHUNK):
            if tick is not None:
                tick()
            stop = min(start + COMPILED_CHUNK, B)
            compiled.cluster_labels(lines[start:stop], valid[start:stop], sigma[start:stop],
                                    out[start:stop])
        return out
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

    labels_items = np.tile(np.arange(n), (B, 1))
    if len(uniq):
        components, clique = threshold_components(rep, owner, slot, first, groups, sigma, tick)
        _cluster_components(components, clique, rep, owner, slot, counts, sigma, labels_items,
                            tick)
    out = np.take_along_axis(labels_items, np.maximum(item_of_line, 0), axis=1)
    return smallest_member_labels(np.where(valid, out, -1))


def smallest_member_labels(labels: np.ndarray) -> np.ndarray:
    """(B, n) the same clusters, each labelled by its smallest line index (-1
    stays -1): one labelling whatever the route, so that ties between equal
    clusters are broken alike downstream (analysis.significant_clusters)."""
    B, n = labels.shape
    valid = labels >= 0
    key = (labels + n * np.arange(B)[:, None])[valid]
    smallest = np.full(B * n, n, dtype=np.int64)
    np.minimum.at(smallest, key, np.broadcast_to(np.arange(n), (B, n))[valid])
    out = np.full((B, n), -1, dtype=np.int64)
    out[valid] = smallest[key]
    return out
