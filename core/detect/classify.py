"""One feature test of a set of points at one (k, σ): the Gauss map (§3.3),
its clustering (§3, eq. 3–4) and the cluster analysis (§3, Analysis), in
blocks of points so that memory stays bounded whatever the cloud's size.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..progress import Progress
from ..threads import for_each_block, worker_count
from . import kernels
from .analysis import (
    KIND_CORNER,
    KIND_EDGE,
    KIND_NONE,
    dihedral_angles,
    distinct_face_mask,
    distinct_faces,
    edge_distance,
    face_members_ok,
    face_normals,
    face_one_sided,
    face_planes,
    face_votes,
    line_angle,
    significant_clusters,
)
from .clustering import cluster_lines
from .flatness import flat_lines, flat_points
from .gauss_map import compiled_triangle_lines, pair_indices, triangle_lines
from .parameters import Parameters

#: A point whose Gauss map holds one face only is tested for a second face
#: among its neighbours further than this many local spacings from the first
#: face's plane, plus ``noise_factor`` times the RMS height of the first
#: face's own neighbours above it, so that noise does not make a second face
#: (:func:`_one_face_split`; the compiled kernel takes it as its
#: ``one_face_residual``). Our addition, for irregular samples, where a
#: sample beside an edge sees the other face's lines smeared into no cluster.
#: The margin only has to clear float rounding on an exact cloud (where the
#: RMS is 0): from 1e-6 to 0.3 spacings the fold scores move by 0.0004 at
#: most (docs/results.md, Tolerances that the data cannot choose), so it
#: is no parameter (it was one, one_face_residual, until
#: issue 17's fifteenth round). 0 turns the test off, which only the tests
#: do, to measure what it adds.
ONE_FACE_MARGIN = 0.05

#: Bytes one block's Gauss-map lines may take (B·n·3·8 for n lines a point):
#: about 1,400 points at k = 20. Large enough that the clustering finds many
#: components of each size to cluster in one go, small enough that a block's
#: steps between progress ticks stay well under the 0.2 s cancel promise.
BLOCK_BYTES = 6 * 2 ** 20
#: The fewest points a block is cut down to so that every thread gets work
#: (block_size): below a few dozen points, a block's numpy passes (its lines,
#: and the whole analysis where numba is missing) cost more per point than a
#: second core gives back.
MIN_SHARED_BLOCK = 48


@dataclass
class Classification:
    """Per tested point: feature or not, kind (0/1/2), dihedral angle (°), and
    whether it passed the flatness test (only set when that test ran).
    deferred: with the mean's flatness test, the points that the median's
    passes and the mean's does not: neither flat nor clustered at this
    level (the detector tests them at the smallest k); None without it."""
    is_feature: np.ndarray
    kind: np.ndarray
    angle: np.ndarray
    flat: np.ndarray
    deferred: np.ndarray | None = None


def block_size(k: int, m: int | None = None, workers: int | None = None) -> int:
    """Points per block of a test at k: as many as BLOCK_BYTES of lines
    hold, and, given m points and ``workers`` threads, few enough that each
    thread gets about two blocks. The refinement tests a few hundred points
    at a time; in one block they would run on one core."""
    n = max(k * (k - 1) // 2, 1)
    step = max(16, BLOCK_BYTES // (24 * n))
    threads = worker_count(workers)
    if m is not None and threads > 1:
        step = min(step, max(MIN_SHARED_BLOCK, -(-m // (2 * threads))))
    return step


def clustered_lines(k: int, budget: int | None) -> np.ndarray | None:
    """(k(k−1)/2,) bool, the lines of a neighbourhood of k that the
    clustering takes when it may take at most ``budget`` of them, or None
    for all: a fixed random choice per k (the same pairs of neighbours for
    every point), so a larger scale of the vote (core/detect/scale_vote.py)
    clusters as many lines as the smallest does. The flatness test still
    reads all of them."""
    n = k * (k - 1) // 2
    if budget is None or n <= budget:
        return None
    return _kept_lines(k, budget)


@lru_cache(maxsize=64)
def _kept_lines(k: int, budget: int) -> np.ndarray:
    n = k * (k - 1) // 2
    keep = np.zeros(n, dtype=bool)
    keep[np.random.default_rng(k).choice(n, size=budget, replace=False)] = True
    keep.flags.writeable = False
    return keep


def classify_points(points: np.ndarray, neighbours: np.ndarray, spacing: np.ndarray,
                which: np.ndarray, k: int, sigma: float, params: Parameters,
                progress: Progress, flatness: float | None = None,
                workers: int | None = None, flat_only: bool = False,
                mean_flatness: bool = False,
                line_budget: int | None = None) -> Classification:
    """Test the points ``which`` (M,) at neighbourhood size k and sensitivity σ.

    points (N, 3) float64 in the normalised frame; neighbours (N, >= k);
    spacing (N,) the local sample spacing. With ``flatness`` (a threshold in
    radians) the flatness test runs first, and flat points are no feature
    without being clustered (the first pass of §3 and §4.3); with
    ``flat_only`` too, the test stops there and sets ``flat`` only (the
    live-tuning sweep tests the others, core/detect/sigma_sweep.py);
    ``mean_flatness`` a point must pass the test by the lines' mean angle
    too; one that passes by their median only is deferred, neither flat nor
    clustered (core/detect/flatness.py says why). workers: threads
    (core/threads.worker_count); the blocks write their own slices, so the
    result does not depend on it. line_budget: the most lines a point's
    clustering takes (:func:`clustered_lines`), None for all.
    """
    m = len(which)
    feat = np.zeros(m, dtype=bool)
    kind = np.zeros(m, dtype=np.int8)
    angle = np.full(m, 180.0, dtype=np.float32)
    flat = np.zeros(m, dtype=bool)
    deferred = np.zeros(m, dtype=bool) if flatness is not None and mean_flatness else None
    out = Classification(feat, kind, angle, flat, deferred)
    step = block_size(k, m, workers)
    blocks = [(start, min(start + step, m)) for start in range(0, m, step)]

    keep = clustered_lines(k, line_budget)

    def run(block):
        progress.tick(block[0] / max(m, 1))
        _classify_block(points, neighbours, spacing, which, block, k, sigma, params, progress,
                        flatness, out, flat_only, mean_flatness, keep)

    for_each_block(run, blocks, workers)
    kind[~feat] = KIND_NONE
    return out


def _store_flat(result: Classification, sel: slice, by_median: np.ndarray,
                by_mean: np.ndarray | None) -> None:
    """The flatness test's answer for the block ``sel``: flat by the median
    (and by the mean, when it ran); flat by the median alone is deferred."""
    if by_mean is None:
        result.flat[sel] = by_median
        return
    result.flat[sel] = by_mean
    result.deferred[sel] = by_median & ~by_mean


def _classify_block(points, neighbours, spacing, which, block, k, sigma, params, progress,
                    flatness, result: Classification, flat_only: bool = False,
                    mean_flatness: bool = False, keep: np.ndarray | None = None) -> None:
    """classify_points on which[start:stop], written into result's arrays;
    keep: the lines the clustering takes (:func:`clustered_lines`)."""
    start, stop = block
    sel = slice(start, stop)
    centres = which[sel]
    nbr = neighbours[centres, :k]
    todo = np.arange(len(centres))
    compiled = kernels.load(progress.tick)
    if compiled is not None:
        if flatness is not None:
            # Compiled, the flatness test needs no line arrays: they are
            # built below for the few points that are not flat.
            level_flat, by_mean = flat_points(compiled, points, centres, nbr, k,
                                              params.min_triangle_sine, flatness, mean_flatness)
            _store_flat(result, sel, level_flat, by_mean)
            todo = np.flatnonzero(~level_flat)
            if not todo.size or flat_only:
                return
            nbr, centres = nbr[todo], centres[todo]
        lines, valid = compiled_triangle_lines(compiled, points, centres, nbr, k,
                                               params.min_triangle_sine)
    else:
        lines, valid = triangle_lines(points, centres, nbr, k, params.min_triangle_sine)
        if flatness is not None:
            level_flat, by_mean = flat_lines(lines, valid, flatness, mean_flatness)
            _store_flat(result, sel, level_flat, by_mean)
            todo = np.flatnonzero(~level_flat)
            if not todo.size or flat_only:
                return
            lines, valid, nbr, centres = lines[todo], valid[todo], nbr[todo], centres[todo]
    pairs = None
    if keep is not None:
        # The same lines in the same order, fewer of them: what the
        # clustering and the analysis pay for is the lines they get.
        lines, valid = lines[:, keep], valid[:, keep]
        I, J = pair_indices(k)
        pairs = I[keep], J[keep]
    labels = cluster_lines(lines, valid, sigma, tick=progress.tick)
    out = np.arange(sel.start, sel.stop)[todo]
    _analyse(points, spacing, nbr, centres, lines, valid, labels, out, k, sigma, params, result,
             progress, pairs=pairs)


def _analyse(points, spacing, nbr, centres, lines, valid, labels, out, k, sigma,
             params: Parameters, result: Classification, progress: Progress,
             separations: np.ndarray | None = None, pairs=None) -> None:
    """The cluster analysis (§3, Analysis) of B tested points from their
    clusters: nbr (B, k) and centres (B,) as tested, lines and valid (B, n)
    their Gauss maps, labels (B, n) the clusters at σ (a float, or (B,) one
    per point); writes the features into result's arrays at ``out`` (B,).
    pairs: (I, J), each (n,), the neighbours of each line's triangle, where
    the lines are not all of gauss_map.pair_indices(k) (clustered_lines).

    separations (B, separation_columns(params)), when given, gets each point's angles
    between its candidate faces' directions (radians, NaN for none): the
    only values that σ is compared with once the clusters are fixed
    (``edge_min_angle_factor``·σ and ``corner_min_angle_factor``·σ)."""
    feat, kind, angle = result.is_feature, result.kind, result.angle
    compiled = kernels.load(progress.tick)
    if compiled is not None and len(centres):
        _analyse_compiled(compiled, points, spacing, nbr, centres, lines, valid, labels, out, k,
                          sigma, params, result, separations, pairs)
        return
    # One cluster more than the maximum is kept, since the face test below
    # may still drop one.
    count, top, top_ok = significant_clusters(labels, valid, params.min_cluster_share,
                                              params.max_clusters + 1,
                                              params.min_cluster_relative)
    if ONE_FACE_MARGIN > 0:
        one = np.flatnonzero(count == 1)
        if one.size:
            progress.tick()
            split = _one_face_split(points, nbr[one], centres[one], spacing, labels[one],
                                    valid[one], top[one], top_ok[one], out[one], k,
                                    _rows(sigma, one), params, result, progress, pairs)
            if separations is not None:
                separations[one, 0] = split
    h = np.flatnonzero((count >= 2) & (count <= params.max_clusters + 1))
    if not h.size:
        return
    # The face tests below are whole-block numpy passes, each long on a
    # block of noisy candidates: a tick between them keeps the cancel
    # promise.
    progress.tick()
    offsets = points[nbr[h]] - points[centres[h]][:, None, :]
    votes = face_votes(labels[h], valid[h], top[h], top_ok[h], k, pairs)
    faces = top_ok[h] & face_members_ok(votes, 2)
    normals = face_normals(lines[h], valid[h], labels[h], top[h])
    if separations is not None:
        separations[h] = _pair_angles(normals)
    progress.tick()
    planes = face_planes(offsets, votes, faces, 2)
    faces, hit = _face_tests(offsets, votes, faces, normals, planes, spacing[centres[h]], params,
                             progress)
    n_faces = count[h] - (top_ok[h] & ~faces).sum(axis=1)
    hit &= (n_faces >= 2) & (n_faces <= params.max_clusters)
    edge_faces, hit = _edge_faces(normals, faces, hit, _rows(sigma, h), params)
    progress.tick()
    if hit.any():
        g, found = _creases(offsets, normals, edge_faces, votes, hit, params)
        feat[out[h[g]]] = True
        angle[out[h[g]]] = found
        distinct = distinct_faces(normals[g], faces[g],
                                  params.corner_min_angle_factor * _rows(sigma, h[g]))
        kind[out[h[g]]] = np.where(distinct >= 3, KIND_CORNER, KIND_EDGE)


def _analyse_compiled(compiled, points, spacing, nbr, centres, lines, valid, labels, out, k,
                      sigma, params: Parameters, result: Classification,
                      separations: np.ndarray | None, pairs=None) -> None:
    """_analyse by the compiled kernel (core/detect/numba_analysis.py): the
    same features, kinds and angles, one point at a time."""
    I, J = pair_indices(k) if pairs is None else pairs
    B = len(centres)
    with_separations = separations is not None
    compiled.analyse_points(
        np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(spacing, dtype=np.float64),
        np.ascontiguousarray(nbr[:, :k], dtype=np.int64), np.ascontiguousarray(centres, dtype=np.int64),
        np.ascontiguousarray(lines, dtype=np.float64), np.ascontiguousarray(valid),
        np.ascontiguousarray(labels, dtype=np.int64),
        kernels.writable(np.broadcast_to(np.asarray(sigma, dtype=np.float64), (B,))),
        np.asarray(I, dtype=np.int64), np.asarray(J, dtype=np.int64),
        float(params.min_cluster_share),
        int(params.max_clusters), float(params.min_cluster_relative),
        float(ONE_FACE_MARGIN), float(params.noise_factor), float(params.max_face_mix),
        float(params.max_edge_distance), float(params.edge_min_angle_factor),
        float(params.corner_min_angle_factor), float(params.max_dihedral_deg),
        np.ascontiguousarray(out, dtype=np.int64), result.is_feature, result.kind, result.angle,
        separations if with_separations else np.empty((1, 1)), with_separations)


def _rows(sigma, which):
    """σ of the points ``which``: the scalar itself, or its rows."""
    return sigma if np.ndim(sigma) == 0 else sigma[which]


def separation_columns(params: Parameters) -> int:
    """The columns of the separations that _analyse reports: the pairs of
    the max_clusters + 1 candidate faces it keeps (10 at the default 4)."""
    m = params.max_clusters + 1
    return m * (m - 1) // 2


def _pair_angles(normals: np.ndarray) -> np.ndarray:
    """(B, m(m-1)/2) the angles (radians) between each pair of the B points'
    m face directions (B, m, 3), in analysis.distinct_face_mask's order."""
    m = normals.shape[1]
    return np.stack([line_angle(normals[:, a], normals[:, b])
                     for b in range(1, m) for a in range(b)], axis=1)


