"""Feature lines: the detected sharp points chained into clean polylines.

The paper stops at feature points and names feature-line approximation as
the next step (as in Gumhold et al. 2001, which it cites). The steps here, all in units
of the cloud's sample spacing h (so every default is scale-free):

1. **Midline.** The detected points form a band a few samples wide. Each
   feature point is projected onto the principal line of the feature points
   within ``band_radius`` h (where they form a line), which collapses the
   band onto its midline.
2. **Nodes.** The projected points are pooled in cubic cells of ``cell`` h;
   each cell gives one node at the mean of its points. All the detected
   corner points (kind 2) that lie within ``corner_radius`` h of each other
   become one corner node.
3. **Graph.** Nodes closer than ``link_radius`` h are joined, and the
   minimum spanning forest of that graph keeps one chain along each feature.
4. **Spurs.** Branches that end freely and are shorter than ``spur_length``
   h (side twigs of a wide band) are cut off, repeatedly.
5. **Gaps.** A free end is joined to the node within ``gap`` h that lies
   within ``gap_angle_deg`` of its tangent, when the graph does not already
   join them closely; this also closes the loops that the spanning tree cut.
6. **Junctions.** Chains shorter than ``junction_length`` h between two
   junctions (one corner smeared over several nodes) are contracted into one
   node, so a corner is the shared end of the lines meeting there.
7. **Lines.** The graph is cut at every node of degree other than 2 (of
   two short chains between the same two nodes, a loop two bridges made,
   only the shorter is kept first) and where a chain turns by more than
   ``split_angle_deg``; each piece is a polyline, closed when it is a
   cycle. Pieces whose free ends lie within ``gap`` h and face each other
   (the segment between them within ``gap_angle_deg`` of both ends'
   directions over ``turn_span`` h) are joined end to end: step 5 looks
   from a node over a 2 h tangent, which on sparse detections leaves a line
   in pieces (random boxes, seeds 3–8 and two shapes: 15.5 lines for 12
   edges on average, 13.2 with the joining); a free end left facing a
   junction within ``junction_gap`` h ends there (free ends on those boxes:
   7.5 a box without, 5.5 with). Pieces shorter than
   ``min_length`` h that touch nothing are dropped. A corner node that two
   branches pass through straight is not cut: on irregular samples the
   detector marks stray corner points along edges (a uniformly sampled box:
   14 to 18 corner nodes for its 8 corners), and cutting there broke one
   edge into several lines.
8. **Smoothing.** ``smooth_iterations`` steps of Laplacian smoothing with
   fixed ends; no vertex moves further than ``smooth_tolerance`` h from its
   node, so the lines stay on the feature (the node is the mean of feature
   points on the midline).

Arrays in, arrays out; no bpy. Python loops run per line, junction or
free end, never per point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, depth_first_order, dijkstra, \
    minimum_spanning_tree
from scipy.spatial import cKDTree

from .analysis import KIND_CORNER
from .line_parameters import LineParameters
from .progress import Progress

__all__ = ["feature_lines", "lines_from_result", "FeatureLines", "LineParameters"]


@dataclass
class FeatureLines:
    """Polylines over shared vertices.

    vertices: (V, 3) float64, in the unit and frame of the input points;
    lines: list of (n_i,) int64 vertex indices, in order; a line that ends
    where it starts (first == last) is closed; corners: (C,) int64 indices
    of the vertices where two or more lines meet; spacing: the h used.
    """
    vertices: np.ndarray
    lines: list
    corners: np.ndarray
    spacing: float
    seconds: float = 0.0
    params: LineParameters = field(default_factory=LineParameters)

    @property
    def closed(self) -> np.ndarray:
        """(L,) bool: the lines that are closed loops."""
        return np.array([len(l) > 2 and l[0] == l[-1] for l in self.lines], dtype=bool)

    def lengths(self) -> np.ndarray:
        """(L,) float64 length of each line, in the unit of the points."""
        return np.array([np.linalg.norm(np.diff(self.vertices[l], axis=0), axis=1).sum()
                         for l in self.lines], dtype=np.float64)

    def polylines(self) -> list:
        """The lines as a list of (n_i, 3) float64 position arrays."""
        return [self.vertices[l] for l in self.lines]

    def summary(self) -> str:
        return (f"lines {len(self.lines)} ({int(self.closed.sum())} closed), total length "
                f"{self.lengths().sum():.4g}, corners {len(self.corners)}, "
                f"seconds {self.seconds:.2f}")


def feature_lines(points, is_feature, kind, params: LineParameters = LineParameters(),
                  spacing: Optional[float] = None,
                  progress: Optional[Callable[[float], None]] = None,
                  cancel: Optional[Callable[[], bool]] = None) -> FeatureLines:
    """Chain the feature points of a cloud into polylines (see the module doc).

    points: (N, 3) positions, any unit; is_feature: (N,) bool and kind: (N,)
    int (2 = corner), as in ``core.detect``'s result. spacing: the sample
    spacing h in the unit of the points (default: the cloud's median spacing,
    ``neighbourhoods.typical_spacing``). progress / cancel as for detect:
    cancel makes the run raise ``core.progress.Cancelled``.
    Raises ValueError (one line) for mismatched arrays or bad parameters.
    """
    t0 = time.perf_counter()
    params = params.validated()
    p = np.asarray(points, dtype=np.float64)
    feat = np.asarray(is_feature, dtype=bool)
    kinds = np.asarray(kind)
    if p.ndim != 2 or p.shape[1] != 3 or feat.shape != (len(p),) or kinds.shape != (len(p),):
        raise ValueError(f"points (N x 3), is_feature and kind (N) must match; got "
                         f"{p.shape}, {feat.shape}, {kinds.shape}")
    if spacing is None:
        from .neighbourhoods import typical_spacing
        spacing = typical_spacing(p)
    h = float(spacing)
    prog = Progress(progress, cancel)
    empty = FeatureLines(np.zeros((0, 3)), [], np.zeros(0, dtype=np.int64), h,
                         time.perf_counter() - t0, params)
    fp = p[feat]
    if len(fp) < 2 or not h > 0:
        return empty
    corner_pt = kinds[feat] == KIND_CORNER

    prog.stage(0.0, 0.3)
    mid = _midline(fp, params.band_radius * h)
    prog.tick(0.5)
    nodes, node_corner = _nodes(mid, fp, corner_pt, params.cell * h, params.corner_radius * h)
    prog.stage(0.3, 0.6)
    edges = _spanning_forest(nodes, params.link_radius * h)
    prog.tick(0.5)
    edges = _prune_spurs(len(nodes), edges, nodes, node_corner, params.spur_length * h)
    prog.stage(0.6, 0.8)
    edges = _bridge_gaps(nodes, edges, params.gap * h, np.radians(params.gap_angle_deg),
                         2.0 * h, prog)
    edges = _prune_spurs(len(nodes), edges, nodes, node_corner, params.spur_length * h)
    nodes, node_corner, edges = _contract_junctions(nodes, node_corner, edges,
                                                    params.junction_length * h)
    prog.stage(0.8, 1.0)
    chains = _chains(len(nodes), edges)
    chains = _chains(len(nodes), _edges_of(_drop_parallel(chains, nodes, params.gap * h)))
    chains = _split_turns(chains, nodes, np.radians(params.split_angle_deg),
                          params.turn_span * h)
    chains = _join_collinear(chains, nodes, params.gap * h, np.radians(params.gap_angle_deg),
                             params.turn_span * h, params.junction_gap * h)
    chains = _drop_short(chains, nodes, params.min_length * h)
    prog.tick(0.5)
    vertices, lines = _compact(nodes, chains)
    vertices = _smooth(vertices, lines, params.smooth_iterations, params.smooth_tolerance * h)
    corners = _corners(lines)
    prog.finish()
    return FeatureLines(vertices, lines, corners, h, time.perf_counter() - t0, params)


def lines_from_result(points, result, params: LineParameters = LineParameters(), **kwargs):
    """:func:`feature_lines` from a ``core.detect`` result."""
    return feature_lines(points, result.is_feature, result.kind, params, **kwargs)


# --------------------------------------------------------------------------- steps


def _midline(fp: np.ndarray, radius: float, k: int = 48,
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


def _nodes(mid, fp, corner_pt, cell, corner_radius):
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


def _spanning_forest(nodes, radius) -> np.ndarray:
    """(E, 2) the edges of the minimum spanning forest of the radius graph."""
    n = len(nodes)
    pairs = cKDTree(nodes).query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    w = np.linalg.norm(nodes[pairs[:, 0]] - nodes[pairs[:, 1]], axis=1) + 1e-12 * radius
    tree = minimum_spanning_tree(coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(n, n))).tocoo()
    return np.stack([tree.row, tree.col], axis=1).astype(np.int64)


def _chains(n, edges, split=None) -> list:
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


def _chain_length(nodes, chain) -> float:
    return float(np.linalg.norm(np.diff(nodes[chain], axis=0), axis=1).sum())


def _arc_lengths(pts: np.ndarray) -> np.ndarray:
    """(m,) the arc length from pts[0] to each of the (m, 3) polyline's vertices."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])


