"""Each point's first-pass feature test (§3) over a range of σ, exactly: the
σ values at which its answer changes, for live tuning (core/detect/tuning.py).

With the points' Gauss maps and k fixed, σ enters the test in two places
only (core/detect/classify.py):

- the clustering, cut at σ (§3, eq. 4). Average linkage is reducible, so
  the clusters at any cut are those of the dendrogram's merges up to it
  (numba_kernels.cluster_merges gives them, lowest first);
- the faces' separation: an edge needs two faces whose directions differ by
  more than ``edge_min_angle_factor``·σ.

So a point's answer can change only at the height of a merge that changes
the clusters the analysis counts (a merge among clusters too small to count
changes nothing), or where σ passes one of its faces' separations divided
by that factor. Each point is tested at its range's start and again at each
such event, in order, all points at once, one event each per round. The
result is exactly a run's test at any σ of the range (tests check it at
every σ of a grid and between).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..progress import Progress
from ..threads import for_each_block
from . import kernels
from .analysis import counted_sizes
from .classify import Classification, _analyse, block_size, separation_columns
from .clustering import cluster_sizes
from .gauss_map import line_distances, triangle_lines
from .parameters import Parameters

#: Points per call of the compiled dendrogram between two ticks.
COMPILED_ROWS = 32
#: Past a separation's event, σ is this much above it in ratio, so that the
#: faces' test, a strict comparison, sees the far side.
PAST = 1e-12


@dataclass
class Flips:
    """The first pass of points ``which`` (M,) from σ = low to high.

    start (M,) bool: the answer at low; point (T,) int and at (T,) float:
    the tested point (index into which) and the σ where its answer flips,
    for σ >= at, sorted by point and then σ; kind (M,) int8 and angle (M,)
    float32: each point's kind and dihedral angle at the tested σ nearest
    ``centre`` where it is a feature (0 and 180 where it never is);
    central: a classify_points Classification of the points at σ = centre
    itself (``flat`` unset), the same as that test would give."""
    start: np.ndarray
    point: np.ndarray
    at: np.ndarray
    kind: np.ndarray
    angle: np.ndarray
    central: Classification


def first_pass_flips(points: np.ndarray, neighbours: np.ndarray, spacing: np.ndarray,
                     which: np.ndarray, k: int, low: float, high: float, centre: float,
                     params: Parameters, progress: Progress,
                     workers: int | None = None) -> Flips:
    """The test of classify.classify_points (without the flatness test) of
    the points ``which`` at every σ in [low, high], as :class:`Flips`."""
    m = len(which)
    start = np.zeros(m, dtype=bool)
    kind = np.zeros(m, dtype=np.int8)
    angle = np.full(m, 180.0, dtype=np.float32)
    central = Classification(np.zeros(m, dtype=bool), np.zeros(m, dtype=np.int8),
                             np.full(m, 180.0, dtype=np.float32), np.zeros(m, dtype=bool))
    found: list = []
    step = block_size(k)
    blocks = [(a, min(a + step, m)) for a in range(0, m, step)]

    def run(block):
        progress.tick(block[0] / max(m, 1))
        found.append(_block_flips(points, neighbours, spacing, which, block, k, low, high,
                                  centre, params, progress, start, kind, angle, central))

    for_each_block(run, blocks, workers)
    rows = np.concatenate([f[0] for f in found]) if found else np.zeros(0, dtype=np.int64)
    at = np.concatenate([f[1] for f in found]) if found else np.zeros(0)
    order = np.lexsort((at, rows))
    return Flips(start, rows[order], at[order], kind, angle, central)


def _dendrograms(lines, valid, low, centre, high, progress):
    """(base, mid, mx, my, mh, count, first) as numba_kernels.cluster_merges
    gives them; without the compiled kernels, scipy's average linkage of
    each point in turn (the numpy fallback: slower, the same merges)."""
    B, n = valid.shape
    base = np.empty((B, n), dtype=np.int64)
    mid = np.empty((B, n), dtype=np.int64)
    mx = np.zeros((B, n), dtype=np.int64)
    my = np.zeros((B, n), dtype=np.int64)
    mh = np.full((B, n), np.inf)
    count = np.zeros(B, dtype=np.int64)
    first = np.zeros(B, dtype=np.int64)
    compiled = kernels.load(progress.tick)
    if compiled is not None:
        for a in range(0, B, COMPILED_ROWS):
            progress.tick()
            r = slice(a, min(a + COMPILED_ROWS, B))
            compiled.cluster_merges(np.ascontiguousarray(lines[r]), np.ascontiguousarray(valid[r]),
                                    float(low), float(centre), float(high), base[r], mid[r],
                                    mx[r], my[r], mh[r], count[r], first[r])
        return base, mid, mx, my, mh, count, first
    from scipy.cluster.hierarchy import linkage  # this numpy path alone needs it

    dist = line_distances(lines, valid)
    for b in range(B):
        progress.tick()
        idx = np.flatnonzero(valid[b])
        base[b] = -1
        base[b, idx] = idx
        mid[b] = base[b]
        if len(idx) < 2:
            continue
        d = dist[b][np.ix_(idx, idx)]
        Z = linkage(d[np.triu_indices(len(idx), 1)], "average")
        smallest = np.concatenate([idx, np.zeros(len(idx) - 1, dtype=np.int64)])
        j = 0
        for c, (x, y, h, _) in enumerate(Z):
            x, y = int(x), int(y)
            smallest[len(idx) + c] = min(smallest[x], smallest[y])
            if h > high:
                break
            a_, b_ = sorted((smallest[x], smallest[y]))
            mx[b, j], my[b, j], mh[b, j] = a_, b_, h
            j += 1
        count[b] = j
        first[b] = int(np.searchsorted(mh[b, :j], low, side="right"))
        for q in range(j):
            if mh[b, q] <= low:
                base[b] = np.where(base[b] == my[b, q], mx[b, q], base[b])
            if mh[b, q] <= centre:
                mid[b] = np.where(mid[b] == my[b, q], mx[b, q], mid[b])
    return base, mid, mx, my, mh, count, first


def _counted_labels(labels: np.ndarray, valid: np.ndarray, params: Parameters) -> np.ndarray:
    """(B, n) each line's label where its cluster counts
    (analysis.significant_clusters' rule), -1 elsewhere: the clusters that
    the analysis reads."""
    sizes = cluster_sizes(np.maximum(labels, 0), valid)
    counted = counted_sizes(sizes, valid, params.min_cluster_share, params.min_cluster_relative)
    ok = valid & np.take_along_axis(counted, np.maximum(labels, 0), axis=1)
    return np.where(ok, labels, -1)


def _block_flips(points, neighbours, spacing, which, block, k, low, high, centre,
                 params: Parameters, progress: Progress, start, kind, angle, central):
    """first_pass_flips on which[a:b]: writes start, kind, angle and
    central there and returns the flips (rows into which, σ)."""
    a, b = block
    centres = which[a:b]
    nbr = neighbours[centres, :k]
    lines, valid = triangle_lines(points, centres, nbr, k, params.min_triangle_sine)
    B = len(centres)
    labels, mid, mx, my, mh, count, ptr = _dendrograms(lines, valid, low, centre, high,
                                                       progress)
    scratch = Classification(np.zeros(B, dtype=bool), np.zeros(B, dtype=np.int8),
                             np.full(B, 180.0, dtype=np.float32), np.zeros(B, dtype=bool))
    columns = separation_columns(params)
    separations = np.full((B, columns), np.nan)
    rows = np.arange(B)

    def test(redo, sigma, clusters):
        scratch.is_feature[redo] = False
        scratch.kind[redo] = 0
        scratch.angle[redo] = 180.0
        seps = np.full((len(redo), columns), np.nan)
        _analyse(points, spacing, nbr[redo], centres[redo], lines[redo], valid[redo],
                 clusters[redo], redo, k, sigma, params, scratch, progress, separations=seps)
        separations[redo] = seps

    test(rows, np.full(B, float(low)), labels)
    state = scratch.is_feature.copy()
    start[a:b] = state
    best = np.where(state, abs(np.log(low / centre)), np.inf)
    kind[a:b] = np.where(state, scratch.kind, 0)
    angle[a:b] = np.where(state, scratch.angle, 180.0)
    counted = _counted_labels(labels, valid, params)
    cur = np.full(B, float(low))
    flip_rows, flip_at = [], []
    factor = params.edge_min_angle_factor
    while True:
        progress.tick()
        merge = np.where(ptr < count, mh[rows, np.minimum(ptr, mh.shape[1] - 1)], np.inf)
        merge[merge > high] = np.inf
        crossing = separations / factor
        with np.errstate(invalid="ignore"):
            crossing = np.where(crossing > cur[:, None], crossing, np.inf).min(axis=1)
        crossing[crossing >= high] = np.inf
        nxt = np.minimum(merge, crossing)
        live = np.flatnonzero(np.isfinite(nxt))
        if not live.size:
            break
        by_merge = merge[live] <= crossing[live]
        merging = live[by_merge]
        redo = live[~by_merge]
        if merging.size:
            x = mx[merging, ptr[merging]]
            y = my[merging, ptr[merging]]
            lab = labels[merging]
            labels[merging] = np.where(lab == y[:, None], x[:, None], lab)
            ptr[merging] += 1
            now = _counted_labels(labels[merging], valid[merging], params)
            changed = (now != counted[merging]).any(axis=1)
            counted[merging] = now
            redo = np.concatenate([merging[changed], redo])
        cur[live] = nxt[live]
        if not redo.size:
            continue
        sigma = cur[redo] * np.where(np.isin(redo, merging), 1.0, 1.0 + PAST)
        test(redo, sigma, labels)
        now = scratch.is_feature[redo]
        flipped = redo[now != state[redo]]
        state[redo] = now
        flip_rows.append(flipped)
        flip_at.append(cur[flipped])
        # Kind and angle from the tested σ nearest the centre.
        near = abs(np.log(cur[redo] / centre))
        take = redo[now & (near < best[redo])]
        best[take] = abs(np.log(cur[take] / centre))
        kind[a + take] = scratch.kind[take]
        angle[a + take] = scratch.angle[take]
    # The test at the centre itself, for the points that are features there
    # (the flips say which; the others are none at the centre either).
    flipped = np.concatenate(flip_rows) if flip_rows else np.zeros(0, dtype=np.int64)
    flipped_at = np.concatenate(flip_at) if flip_at else np.zeros(0)
    passed = np.bincount(flipped[flipped_at <= centre], minlength=B)
    there = np.flatnonzero(start[a:b] ^ (passed % 2 == 1))
    if there.size:
        test(there, float(centre), mid)
        for name in ("is_feature", "kind", "angle"):
            getattr(central, name)[a + there] = getattr(scratch, name)[there]
    return flipped + a, flipped_at
