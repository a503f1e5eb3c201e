"""The feature-line graph: midline, nodes, spanning forest, spurs and
junctions (steps 1–4 and 6 of core/lines/chaining.py), and the chain
helpers that the other steps share.

nodes: (V, 3) float64 positions; edges: (E, 2) int64 node indices; a chain
is an (n,) int64 array of node indices in order. Lengths are in the unit of
the points. Python loops run per chain or junction, never per point.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, depth_first_order, minimum_spanning_tree
from scipy.spatial import cKDTree


def midline(fp: np.ndarray, radius: float, k: int = 48,
             max_spread_ratio: float = 0.5) -> np.ndarray:
    """(M, 3) each feature point projected onto the principal line of the
    feature points within ``radius`` (at most ``k`` of them), unchanged
    where they form no line: where the second principal variance exceeds
    ``max_spread_ratio`` of the first (a corner, a junction, a lone blob).
    A band five samples wide and six long still has a ratio near 0.4."""
    k = min(k, len(fp))
    dist, idx = cKDTree(fp).query(fp, k=k, workers=-1)
    w = (dist <= radius).astype(np.float64)
    count = w.sum(axis=1)
    centre = (fp[idx] * w[..., None]).sum(axis=1) / count[:, None]
    off = (fp[idx] - centre[:, None, :]) * w[..., None]
    vals, vecs = np.linalg.eigh(np.einsum("mki,mkj->mij", off, off))
    axis = vecs[:, :, 2]
    line_like = (count >= 3) & (vals[:, 1] <= max_spread_ratio * np.maximum(vals[:, 2], 1e-300))
    along = ((fp - centre) * axis).sum(axis=1)
    projected = centre + along[:, None] * axis
    return np.where(line_like[:, None], projected, fp)


def pool_nodes(mid, fp, corner_pt, cell, corner_radius):
    """Pool the midline points into nodes: (nodes (K, 3), is_corner (K,) bool).

    Corner points merge into one node per group within ``corner_radius``, at
    the mean of the group's detected positions; the other points pool by
    cells of side ``cell``.
    """
    out, out_corner = [], []
    rest = ~corner_pt
    if corner_pt.any():
        cp = fp[corner_pt]
        pairs = cKDTree(cp).query_pairs(corner_radius, output_type="ndarray")
        n = len(cp)
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        ncomp, label = connected_components(graph, directed=False)
        sums = np.zeros((ncomp, 3))
        np.add.at(sums, label, cp)
        centres = sums / np.bincount(label, minlength=ncomp)[:, None]
        out.append(centres)
        out_corner.append(np.ones(ncomp, dtype=bool))
        # Points next to a corner would make a second junction beside it.
        near, _ = cKDTree(centres).query(mid, k=1)
        rest &= near > 0.75 * cell
    if rest.any():
        q = mid[rest]
        # An origin off the sample grid keeps grid-aligned features (a cube's
        # edges) from straddling cell faces.
        origin = q.min(axis=0) - 0.37 * cell
        keys = np.floor((q - origin) / cell).astype(np.int64)
        _, label = np.unique(keys, axis=0, return_inverse=True)
        label = label.ravel()
        ncell = label.max() + 1
        sums = np.zeros((ncell, 3))
        np.add.at(sums, label, q)
        out.append(sums / np.bincount(label, minlength=ncell)[:, None])
        out_corner.append(np.zeros(ncell, dtype=bool))
    return np.concatenate(out), np.concatenate(out_corner)


def spanning_forest(nodes, radius) -> np.ndarray:
    """(E, 2) the edges of the minimum spanning forest of the radius graph."""
    n = len(nodes)
    pairs = cKDTree(nodes).query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    w = np.linalg.norm(nodes[pairs[:, 0]] - nodes[pairs[:, 1]], axis=1) + 1e-12 * radius
    tree = minimum_spanning_tree(coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(n, n))).tocoo()
    return np.stack([tree.row, tree.col], axis=1).astype(np.int64)


def graph_chains(n, edges, split=None) -> list:
    """The graph cut into chains: a list of (m_i,) node index arrays, in order.

    A chain runs between nodes of degree other than 2 (or ``split`` nodes);
    a cycle through none of them comes back to its first node (first ==
    last). Each edge belongs to exactly one chain.
    """
    if len(edges) == 0:
        return []
    deg = np.bincount(edges.ravel(), minlength=n)
    cut = deg != 2
    if split is not None:
        cut |= split
    # Give every edge its own copy of each cut end: the graph falls apart
    # into paths (between copies) and cycles, one component per chain.
    e = edges.copy()
    m = len(e)
    copies = np.arange(2 * m).reshape(m, 2) + n
    e = np.where(cut[e], copies, e)
    origin = np.concatenate([np.arange(n), edges.ravel()])
    total = n + 2 * m
    graph = coo_matrix((np.ones(m), (e[:, 0], e[:, 1])), shape=(total, total)).tocsr()
    _, label = connected_components(graph, directed=False)
    edeg = np.bincount(e.ravel(), minlength=total)
    used = edeg > 0
    # One start per chain: an end (a node with one edge) where there is one.
    nodes_used = np.flatnonzero(used)
    rank = np.where(edeg[nodes_used] == 1, 0, 1)
    order = np.lexsort((rank, label[nodes_used]))
    first = np.ones(len(order), dtype=bool)
    first[1:] = label[nodes_used[order[1:]]] != label[nodes_used[order[:-1]]]
    starts = nodes_used[order[first]]
    # One depth-first walk from a virtual root tied to every start visits the
    # chains one after the other, each in order along itself.
    root = total
    rows = np.concatenate([e[:, 0], np.full(len(starts), root)])
    cols = np.concatenate([e[:, 1], starts])
    walk_graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(total + 1, total + 1)).tocsr()
    walk = depth_first_order(walk_graph, root, directed=False, return_predecessors=False)[1:]
    cuts = np.flatnonzero(label[walk[1:]] != label[walk[:-1]]) + 1
    chains = []
    for piece in np.split(walk, cuts):
        chain = origin[piece]
        if edeg[piece[0]] != 1:         # a cycle: back to its first node
            chain = np.append(chain, chain[0])
        chains.append(chain.astype(np.int64))
    return chains


def chain_length(nodes, chain) -> float:
    return float(np.linalg.norm(np.diff(nodes[chain], axis=0), axis=1).sum())


def arc_lengths(pts: np.ndarray) -> np.ndarray:
    """(m,) the arc length from pts[0] to each of the (m, 3) polyline's vertices."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])