def _face_tests(offsets, votes, faces, normals, planes, h, params: Parameters, progress):
    """The tests a point's faces pass to make it a feature, shared by the
    Gauss-map faces and the one-face split: (faces, hit).

    offsets (B, k, 3), votes (B, k, m) and faces (B, m) as for
    analysis.face_one_sided; normals (B, m, 3) the faces' directions;
    planes: analysis.face_planes of those faces (a face's plane does not
    depend on the others, so it may be fitted before the one-sided test);
    h (B,) the points' local spacings. Returns the faces left after the
    one-sided test, and whether the point lies within ``max_edge_distance``
    spacings of the line where two of them meet.
    """
    faces = faces & face_one_sided(offsets, votes, normals, faces, 2, params.max_face_mix)
    # On the feature, not beside it: p must lie near the line where two of
    # its faces meet.
    progress.tick()
    member, normal, offset, usable = planes
    usable = usable & faces
    hit = edge_distance(normal, offset, usable) <= params.max_edge_distance * h
    return faces, hit


def _edge_faces(normals, faces, hit, sigma, params: Parameters):
    """(edge_faces, hit): two faces whose lines are only about σ apart are
    one surface that the clustering split (a plane's lines smeared by a
    sample beside an edge), so an edge needs two faces further apart than
    ``edge_min_angle_factor``·σ (analysis.distinct_face_mask)."""
    edge_faces = distinct_face_mask(normals, faces, params.edge_min_angle_factor * sigma)
    return edge_faces, hit & (edge_faces.sum(axis=1) >= 2)


