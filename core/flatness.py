"""The flatness test (paper §3, "Flatness test").

"If the lines passing through p and spanned by n_ij with i < j are all almost
parallel, then the underlying surface is nearly flat at p." The test takes
the median direction of the lines, the principal axis of their orientation
tensor Σ u uᵀ (the axial analogue of a mean direction), and the RMS of the
lines' angles to it. Below the threshold (15 % of 90°, about 13°) the point is
flat and no feature candidate.
"""

from __future__ import annotations

import numpy as np


def principal_axes(lines: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(B, 3) unit principal axis of the weighted orientation tensor of each line set.

    lines: (B, n, 3) unit vectors; weights: (B, n) non-negative.
    """
    tensor = np.einsum("bn,bni,bnj->bij", weights, lines, lines)
    _, vectors = np.linalg.eigh(tensor)
    return vectors[:, :, -1]


def line_deviation(lines: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(B,) RMS angle (radians) of the valid lines to their principal axis;
    +inf where fewer than 3 lines are valid (no direction can be trusted)."""
    w = valid.astype(np.float64)
    axis = principal_axes(lines, w)
    cos = np.abs(np.einsum("bnd,bd->bn", lines, axis))
    angle = np.arccos(np.clip(cos, 0.0, 1.0))
    count = w.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt((w * angle ** 2).sum(axis=1) / count)
    return np.where(count >= 3, rms, np.inf)


def is_flat(lines: np.ndarray, valid: np.ndarray, threshold_deg: float) -> np.ndarray:
    """(B,) True where the neighbourhood passes the flatness test."""
    return line_deviation(lines, valid) < np.radians(threshold_deg)
