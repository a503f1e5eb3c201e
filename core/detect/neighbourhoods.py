"""k-nearest-neighbour graph (paper §3.1: "As neighborhood we use the k-nearest").

One kd-tree query for the largest k in use; every smaller k is a slice of the
same sorted rows, so the adaptive method (§4.3), which lowers k step by step,
never queries again.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Optional

import numpy as np

from ..threads import worker_count
from .cell_grid import cell_size, grid_rows

if TYPE_CHECKING:
    from scipy.spatial import cKDTree


def normalised_frame(points: np.ndarray) -> np.ndarray:
    """Points moved to their centroid and scaled to unit RMS radius, float64.

    All the detector's tests are scale-free; this frame keeps the arithmetic
    well conditioned for georeferenced coordinates (1e6 offsets) and for
    millimetre or kilometre units alike.
    """
    p = np.asarray(points, dtype=np.float64)
    centred = p - p.mean(axis=0)
    radius = float(np.sqrt((centred ** 2).sum(axis=1).mean()))
    return centred / radius if radius > 0 else centred


#: Points per kd-tree query call, so that progress and cancel checks come often
#: (a call of 32,768 at k = 20 took up to 0.22 s on a busy 2-core machine).
QUERY_CHUNK = 16384
#: ... and at most this many neighbour ranks per call in all (QUERY_CHUNK
#: points at k = 20): a strided query that reaches the 320th neighbour takes
#: proportionally fewer points per call, or one call would outlast the 0.2 s
#: cancel promise (docs/results.md, In Blender).
QUERY_RANKS = QUERY_CHUNK * 21


def _chunked_query(tree: cKDTree, query: np.ndarray, k, width: int,
                   tick: Optional[Callable[[float], None]],
                   finish: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None,
                   out_width: Optional[int] = None, workers: Optional[int] = None,
                   order: Optional[np.ndarray] = None, dtype=np.int64) -> np.ndarray:
    """The tree's neighbours of ``query`` (M, width), in chunks with a tick
    between them, on ``workers`` threads (core/threads.worker_count);
    ``finish(idx, rows)`` turns the rows ``rows`` (the query points' indices)
    of a chunk into the (len(rows), out_width) rows kept. ``order``: the
    order in which the query points are taken, such as the tree's own order
    when the query is the tree's points: each chunk is then one compact
    region, and a cloud stored in no spatial order is queried 2.6 times
    faster (1M points, shuffled: 7.1 s against 2.7). A point's neighbours do
    not depend on the other points of its call. dtype: the rows' integer type."""
    out = np.empty((len(query), out_width or width), dtype=dtype)
    threads = worker_count(workers)
    deepest = int(np.max(k))
    chunk = max(256, min(QUERY_CHUNK, QUERY_RANKS // deepest))
    for start in range(0, len(query), chunk):
        if tick is not None:
            tick(start / len(query))
        stop = min(start + chunk, len(query))
        rows = np.arange(start, stop) if order is None else order[start:stop]
        _, idx = tree.query(query[rows], k=k, workers=threads)
        idx = np.asarray(idx).reshape(len(rows), width)
        out[rows] = idx if finish is None else finish(idx, rows)
    return out


def _drop_self(idx: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Rows of k+1 tree neighbours of the points ``rows`` without the point
    itself (k columns)."""
    m, width = idx.shape
    is_self = idx == rows[:, None]
    # With duplicates the point itself may fall outside the k+1 returned; then
    # the farthest entry is the one to drop.
    is_self[~is_self.any(axis=1), -1] = True
    keep = np.ones_like(is_self)
    keep[np.arange(m), is_self.argmax(axis=1)] = False
    return idx[keep].reshape(m, width - 1)


def tree_order(tree: cKDTree, query: np.ndarray) -> Optional[np.ndarray]:
    """The tree's own order of its points when ``query`` is the very array
    the tree holds (the detector's case: cKDTree keeps a float64 C-ordered
    array as it is), else None (the given order). A LazyTree not yet built
    is not built for this: the given order then."""
    if isinstance(tree, LazyTree) and not tree.built:
        return None
    if query is tree.data:
        return tree.indices
    return None


def kd_tree(points: np.ndarray) -> cKDTree:
    """scipy's cKDTree of ``points`` (N, 3). scipy.spatial is imported here,
    at the first tree, not with the detector: on a cloud that is not exact
    the cells answer every query and no tree is built (none on the 100k
    bench clouds), and the import was 0.12 s of a command line's start."""
    from scipy.spatial import cKDTree
    return cKDTree(points)


class LazyTree:
    """The kd-tree of ``points``, built by ``build(points)`` on first use.

    On a cloud that is not exact the cells (core/detect/cell_grid.py)
    usually answer every query, and the tree is then never built. ``build``
    is the detector's polling call (Progress.call), so that a cancel is
    heard while a large tree is built.
    """

    def __init__(self, points: np.ndarray, build: Optional[Callable] = None):
        self._points, self._build, self._tree = points, build or kd_tree, None

    @property
    def built(self) -> bool:
        return self._tree is not None

    @property
    def tree(self) -> cKDTree:
        """The tree itself, built now if it was not."""
        if self._tree is None:
            self._tree = self._build(self._points)
        return self._tree

    def __getattr__(self, name):
        # Only for what the instance lacks: the tree's own attributes.
        return getattr(self.tree, name)


def as_tree(tree) -> cKDTree:
    """The kd-tree itself, a LazyTree's built now: before a whole cloud's
    query, so that tree_order sees it."""
    return tree.tree if isinstance(tree, LazyTree) else tree


def _rows_of(tree, points: np.ndarray, rows: np.ndarray, k: int,
             tick: Optional[Callable[[float], None]], workers: Optional[int]) -> np.ndarray:
    """(M, k) the tree's k nearest other points of the points ``rows`` (M,),
    nearest first, the point itself dropped as :func:`_drop_self` does: the
    rows the cells leave, and the noise sample's rows."""
    return _chunked_query(tree, points[rows], k + 1, k + 1, tick,
                          finish=lambda idx, at: _drop_self(idx, rows[at]), out_width=k,
                          workers=workers)


def nearest_neighbours(points: np.ndarray, k: int, tree: cKDTree | None = None,
                       tick: Optional[Callable[[float], None]] = None,
                       workers: Optional[int] = None,
                       reach: Optional[tuple[int, float]] = None) -> np.ndarray:
    """(N, k) int64 indices of each point's k nearest other points, nearest first.

    The point itself is never among its neighbours, even where duplicates make
    the tree return a copy first. ``tick`` is called with the fraction done.
    reach: (m, r), the typical distance r from a point to its m-th nearest,
    where known: the rows then come from the cells (core/detect/cell_grid.py),
    the same rows, with the tree asked only for those the cells cannot
    certify.
    """
    tree = LazyTree(points) if tree is None else tree

    def from_tree(rows):
        return _rows_of(tree, points, rows, k, tick, workers)

    if reach is not None:
        near = grid_rows(points, k + 1, cell_size(reach[1], reach[0], k + 1), from_tree, tick,
                         workers, itself=False)
        if near is not None:
            return near
    tree = as_tree(tree)
    return _chunked_query(tree, points, k + 1, k + 1, tick, finish=_drop_self, out_width=k,
                          workers=workers, order=tree_order(tree, points))


def neighbours_of(points: np.ndarray, which: np.ndarray, k: int, tree: cKDTree,
                  workers: Optional[int] = None, cells: bool = False,
                  tick: Optional[Callable[[float], None]] = None) -> np.ndarray:
    """(M, k) the rows of :func:`nearest_neighbours` for the points ``which``
    (M,) alone, from one query: the same rows, since a point's neighbours do
    not depend on the points queried with it. For a sample (core/detect/noise.py).
    cells: from cells sized by the bounding box (cell_grid.first_size), the
    tree asked only for the rows they cannot certify. tick: called while
    the kernels load (a process's first query waits for them)."""
    def from_tree(rows):
        return _rows_of(tree, points, rows, k, tick, workers)

    if cells:
        near = grid_rows(points, k + 1, None, from_tree, tick, workers, itself=False,
                         which=which)
        if near is not None:
            return near
    return from_tree(which)


def nearest_with_wide(points: np.ndarray, k: int, wide: int, tree: cKDTree,
                      tick: Optional[Callable[[float], None]] = None,
                      workers: Optional[int] = None,
                      reach: Optional[tuple[int, float]] = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`nearest_neighbours` (N, k) int64, and (N, wide + 1) int32 rows of
    each point's ``wide`` nearest, itself first) from one query of the wider
    rows: for a cloud that needs both (the fold test's rows, core/detect/folds.py),
    one query instead of two. The first k + 1 of the wider rows are the
    narrower query's where no two neighbours lie at the same distance, which
    is so on any noisy cloud (the detector asks for these on noisy clouds only).
    reach: as :func:`nearest_neighbours` takes it."""
    if reach is not None:
        def from_tree(rows):
            return _chunked_query(tree, points[rows], wide + 1, wide + 1, tick, workers=workers,
                                  dtype=np.int32)

        wider = grid_rows(points, wide + 1, cell_size(reach[1], reach[0], wide + 1), from_tree,
                          tick, workers, dtype=np.int32)
        if wider is not None:
            # Each row has the point itself first (the cells certify that,
            # and the tree's rows of distinct points agree), so the narrow
            # rows are the next k columns; _drop_self only for any that don't.
            near = wider[:, 1:k + 1].astype(np.int64)
            odd = np.flatnonzero(wider[:, 0] != np.arange(len(points)))
            if odd.size:
                near[odd] = _drop_self(wider[odd, :k + 1].astype(np.int64), odd)
            return near, wider
    near = np.empty((len(points), k), dtype=np.int64)
    tree = as_tree(tree)

    def keep_nearest(idx, rows):
        # Each chunk's narrow rows while it is at hand, not in a second pass.
        near[rows] = _drop_self(idx[:, :k + 1], rows)
        return idx

    wider = _chunked_query(tree, points, wide + 1, wide + 1, tick, finish=keep_nearest,
                           workers=workers, order=tree_order(tree, points), dtype=np.int32)
    return near, wider


def strided_neighbours(tree: cKDTree, query: np.ndarray, query_index: np.ndarray,
                       k: int, stride: int,
                       tick: Optional[Callable[[float], None]] = None,
                       workers: Optional[int] = None) -> np.ndarray:
    """(M, k) every ``stride``-th of the k·stride nearest neighbours of the
    points ``query`` (whose own indices are ``query_index``), nearest first.

    A neighbourhood of the same size k spread over a larger disc: its
    triangles are about √stride times longer, so position noise tilts their
    normals that much less (see core/detect/noise.py). stride 1 is the plain kNN.
    """
    ranks = [1 + stride * j for j in range(1, k + 1)]      # rank 1 is the point itself
    tree = as_tree(tree)
    idx = _chunked_query(tree, query, ranks, k, tick, workers=workers,
                         order=tree_order(tree, query))
    # With duplicates the point itself can sit at a later rank; any later
    # entry then stands in for it (a copy or a near point, harmless either way).
    is_self = idx == query_index[:, None]
    if is_self.any():
        rows, cols = np.nonzero(is_self)
        idx[rows, cols] = idx[rows, np.where(cols + 1 < k, cols + 1, cols - 1)]
    return idx


def local_spacing(points: np.ndarray, neighbours: np.ndarray, ring: int = 12,
                  around: int = 8, tick: Optional[Callable[[float], None]] = None) -> np.ndarray:
    """(N,) the local sample spacing: the side of the square of surface that
    one sample stands for, sqrt(π r² / ring), with r the distance to the
    ``ring``-th nearest neighbour; the median of that over a point and its
    ``around`` nearest neighbours. A grid of step h gives about h, and so does
    a random sampling of the same density (whose nearest-neighbour distance
    is only half of that). Same unit as ``points``.
    """
    n = len(points)
    ring = min(ring, neighbours.shape[1])
    around = min(around, neighbours.shape[1])
    per_point = np.empty(n)
    out = np.empty(n)
    for start in range(0, n, QUERY_CHUNK):  # two passes: the medians need every per_point
        if tick is not None:
            tick(0.5 * start / n)
        stop = min(start + QUERY_CHUNK, n)
        r = np.linalg.norm(points[neighbours[start:stop, ring - 1]] - points[start:stop], axis=1)
        per_point[start:stop] = r * np.sqrt(np.pi / ring)
    for start in range(0, n, QUERY_CHUNK):
        if tick is not None:
            tick(0.5 + 0.5 * start / n)
        stop = min(start + QUERY_CHUNK, n)
        values = np.concatenate([per_point[start:stop, None],
                                 per_point[neighbours[start:stop, :around]]], axis=1)
        out[start:stop] = np.median(values, axis=1)
    return out


def typical_spacing(points: np.ndarray, ring: int = 12, sample: int = 20000,
                    workers: Optional[int] = None) -> float:
    """The cloud's median sample spacing (as in :func:`local_spacing`), in
    the unit of ``points``, from at most ``sample`` evenly strided points.
    0.0 for fewer than ``ring + 1`` points. Used to size display and lines.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) <= ring:
        return 0.0
    probe = p[:: max(1, len(p) // sample)]
    d, _ = kd_tree(p).query(probe, k=ring + 1, workers=worker_count(workers))
    return float(np.median(d[:, ring]) * np.sqrt(np.pi / ring))
