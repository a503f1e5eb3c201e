"""Exact k-nearest rows from a uniform grid of cells, for the compiled path.

The kd-tree's query (scipy's cKDTree) is the detector's largest single cost
on noisy clouds: the first kNN, the wider rows of the fold test, and a new
kNN after each projection onto the local planes (core/detect/noise.py). A
surface cloud fills a grid of cells about as wide as its neighbourhoods
evenly, so a point's neighbours lie in the 3 × 3 × 3 cells around its own,
and a compiled scan of those cells (numba_kernels.grid_nearest) finds them
in about half the tree's time (1M points, one thread: 21 nearest 1.7 s
against 4.1 s, 61 nearest 5.5 s against 10.9 s; docs/results.md, Speed).

The rows are the tree's own. A row is kept only when the cells certify it:
its nearest lie closer than the searched block's nearest face, so nothing
outside could come between them, and no two of its distances tie (where
the tree's order among equal distances is its own business). Every other
row, and every row of a cloud whose cells would not fit in memory, comes
from the tree, so the result never depends on which path found it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from ..threads import for_each_block
from . import kernels

#: The widest reach tried, in cells, before a row is left to the tree.
MOST_REACH = 3
#: Cells a little wider than the typical reach of the rows asked for: most
#: rows are then certified within one cell (measured on the bench clouds:
#: at 1.0 × the reach, 4 % of the rows needed a second pass; at 1.2, none).
CELL_PER_REACH = 1.2
#: Candidates a row may scan, per neighbour asked for, before it is left to
#: the tree: a cluster far denser than the cells were sized for costs the
#: grid no more than a bounded scan.
MOST_CANDIDATES_PER_ROW = 48
#: Points per block of the query: a tick between blocks (cancel).
BLOCK = 16384


@dataclass
class CellGrid:
    """The points sorted into cubic cells of side ``size``. Axes are
    permuted so that the longest extent runs along z, which keeps the (x,
    y) column table small. ``points`` (N, 3) are the permuted coordinates,
    ``cells`` (N, 3) the same sorted by cell, ``order`` (N,) the index of
    each sorted row; ``cell_z`` and ``cell_start`` (C + 1,) the occupied
    cells' z and first rows; ``column_start`` (X·Y + 1,) each column's first
    occupied cell."""
    points: np.ndarray
    cells: np.ndarray
    order: np.ndarray
    cell_z: np.ndarray
    cell_start: np.ndarray
    column_start: np.ndarray
    low: np.ndarray
    size: float
    dims: np.ndarray

    @classmethod
    def build(cls, points: np.ndarray, size: Optional[float], compiled) -> Optional["CellGrid"]:
        """The grid of ``points`` (N, 3) with cells of side ``size`` (None: sized
        by :func:`first_size`), or None where it does not pay: a size that is
        not a positive number, or a column table above 4N entries (a cloud
        spread thinly over a large box). compiled: the kernels."""
        n = len(points)
        if n == 0:
            return None
        points = np.ascontiguousarray(points, dtype=np.float64)
        low, high = np.empty(3), np.empty(3)
        compiled.bounds(points, low, high)
        extent = high - low
        if size is None:
            size = first_size(extent, n)
        if not (np.isfinite(size) and size > 0):
            return None
        axes = np.argsort(extent, kind="stable")
        dims = np.floor(extent[axes] / size).astype(np.int64) + 1
        if dims[0] * dims[1] > max(4 * n, 1 << 16) or float(np.prod(dims.astype(float))) > 2.0 ** 62:
            return None
        p = np.empty_like(points)
        key = np.empty(n, dtype=np.int64)
        low = np.ascontiguousarray(low[axes])
        compiled.cell_keys(points, axes.astype(np.int64), low, float(size), dims, p, key)
        # Stable: numpy's radix sort, fast on keys that are nearly in order
        # already (a cloud stored face by face).
        order = np.argsort(key, kind="stable")
        sorted_key = key[order]
        start = np.flatnonzero(sorted_key[1:] != sorted_key[:-1]) + 1
        cell_start = np.concatenate([[0], start, [n]]).astype(np.int64)
        occupied = sorted_key[cell_start[:-1]]
        column_start = np.searchsorted(occupied // dims[2], np.arange(dims[0] * dims[1] + 1))
        return cls(points=p, cells=np.ascontiguousarray(p[order]), order=order.astype(np.int64),
                   cell_z=occupied % dims[2], cell_start=cell_start,
                   column_start=column_start.astype(np.int64), low=low, size=float(size),
                   dims=dims)


def _rings(reach: int) -> tuple[np.ndarray, np.ndarray]:
    """(reach + 1, (2·reach + 1)²) each: for every reach r ≥ 1, the (x, y)
    offsets of the columns within r, nearest first (rows padded with the
    last offset; only the first (2r + 1)² of row r are read)."""
    side = 2 * reach + 1
    ring_x = np.zeros((reach + 1, side * side), dtype=np.int64)
    ring_y = np.zeros_like(ring_x)
    for r in range(1, reach + 1):
        dx, dy = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij")
        dx, dy = dx.ravel(), dy.ravel()
        near = np.lexsort((dy, dx, dx * dx + dy * dy))
        ring_x[r, :len(near)], ring_y[r, :len(near)] = dx[near], dy[near]
    return ring_x, ring_y


def cell_size(reach: float, measured_at: int, width: int) -> float:
    """The cell side for rows of ``width`` (the point itself included), from
    ``reach``, the typical distance to the ``measured_at``-th nearest: on a
    surface the distance to the m-th nearest grows as √m."""
    return CELL_PER_REACH * reach * np.sqrt(width / max(measured_at, 1))


def first_size(extent: np.ndarray, n: int) -> float:
    """A cell side before any neighbour is known, for n points whose
    bounding box has the sides ``extent`` (3,): the side of a cube that
    holds one point of the box, each side at least a thousandth of the
    largest (a flat sheet). A surface fills its box more thinly than that,
    so at 1M points the side is about 4 spacings, and at 10k about 2: of the
    size the 21 nearest need, within a reach of two."""
    extent = np.maximum(extent, 1e-3 * extent.max())
    return float((np.prod(extent) / max(n, 1)) ** (1.0 / 3.0))


def grid_rows(points: np.ndarray, width: int, size: Optional[float],
              rest: Callable[[np.ndarray], np.ndarray],
              tick: Optional[Callable[[float], None]] = None, workers: Optional[int] = None,
              dtype=np.int64, itself: bool = True,
              which: Optional[np.ndarray] = None) -> Optional[np.ndarray]:
    """(N, width) each point's ``width`` nearest, itself first, nearest first,
    as cKDTree(points).query(points, k=width) gives them; without
    ``itself``, (N, width - 1) the same less the first column (the point
    itself); with ``which`` (M,), the rows of those points alone (M, ...).
    size: the cells' side (:func:`cell_size`; None: :func:`first_size`).
    None where the grid does not apply: no compiled kernels, or
    :meth:`CellGrid.build` says no. ``rest(rows)`` gives the rows of the
    points ``rows`` that the cells cannot certify, in the same form, from
    the kd-tree; it is called only if there are some."""
    compiled = kernels.load(tick)
    n = len(points)
    if compiled is None or n < width + 1:
        return None
    grid = CellGrid.build(points, size, compiled)
    if grid is None:
        return None
    skip = 0 if itself else 1
    asked = len(points) if which is None else len(which)
    out = np.empty((asked, width - skip), dtype=dtype)
    failed = np.zeros(asked, dtype=bool)
    ring_x, ring_y = _rings(MOST_REACH)
    most = MOST_CANDIDATES_PER_ROW * (width + 1)

    def scan(start):
        if tick is not None:
            tick(start / asked)
        if which is None:
            # In the cells' order: each block is one compact region.
            rows = at = grid.order[start:start + BLOCK]
        else:
            rows = np.ascontiguousarray(which[start:start + BLOCK], dtype=np.int64)
            at = np.arange(start, start + len(rows))
        compiled.grid_nearest(grid.cells, grid.order, grid.cell_z, grid.cell_start,
                              grid.column_start, grid.low, grid.size, grid.dims, ring_x, ring_y,
                              grid.points, rows, at, width, skip, most, out, failed)

    for_each_block(scan, range(0, asked, BLOCK), workers)
    left = np.flatnonzero(failed)
    if left.size:
        out[left] = rest(left if which is None else which[left])
    return out
