"""Folds: the rims of sheets thinner than the neighbourhood, on heavily noisy clouds.

Our addition to the paper. The Gauss map (§3.2) holds lines, not vectors:
n and −n are one line. So the top and the bottom of a plate give one
cluster, and where the plate ends, the surface turns back on itself without
a second cluster. When the plate is thick enough for its side wall to fill a
neighbourhood's share of triangles, the side is that second cluster and the
rims are ordinary edges. Under heavy noise it is not: the side wall of a
plate two spacings thick is two rows of samples smeared by the noise, its
triangles scatter, and the rims look flat. The noisy ABC model 7034 of the
PCEDNet benchmark is such a plate, and the clustering alone finds none of
its sharp points (docs/results.md, fold_k).

At a scale larger than the plate's thickness its rim is the boundary of a
two-sheeted surface. Two measures over the ``k`` nearest neighbours find
it without the triangles:

- one-sided: the neighbours' centroid lies off the point, in the plane of
  their least principal direction, by at least MIN_OFFSET of their RMS
  radius in that plane (0 inside a sheet, 0.75 on the straight border of a
  uniformly sampled one: a half disc of radius R has its centroid 4R/3π
  from the point and an RMS radius of 0.566 R about it);
- two sheets, by density: seen from that plane the neighbours lie twice as
  densely as the point's own sheet does. The plane's density is
  (k+1) / (2 (λ1 + λ2)), with λ the in-plane principal variances (a
  uniform disc of radius R has λ1 + λ2 = R²/2); the sheet's is 6 / r6²,
  with r6 the distance to the 6th nearest neighbour, which lies on the
  same sheet while the sheets are more than about 1.5 spacings apart. One
  sheet gives a ratio of 1, two give 2 (noise moves the measured ratios a
  little, docs/results.md, fold_k).

The density ratio scatters from point to point, so it is taken as its
median over the point's neighbours: the shape of the surface around it.
Until issue 17 a third measure backed it, a low kurtosis of the neighbours'
distances from the plane; left out, the fold scores rose (A +0.005, B ±0)
and a noisy open sheet's border still gives no fold point
(docs/results.md, Parameter ablations of issue 17).

Only both together: one sheet's open border (a scan's edge) is one-sided
but has one sheet; a plate's interior has two sheets but is not one-sided;
a noisy box's 90° edge is not one-sided at this scale.

Where it fails: when the noise reaches the plate's thickness, a plate and
one thick noisy sheet are the same cloud, and a noisy open sheet's border
starts to fire (docs/results.md, fold_k, for where).

It runs only on the heavily noisy clouds that core/detect/noise.py projects:
on an exact or mildly noisy cloud the Gauss map sees the plates' side walls
anyway.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Optional

import numpy as np

from ..threads import for_each_block
from . import kernels
from .neighbourhoods import as_tree, tree_order

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

#: The own sheet's density is taken from the distance to this nearest neighbour.
SHEET_RANK = 6
#: The one-sided test's bound: halfway between a sheet's inside (0) and its
#: straight border (0.75).
MIN_OFFSET = 0.375
#: The two-sheet test's bound on the density ratio: halfway between one
#: sheet (1) and two (2). Until the fourteenth round both bounds were
#: parameters chosen on the noisy benchmark plate, 0.4 and 1.7; the
#: midpoints moved the folds' scores by +0.0026 and −0.0015, and a noisy
#: open sheet's border still gives no fold point (docs/results.md,
#: Parameters that became their tests' midpoints).
MIN_DENSITY_RATIO = 1.5
#: Points per block: bounds the (block, k, 3) arrays and the time between ticks.
BLOCK = 4096


def _plane_moments(points: np.ndarray, nb: np.ndarray):
    """For each row of ``nb`` (M, k+1) neighbour indices, nearest first and
    the point itself first of all: its in-plane offset from the centroid
    over the in-plane RMS radius, and the density ratio (plane over own
    sheet). Two (M,) arrays."""
    q = points[nb]
    centre = q.mean(axis=1)
    x = q - centre[:, None, :]
    # matmul, not einsum: about twice as fast over the block (docs/results.md, Speed).
    var, vec = np.linalg.eigh(np.matmul(x.transpose(0, 2, 1), x) / nb.shape[1])
    normal = vec[:, :, 0]
    off = points[nb[:, 0]] - centre
    off -= np.einsum("md,md->m", off, normal)[:, None] * normal
    radius2 = var[:, 1] + var[:, 2]
    offset = np.where(radius2 > 0, np.sqrt((off ** 2).sum(axis=1) / np.maximum(radius2, 1e-300)), 0.0)
    r6 = np.linalg.norm(q[:, SHEET_RANK] - q[:, 0], axis=1)
    ratio = np.where(radius2 > 0, nb.shape[1] * r6 ** 2 / np.maximum(2 * radius2 * SHEET_RANK, 1e-300), 0.0)
    return offset, ratio


def fold_points(points: np.ndarray, tree: cKDTree, k: int,
                tick: Optional[Callable[[float], None]] = None,
                workers: Optional[int] = None,
                rows: Optional[np.ndarray] = None) -> np.ndarray:
    """(N,) bool: the points on the rim of a two-sheeted surface.

    points (N, 3), any unit (all measures are scale-free); tree: their
    kd-tree; k: neighbours per point. The one-sidedness needed (in-plane
    centroid offset over RMS radius) is MIN_OFFSET, the two-sheet test's
    bound on the median over the point's neighbours MIN_DENSITY_RATIO.
    tick: called with the fraction done between blocks; workers: threads
    (core/threads.worker_count); rows: each point's k + 1 nearest, itself
    first, if the caller has them (the tree's query otherwise).
    """
    n = len(points)
    out = np.zeros(n, dtype=bool)
    if k < SHEET_RANK or n < k + 1:
        return out
    offset = np.empty(n)
    ratio = np.empty(n)
    neighbours = rows if rows is not None else np.empty(
        (n, k + 1), dtype=np.int32 if n < 2 ** 31 else np.int64)
    compiled = kernels.load(None if tick is None else (lambda: tick(0.0)))
    points = np.ascontiguousarray(points, dtype=np.float64)

    # The blocks follow the tree's order of the points where it holds them:
    # each block is then one compact region.
    if rows is None:
        tree = as_tree(tree)  # its queries follow; its order serves the blocks
    order = tree_order(tree, points)
    if order is None:
        order = np.arange(n)

    def measure(start):
        # A block a thread: its query on one core, since the blocks run side by side.
        if tick is not None:
            tick(0.8 * start / n)
        block = order[start:start + BLOCK]
        if rows is not None:
            nb = rows[block]
        else:
            _, nb = tree.query(points[block], k=k + 1, workers=1)
            # The tree returns the point itself first, except among exact
            # copies, which the detector has removed before.
            neighbours[block] = nb
        if compiled is not None:
            off, rat = np.empty(len(block)), np.empty(len(block))
            compiled.plane_moments(points, np.ascontiguousarray(nb, dtype=np.int64), SHEET_RANK,
                                   off, rat)
        else:
            off, rat = _plane_moments(points, nb)
        offset[block], ratio[block] = off, rat

    for_each_block(measure, range(0, n, BLOCK), workers)
    candidates = np.flatnonzero(offset >= MIN_OFFSET)
    for start in range(0, candidates.size, BLOCK):
        if tick is not None:
            tick(0.8 + 0.2 * start / candidates.size)
        c = candidates[start:start + BLOCK]
        around = neighbours[c]
        out[c] = np.median(ratio[around], axis=1) >= MIN_DENSITY_RATIO
    return out
