"""Bridging the feature-line graph across gaps (step 5 of
core/lines/chaining.py), and joining the pieces whose free ends face each
other (step 7).

nodes: (V, 3) float64; edges: (E, 2) int64; chains: lists of (n,) int64
node indices. Lengths are in the unit of the points, angles in radians.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .graph import arc_lengths, chain_length, graph_chains


def bridge_gaps(nodes, edges, gap, max_angle, tangent_span, prog) -> np.ndarray:
    """Join free ends across gaps up to ``gap`` along their tangent.

    A free end (degree 1) is joined to a node within ``gap`` that lies
    within ``max_angle`` of its outward tangent (measured over
    ``tangent_span`` of its chain), unless the graph already joins the two
    by a path shorter than 3 × their distance + 2 × gap (they are then
    neighbours on one line, or the join would make a tiny loop). Other free
    ends are preferred, then the nearest.
    """
    n = len(nodes)
    if len(edges) == 0:
        return edges
    deg = np.bincount(edges.ravel(), minlength=n)
    ends = np.flatnonzero(deg == 1)
    if len(ends) == 0:
        return edges
    chains = graph_chains(n, edges)
    outward = np.zeros((n, 3))
    for c in chains:
        for chain in (c, c[::-1]):
            if deg[chain[0]] != 1:
                continue
            pts = nodes[chain]
            arc = arc_lengths(pts)
            j = min(int(np.searchsorted(arc, tangent_span)), len(chain) - 1)
            v = pts[0] - pts[j]
            norm = np.linalg.norm(v)
            if norm > 0:
                outward[chain[0]] = v / norm
    w = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    graph = coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    limit = 3.0 * gap + 2.0 * gap
    path = dijkstra(graph, directed=False, indices=ends, limit=limit)
    prog.tick(0.5)
    tree = cKDTree(nodes)
    candidates = tree.query_ball_point(nodes[ends], gap)
    cos_max = np.cos(max_angle)
    proposals = []
    for row, (e, near) in enumerate(zip(ends, candidates, strict=True)):
        near = np.asarray(near, dtype=np.int64)
        near = near[near != e]
        if len(near) == 0 or not outward[e].any():
            continue
        vec = nodes[near] - nodes[e]
        dist = np.linalg.norm(vec, axis=1)
        cos = (vec @ outward[e]) / np.maximum(dist, 1e-300)
        far_in_graph = path[row, near] > 3.0 * dist + 2.0 * gap
        ok = (cos >= cos_max) & far_in_graph
        if not ok.any():
            continue
        near, dist = near[ok], dist[ok]
        # An end facing the other way is the other side of the same gap.
        other_end = (deg[near] == 1) & ((outward[near] @ outward[e]) < -cos_max)
        score = dist * np.where(other_end, 0.5, 1.0)
        best = int(np.argmin(score))
        proposals.append((score[best], e, near[best]))
    if not proposals:
        return edges
    # Nearest first; an end that got joined is no longer free, but a node
    # may take several joins (lines with gaps before a shared corner).
    joined = set()
    added = []
    for _, a, b in sorted(proposals):
        if a in joined:
            continue
        added.append((a, b))
        joined.update((a, b))
    return np.concatenate([edges, np.array(added, dtype=np.int64)])


def end_direction(nodes, chain, span) -> np.ndarray:
    """Unit outward direction at chain[0], over ``span`` of arc (or over the
    whole chain's principal axis when it is shorter); zero if undefined."""
    pts = nodes[chain]
    arc = arc_lengths(pts)
    if arc[-1] >= span:
        v = pts[0] - pts[int(np.searchsorted(arc, span))]
    else:
        centred = pts - pts.mean(axis=0)
        axis = np.linalg.eigh(centred.T @ centred)[1][:, 2]
        v = axis * np.sign(axis @ (pts[0] - pts.mean(axis=0)) or 1.0)
    norm = np.linalg.norm(v)
    return v / norm if norm > 0 else np.zeros(3)


def join_collinear(chains, nodes, gap, max_angle, span, junction_gap=0.0) -> list:
    """Join open chains end to end where two free ends (each the end of one
    chain only) lie within ``gap`` and face each other: the segment between
    them within ``max_angle`` of both ends' outward directions (over ``span``
    of arc). The graph's bridges (step 5) look from node to node over a short
    tangent; on sparse detections a line then stays in pieces whose ends
    face each other across a few spacings. Nearest pairs first; a chain
    whose two ends meet becomes closed (if longer than 3 × gap). Then a free
    end facing a junction (the end of two or more chains) within
    ``junction_gap`` is extended to it."""
    open_ = [i for i, c in enumerate(chains) if c[0] != c[-1]]
    if not open_:
        return chains
    # How many chain ends and inner vertices each node is: 1 is a free end.
    uses = np.bincount(np.concatenate([c[:-1] if c[0] == c[-1] else c for c in chains]),
                       minlength=len(nodes))
    ends, owner, direction = [], [], []
    for i in open_:
        c = chains[i]
        for node, chain in ((c[0], c), (c[-1], c[::-1])):
            if uses[node] == 1:
                ends.append(node)
                owner.append(i)
                direction.append(end_direction(nodes, chain, span))
    if not ends:
        return chains
    ends = np.array(ends)
    direction = np.array(direction)
    pairs = cKDTree(nodes[ends]).query_pairs(gap, output_type="ndarray")
    cos_max = np.cos(max_angle)
    proposals = []
    for a, b in pairs:
        v = nodes[ends[b]] - nodes[ends[a]]
        dist = np.linalg.norm(v)
        if dist == 0:
            continue
        u = v / dist
        if direction[a] @ u < cos_max or direction[b] @ -u < cos_max:
            continue
        proposals.append((dist, a, b))
    current = {i: chains[i] for i in range(len(chains))}
    chain_of = {int(ends[j]): owner[j] for j in range(len(ends))}
    for _, a, b in sorted(proposals):
        na, nb = int(ends[a]), int(ends[b])
        if na not in chain_of or nb not in chain_of:
            continue
        ia, ib = chain_of[na], chain_of[nb]
        ca, cb = current[ia], current[ib]
        if ia == ib:
            # Both ends of one line (perhaps joined here already): a loop,
            # unless the line is too short to go round one.
            if chain_length(nodes, ca) > 3 * gap:
                del chain_of[na], chain_of[nb]
                current[ia] = np.append(ca, ca[0]) if ca[-1] == na else np.append(ca[::-1], ca[-1])
            continue
        del chain_of[na], chain_of[nb]
        ca = ca if ca[-1] == na else ca[::-1]
        cb = cb if cb[0] == nb else cb[::-1]
        current[ia] = np.concatenate([ca, cb])
        del current[ib]
        far = int(current[ia][-1])
        if far in chain_of:
            chain_of[far] = ia
    # A free end left facing a junction (a corner two other lines share)
    # across a gap ends there.
    hubs = np.flatnonzero(uses >= 2)
    hubs = hubs[np.isin(hubs, np.concatenate([[c[0], c[-1]] for c in current.values()]))]
    if hubs.size and chain_of and junction_gap > 0:
        tree = cKDTree(nodes[hubs])
        for j in range(len(ends)):
            node = int(ends[j])
            if node not in chain_of:
                continue
            near = np.asarray(tree.query_ball_point(nodes[node], junction_gap), dtype=np.int64)
            if not near.size:
                continue
            v = nodes[hubs[near]] - nodes[node]
            dist = np.linalg.norm(v, axis=1)
            ok = (dist > 0) & ((v @ direction[j]) >= cos_max * dist)
            if not ok.any():
                continue
            hub = int(hubs[near[ok][np.argmin(dist[ok])]])
            i = chain_of.pop(node)
            c = current[i]
            current[i] = np.append(c, hub) if c[-1] == node else np.insert(c, 0, hub)
    return [current[i] for i in sorted(current)]