def edges_of(chains) -> np.ndarray:
    if not chains:
        return np.zeros((0, 2), dtype=np.int64)
    return np.concatenate([np.stack([c[:-1], c[1:]], axis=1) for c in chains]).astype(np.int64)


def prune_spurs(n, edges, nodes, node_corner, length, rounds: int = 12) -> np.ndarray:
    """Cut off free branches shorter than ``length`` that hang on a junction
    (a node of degree 3 or more, or a corner of degree 2 or more).

    A corner node with one edge is the end of its line, not a junction: on
    irregular samples the detector marks stray corner points along edges,
    and counted as junctions they let a line's end be cut off round after
    round (docs/results.md, Line steps).

    Per round only the shortest such branch of each junction goes: a twig
    beside a line must not take the line's short end with it (the spanning
    tree may have cut a loop right next to the twig).
    """
    for _ in range(rounds):
        deg = np.bincount(edges.ravel(), minlength=n)
        chains = graph_chains(n, edges, node_corner)
        shortest = {}
        for i, c in enumerate(chains):
            a, b = deg[c[0]], deg[c[-1]]
            free_a, free_b = a == 1 and not node_corner[c[0]], b == 1 and not node_corner[c[-1]]
            hub_a = a >= 3 or (node_corner[c[0]] and a >= 2)
            hub_b = b >= 3 or (node_corner[c[-1]] and b >= 2)
            if free_a and hub_b:
                junction = c[-1]
            elif free_b and hub_a:
                junction = c[0]
            else:
                continue
            size = chain_length(nodes, c)
            if size < length and size < shortest.get(junction, (np.inf, -1))[0]:
                shortest[junction] = (size, i)
        if not shortest:
            break
        cut = {i for _, i in shortest.values()}
        edges = edges_of([c for i, c in enumerate(chains) if i not in cut])
    return edges


def contract_junctions(nodes, node_corner, edges, length):
    """Merge the two ends of every chain shorter than ``length`` that runs
    between junctions (degree >= 3 or corner), into one node (at the corner
    where one is, else at their mean). Returns (nodes, node_corner, edges)."""
    n = len(nodes)
    for _ in range(4):
        if len(edges) == 0:
            break
        deg = np.bincount(edges.ravel(), minlength=n)
        junction = (deg >= 3) | node_corner
        chains = graph_chains(n, edges, node_corner)
        short = [c for c in chains if c[0] != c[-1] and junction[c[0]] and junction[c[-1]]
                 and chain_length(nodes, c) < length]
        if not short:
            break
        pairs = np.array([[c[0], c[-1]] for c in short])
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        # Each merged group goes to its corners' mean, or else its members' mean.
        weight = np.where(node_corner, 1e6, 1.0)
        sums = np.zeros((label.max() + 1, 3))
        np.add.at(sums, label, nodes * weight[:, None])
        merged = sums / np.bincount(label, weights=weight)[:, None]
        corner = np.bincount(label, weights=node_corner.astype(float)) > 0
        # The short chains' inner nodes are dropped; the rest is relabelled.
        drop = np.zeros(n, dtype=bool)
        for c in short:
            drop[c[1:-1]] = True
        kept = [c for c in chains if not any(c is s for s in short)]
        e = edges_of(kept)
        e = label[e]
        e = e[e[:, 0] != e[:, 1]]
        e = np.unique(np.sort(e, axis=1), axis=0)
        nodes, node_corner, edges = merged, corner, e
        n = len(nodes)
    return nodes, node_corner, edges


def compact_lines(nodes, chains):
    """(vertices, lines): only the nodes the chains use, renumbered."""
    if not chains:
        return np.zeros((0, 3)), []
    used = np.unique(np.concatenate(chains))
    new = np.full(len(nodes), -1, dtype=np.int64)
    new[used] = np.arange(len(used))
    return nodes[used].copy(), [new[c] for c in chains]


def line_corners(lines) -> np.ndarray:
    """(C,) the vertices where two or more lines end together."""
    if not lines:
        return np.zeros(0, dtype=np.int64)
    ends = np.concatenate([[l[0], l[-1]] for l in lines if l[0] != l[-1]] or [np.zeros(0, int)])
    loop_junctions = [l[0] for l in lines if l[0] == l[-1]]
    count = np.bincount(np.concatenate([ends, loop_junctions, loop_junctions]).astype(np.int64))
    corners = np.flatnonzero(count >= 2)
    # A lone closed loop's start is no corner.
    lone = np.array([l[0] for l in lines if l[0] == l[-1]], dtype=np.int64)
    if len(lone):
        solo = np.bincount(np.concatenate([ends, lone]).astype(np.int64), minlength=len(count))
        loop_only = np.bincount(lone, minlength=len(count))
        corners = corners[~((solo[corners] == loop_only[corners]) & (loop_only[corners] == 1))]
    return corners.astype(np.int64)
