"""Filling the gaps of a feature line on a heavily noisy cloud.

Our addition to the paper. Under heavy noise (the clouds that
``Parameters.heavy_noise_deg`` sends through the projection of
core/noise.py) each point's test is decided by the noise as much as by the
surface: along a feature the accepted points form a dotted line, and the
points in its holes failed by chance, not because they lie off the feature.
So a point is taken as well when its accepted neighbours form a line
(one principal direction), it lies within ``distance`` local spacings of
that line, and between their ends along it (so lines are not extended past
their ends). Repeated a few rounds, a hole closes from both sides.

Measured on the noisy ABC set of the PCEDNet benchmark (README, Results):
mean MCC 0.332 without, 0.360 with (0.379 with the refinement rules added
after it), each of the three models with any detection up by 0.02 to 0.06. It is not used on clean or mildly noisy
clouds, where a hole in the detections is a stretch where no sample lies
close enough to the feature (the ABC labels have the same holes), and
filling it only adds points beside the line: run on every cloud, a first
version took the clean ABC mean from 0.79 to 0.76 and SHREC's from 0.43 to
0.47, a trade of one labelling convention for another, not a better
detector.
"""

from __future__ import annotations

import numpy as np

#: A neighbourhood's accepted points form a line when their second principal
#: variance is at most this share of the first.
LINE_RATIO = 0.2


def fill_gaps(points: np.ndarray, features: np.ndarray, neighbours: np.ndarray,
              spacing: np.ndarray, distance: float, support: int,
              rounds: int, tick=None) -> np.ndarray:
    """(N,) bool: ``features`` with the gaps of its lines filled.

    points (N, 3); features (N,) bool; neighbours (N, K) int, each row the K
    nearest other points; spacing (N,) the local sample spacing; distance:
    how far from the line of its accepted neighbours a point may lie, in
    spacings; support: how many accepted neighbours it needs; rounds: how
    many times to repeat. tick: called between rounds.
    """
    out = features.copy()
    for _ in range(rounds):
        if tick is not None:
            tick()
        q = np.flatnonzero(~out & (out[neighbours].sum(axis=1) >= support))
        if not q.size:
            break
        nb = neighbours[q]
        m = out[nb].astype(np.float64)                                       # (Q, K)
        pos = points[nb]
        count = m.sum(axis=1)
        centre = np.einsum("qk,qkd->qd", m, pos) / count[:, None]
        centred = (pos - centre[:, None, :]) * m[:, :, None]
        var, vec = np.linalg.eigh(np.einsum("qki,qkj->qij", centred, centred) / count[:, None, None])
        direction = vec[:, :, 2]
        line_like = var[:, 1] <= LINE_RATIO * var[:, 2]
        rel = points[q] - centre
        along = np.einsum("qd,qd->q", rel, direction)
        off = np.linalg.norm(rel - along[:, None] * direction, axis=1)
        ts = np.einsum("qkd,qd->qk", pos - centre[:, None, :], direction)
        lo = np.where(m > 0, ts, np.inf).min(axis=1)
        hi = np.where(m > 0, ts, -np.inf).max(axis=1)
        add = q[line_like & (along > lo) & (along < hi) & (off <= distance * spacing[q])]
        if not add.size:
            break
        out[add] = True
    return out
