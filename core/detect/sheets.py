"""Sheets: where a neighbourhood holds two parallel sheets, a point keeps its own.

Our addition to the paper, whose neighbourhoods (§3.1) are discs of one
surface. A plate thinner than a neighbourhood breaks that: a point's k
nearest hold its own sheet and, over it, a few points of the far one. The
triangles that join the two sheets stand 60° to 75° from them; under noise
they form a second cluster and the point passes for an edge (docs/results.md,
Two sheets in a neighbourhood). The projection onto local planes
(core/detect/noise.py) suffers too: it fits planes through both sheets and
moves each point by a mix of tilted planes rather than removing its noise.

At the fold test's scale (``Parameters.fold_k``, where both sheets of a
plate fill the disc: core/detect/folds.py) such a neighbourhood is two
parallel planes. They are fitted by alternating a split and a normal
(:data:`ROUNDS` times): the split is the two-means of the heights along the
normal, the normal the least principal direction of the two halves' scatter
about their own centroids. The fit's measure is

    r = (squared heights about their half's mean) / (squared heights about the mean),

0 for two exact sheets, σ² / (σ² + g²/4) for sheets g apart under noise σ
along the normal, 1 − 2/π = 0.36 for one sheet under Gaussian noise (0.30
under noise uniform in a ball), and 0.2 to 0.3 on a curved sheet or across
an edge, whose heights do not fall into two groups.

A neighbourhood holds two sheets where, together:

- r is under :data:`MAX_SPLIT`;
- the point is not on a rim: its in-plane offset from the centroid is under
  the fold test's one-sided bound (folds.MIN_OFFSET). A rim's neighbourhood
  is the turn of the surface, which the fold test and the clustering read
  (docs/results.md, Two sheets in a neighbourhood).

There the points of the far half are moved to the end of the point's row,
so that its first k are its own sheet's, nearest first.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from ..threads import for_each_block
from . import kernels
from .folds import MIN_OFFSET

#: The bound on r: two sheets each within ±3σ of their plane do not touch
#: (g > 6σ), which is r < 1/10. One noisy sheet gives three times as much.
MAX_SPLIT = 0.1
#: The share of the noise sample (noise.noise_sample) that must hold two
#: sheets before the cloud's rows are tested: the test costs about 4 s per
#: million points on one thread, and on a cloud without thin parts it
#: finds next to nothing (under 1 % on every model of the development
#: corpus without thin walls, docs/results.md, Two sheets in a neighbourhood).
MIN_CLOUD_SHARE = 0.01
#: Rounds of the alternation. The points found to hold two sheets after 0,
#: 1, 2, 3 and 5 rounds, on the test plate at 0.5 spacings of noise: 7,946,
#: 17,052, 17,857, 17,986, 18,018 (at 0.3: 11,475 to 18,492).
ROUNDS = 3
#: Points per block: bounds the (block, m, 3) arrays of the numpy path.
BLOCK = 4096


def _least(scatter: np.ndarray) -> np.ndarray:
    return np.linalg.eigh(scatter)[1][..., 0]


def two_planes(points: np.ndarray, rows: np.ndarray):
    """The two-parallel-planes fit of each row of ``rows`` (B, m) indices
    into points (N, 3), the point itself first: r (B,) (module docstring),
    offset (B,), the point's in-plane distance from the centroid over the
    RMS radius, and own (B, m) bool, the members on the point's side of the
    split."""
    nb = points[rows]
    d = nb - nb.mean(axis=1, keepdims=True)
    normal = _least(np.matmul(d.transpose(0, 2, 1), d))
    tau = np.zeros(len(rows))
    for _ in range(ROUNDS):
        t = np.einsum("bkd,bd->bk", d, normal)
        for _ in range(2):
            tau = 0.5 * np.add(*_half_means(t, t > tau[:, None]))
        up = t > tau[:, None]
        above, below = _half_means(d, up[..., None])
        e = d - np.where(up[..., None], above[:, None], below[:, None])
        new = _least(np.matmul(e.transpose(0, 2, 1), e))
        # The same orientation, so that tau keeps its meaning.
        normal = new * np.where(np.einsum("bd,bd->b", new, normal) < 0, -1.0, 1.0)[:, None]
    t = np.einsum("bkd,bd->bk", d, normal)
    up = t > tau[:, None]
    mu, md = _half_means(t, up)
    inside = ((t - np.where(up, mu[:, None], md[:, None])) ** 2).sum(axis=1)
    total = ((t - t.mean(axis=1, keepdims=True)) ** 2).sum(axis=1)
    r = inside / np.maximum(total, np.finfo(float).tiny)
    flat = d - t[..., None] * normal[:, None, :]
    rms = np.sqrt(np.maximum((flat ** 2).sum(axis=2).mean(axis=1), np.finfo(float).tiny))
    offset = np.linalg.norm(flat[:, 0], axis=1) / rms
    return r, offset, up == up[:, :1]


def _half_means(values: np.ndarray, up: np.ndarray):
    """The means of ``values`` (B, m[, 3]) over the members above the split
    (up) and over the rest, each (B[, 3]); 0 for an empty half."""
    above = (values * up).sum(axis=1) / np.maximum(up.sum(axis=1), 1)
    below = (values * ~up).sum(axis=1) / np.maximum((~up).sum(axis=1), 1)
    return above, below


def holds_two_sheets(r, offset) -> np.ndarray:
    """(B,) bool: the rows of :func:`two_planes` that hold two sheets."""
    return (r < MAX_SPLIT) & (offset < MIN_OFFSET)


def cloud_holds_sheets(points: np.ndarray, sample_rows: np.ndarray,
                       workers: Optional[int] = None,
                       tick: Optional[Callable[[], None]] = None) -> bool:
    """Whether at least MIN_CLOUD_SHARE of the sample's wide rows
    ``sample_rows`` (S, m), each point itself first, hold two sheets.
    tick: as :func:`own_sheet_rows` takes it."""
    # Small blocks, so that the sample's few thousand rows share the threads.
    _, count = own_sheet_rows(points, sample_rows, 1, workers=workers, tick=tick, block=1024)
    return count >= MIN_CLOUD_SHARE * len(sample_rows)


def own_sheet_rows(points: np.ndarray, wide: np.ndarray, k: int,
                   plain: Optional[np.ndarray] = None, workers: Optional[int] = None,
                   tick: Optional[Callable[[], None]] = None,
                   block: int = BLOCK) -> tuple[np.ndarray, int]:
    """(N, k) int64 each point's neighbours: where its ``wide`` row (N, m),
    itself first, the others nearest first, holds two sheets, its k
    nearest on its own sheet (the far sheet's after them, if its own has
    fewer than k); elsewhere its row of ``plain`` (N, >= k), or its k
    nearest of ``wide``. And how many points hold two sheets. points (N,
    3), any unit (the measures are scale-free); wide may hold the rows of
    some of them only (N is then its length). tick: called between blocks
    of ``block`` rows, and while the kernels load (a first session compiles
    them), so that a cancel is heard; it may raise to stop."""
    n = len(wide)
    out = np.empty((n, k), dtype=np.int64)
    counts = {}
    compiled = kernels.load(tick)
    points = np.ascontiguousarray(points, dtype=np.float64)

    def run(start):
        if tick is not None:
            tick()
        stop = min(start + block, n)
        rows = np.asarray(wide[start:stop], dtype=np.int64)
        if compiled is not None:
            two = np.empty(stop - start, dtype=bool)
            compiled.own_sheet_rows(points, rows, k, ROUNDS, MAX_SPLIT, MIN_OFFSET,
                                    out[start:stop], two)
        else:
            r, offset, own = two_planes(points, rows)
            two = holds_two_sheets(r, offset)
            far = two[:, None] & ~own[:, 1:]
            order = np.argsort(far, axis=1, kind="stable")[:, :k]
            out[start:stop] = np.take_along_axis(rows[:, 1:], order, axis=1)
        if plain is not None:
            out[start:stop][~two] = plain[start:stop, :k][~two]
        counts[start] = int(two.sum())

    for_each_block(run, range(0, n, block), workers)
    return out, sum(counts.values())