def _creases(offsets, normals, edge_faces, votes, hit, params: Parameters):
    """(g, angle): of the points ``hit``, the indices whose faces meet at a
    dihedral angle below ``max_dihedral_deg`` and those angles. Faces
    meeting at nearly 180° are one surface turning gently (the rim of a
    large fillet), not a crease."""
    g = np.flatnonzero(hit)
    found = dihedral_angles(offsets[g], normals[g], edge_faces[g], votes[g])
    sharp = found < params.max_dihedral_deg
    return g[sharp], found[sharp]


def _one_face_split(points, nbr, centres, spacing, labels, valid, top, top_ok, out, k, sigma,
                    params: Parameters, result: Classification, progress: Progress,
                    pairs=None) -> np.ndarray:
    """The points whose Gauss map holds one face only, tested for a second
    face among the neighbours off that face's plane. Our addition, for
    irregular samples (ONE_FACE_MARGIN).

    A sample a fraction of a spacing beside an edge sees its own face as one
    tight cluster, but the triangles it spans with the other face's samples
    are tilted by its offset from that face's plane, so their lines smear and
    no second cluster forms (many of the samples beside an edge of a box
    sampled uniformly at random: docs/results.md, one_face_residual). Here
    the neighbours further from the plane of the one face than ONE_FACE_MARGIN local spacings
    plus ``noise_factor`` times the RMS height of the face's own
    neighbours above it are taken as a second face, and the point is an edge
    when the two faces pass the same tests as Gauss-map faces: at least
    three neighbours each, each with the other on one side, their line
    within ``max_edge_distance`` of the point, normals more than
    ``edge_min_angle_factor``·σ apart, and a dihedral angle below
    ``max_dihedral_deg``. Writes into ``result`` at ``out``; returns (B,)
    the angle between the two faces' normals (radians), which σ is tested
    against.
    """
    offsets = points[nbr] - points[centres][:, None, :]                     # (B, k, 3)
    votes = face_votes(labels, valid, top[:, :1], top_ok[:, :1], k, pairs)
    member, normal, offset, usable = face_planes(offsets, votes, top_ok[:, :1], 2)
    h = spacing[centres]
    height = np.abs(np.einsum("bkd,bd->bk", offsets, normal[:, 0]) - offset[:, :1])
    # The face's own scatter about its plane: 0 on an exact cloud, the
    # noise's height on a noisy one.
    own = member[:, :, 0]
    rms = np.sqrt((np.where(own, height, 0.0) ** 2).sum(axis=1) / np.maximum(own.sum(axis=1), 1))
    off_plane = height > (ONE_FACE_MARGIN * h + params.noise_factor * rms)[:, None]
    # Votes as face_votes gives them: 2 marks a member of a face.
    two = 2.0 * np.stack([~off_plane, off_plane], axis=2)                   # (B, k, 2)
    faces = np.repeat(usable, 2, axis=1) & face_members_ok(two, 2)
    planes = face_planes(offsets, two, faces, 2)
    _, normal, _, usable = planes
    # The faces' directions are their fitted planes' normals: a point with
    # one cluster has no second cluster of lines to take one from.
    faces, hit = _face_tests(offsets, two, usable, normal, planes, h, params, progress)
    edge_faces, hit = _edge_faces(normal, faces, hit & faces.all(axis=1), sigma, params)
    separation = _pair_angles(normal)[:, 0]
    if hit.any():
        g, found = _creases(offsets, normal, edge_faces, two, hit, params)
        result.is_feature[out[g]] = True
        result.kind[out[g]] = KIND_EDGE
        result.angle[out[g]] = found
    return separation