def _edges_of(chains) -> np.ndarray:
    if not chains:
        return np.zeros((0, 2), dtype=np.int64)
    return np.concatenate([np.stack([c[:-1], c[1:]], axis=1) for c in chains]).astype(np.int64)


def _prune_spurs(n, edges, nodes, node_corner, length, rounds: int = 12) -> np.ndarray:
    """Cut off free branches shorter than ``length`` that hang on a junction
    (a node of degree 3 or more, or a corner of degree 2 or more).

    A corner node with one edge is the end of its line, not a junction: on
    irregular samples the detector marks stray corner points along edges,
    and counted as junctions they let a line's end be cut off round after
    round (random boxes, seeds 3–8 and two shapes: 13.6 lines for 12 edges,
    coverage 0.976, 5.5 free ends a box; 13.2, 0.984 and 4.5 without).

    Per round only the shortest such branch of each junction goes: a twig
    beside a line must not take the line's short end with it (the spanning
    tree may have cut a loop right next to the twig).
    """
    for _ in range(rounds):
        deg = np.bincount(edges.ravel(), minlength=n)
        chains = _chains(n, edges, node_corner)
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
            size = _chain_length(nodes, c)
            if size < length and size < shortest.get(junction, (np.inf, -1))[0]:
                shortest[junction] = (size, i)
        if not shortest:
            break
        cut = {i for _, i in shortest.values()}
        edges = _edges_of([c for i, c in enumerate(chains) if i not in cut])
    return edges


