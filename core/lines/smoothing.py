"""Smoothing the finished lines (step 8 of core/lines/chaining.py):
Laplacian steps with fixed ends, each vertex held within a tolerance of its
node.
"""

from __future__ import annotations

import numpy as np


def smooth_lines(vertices, lines, iterations, tolerance) -> np.ndarray:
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
