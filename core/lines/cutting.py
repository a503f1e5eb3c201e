"""Cutting the feature-line graph into lines (step 7 of
core/lines/chaining.py): at sharp turns, between parallel short chains, and
by dropping short loose pieces.

chains: lists of (n,) int64 indices into nodes (V, 3) float64. Lengths are
in the unit of the points, angles in radians.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np

from .graph import arc_lengths, chain_length


def split_turns(chains, nodes, max_turn, span) -> list:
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
        arc = arc_lengths(pts)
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
        for s, t in pairwise(bounds):
            if t > s:
                out.append(c[s:t + 1])
    return out


def drop_parallel(chains, nodes, length) -> list:
    """Of two or more open chains shorter than ``length`` between the same two
    nodes (a small loop that two bridges made beside one another), keep the
    shortest: they are one stretch of feature."""
    best = {}
    for i, c in enumerate(chains):
        if c[0] == c[-1] or len(c) < 2:
            continue
        size = chain_length(nodes, c)
        if size >= length:
            continue
        key = (min(c[0], c[-1]), max(c[0], c[-1]))
        best.setdefault(key, []).append((size, i))
    drop = {i for group in best.values() if len(group) > 1 for _, i in sorted(group)[1:]}
    return [c for i, c in enumerate(chains) if i not in drop]


def drop_short(chains, nodes, length) -> list:
    """Drop chains shorter than ``length`` that share no node with another chain."""
    if not chains:
        return chains
    ends = np.concatenate([[c[0], c[-1]] for c in chains])
    count = np.bincount(ends)
    out = []
    for c in chains:
        touches = (count[c[0]] > 2 if c[0] == c[-1] else count[c[0]] > 1 or count[c[-1]] > 1)
        if touches or chain_length(nodes, c) >= length:
            out.append(c)
    return out