def _bridge_gaps(nodes, edges, gap, max_angle, tangent_span, prog) -> np.ndarray:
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
    chains = _chains(n, edges)
    outward = np.zeros((n, 3))
    for c in chains:
        for chain in (c, c[::-1]):
            if deg[chain[0]] != 1:
                continue
            pts = nodes[chain]
            arc = _arc_lengths(pts)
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
    for row, (e, near) in enumerate(zip(ends, candidates)):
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


def _contract_junctions(nodes, node_corner, edges, length):
    """Merge the two ends of every chain shorter than ``length`` that runs
    between junctions (degree >= 3 or corner), into one node (at the corner
    where one is, else at their mean). Returns (nodes, node_corner, edges)."""
    n = len(nodes)
    for _ in range(4):
        if len(edges) == 0:
            break
        deg = np.bincount(edges.ravel(), minlength=n)
        junction = (deg >= 3) | node_corner
        chains = _chains(n, edges, node_corner)
        short = [c for c in chains if c[0] != c[-1] and junction[c[0]] and junction[c[-1]]
                 and _chain_length(nodes, c) < length]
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
        e = _edges_of(kept)
        e = label[e]
        e = e[e[:, 0] != e[:, 1]]
        e = np.unique(np.sort(e, axis=1), axis=0)
        nodes, node_corner, edges = merged, corner, e
        n = len(nodes)
    return nodes, node_corner, edges


def _split_turns(chains, nodes, max_turn, span) -> list:
    """Split chains where they turn by more than ``max_turn`` (radians): at
    the sharpest vertex of each run of vertices over the limit. The turn at a
    vertex is the angle between the chords to the vertices ``span`` of arc
    before and after it."""
    out = []
    for c in chains:
        pts = nodes[c]
        if len(c) < 5:
            out.append(c)
            continue
        arc = _arc_lengths(pts)
        closed = c[0] == c[-1]
        if closed:
            total = arc[-1]
            ext = np.concatenate([pts[:-1], pts[:-1], pts[:-1]])
            ext_arc = np.concatenate([arc[:-1] - total, arc[:-1], arc[:-1] + total])
            base = len(c) - 1
        else:
            ext, ext_arc, base = pts, arc, 0
        inner = np.arange(len(c) - 1) if closed else np.arange(1, len(c) - 1)
        a = ext_arc[inner + base]
        before = np.clip(np.searchsorted(ext_arc, a - span, side="right") - 1, 0, len(ext) - 1)
        after = np.clip(np.searchsorted(ext_arc, a + span), 0, len(ext) - 1)
        u = ext[inner + base] - ext[before]
        v = ext[after] - ext[inner + base]
        nu, nv = np.linalg.norm(u, axis=1), np.linalg.norm(v, axis=1)
        cos = (u * v).sum(axis=1) / np.maximum(nu * nv, 1e-300)
        turn = np.arccos(np.clip(cos, -1, 1))
        # Too close to an end to be measured over the whole span.
        if not closed:
            turn[(a < span) | (a > arc[-1] - span)] = 0.0
        over = turn > max_turn
        if not over.any():
            out.append(c)
            continue
        cuts = []
        run_id = np.cumsum(np.concatenate([[over[0]], over[1:] & ~over[:-1]]))
        for r in np.unique(run_id[over]):
            members = np.flatnonzero(over & (run_id == r))
            cuts.append(int(inner[members[np.argmax(turn[members])]]))
        cuts = sorted(set(cuts))
        if closed:
            ring = np.concatenate([c[cuts[0]:-1], c[:cuts[0] + 1]])
            pieces_at = [x - cuts[0] for x in cuts] + [len(ring) - 1]
            c, cuts = ring, pieces_at[:-1]
            bounds = cuts + [len(c) - 1]
        else:
            bounds = [0] + cuts + [len(c) - 1]
        for s, t in zip(bounds[:-1], bounds[1:]):
            if t > s:
                out.append(c[s:t + 1])
    return out


