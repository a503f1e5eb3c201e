"""The flatness test (paper §3, "Flatness test").

"If the lines passing through p and spanned by n_ij with i < j are all almost
parallel, then the underlying surface is nearly flat at p." The test takes
the median direction of the lines, the principal axis of their orientation
tensor Σ u uᵀ (the axial analogue of a mean direction), and the *median* of
the lines' angles to it. Below the threshold (15 % of 90°, about 13°) the
point is flat and no feature candidate.

The paper speaks of the "standard deviation of these angles", a measure of
all the lines. We take the *median*: the normal of a triangle with a short
or steep edge is dominated by position noise, so on a noisy plane a few such
lines make the RMS large while most lines agree; the median is what the bulk
of the lines says (see core/detect/noise.py for the rest of the noise
handling).

The median says nothing of the lines beyond the middle one, though. A crease
sample whose neighbours lie mostly on one face (a face sampled more densely
than the other, an unevenly sampled rim) has most of its lines in that face
and passes the median's test. So where no noise remedy acts (the points are
not projected and the noise floor leaves the paper's threshold as it is),
the *mean* of the angles must pass too; a point that passes by the median
only is *deferred*: neither flat nor clustered at the first k, it is tested
at the smallest k with the first pass's other failures (detector.detect).
Unlike the RMS, a few noisy lines move the mean little: on the 100k
light-noise cloud of bench/speed.py 4,573 points are not flat by the
median, 2,853 more are deferred by the mean, and the RMS would have taken
22,054 more. Clustered at the first k as well, the deferred points gave
the corpus's folds 0.001 more and cost a fifth of a light cloud's time (1M
points: 5.2 to 5.5 s a run against 4.2 to 4.6). On ABC 7041 (an
unevenly sampled 120° flange rim) the recall is 0.746 without the mean's
test and 1.000 with it (docs/results.md, "The flatness test by the mean
angle").
"""

from __future__ import annotations

import numpy as np

from .gauss_map import unit_arccos


def principal_axes(lines: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(B, 3) unit principal axis of the weighted orientation tensor of each line set.

    lines: (B, n, 3) unit vectors; weights: (B, n) non-negative.
    """
    # The six entries of the symmetric tensor as plain weighted sums (an
    # einsum over three operands is slow here).
    x, y, z = lines[..., 0], lines[..., 1], lines[..., 2]
    wx, wy, wz = weights * x, weights * y, weights * z
    xx, yy, zz = (wx * x).sum(1), (wy * y).sum(1), (wz * z).sum(1)
    xy, xz, yz = (wx * y).sum(1), (wx * z).sum(1), (wy * z).sum(1)
    tensor = np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1),
                       np.stack([xz, yz, zz], -1)], -2)
    _, vectors = np.linalg.eigh(tensor)
    return vectors[:, :, -1]


def line_deviation(lines: np.ndarray, valid: np.ndarray, quantile: float = 0.5) -> np.ndarray:
    """(B,) the ``quantile`` (0.5: the median) of the valid lines' angles
    (radians) to their principal axis: the angle within which that share of
    them lie (the lower one of a pair). +inf where fewer than 3 lines are
    valid (no direction can be trusted)."""
    return _angle_at(*_sorted_cosines(lines, valid), quantile)


def _axis_cosines(lines: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(B, n) the |cosines| of the lines to the principal axis of the valid
    ones, in [0, 1] (the invalid lines' too: callers mask them)."""
    axis = principal_axes(lines, valid.astype(np.float64))
    cos = np.abs(lines[..., 0] * axis[:, None, 0] + lines[..., 1] * axis[:, None, 1]
                 + lines[..., 2] * axis[:, None, 2])
    return np.clip(cos, 0.0, 1.0)


def _sorted_cosines(lines: np.ndarray, valid: np.ndarray, cos: np.ndarray | None = None):
    """((B, n) the |cosines| of the lines to their principal axis, ascending,
    with -1 for the invalid ones; (B,) the number of valid lines). cos: the
    unsorted :func:`_axis_cosines`, when already found."""
    cos = np.where(valid, _axis_cosines(lines, valid) if cos is None else cos, -1.0)
    cos.sort(axis=1)
    return cos, valid.sum(axis=1)


def _angle_at(cos: np.ndarray, count: np.ndarray, quantile: float) -> np.ndarray:
    """(B,) the angle at ``quantile`` from :func:`_sorted_cosines`. arccos
    falls as cos rises, so it is the arccos of the cosine at the same rank
    counted from the top: one arccos per point. The rank, from the smallest
    angle, is (count - 1)·quantile rounded down (the median of an even count
    is the lower of its pair), as numba_kernels._deviation counts it."""
    n = cos.shape[1]
    rank = n - 1 - np.maximum(((count - 1) * quantile).astype(np.int64), 0)
    at = np.take_along_axis(cos, rank[:, None], axis=1)[:, 0]
    return np.where(count >= 3, np.arccos(np.clip(at, 0.0, 1.0)), np.inf)


def mean_line_angle(lines: np.ndarray, valid: np.ndarray,
                    cos: np.ndarray | None = None) -> np.ndarray:
    """(B,) the mean of the valid lines' angles (radians) to their principal
    axis; +inf where fewer than 3 lines are valid. The angles are
    gauss_map.unit_arccos's and summed in line order (an invalid line adds
    0), as numba_kernels._mean_angle sums them. cos: the lines'
    :func:`_axis_cosines`, when already found."""
    if cos is None:
        cos = _axis_cosines(lines, valid)
    angles = np.where(valid, unit_arccos(cos), 0.0)
    count = valid.sum(axis=1)
    total = np.cumsum(angles, axis=1)[:, -1] if angles.shape[1] else np.zeros(len(angles))
    return np.where(count >= 3, total / np.maximum(count, 1), np.inf)


def flat_lines(lines: np.ndarray, valid: np.ndarray, threshold: float,
               mean: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """The numpy twin of :func:`flat_points`, from the lines themselves:
    (B,) True where the neighbourhood passes the flatness test, the lines'
    median angle to their principal axis (:func:`line_deviation`) below
    ``threshold`` (radians); and with ``mean``, (B,) where the lines are
    flat by their mean angle too (else None), from one principal axis."""
    cos = _axis_cosines(lines, valid)
    by_median = _angle_at(*_sorted_cosines(lines, valid, cos), 0.5) < threshold
    if not mean:
        return by_median, None
    return by_median, by_median & (mean_line_angle(lines, valid, cos) < threshold)


def flat_points(compiled, points: np.ndarray, centres: np.ndarray, neighbours: np.ndarray,
                k: int, min_sine: float, threshold: float,
                mean: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """(B,) :func:`flat_lines` of the lines of points ``centres`` over their k
    nearest ``neighbours`` (B, >= k), by the compiled kernel ``compiled``
    (core/detect/kernels.py), which builds the lines as gauss_map.triangle_lines
    does and compares their median angle with ``threshold`` by counting the
    lines within it (numba_kernels.flat_flags); and with ``mean``, (B,)
    where they are flat by their mean angle too, else None."""
    flat = np.empty(len(centres), dtype=np.bool_)
    by_mean = np.empty(len(centres) if mean else 0, dtype=np.bool_)
    compiled.flat_flags(np.ascontiguousarray(points, dtype=np.float64),
                        np.ascontiguousarray(centres, dtype=np.int64),
                        np.ascontiguousarray(neighbours[:, :k], dtype=np.int64), k,
                        float(min_sine), float(threshold), flat, by_mean)
    return flat, (by_mean if mean else None)
