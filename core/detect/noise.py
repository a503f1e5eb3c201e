"""The cloud's noise floor on the Gauss sphere, and the thresholds it sets.

Why a straightforward reading fails on noisy clouds: the Gauss map is made of
the normals of triangles (p, p_i, p_j) over nearest neighbours, whose edges
are one to three sample spacings long. A position error ε tilts such a normal
by about ε / (edge · sin angle): on the paper's cube-with-hole at 0.4 % noise
the lines of a flat point spread by a median of 6°, at 0.8 % by 12°. The
paper's fixed thresholds (flatness about 13°, σ from 0.1 rad = 5.7°) are
below that spread, so the flatness test passes almost nothing and the
clustering splits one noisy plane into several "faces".

The fix: measure the spread and let it set the floor. For a deterministic
sample of the cloud, the median angle of each point's lines to their
principal axis is taken at each neighbourhood size k; a low quantile of it
over the sample (the first quartile) is the noise floor ν(k). The flattest
quarter of a cloud is smooth surface in any part or scan, so ν is the
spread that noise alone gives, not the spread of thin walls, fillets or
features; a clean CAD part gives 0, and then the paper's values hold
unchanged. The clustering never uses a σ below ``noise_factor · ν(k)``,
and the flatness threshold is never below ``noise_factor · ν(k)`` either.

ν(k) is capped at its value at the smallest k of the schedule: noise tilts
a small neighbourhood's triangles at least as much as a large one's, so
what ν gains with k is curvature and nearby features, not noise (a clean
but sparse cloud would otherwise pass for a noisy one).

Two further steps act only where ν(k) is above ``noise_target_deg``. Every
point is projected onto the least-squares plane of its nearest neighbours
(:func:`project_to_local_planes`), which removes most of the noise across
the surface before the Gauss map is built, again while ν stays above the
target, at most ``DENOISE_ROUNDS`` times; the first time, where the noise is
moderate (:data:`CREASE_KEEPING_NOISE`), in a way that keeps creases rather
than cutting them to chamfers. Where plain rounds brought ν under the target,
one more round keeps creases: at that noise its planes tell a crease from
noise, and it takes off the faces most of what the plain rounds left. It
weighs the projected points' planes but moves the points as given (its
``guide``), so that the chamfers the plain rounds cut are not kept. Where ν
is still above the target, the k neighbours are spread over a wider disc
(:func:`choose_stride`).

Every crease-keeping round, and every plain round but those below, first
filters the planes' normals by their neighbours' (:func:`filtered_normals`: a bilateral filter on the
sphere, the range weighed by the angle between two normals). The noise
tilts a plane about as much as its neighbours' the other way, and the
filter averages that out; a plane across a crease turns too far from the
planes of either face to be pulled by them, so the creases stay. A plain
round then moves each point onto the plane through its neighbourhood's
centroid along the filtered normal, and a crease-keeping round weighs and
moves by the filtered planes (docs/results.md, Normals filtered before
each projection).

The plain rounds of a cloud whose noise sample holds two sheets anywhere
(core/detect/sheets.py: a thin plate) are not filtered, nor those of a
cloud the sheets test did not read (the fold test off). Those rounds pull
the two sheets together, and filtered they flatten the merged sheet's
flattest quarter before the rest: ν falls under the target while the faces
are still in facets, the neighbourhoods are not widened, and the
clustering reads the facets as creases (a plate two spacings thick under
0.9 spacings of noise: 0.987 of the detections on its rims unfiltered,
0.581 filtered).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..threads import for_each_block
from . import kernels
from .flatness import line_deviation
from .gauss_map import pair_indices, triangle_lines
from .neighbourhoods import strided_neighbours

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

#: The most projections onto the local planes. Each removes most of the noise
#: left across the surface, but also some of the curvature, which it cannot
#: tell from noise, so the rounds are bounded (docs/results.md, Generalization).
DENOISE_ROUNDS = 3

#: The first projection keeps creases (project_to_local_planes'
#: ``keep_creases``) where ν(k) of the points as given is at most this many
#: times ``noise_target_deg``. There one projection brings the noise under
#: the target, and it is the projection's chamfer that hides a shallow
#: crease: ABC 7022's 134° crease measures 153° at 0.2 % noise and the 150°
#: crease bound drops it. Heavier noise needs more rounds, and there the
#: planes' roughness says more of the noise than of the creases (at 0.4 %
#: and 0.8 % keeping creases loses). The noisy ABC clouds measure about 14°
#: at 0.2 %, 25° at 0.4 % and 31° at 0.8 %; at 1.5, 2 and 2.5 times the
#: target the fold scores are within 0.002 (docs/results.md, A
#: crease-keeping first projection).
CREASE_KEEPING_NOISE = 2.0

#: Passes of the normals' filter before a projection (filtered_normals): a
#: second pass lets a plane be pulled by planes two neighbourhoods off, which
#: a noisy one needs when its nearest are noisy too. One pass scored fold A
#: 0.526 and fold B 0.490 on the quick corpus, two 0.531 and 0.490 (with
#: every round filtered and the Gaussian in the angle; docs/results.md,
#: Normals filtered before each projection).
NORMAL_FILTER_PASSES = 2

#: The filter's range width, in multiples of the median angle between the
#: planes' normals and their neighbours' over the noise sample: about the
#: noise's own spread, so that a plane turned by noise is pulled back and one
#: across a crease, turned by half the crease angle, is not. Fold A chooses
#: 1.5 of 1.0, 1.5 and 2.0 (0.529, 0.531, 0.528), fold B 2.0 (0.488, 0.488,
#: 0.491), with the Gaussian in the angle; each choice gains on the other
#: fold. The von Mises-Fisher kernel that replaced the Gaussian gives 0.531
#: and 0.489 at 1.5 (docs/results.md, Normals filtered before each
#: projection).
NORMAL_FILTER_WIDTH = 1.5

#: Points sampled for the estimate; enough for a stable quantile, cheap at any N.
SAMPLE_POINTS = 4000
#: Sample points per call of the compiled noise measure, between two ticks.
NOISE_CHUNK = 500
#: Neighbourhood strides tried, in order, when the noise floor is too high.
STRIDES = (1, 2, 3, 4, 6, 8, 12, 16)

#: Two of a point's lines within this angle (degrees) are one plane's: the
#: exactness test's tolerance (Parameters.exact_line_share). A tolerance,
#: not a choice: 0.006° (1e-4 rad) is far above float32 rounding of a
#: coordinate (about 1e-7 of the cloud, 1e-5 of a spacing) and far below
#: the spread of any noise worth the name, which leaves no two triangles
#: coplanar; 0.001° to 0.03° move no fold score by more than 0.001
#: (docs/results.md, The crease bound and the exactness tolerance). It was
#: a parameter, exact_line_deg, until issue 17's fifteenth round.
EXACT_LINE_DEG = 0.006


def noise_sample(n: int) -> np.ndarray:
    """A deterministic, evenly strided sample of point indices."""
    return np.arange(0, n, max(1, n // SAMPLE_POINTS))


def noise_floor(points: np.ndarray, neighbours: np.ndarray, ks: list[int],
                min_sine: float, quantile: float, sample: np.ndarray | None = None,
                tick=None, workers: int | None = None) -> dict[int, float]:
    """ν(k) in radians for each k in ``ks``: the ``quantile`` over a sample of
    points of the median angle of their lines to the principal axis.

    neighbours: (N, >= max ks) for the whole cloud, or (len(sample), ...) rows
    for the sample alone when ``sample`` is given. workers: threads
    (core/threads.worker_count).
    """
    if sample is None:
        sample = noise_sample(len(points))
        rows = neighbours[sample]
    else:
        rows = neighbours
    # One line set at the largest k serves every smaller k by masking (see
    # gauss_map.pair_indices): the same triangles, so the same lines.
    top = max(ks)
    if tick is not None:
        tick()
    order = sorted(set(ks))
    compiled = kernels.load(tick)
    if compiled is not None:
        levels = np.empty((len(sample), len(order)))
        pts = np.ascontiguousarray(points, dtype=np.float64)
        ks = np.array(order, dtype=np.int64)

        def measure(start):
            if tick is not None:
                tick()
            stop = min(start + NOISE_CHUNK, len(sample))
            compiled.deviation_levels(pts, np.ascontiguousarray(sample[start:stop], dtype=np.int64),
                                      np.ascontiguousarray(rows[start:stop, :top], dtype=np.int64),
                                      top, ks, float(min_sine), levels[start:stop])

        for_each_block(measure, range(0, len(sample), NOISE_CHUNK), workers)
        deviations = [levels[:, i] for i in range(len(order))]
    else:
        lines, valid = triangle_lines(points, sample, rows, top, min_sine)
        _, J = pair_indices(top)
        deviations = []
        for k in order:
            if tick is not None:
                tick()
            deviations.append(line_deviation(lines, valid & (J < k)))
    out = {}
    for k, dev in zip(order, deviations, strict=True):
        dev = dev[np.isfinite(dev)]
        out[k] = float(np.quantile(dev, quantile)) if dev.size else 0.0
    return out


def exact_share(points: np.ndarray, neighbours: np.ndarray, k: int, min_sine: float,
                max_angle: float, tick=None, workers: int | None = None,
                sample_rows: bool = False) -> float:
    """The median, over the noise sample, of the share of a point's valid
    lines that have another of its lines within ``max_angle`` radians: the
    cloud is exact when it reaches Parameters.exact_line_share. Triangles of
    samples that lie exactly in one plane share their normal; noise leaves
    no two alike (EXACT_LINE_DEG). The upper median (the value at
    rank M // 2 of M): at least half of the sample reach it.

    points (N, 3), neighbours (N, >= k) over the whole cloud, or, with
    ``sample_rows``, the rows of the noise sample ``noise_sample(N)`` alone
    (in its order), as :func:`noise_floor` takes them. Every second point of
    that sample: at most SAMPLE_POINTS / 2 points, in blocks (B·n² cosines
    each).
    """
    sample, rows = _exact_sample(points, neighbours, sample_rows)
    if not len(sample):
        return 0.0
    share = _repeated_shares(points, sample, rows, k, min_sine, max_angle, tick, workers)
    return float(np.sort(share)[len(share) // 2])


def is_exact(points: np.ndarray, neighbours: np.ndarray, k: int, min_sine: float,
             max_angle: float, min_share: float, tick=None, workers: int | None = None,
             sample_rows: bool = False) -> bool:
    """Whether :func:`exact_share` (the same arguments) reaches ``min_share``,
    from as few of the sample's points as settle it. The upper median of M
    shares reaches it exactly when at least M − M // 2 of them do, so once
    M // 2 + 1 points agree the rest cannot change the answer: on a noisy
    cloud (every share 0) and on an exact one, half the sample decides,
    and the exactness test costs half as much. Each point's share does not
    depend on the others', so the answer is the median's."""
    sample, rows = _exact_sample(points, neighbours, sample_rows)
    m = len(sample)
    if not m:
        return 0.0 >= min_share
    # Every second point first, so that the first half spans the cloud.
    order = np.concatenate([np.arange(0, m, 2), np.arange(1, m, 2)])
    first, rest = order[:m // 2 + 1], order[m // 2 + 1:]
    reach = int((_repeated_shares(points, sample[first], rows[first], k, min_sine, max_angle,
                                  tick, workers) >= min_share).sum())
    if reach == len(first) or reach == 0:
        return reach > 0
    reach += int((_repeated_shares(points, sample[rest], rows[rest], k, min_sine, max_angle,
                                   tick, workers) >= min_share).sum())
    return reach >= m - m // 2


def _exact_sample(points: np.ndarray, neighbours: np.ndarray,
                  sample_rows: bool) -> tuple[np.ndarray, np.ndarray]:
    """(M,) the exactness test's points, every second of the noise sample,
    and (M, >= k) their rows (see :func:`exact_share`)."""
    sample = noise_sample(len(points))[::2]
    return sample, neighbours[::2] if sample_rows else neighbours[sample]


def _repeated_shares(points: np.ndarray, sample: np.ndarray, rows_of_sample: np.ndarray,
                     k: int, min_sine: float, max_angle: float, tick=None,
                     workers: int | None = None) -> np.ndarray:
    """(M,) each point sample[m]'s share of valid lines (over its k nearest,
    rows_of_sample[m]) that have another of its lines within ``max_angle``."""
    limit = np.cos(max_angle)
    share = np.empty(len(sample))
    compiled = kernels.load(tick)
    pts = np.ascontiguousarray(points, dtype=np.float64)

    def measure(start):
        if tick is not None:
            tick()
        stop = min(start + NOISE_CHUNK, len(sample))
        rows = sample[start:stop]
        if compiled is not None:
            compiled.repeated_share(pts, np.ascontiguousarray(rows, dtype=np.int64),
                                    np.ascontiguousarray(rows_of_sample[start:stop, :k],
                                                         dtype=np.int64), k,
                                    float(min_sine), float(limit), share[start:stop])
            return
        for at in range(start, stop, 100):  # numpy: 100 points' n² cosines at a time
            part = sample[at:min(at + 100, stop)]
            lines, valid = triangle_lines(points, part, rows_of_sample[at:at + len(part)], k,
                                          min_sine)
            cos = np.abs(np.matmul(lines, lines.transpose(0, 2, 1)))
            n = lines.shape[1]
            cos[:, np.arange(n), np.arange(n)] = 0.0      # invalid lines are zero: never close
            repeated = (cos >= limit).any(axis=2) & valid
            share[at:at + len(part)] = repeated.sum(axis=1) / np.maximum(valid.sum(axis=1), 1)

    for_each_block(measure, range(0, len(sample), NOISE_CHUNK), workers)
    return share


def choose_stride(points: np.ndarray, tree: cKDTree, k: int, min_sine: float,
                  quantile: float, target: float, tick=None,
                  known: dict[int, float] | None = None,
                  workers: int | None = None) -> tuple[int, float]:
    """The smallest neighbourhood stride whose noise floor ν(k) is at most
    ``target`` radians (or the quietest one tried), and that floor.
    known: ν(k) already measured for some strides on these points (stride 1
    is the plain kNN, which :func:`noise_floor` gives), not measured again.

    A clean or mildly noisy cloud keeps stride 1, the paper's k nearest
    neighbours. A very noisy one gets its k neighbours spread over a wider
    disc, so that its Gauss map says more of the surface than of the noise.
    """
    n = len(points)
    sample = noise_sample(n)
    best = (1, np.inf)
    for stride in STRIDES:
        if k * stride + 1 > n:
            break
        if tick is not None:
            tick()
        if known is not None and stride in known:
            nu = known[stride]
        else:
            rows = strided_neighbours(tree, points[sample], sample, k, stride, workers=workers)
            nu = noise_floor(points, rows, [k], min_sine, quantile, sample=sample, tick=tick,
                             workers=workers)[k]
        if nu < best[1]:
            best = (stride, nu)
        if nu <= target:
            return stride, nu
    return best


def project_to_local_planes(points: np.ndarray, tree: cKDTree, k: int,
                            tick=None, workers: int | None = None,
                            neighbours: np.ndarray | None = None,
                            keep_creases: bool = False,
                            guide: np.ndarray | None = None,
                            filter_normals: bool = True) -> np.ndarray:
    """(N, 3) each point moved onto the plane of its k nearest neighbours
    (itself included): the plane through their centroid, along the normal
    of their least-squares plane filtered by the neighbours' normals
    (:func:`filtered_normals`). One step of denoising along the surface
    normal, which leaves the points' spread along the surface as it was.

    Used only where the noise floor is above the target, where the
    triangles' normals say more of the noise than of the surface (see
    Parameters.noise_target_deg).
    Blocks of points, so memory stays bounded. neighbours: the points'
    nearest other points (N, >= k - 1), nearest first, when already known
    (the detector's kNN of the same points): their first k - 1 and the point
    itself are the k nearest, which the tree is then not asked again for.

    keep_creases: a point's own plane cuts a crease to a chamfer about a
    neighbourhood wide (the feature points of ABC 0133 at 0.2 % noise end
    0.64 spacings off the true surface, against the noise's 0.19). Instead,
    each point moves by the weighted mean of its heights over the planes of
    its k nearest points (its own among them): a plane weighs
    exp(-ρ² / 2s² - d² / 2(2s)²), where ρ² is the plane's own mean squared
    residual, d the point's height over it and s² the cloud's median ρ².
    On a face every plane is about as flat and the mean is an average of
    them; beside a crease the planes that span it are rough and those of the
    other face lie far from the point, so it stays on its own face
    (0133: 0.26 spacings off; the faces stay at 0.07). See
    :data:`CREASE_KEEPING_NOISE` for where the detector uses it.

    guide: only with keep_creases, (N, 3) the same points after plain rounds of
    this projection, in the same order; tree and neighbours are then the
    guide's. The planes are the guide's, each weighed as the guide point
    sees it, and each of ``points`` moves by the weighted mean of its own
    heights over them: onto the planes of its own face, where the plain
    rounds had cut the crease to a chamfer that a round over the guide's own
    heights would keep (:func:`crease_keeping_moves`).

    filter_normals: the planes' normals are filtered first
    (:func:`filtered_normals`); their centroids and residuals stay the
    least-squares planes'. Off, a plain round moves each point onto its own
    least-squares plane. The detector turns it off for the plain rounds of
    a cloud that holds two sheets (see the module's docstring).
    """
    n = len(points)
    k = min(k, n)  # a tiny cloud: the whole cloud is every point's neighbourhood
    known = neighbours is not None and neighbours.shape[1] >= k - 1
    step = 16384  # short enough a block that ticks between blocks keep the 0.2 s cancel promise
    compiled = kernels.load(tick)
    points = np.ascontiguousarray(points, dtype=np.float64)
    guided = guide is not None
    if guided and (not keep_creases or np.shape(guide) != np.shape(points)):
        # A plain round has no weights for a guide to set: it would be ignored.
        raise ValueError("guide needs keep_creases and the points' shape")
    # The points whose planes are fitted, and whose rows the tree gives.
    fitted = np.ascontiguousarray(guide, dtype=np.float64) if guided else points
    # The rows the tree gave, kept where later passes over the blocks read
    # them again (the filter's passes, the crease-keeping moves); a plain
    # unfiltered round reads each block's rows once, and keeping them would
    # hold N·k indices for nothing.
    asked = {}
    again = keep_creases or filter_normals

    def known_rows(index):
        # The k nearest of the points ``index``: each itself, then its k - 1
        # nearest others.
        return np.concatenate([index[:, None], neighbours[index, :k - 1]], axis=1)

    def rows(start, stop):
        if known:
            return known_rows(np.arange(start, stop))
        if start in asked:
            return asked[start]
        _, idx = tree.query(fitted[start:stop], k=k, workers=1)
        idx = idx.reshape(stop - start, k)
        if again:
            asked[start] = idx
        return idx

    def sample_rows():
        # The noise sample's rows, for the filter's width.
        sample = noise_sample(n)
        if known:
            return known_rows(sample)
        _, idx = tree.query(fitted[sample], k=k, workers=workers if workers else 1)
        return idx.reshape(len(sample), k)

    def blocks(work):
        # A block a thread, its query on one core: the fit's numpy passes
        # are single-threaded, so the blocks run side by side instead.
        def run(start):
            if tick is not None:
                tick()
            stop = min(start + step, n)
            work(start, stop, rows(start, stop))
        for_each_block(run, range(0, n, step), workers)

    centre, normal, residual = local_planes(fitted, blocks, compiled)
    if filter_normals:
        normal = filtered_normals(normal, blocks, sample_rows(), compiled)
    if keep_creases:
        # The noise's scale; a cloud mostly exact but for a noisy part (its
        # median 0) must still give every point a finite weight on its own
        # plane, which holds the point: residual_own >= height_own² / k.
        scale = max(float(np.median(residual)), 1e-12 * float(residual.mean()),
                    np.finfo(float).tiny)

        def weighted(start, stop, idx):
            out[start:stop] = crease_keeping_moves(points, start, idx, (centre, normal, residual),
                                                   scale, compiled,
                                                   guide=fitted if guided else None)

        out = np.empty_like(points)
        blocks(weighted)
        return out

    height = np.einsum("bd,bd->b", points - centre, normal)
    return points - height[:, None] * normal


def filtered_normals(normal: np.ndarray, blocks, sample_rows: np.ndarray,
                     compiled) -> np.ndarray:
    """(N, 3) unit normals, the planes' normals ``normal`` (N, 3, either
    sign) after NORMAL_FILTER_PASSES passes of a bilateral filter on the
    sphere: each becomes the unit mean of its neighbourhood's normals (its
    own among them), each turned to its side and weighed by its angle θ to
    it with the von Mises-Fisher kernel exp((cos θ - 1) / w²), which is
    exp(-θ² / 2w²) for small θ and needs no arccos (a third of the pass's
    time). w is NORMAL_FILTER_WIDTH times the median, over the noise
    sample, of each sample point's median angle to its neighbours' normals
    (sample_rows (M, k), each point first), in radians.

    blocks(work): as in project_to_local_planes (rows (b, k), the point
    first). compiled: the kernels, or None; the two paths agree within
    rounding. Where the normals agree exactly (w = 0: a plane sampled
    without noise) they are given back as they are. On the bilateral
    filter of normals: Jones et al. 2004, Zheng et al. 2011; here the
    filtered normals only set the planes that the points move onto.
    """
    cosines = np.abs(np.einsum("md,mkd->mk", normal[sample_rows[:, 0]],
                               normal[sample_rows[:, 1:]]))
    spread = (np.median(np.arccos(np.minimum(cosines, 1.0)), axis=1) if cosines.size
              else np.zeros(0))
    width = NORMAL_FILTER_WIDTH * float(np.median(spread)) if spread.size else 0.0
    if not width > 0.0:
        return normal
    kappa = 1.0 / (width * width)
    for _ in range(NORMAL_FILTER_PASSES):
        before, after = normal, np.empty_like(normal)

        def one_pass(start, stop, idx, before=before, after=after):
            if compiled is not None:
                compiled.filter_normals(before, start, np.ascontiguousarray(idx, dtype=np.int64),
                                        kappa, after[start:stop])
                return
            near = before[idx]                                          # (b, k, 3)
            own = before[start:stop]
            c = (own[:, None, 0] * near[:, :, 0] + own[:, None, 1] * near[:, :, 1]) \
                + own[:, None, 2] * near[:, :, 2]
            w = np.where(c < 0.0, -1.0, 1.0) * np.exp((np.abs(c) - 1.0) * kappa)
            total = np.zeros((len(idx), 3))
            for j in range(idx.shape[1]):                 # the kernel's order of the sum
                total += w[:, j, None] * near[:, j]
            length = np.sqrt((total[:, 0] ** 2 + total[:, 1] ** 2) + total[:, 2] ** 2)
            after[start:stop] = total / length[:, None]

        blocks(one_pass)
        normal = after
    return normal


def crease_keeping_moves(points: np.ndarray, start: int, rows: np.ndarray, planes, scale: float,
                         compiled, guide: np.ndarray | None = None) -> np.ndarray:
    """(b, 3) the points start .. start + b of ``points`` (N, 3), each moved
    by the weighted mean of its heights over the planes of the points
    ``rows`` (b, k) indexes: project_to_local_planes' crease-keeping step.
    planes: (centre, normal, residual) of every point (local_planes); a
    plane weighs exp(-residual / 2 scale - height² / 8 scale). guide: (N, 3)
    the points whose heights set the weights, where they are not ``points``
    themselves (project_to_local_planes' guide). compiled: the kernels,
    which give the same bits, or None."""
    centre, normal, residual = planes
    if compiled is not None:
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        height, exponent = np.empty(rows.shape), np.empty(rows.shape)
        compiled.crease_keeping_heights(points if guide is None else guide, start, rows, centre,
                                        normal, residual, scale, height, exponent)
        if guide is not None:
            # The weights are the guide's; the heights that move are the points'.
            compiled.crease_keeping_heights(points, start, rows, centre, normal, residual, scale,
                                            height, np.empty(rows.shape))
        moved = np.empty((len(rows), 3))
        # numpy's exp, not the kernel's libm: they differ in the last bit for
        # about a quarter of the values.
        compiled.crease_keeping_moves(points, start, rows, normal, height, np.exp(exponent), moved)
        return moved
    own = points[start:start + len(rows)]
    tilt = normal[rows]                                              # (b, k, 3)
    height = np.einsum("bjd,bjd->bj", own[:, None, :] - centre[rows], tilt)
    seen = height
    if guide is not None:
        seen = np.einsum("bjd,bjd->bj", guide[start:start + len(rows)][:, None, :] - centre[rows],
                         tilt)
    log_w = -(residual[rows] / (2.0 * scale)) - seen ** 2 / (8.0 * scale)
    w = np.exp(log_w - log_w.max(axis=1, keepdims=True))
    w /= w.sum(axis=1, keepdims=True)
    return own - np.einsum("bj,bj,bjd->bd", w, height, tilt)


def local_planes(points: np.ndarray, blocks,
                 compiled) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The least-squares plane of each point's neighbourhood: centroids
    (N, 3), unit normals (N, 3), either sign, and the mean squared height of
    the neighbourhood above its plane (N,), in the points' units squared.
    blocks(work) calls work(start, stop, rows) for blocks of the N points,
    rows (b, k) the points of each one's neighbourhood (as
    project_to_local_planes does); compiled: the kernels, or None."""
    n = len(points)
    centre, normal, residual = np.empty((n, 3)), np.empty((n, 3)), np.empty(n)

    def fit(start, stop, idx):
        if compiled is not None:
            compiled.plane_fits(points, np.ascontiguousarray(idx, dtype=np.int64),
                                centre[start:stop], normal[start:stop], residual[start:stop])
            return
        centre[start:stop], normal[start:stop], residual[start:stop] = _planes_of(points[idx])

    blocks(fit)
    return centre, normal, residual


def _planes_of(nb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The least-squares planes of B neighbourhoods nb (B, k, 3): centroids
    (B, 3), unit normals (B, 3) and mean squared heights above them (B,)."""
    centre = nb.mean(axis=1)
    d = nb - centre[:, None, :]
    values, vec = np.linalg.eigh(np.einsum("bki,bkj->bij", d, d) / nb.shape[1])
    return centre, vec[:, :, 0], np.maximum(values[:, 0], 0.0)