def _drop_parallel(chains, nodes, length) -> list:
    """Of two or more open chains shorter than ``length`` between the same two
    nodes (a small loop that two bridges made beside one another), keep the
    shortest: they are one stretch of feature."""
    best = {}
    for i, c in enumerate(chains):
        if c[0] == c[-1] or len(c) < 2:
            continue
        size = _chain_length(nodes, c)
        if size >= length:
            continue
        key = (min(c[0], c[-1]), max(c[0], c[-1]))
        best.setdefault(key, []).append((size, i))
    drop = {i for group in best.values() if len(group) > 1 for _, i in sorted(group)[1:]}
    return [c for i, c in enumerate(chains) if i not in drop]


def _end_direction(nodes, chain, span) -> np.ndarray:
    """Unit outward direction at chain[0], over ``span`` of arc (or over the
    whole chain's principal axis when it is shorter); zero if undefined."""
    pts = nodes[chain]
    arc = _arc_lengths(pts)
    if arc[-1] >= span:
        v = pts[0] - pts[int(np.searchsorted(arc, span))]
    else:
        centred = pts - pts.mean(axis=0)
        axis = np.linalg.eigh(centred.T @ centred)[1][:, 2]
        v = axis * np.sign(axis @ (pts[0] - pts.mean(axis=0)) or 1.0)
    norm = np.linalg.norm(v)
    return v / norm if norm > 0 else np.zeros(3)


def _join_collinear(chains, nodes, gap, max_angle, span, junction_gap=0.0) -> list:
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
                direction.append(_end_direction(nodes, chain, span))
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
            if _chain_length(nodes, ca) > 3 * gap:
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


def _drop_short(chains, nodes, length) -> list:
    """Drop chains shorter than ``length`` that share no node with another chain."""
    if not chains:
        return chains
    ends = np.concatenate([[c[0], c[-1]] for c in chains])
    count = np.bincount(ends)
    out = []
    for c in chains:
        touches = (count[c[0]] > 2 if c[0] == c[-1] else count[c[0]] > 1 or count[c[-1]] > 1)
        if touches or _chain_length(nodes, c) >= length:
            out.append(c)
    return out


def _compact(nodes, chains):
    """(vertices, lines): only the nodes the chains use, renumbered."""
    if not chains:
        return np.zeros((0, 3)), []
    used = np.unique(np.concatenate(chains))
    new = np.full(len(nodes), -1, dtype=np.int64)
    new[used] = np.arange(len(used))
    return nodes[used].copy(), [new[c] for c in chains]


def _smooth(vertices, lines, iterations, tolerance) -> np.ndarray:
    """Laplacian smoothing along the lines with fixed line ends; each vertex
    stays within ``tolerance`` of where it started."""
    if iterations <= 0 or not lines:
        return vertices
    prev_i, next_i, idx = [], [], []
    for l in lines:
        closed = l[0] == l[-1]
        if closed and len(l) > 3:
            ring = l[:-1]
            idx.append(ring)
            prev_i.append(np.roll(ring, 1))
            next_i.append(np.roll(ring, -1))
        elif len(l) > 2:
            idx.append(l[1:-1])
            prev_i.append(l[:-2])
            next_i.append(l[2:])
    if not idx:
        return vertices
    idx, prev_i, next_i = (np.concatenate(a) for a in (idx, prev_i, next_i))
    # A vertex on two lines (a junction) is an end and never moves.
    ends = np.zeros(len(vertices), dtype=bool)
    for l in lines:
        if not (l[0] == l[-1] and len(l) > 3):
            ends[[l[0], l[-1]]] = True
    movable = ~ends[idx]
    idx, prev_i, next_i = idx[movable], prev_i[movable], next_i[movable]
    start = vertices.copy()
    v = vertices.copy()
    for _ in range(iterations):
        target = 0.5 * v[idx] + 0.25 * (v[prev_i] + v[next_i])
        move = target - start[idx]
        norm = np.linalg.norm(move, axis=1)
        scale = np.minimum(1.0, tolerance / np.maximum(norm, 1e-300))
        v[idx] = start[idx] + move * scale[:, None]
    return v


def _corners(lines) -> np.ndarray:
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
