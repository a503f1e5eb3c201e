"""The public entry point: :func:`detect` (paper §3 and §4.3).

Arrays in, arrays out. The cloud is moved into a centred, unit-radius frame
(every test is scale-free, so results do not depend on units or placement),
the kNN graph is built once for the largest k, the first pass runs the
flatness test and the Gauss map clustering at (k, σ) on every point, and the
adaptive method then refines the candidates (§4.3).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from ..memory import check_fits
from ..progress import Cancelled, Progress
from ..threads import worker_count
from . import kernels, scale_vote
from .adaptive import LevelCache, refine
from .analysis import KIND_CORNER, KIND_EDGE
from .classify import Classification, classify_points
from .folds import SHEET_RANK, fold_points
from .gap_fill import MIN_SUPPORT, fill_gaps, fills
from .neighbourhoods import (
    LazyTree,
    kd_tree,
    local_spacing,
    nearest_neighbours,
    nearest_with_wide,
    neighbours_of,
    normalised_frame,
    strided_neighbours,
)
from .noise import (
    CREASE_KEEPING_NOISE,
    DENOISE_ROUNDS,
    EXACT_LINE_DEG,
    choose_stride,
    is_exact,
    noise_floor,
    noise_sample,
    project_to_local_planes,
)
from .parameters import Parameters
from .sheets import cloud_holds_sheets, own_sheet_rows
from .sigma_sweep import first_pass_flips
from .tuning import RANGE, Tuning, gather

#: Where each stage of a run ends on the progress bar (the set-up: the kNN,
#: the exactness test and the first noise floor; the spacing; the noise
#: remedies; the first pass; the retry at the smallest k; then the
#: refinement to 1), following their measured shares of the time on
#: bench/speed.py's clouds, 100k to 1M points: on the points as given the
#: first pass takes most of it; where the remedies project the points,
#: they, the first pass and the refinement a third each of what follows
#: the set-up (docs/results.md, The progress bar on noisy clouds).
STAGES_AS_GIVEN = (0.22, 0.27, 0.3, 0.92, 0.95)
STAGES_PROJECTED = (0.22, 0.24, 0.5, 0.73, 0.74)

__all__ = ["detect", "DetectionResult", "Cancelled"]

#: (point, σ) pairs per block of the gap filling's sweep: K neighbours' 3
#: coordinates each, a few MiB.
FILL_PAIRS = 16384


@dataclass
class DetectionResult:
    """Per point, in input order (N = number of input points):

    is_feature: (N,) bool; kind: (N,) int8, 0 none, 1 edge, 2 corner;
    angle: (N,) float32 dihedral angle in degrees, 180 where no feature and
    0 on a fold (a thin sheet's rim, core/detect/folds.py);
    k: (N,) int16 and sigma: (N,) float32, the neighbourhood size and
    sensitivity at which each feature was accepted (0 where no feature; a
    fold reports the fold test's k and the first level's σ);
    seconds: the wall time of the run.
    """
    is_feature: np.ndarray
    kind: np.ndarray
    angle: np.ndarray
    k: np.ndarray
    sigma: np.ndarray
    seconds: float
    params: Parameters
    #: The answer at every σ from σ/2 to 2σ (core/detect/tuning.py), when asked for.
    tuning: Optional[Tuning] = None

    @property
    def counts(self) -> dict:
        return {
            "points": int(len(self.is_feature)),
            "features": int(self.is_feature.sum()),
            "edges": int((self.kind == KIND_EDGE).sum()),
            "corners": int((self.kind == KIND_CORNER).sum()),
        }

    def summary(self) -> str:
        c = self.counts
        return (f"points {c['points']}, features {c['features']}, edges {c['edges']}, "
                f"corners {c['corners']}, seconds {self.seconds:.2f}")


def check_points(points) -> np.ndarray:
    """The input as an (N, 3) float64 array, or ValueError with a one-line reason."""
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be an N x 3 array, got shape {p.shape}")
    if p.dtype.kind not in "iuf":
        raise ValueError(f"points must be numbers, not {p.dtype}")
    p = p.astype(np.float64, copy=False)
    if not np.isfinite(p).all():
        bad = int((~np.isfinite(p).all(axis=1)).sum())
        raise ValueError(f"{bad} point(s) have non-finite coordinates")
    return p


def _no_features(n: int, params: Parameters, seconds: float) -> DetectionResult:
    return DetectionResult(is_feature=np.zeros(n, dtype=bool), kind=np.zeros(n, dtype=np.int8),
                           angle=np.full(n, 180.0, dtype=np.float32),
                           k=np.zeros(n, dtype=np.int16), sigma=np.zeros(n, dtype=np.float32),
                           seconds=seconds, params=params)


def distinct_points(p: np.ndarray) -> tuple[np.ndarray, Optional[np.ndarray]]:
    """(M, 3) the distinct points, in order of first appearance, and (N,) the
    index of each input point among them; None when all are distinct.

    Exact copies (scans stitched from overlapping takes, meshes with split
    vertices) would be each other's nearest neighbours at distance 0, which
    leaves their triangles degenerate; detecting on the distinct points and
    handing each copy its original's result avoids that.
    """
    if not _may_repeat(p):
        return p, None
    _, first, inverse = np.unique(p, axis=0, return_index=True, return_inverse=True)
    if len(first) == len(p):
        return p, None
    order = np.argsort(first)                 # distinct points in input order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return p[first[order]], rank[inverse.ravel()]


def _may_repeat(p: np.ndarray) -> bool:
    """Whether some two rows of p are bitwise equal: a sort of one 64-bit
    hash per row, and a comparison of the rows that share one. Far quicker
    than np.unique(axis=0), whose sort of row bytes also holds the GIL."""
    bits = np.ascontiguousarray(p).view(np.uint64)
    with np.errstate(over="ignore"):
        h = (bits[:, 0] * np.uint64(0x9E3779B97F4A7C15)
             ^ bits[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)
             ^ bits[:, 2] * np.uint64(0x165667B19E3779F9))
    order = np.argsort(h, kind="stable")
    same = np.flatnonzero(h[order[1:]] == h[order[:-1]])
    if not same.size:
        return False
    return bool((bits[order[same]] == bits[order[same + 1]]).all(axis=1).any())


def _noise_at_k(frame, rows, sample, nominal, params: Parameters, prog: Progress,
                workers: int) -> float:
    """ν(k) of the points ``frame``, from the rows ``rows`` of the noise
    sample ``sample`` alone, capped at its value at the schedule's smallest
    k: noise tilts the triangles of a small neighbourhood at least as much
    as those of a large one (their edges are shorter), while curvature and
    nearby features tilt the large one's more, so what ν gains above its
    value at the smallest k is structure, not noise."""
    k_small = min(k for k, _ in nominal)
    floors = noise_floor(frame, rows, sorted({params.k, k_small}), params.min_triangle_sine,
                         params.noise_quantile, sample=sample, tick=prog.tick, workers=workers)
    return min(floors[params.k], floors[k_small])


def _noise_floors(frame, tree, rows: list, nominal, params: Parameters, prog: Progress,
                  workers: int, first_nu: float | None = None, reach=None, wide=None):
    """The noise remedies of core/detect/noise.py on a cloud that is not exact:
    returns the points (projected onto their local planes while the noise
    floor is above the target), their k neighbours (strided where it still
    is), ν(k) at each k of the schedule ``nominal``, their plain k nearest
    neighbours, and whether they were projected. first_nu: ν(k) of the
    points as given, if the caller has measured it (:func:`_noise_at_k`).
    reach: the typical reach of the rows, for the cells' queries
    (neighbourhoods.nearest_neighbours); a projection moves the points by
    about the noise, far less than a neighbourhood's reach, so the one
    measured on the given points serves the projected ones too. rows: a
    list [neighbours, own] that this function empties, so that it holds the
    only references and frees each round's rows before it asks for the
    projected points' (at 1M points an (N, k) array is 160 MB): the points'
    k nearest neighbours, and their rows of their own sheet
    (sheets.own_sheet_rows) where the cloud holds two sheets anywhere, else
    None. wide: their wider rows (N, fold_k + 1), itself first, where known.
    The rows returned are then the own sheet's, of the points as returned."""
    neighbours, own = rows
    rows.clear()
    n = len(frame)
    k_small = min(k for k, _ in nominal)
    target = np.radians(params.noise_target_deg)

    sample = noise_sample(n)

    def measured(frame, neighbours) -> float:
        return _noise_at_k(frame, neighbours[sample], sample, nominal, params, prog, workers)

    def project(frame, tree, rows, keep: bool, guide=None):
        # One round onto the local planes of the rows given.
        return project_to_local_planes(frame, tree, params.denoise_k, tick=prog.tick,
                                       workers=workers, neighbours=rows, keep_creases=keep,
                                       guide=guide, filter_normals=keep or one_sheet)

    def requery(frame):
        # The projected points' tree, nearest neighbours and ν.
        tree = LazyTree(frame, lambda points: prog.call(kd_tree, points))
        neighbours = nearest_neighbours(frame, params.k, tree, tick=prog.tick, workers=workers,
                                        reach=reach)
        return tree, neighbours, measured(frame, neighbours)

    def capped(floors: dict) -> dict:
        # As _noise_at_k caps ν(k), at every k of the schedule.
        return {k: min(v, floors[k_small]) for k, v in floors.items()}

    nu = measured(frame, neighbours) if first_nu is None else first_nu
    given = frame
    # The plain rounds filter the planes' normals only on one sheet: on a
    # thin plate they would flatten the pulled-together sheets' flattest
    # quarter before the rest (core/detect/noise.py). The sheets test read
    # the wider rows; without them (the fold test off) nothing says the
    # cloud is one sheet.
    one_sheet = own is None and wide is not None
    projected = 0
    pulled = False
    while nu > target and projected < DENOISE_ROUNDS:
        # Noise above the target hides the faces from the triangles' normals:
        # projecting onto the local planes removes it across the surface.
        keep = projected == 0 and nu <= CREASE_KEEPING_NOISE * target
        # A crease-keeping projection weighs its planes by their roughness,
        # so its planes must be of one sheet each (core/detect/sheets.py);
        # the plain one pulls a thin plate's sheets together, which hides its
        # inside from the clustering and leaves its rims to the fold test.
        use = own if keep and own is not None else neighbours
        frame = project(frame, tree, use, keep)
        # Nothing reads these rows again, nor the sheets' rows of the points
        # as given: freed before the projected points' rows are asked for.
        use = neighbours = own = None
        tree, neighbours, nu = requery(frame)
        projected += 1
        pulled = pulled or not keep
    if pulled and nu <= target:
        # The plain rounds brought the noise under the target, where the
        # crease-keeping planes tell a crease from noise: one round of them
        # takes most of what is left off the faces without cutting the
        # creases further, and σ's floor falls with it. Where the plain rounds
        # left it above, the cloud is not one surface to them (a plate whose
        # sheets they pulled together), and those planes would cut the noise
        # into facets that the clustering reads as creases (docs/results.md,
        # A last round that keeps creases, once the plain ones succeed).
        # The planes and their weights are the projected points', but the
        # points that move are the given ones: the plain rounds cut each
        # crease to a chamfer, and a given point beside it moves onto the
        # planes of its own face instead (docs/results.md, The last round
        # moves the given points).
        frame = project(given, tree, neighbours, True, guide=frame)
        neighbours = None
        tree, neighbours, nu = requery(frame)
        projected += 1
    if projected:
        # After crease-keeping rounds alone the sheets are apart and cleaner,
        # and the test runs again, on the wider rows of the points as given (a
        # projection moves a point by about the noise, far less than their
        # reach). A plain round pulls a plate's sheets partly together, and a
        # split of what is left cost ABC 7041 and 7023 at 0.4 to 0.6 % noise
        # (docs/results.md, Two sheets in a neighbourhood): there the
        # clustering reads the plain rows, and the fold test the rims.
        if (not pulled and wide is not None
                and cloud_holds_sheets(frame, wide[sample], workers, prog.tick)):
            own, _ = own_sheet_rows(frame, wide, params.k, plain=neighbours, workers=workers,
                                    tick=prog.tick)
            nu = measured(frame, own)
    if own is not None:
        neighbours = own
    plain = neighbours
    stride, _ = choose_stride(frame, tree, params.k, params.min_triangle_sine,
                              params.noise_quantile, target, tick=prog.tick, known={1: nu},
                              workers=workers)
    if stride > 1:
        neighbours = strided_neighbours(tree, frame, np.arange(n), params.k, stride,
                                        tick=prog.tick, workers=workers)
    floor = noise_floor(frame, neighbours, [k for k, _ in nominal],
                        params.min_triangle_sine, params.noise_quantile, tick=prog.tick,
                        workers=workers)
    return frame, neighbours, capped(floor), plain, projected > 0


def _distinct_rows(mask: np.ndarray, copies: Optional[np.ndarray], n: int) -> np.ndarray:
    """(n,) a per-input-point mask on the distinct points (distinct_points):
    copies share their original's answer, so any of them gives it."""
    if copies is None:
        return mask
    out = np.zeros(n, dtype=bool)
    out[copies] = mask
    return out


def _input_rows(values: np.ndarray, copies: Optional[np.ndarray]) -> np.ndarray:
    """(N,) per-distinct-point values in input order, every copy its original's:
    the inverse of :func:`_distinct_rows`."""
    return values if copies is None else values[copies]


def _as_flat_elsewhere(first, tested: np.ndarray, n: int):
    """The first pass's Classification of the points ``tested``, widened to
    all n points, the others flat and no feature."""
    full = Classification(np.zeros(n, dtype=bool), np.zeros(n, dtype=np.int8),
                          np.full(n, 180.0, dtype=np.float32), np.ones(n, dtype=bool),
                          None if first.deferred is None else np.zeros(n, dtype=bool))
    full.is_feature[tested], full.kind[tested], full.angle[tested] = (first.is_feature,
                                                                     first.kind, first.angle)
    full.flat[tested] = first.flat
    if first.deferred is not None:
        full.deferred[tested] = first.deferred
    return full


def _typical_reach(frame: np.ndarray, rows: np.ndarray, sample: np.ndarray) -> float:
    """The median distance from the points ``sample`` to the last of their
    nearest ``rows`` (M, k): what sizes the cells of the kNN queries."""
    return float(np.median(np.linalg.norm(frame[rows[:, -1]] - frame[sample], axis=1)))


def _fill_donors(filled: np.ndarray, detected: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """(F,) for each gap-filled point, the detected point whose kind, angle
    and level it takes: its nearest detected neighbour, or that of its
    nearest filled neighbour that has one (a hole filled from its ends);
    -1 where none is found among the neighbours."""
    donor = np.full(len(detected), -1, dtype=np.int64)
    donor[detected] = np.flatnonzero(detected)
    todo = filled.copy()
    while todo.size:
        nb = neighbours[todo]
        has = donor[nb] >= 0
        got = has.any(axis=1)
        if not got.any():
            break
        first = np.argmax(has, axis=1)
        donor[todo[got]] = donor[nb[got, first[got]]]
        todo = todo[~got]
    return donor[filled]


def detect(points, params: Parameters = Parameters(),
           progress: Optional[Callable[[float], None]] = None,
           cancel: Optional[Callable[[], bool]] = None,
           workers: Optional[int] = None, tuning: bool = False) -> DetectionResult:
    """Find the sharp feature points of a cloud.

    points: (N, 3) array of coordinates, any unit. params: see Parameters.
    progress: called with the fraction done, in [0, 1], at most every 0.05 s.
    cancel: polled at least every 0.2 s of work; when it returns True the run
    raises :class:`Cancelled` and returns nothing.
    workers: threads to use, None for every core the process may use
    (core/threads.worker_count); the result is the same for any count.
    tuning: also find each point's answer at every σ from σ/2 to 2σ, for
    live tuning (core/detect/tuning.py), into ``DetectionResult.tuning``.
    With ``params.scales`` above 1 the detector runs at each of
    ``params.scale_ks()`` and a point is a feature where more than half of
    the runs find it (core/detect/scale_vote.py); live tuning then moves the
    σ of the smallest k's run.
    Raises ValueError (one line) for bad input: wrong shape, non-finite
    coordinates, fewer than k+1 points (of the largest k), bad parameters.
    """
    t0 = time.perf_counter()
    params = params.validated()
    if params.scales == 1:
        return _detect_at(points, params, progress, cancel, workers, tuning, t0)
    given = check_points(points)
    if len(given) < params.largest_k() + 1:
        raise ValueError(f"the cloud has {len(given)} point(s); scales = {params.scales} runs "
                         f"k = {params.largest_k()}, which needs at least "
                         f"{params.largest_k() + 1}")
    # Refused before the first run, not after it: the largest run needs the most.
    check_fits(len(given), params.largest_k())
    settings = scale_vote.run_parameters(params)
    spans = scale_vote.run_spans(len(settings))

    def share(i):
        lo, hi = spans[i]
        return None if progress is None else (lambda f: progress(lo + (hi - lo) * f))

    first: dict = {}
    runs = [_detect_at(given, settings[0], share(0), cancel, workers, tuning, t0, report=first)]
    if not first:
        # Too few distinct points for any k: no surface, no feature.
        return _no_features(len(given), params, time.perf_counter() - t0)
    # The cloud is exact or not whatever the k, and the smallest run's flat,
    # unflagged points are left out of the vote: the larger runs need not
    # test them (core/detect/scale_vote.py).
    skip = first["flat"] & ~runs[0].is_feature
    budget = scale_vote.line_budget(params)
    for i, larger in enumerate(settings[1:], start=1):
        runs.append(_detect_at(given, larger, share(i), cancel, workers, False, t0,
                               line_budget=budget, exact=first["exact"], skip=skip,
                               known_folds=first["folds"]))
    feature, kind, angle, k_used, sigma_used = scale_vote.combine(runs, skip)
    swept = runs[0].tuning
    if swept is not None:
        swept = scale_vote.combined_tuning(swept, runs, feature, kind, angle, skip)
    return DetectionResult(is_feature=feature, kind=kind, angle=angle, k=k_used,
                           sigma=sigma_used, seconds=time.perf_counter() - t0, params=params,
                           tuning=swept)


def _detect_at(points, params: Parameters, progress, cancel, workers, tuning: bool, t0: float,
               line_budget: Optional[int] = None, exact: Optional[bool] = None,
               skip: Optional[np.ndarray] = None, known_folds: Optional[np.ndarray] = None,
               report: Optional[dict] = None) -> DetectionResult:
    """:func:`detect` at the one neighbourhood size ``params.k`` (params
    validated, scales 1 or a run of the vote). For the vote's runs:
    line_budget, the most lines a test clusters (classify.clustered_lines),
    None for all; exact, whether the cloud is exact, None to test it;
    skip (N,) bool in input order, points the first pass takes as flat
    without testing them (not with ``tuning``); known_folds (N,) bool in
    input order, another run's fold test on these points (it depends on
    neither k nor σ), taken where this run would test too; report, a dict
    that gets the run's "exact" and, in input order, its first pass's
    "flat" (N,) and its fold test's "folds" (N,) (None where it ran none)."""
    given = check_points(points)
    if len(given) < params.k + 1:
        raise ValueError(f"the cloud has {len(given)} point(s); k = {params.k} needs at least "
                         f"{params.k + 1}")
    prog = Progress(progress, cancel)
    workers = worker_count(workers)
    # Not a daemon: a process that ends while numba compiles must wait for
    # it, since an interpreter torn down under a running compile can crash.
    threading.Thread(target=kernels.load, name="sharp-features-kernels").start()
    prog.stage(0.0, STAGES_AS_GIVEN[0])
    p, copies = prog.call(distinct_points, given)
    n = len(p)
    if n < params.k + 1:
        # Enough points, but nearly all copies of a few (all identical, say):
        # no surface to speak of, so no feature.
        return _no_features(len(given), params, time.perf_counter() - t0)
    check_fits(n, params.k)
    frame = normalised_frame(p)
    # Built only if a query needs it: on a cloud that is not exact the cells
    # answer them all (core/detect/cell_grid.py).
    tree = LazyTree(frame, lambda points: prog.call(kd_tree, points))
    nominal = params.levels()
    fold_k = min(params.fold_k, n - 1)
    # The exactness test and the first noise floor need the sample's rows
    # only: they decide, before the cloud's query, whether the fold test
    # will run, and then one query of its wider rows serves both.
    sample = noise_sample(n)
    probe = neighbours_of(frame, sample, params.k, tree, workers=workers, cells=True,
                          tick=prog.tick)
    if exact is None:
        exact = is_exact(frame, probe, params.k, params.min_triangle_sine,
                         np.radians(EXACT_LINE_DEG), params.exact_line_share, tick=prog.tick,
                         workers=workers, sample_rows=True)
    first_nu = None if exact else _noise_at_k(frame, probe, sample, nominal, params, prog,
                                              workers)
    # On an exact cloud ties are everywhere, and the tree alone decides
    # their order; elsewhere the cells answer (core/detect/cell_grid.py).
    reach = None if exact else (params.k, _typical_reach(frame, probe, sample))
    # The noise remedies will project the points (_noise_floors).
    noisy = not exact and first_nu > np.radians(params.noise_target_deg)
    # The fold test's wider rows (core/detect/folds.py), which the sheets'
    # test reads too (core/detect/sheets.py): on a cloud that will be
    # projected, and on one whose noise sample holds two sheets.
    wide_rows = None
    sheets = False
    if not exact and params.fold_k > 0 and fold_k >= SHEET_RANK and fold_k > params.k:
        if not noisy:
            # Under the target only the sample's wider rows are asked first.
            rows = np.c_[sample, neighbours_of(frame, sample, fold_k, tree, workers=workers,
                                               cells=True, tick=prog.tick)]
            sheets = cloud_holds_sheets(frame, rows, workers, prog.tick)
        if noisy or sheets:
            neighbours, wide_rows = nearest_with_wide(frame, params.k, fold_k, tree,
                                                      tick=prog.tick, workers=workers,
                                                      reach=reach)
        if noisy:
            sheets = cloud_holds_sheets(frame, wide_rows[sample], workers, prog.tick)
    if wide_rows is None:
        neighbours = nearest_neighbours(frame, params.k, tree, tick=prog.tick, workers=workers,
                                        reach=reach)
    own = None
    if sheets:
        own, _ = own_sheet_rows(frame, wide_rows, params.k, plain=neighbours, workers=workers,
                                tick=prog.tick)
    stages = STAGES_PROJECTED if noisy else STAGES_AS_GIVEN
    prog.stage(stages[0], stages[1])
    spacing = local_spacing(frame, neighbours if own is None else own, tick=prog.tick)
    prog.stage(stages[1], stages[2])
    projected = False
    plain = neighbours
    if exact:
        # No noise to measure: the paper's thresholds hold as they are.
        floor = {k: 0.0 for k, _ in nominal}
    else:
        raw = frame
        # Their only references go to _noise_floors, which frees them as it
        # projects the points.
        rows = [neighbours, own]
        neighbours = plain = own = None
        frame, neighbours, floor, plain, projected = _noise_floors(frame, tree, rows, nominal,
                                                                   params, prog, workers,
                                                                   first_nu, reach, wide_rows)
    fold_set = None
    if projected and params.fold_k > 0 and known_folds is not None:
        # The test reads neither k nor σ: another run's answer on the same points.
        fold_set = _distinct_rows(known_folds, copies, n)
    elif projected and params.fold_k > 0:
        # On the unprojected points: the projection pulls a thin plate's two
        # sheets together, which is what the test looks for. It reads no
        # detection, so it runs here, and the wider rows it is the last to
        # read (490 MB at 1M points) are gone before the clustering.
        fold_set = fold_points(raw, tree, fold_k, tick=prog.tick, workers=workers,
                               rows=wide_rows)
    wide_rows = raw = None
    levels = [(k, max(s, params.noise_factor * floor[k])) for k, s in nominal]
    # σ and the flatness threshold are never below the noise floor's angle.
    floor_sigma = params.noise_factor * floor[params.k]
    flatness = max(np.radians(params.flatness_deg), floor_sigma)
    # Where no noise remedy acts (the points as given, and the paper's
    # threshold), the lines' mean angle must pass the flatness test too: a
    # crease whose neighbours lie mostly on one face passes the median's.
    # Such points are deferred to the smallest k (core/detect/flatness.py),
    # which the global method never tests.
    mean_flatness = (params.method == "adaptive" and not projected
                     and floor_sigma <= np.radians(params.flatness_deg))
    prog.stage(stages[2], stages[3] if params.method == "adaptive" else 1.0)
    cache = LevelCache(frame, neighbours, spacing, levels, params, prog, workers, line_budget)
    everyone = np.arange(n)
    low, high = _tuning_range(params, floor_sigma)
    flips = None
    if tuning and high > low:
        # The sweep tests the points that are not flat at every σ of the
        # range, the run's among them: the first pass is its answer there.
        first = classify_points(frame, neighbours, spacing, everyone, levels[0][0],
                                levels[0][1], params, prog, flatness=flatness, workers=workers,
                                flat_only=True, mean_flatness=mean_flatness)
        todo = _clustered(first)
        flips = first_pass_flips(frame, neighbours, spacing, todo, params.k, low, high,
                                 levels[0][1], params, prog, workers)
        c = flips.central
        first.is_feature[todo], first.kind[todo], first.angle[todo] = c.is_feature, c.kind, c.angle
    else:
        tested = everyone if skip is None else np.flatnonzero(~_distinct_rows(skip, copies, n))
        first = classify_points(frame, neighbours, spacing, tested, levels[0][0],
                                levels[0][1], params, prog, flatness=flatness, workers=workers,
                                mean_flatness=mean_flatness, line_budget=line_budget)
        if skip is not None:
            first = _as_flat_elsewhere(first, tested, n)
    if report is not None:
        report["exact"] = exact
        report["flat"] = _input_rows(first.flat, copies)
        report["folds"] = None
    cache.store(0, everyone, first)
    features = first.is_feature.copy()
    accepted = np.zeros(n, dtype=np.int64)
    if params.method == "adaptive":
        # "One has to initialize the iteration with a set of parameters which
        # won't neglect possible features" (§5): a non-flat point that is no
        # feature at k0 may still be one at k_min, where a neighbourhood is
        # small enough not to span two nearby features (a groove's two rims).
        # The deferred points (flat by the lines' median, not by their mean)
        # are tested there only: clustering them at k0 as well cost a fifth
        # of a light-noise cloud's time for 0.001 of the folds' scores
        # (core/detect/flatness.py).
        last = len(levels) - 1
        prog.stage(stages[3], stages[4])
        if last > 0:
            retry = np.flatnonzero(~first.flat & ~first.is_feature)
            cache.ensure(last, retry)
            small = retry[cache.feature[last, retry]]
            features[small] = True
            accepted[small] = last
        prog.stage(stages[4], 1.0)
        features, accepted = refine(cache, features, accepted, prog)
    fill = not exact and params.gap_distance > 0
    detected = features
    prog.tick()
    features, source = _with_gaps(frame, detected, plain, spacing, params, fill)
    if report is not None and fold_set is not None:
        report["folds"] = _input_rows(fold_set, copies)
    folds = None if fold_set is None else fold_set & ~features
    if folds is not None:
        features = features | folds
    ks = np.array([k for k, _ in levels], dtype=np.int16)
    sig = np.array([s for _, s in levels], dtype=np.float32)
    idx = accepted
    kind = np.where(features, cache.kind[idx[source], source], 0).astype(np.int8)
    angle = np.where(features, cache.angle[idx[source], source], 180.0).astype(np.float32)
    k_used = np.where(features, ks[idx[source]], 0).astype(np.int16)
    sigma_used = np.where(features, sig[idx[source]], 0.0).astype(np.float32)
    if folds is not None:
        # The surface turns back on itself there (angle 0). The clustering
        # never accepted these points: they report the fold test's k and
        # the first level's σ.
        kind[folds] = KIND_EDGE
        angle[folds] = 0.0
        k_used[folds] = fold_k
        sigma_used[folds] = sig[0]
    swept = None
    if tuning:
        swept = _sweep(first, flips, low, high, floor_sigma, params, (features, kind, angle),
                       fill, frame, plain, spacing, fold_set, prog.tick)
    prog.finish()
    if copies is not None:  # every copy of a point gets that point's result
        features, kind, angle = features[copies], kind[copies], angle[copies]
        k_used, sigma_used = k_used[copies], sigma_used[copies]
        if swept is not None:
            swept = swept.take(copies)
    return DetectionResult(
        is_feature=features,
        kind=kind,
        angle=angle,
        k=k_used,
        sigma=sigma_used,
        seconds=time.perf_counter() - t0,
        params=params,
        tuning=swept,
    )


def _with_gaps(frame, detected, plain, spacing, params: Parameters, fill: bool):
    """(features, source), (N,) each: ``detected`` with its lines' gaps
    filled (core/detect/gap_fill.py) when ``fill``, and per point the
    detected point whose kind, angle and level it takes (itself, or for a
    filled point a detected one beside it on the line; a filled point
    without one is dropped)."""
    source = np.arange(len(detected))
    if not fill:
        return detected, source
    features = fill_gaps(frame, detected, plain, spacing, params.gap_distance, params.gap_reach)
    filled = np.flatnonzero(features & ~detected)
    if filled.size:
        donors = _fill_donors(filled, detected, plain)
        features[filled[donors < 0]] = False
        source[filled[donors >= 0]] = donors[donors >= 0]
    return features, source


def _clustered(first) -> np.ndarray:
    """The points that the first pass clusters: neither flat nor deferred
    (classify.Classification)."""
    if first.deferred is None:
        return np.flatnonzero(~first.flat)
    return np.flatnonzero(~first.flat & ~first.deferred)


def _tuning_range(params: Parameters, floor_sigma: float) -> tuple[float, float]:
    """The σ range of live tuning (core/detect/tuning.py), as the first
    pass sees it: σ/RANGE to σ·RANGE, each raised to the noise floor's σ as
    a run raises its σ (detect())."""
    return (max(params.sigma / RANGE, floor_sigma), max(params.sigma * RANGE, floor_sigma))


def _sweep(first, flips, low, high, floor_sigma, params: Parameters, run, fill: bool, frame,
           plain, spacing, fold_set, tick) -> Tuning:
    """The run's answer at every σ from σ/RANGE to σ·RANGE
    (core/detect/tuning.py).

    first: the first pass's Classification (its ``flat`` holds at every σ);
    flips: sigma_sweep.first_pass_flips of its points that are not flat over
    [low, high] (None: the range is one σ, the noise floor's); floor_sigma:
    the σ the noise floor raises every lower σ to; run: the
    run's (features, kind, angle); fill: whether the run filled gaps (on
    ``plain``, its plain kNN); fold_set: the fold test's points (σ plays no
    part in it), or None; tick: the run's progress tick (cancel).
    """
    run_features, run_kind, run_angle = run
    base = first.is_feature.copy()
    kind, angle = first.kind.copy(), first.angle.copy()
    point, at = np.zeros(0, dtype=np.int64), np.zeros(0)
    if flips is not None:
        todo = _clustered(first)
        base[todo], kind[todo], angle[todo] = flips.start, flips.kind, flips.angle
        point, at = todo[flips.point], flips.at
    if params.method == "adaptive":
        # The run's first-pass candidates follow their test; the rest of
        # its features stay, and nothing else becomes one.
        follow = run_features & first.is_feature
        keep = np.isin(point, np.flatnonzero(follow))
        base = np.where(follow, base, run_features)
        return Tuning.from_flips(base, run_kind, run_angle, point[keep], at[keep], params.sigma,
                                 params.method, floor_sigma)
    if fill:
        base, point, at, kind, angle = _fill_flips(frame, plain, spacing, params, base, point,
                                                   at, kind, angle, low, high, tick)
    if fold_set is not None:
        keep = ~fold_set[point]
        point, at = point[keep], at[keep]
        folds = fold_set & ~base
        base = base | fold_set
        kind[folds], angle[folds] = KIND_EDGE, 0.0
    # The run's own kind and angle where it found a feature.
    kind = np.where(run_features, run_kind, kind)
    angle = np.where(run_features, run_angle, angle)
    return Tuning.from_flips(base, kind, angle, point, at, params.sigma, params.method,
                             floor_sigma)


def _state(base, point, at, offsets, low, high, who, sigma):
    """(M,) the answer of points ``who`` at σ ``sigma`` (M,) from the
    answer at ``low`` and the flips (``point``, ``at``) sorted by point and
    σ, ``offsets`` (N + 1,) where each point's start."""
    # One sorted key per flip: the point, and within it the σ as a fraction
    # of the range, so that one search counts each point's flips up to σ.
    width = max(high - low, 1e-12)
    keys = 2.0 * point + (at - low) / width
    asked = 2.0 * who + (sigma - low) / width
    passed = np.searchsorted(keys, asked, side="right") - offsets[who]
    return base[who] ^ (passed % 2 == 1)


def _fill_flips(frame, plain, spacing, params: Parameters, base, point, at, kind, angle,
                low, high, tick):
    """The first pass's flips turned into those of the gap-filled answer
    (core/detect/gap_fill.py): a point that may be filled is tested at the
    range's start and at every flip of its own and of its neighbours, the
    only σ where its answer can change. Returns (base, point, at, kind,
    angle), a filled point taking the kind and angle of its first
    neighbour that is ever a feature."""
    n = len(frame)
    order = np.lexsort((at, point))
    point, at = point[order], at[order]
    count = np.bincount(point, minlength=n)
    offsets = np.concatenate([[0], np.cumsum(count)])
    ever = base.copy()
    ever[point] = True
    always = base & (count == 0)
    q = np.flatnonzero(~always & (ever[plain].sum(axis=1) >= MIN_SUPPORT))
    if not q.size:
        return base, point, at, kind, angle
    K = plain.shape[1]
    members = np.concatenate([q[:, None], plain[q]], axis=1).ravel()     # (Q·(K+1),)
    owner, flip = gather(offsets[members], count[members])
    ask_q = np.concatenate([np.arange(len(q)), owner // (K + 1)])
    ask_at = np.concatenate([np.full(len(q), low), at[flip]])
    ask_at = np.minimum(ask_at, high)
    pairs = np.unique(np.stack([ask_q.astype(np.float64), ask_at], axis=1), axis=0)
    ask_q, ask_at = pairs[:, 0].astype(np.int64), pairs[:, 1]
    final = np.empty(len(ask_q), dtype=bool)
    for a in range(0, len(ask_q), FILL_PAIRS):
        tick()
        r = slice(a, a + FILL_PAIRS)
        who, sigma = q[ask_q[r]], ask_at[r]
        own = _state(base, point, at, offsets, low, high, who, sigma)
        nb = plain[who]
        detected = _state(base, point, at, offsets, low, high, nb.ravel(),
                          np.repeat(sigma, K)).reshape(nb.shape)
        final[r] = own | fills(frame, who, nb, detected, spacing, params.gap_distance,
                               params.gap_reach)
    # The filled answer of each q from the range's start, flip by flip.
    start = np.r_[True, ask_q[1:] != ask_q[:-1]]
    changed = ~start & (final != np.r_[False, final[:-1]])
    new_base = base.copy()
    new_base[q[ask_q[start]]] = final[start]
    taken = np.isin(point, q)
    point = np.concatenate([point[~taken], q[ask_q[changed]]])
    at = np.concatenate([at[~taken], ask_at[changed]])
    # A filled point's kind and angle: its first neighbour's that is ever a feature.
    filled = q[~ever[q]]
    donor = plain[filled][np.arange(len(filled)), np.argmax(ever[plain[filled]], axis=1)]
    kind, angle = kind.copy(), angle.copy()
    kind[filled], angle[filled] = kind[donor], angle[donor]
    return new_base, point, at, kind, angle
