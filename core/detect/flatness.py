"""The flatness test (paper §3, "Flatness test").

"If the lines passing through p and spanned by n_ij with i < j are all almost
parallel, then the underlying surface is nearly flat at p." The test takes
the median direction of the lines, the principal axis of their orientation
tensor Σ u uᵀ (the axial analogue of a mean direction), and the *median* of
the lines' angles to it. Below the threshold (15 % of 90°, about 13°) the
point is flat and no feature candidate.

The paper speaks of the "standard deviation of these angles". We take the
median instead: the normal of a triangle with a short or steep edge is
dominated by position noise, so on a noisy plane a few such lines make the
RMS large while most lines agree; the median is what the bulk of the lines
says (see core/detect/noise.py for the rest of the noise handling).
"""

from __future__ import annotations

import numpy as np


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


def _sorted_cosines(lines: np.ndarray, valid: np.ndarray):
    """((B, n) the |cosines| of the lines to their principal axis, ascending,
    with -1 for the invalid ones; (B,) the number of valid lines)."""
    w = valid.astype(np.float64)
    axis = principal_axes(lines, w)
    cos = np.abs(lines[..., 0] * axis[:, None, 0] + lines[..., 1] * axis[:, None, 1]
                 + lines[..., 2] * axis[:, None, 2])
    cos = np.where(valid, np.clip(cos, 0.0, 1.0), -1.0)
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


def is_flat(lines: np.ndarray, valid: np.ndarray, threshold: float) -> np.ndarray:
    """(B,) True where the neighbourhood passes the flatness test: the lines'
    median angle to their principal axis (:func:`line_deviation`) below
    ``threshold`` (radians)."""
    return line_deviation(lines, valid) < threshold


def flat_points(compiled, points: np.ndarray, centres: np.ndarray, neighbours: np.ndarray,
                k: int, min_sine: float, threshold: float) -> np.ndarray:
    """(B,) is_flat of the lines of points ``centres`` over their k nearest
    ``neighbours`` (B, >= k), by the compiled kernel ``compiled``
    (core/detect/kernels.py), which builds the lines as gauss_map.triangle_lines
    does and compares their median angle with ``threshold`` by counting the
    lines within it (numba_kernels.flat_flags)."""
    flat = np.empty(len(centres), dtype=np.bool_)
    compiled.flat_flags(np.ascontiguousarray(points, dtype=np.float64),
                        np.ascontiguousarray(centres, dtype=np.int64),
                        np.ascontiguousarray(neighbours[:, :k], dtype=np.int64), k,
                        float(min_sine), float(threshold), flat)
    return flat
