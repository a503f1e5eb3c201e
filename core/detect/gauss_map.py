"""The discrete Gauss map of a neighbourhood (paper §3.3), as lines.

For a point p and its k nearest neighbours p_1..p_k, every triangle
Δ_ij = (p, p_i, p_j) with i < j has the normal n_ij = (p_i − p) × (p_j − p)
(eq. 1). Since n_ji = −n_ij, the map is a set of k(k−1)/2 *lines* through the
centre of the Gauss sphere, and the distance between two of them is the angle
between lines (eq. 3), arccos |⟨u, v⟩| ∈ [0, π/2].

Near-collinear triangles carry no surface direction (their normal is fixed by
whatever tiny offset the third point has), so triangles whose angle at p has
a sine below ``min_sine`` are marked invalid. The sine is a ratio of lengths,
so the test does not depend on the cloud's scale.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

#: Two Gauss-map lines whose cosine is within this of cos σ count as closer
#: than σ, in the clustering's graph (clustering.py) and in the compiled
#: kernels alike: the graph may only be coarser than the clustering (a larger
#: component is still exact), never finer, whatever the rounding of arccos.
COSINE_SLACK = 1e-12

#: Cephes' rational approximation of asin on [0, 1/2] (S. L. Moshier, asin.c):
#: asin(t) = t + t·z·P(z)/Q(z) with z = t², and Q monic (z⁵ + Q[0] z⁴ + ...).
ASIN_P = (4.253011369004428248960e-3, -6.019598008014123785661e-1, 5.444622390564711410273e0,
          -1.626247967210700244449e1, 1.956261983317594739197e1, -8.198089802484824371615e0)
ASIN_Q = (-1.474091372988853791896e1, 7.049610280856842141659e1, -1.471791292232726029859e2,
          1.395105614657485689735e2, -4.918853881490881290097e1)
#: π/4 as a double, and what it leaves of π/4 (Cephes' PIO4 and MOREBITS).
QUARTER_PI = 7.85398163397448309616e-1
QUARTER_PI_REST = 6.123233995736765886130e-17


@lru_cache(maxsize=64)
def pair_indices(k: int) -> tuple[np.ndarray, np.ndarray]:
    """(I, J), each (k(k−1)/2,), the neighbour pairs i < j in a fixed order.

    The pairs of a smaller k' are the pairs with ``J < k'``, so one line set
    at the largest k serves every smaller k by masking.
    """
    i, j = np.triu_indices(k, 1)
    return i.astype(np.intp), j.astype(np.intp)


def triangle_lines(points: np.ndarray, centres: np.ndarray, neighbours: np.ndarray,
                   k: int, min_sine: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-map lines of a block of points.

    points: (N, 3) float64, the whole cloud.
    centres: (B,) indices of the points p.
    neighbours: (B, >= k) their neighbour indices, nearest first.
    Returns ``lines`` (B, n, 3) unit vectors and ``valid`` (B, n) bool, with
    n = k(k−1)/2; invalid lines are zero.
    """
    I, J = pair_indices(k)
    offsets = points[neighbours[:, :k]] - points[centres][:, None, :]     # (B, k, 3)
    # The cross products component by component: np.cross on (B, n, 3)
    # arrays is several times slower than six products of (B, n) arrays.
    ox, oy, oz = (np.ascontiguousarray(offsets[..., d]) for d in range(3))
    ax, ay, az = ox[:, I], oy[:, I], oz[:, I]
    bx, by, bz = ox[:, J], oy[:, J], oz[:, J]
    nx = ay * bz
    nx -= az * by
    ny = az * bx
    ny -= ax * bz
    nz = ax * by
    nz -= ay * bx
    length = np.sqrt(nx * nx + ny * ny + nz * nz)
    la = np.sqrt(ox * ox + oy * oy + oz * oz)
    scale = la[:, I] * la[:, J]
    with np.errstate(invalid="ignore", divide="ignore"):
        sine = np.where(scale > 0, length / np.where(scale > 0, scale, 1.0), 0.0)
    valid = sine >= max(min_sine, 1e-12)
    inv = np.where(valid, 1.0 / np.where(length > 0, length, 1.0), 0.0)
    lines = np.stack((nx * inv, ny * inv, nz * inv), axis=-1)
    return lines, valid


def compiled_triangle_lines(compiled, points: np.ndarray, centres: np.ndarray,
                            neighbours: np.ndarray, k: int,
                            min_sine: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`triangle_lines` by the compiled kernel ``compiled``
    (core/detect/kernels.py; numba_kernels.triangle_lines): the same
    operations in the same order, so the same lines and flags."""
    n = k * (k - 1) // 2
    lines = np.empty((len(centres), n, 3))
    valid = np.empty((len(centres), n), dtype=np.bool_)
    compiled.triangle_lines(np.ascontiguousarray(points, dtype=np.float64),
                            np.ascontiguousarray(centres, dtype=np.int64),
                            np.ascontiguousarray(neighbours[:, :k], dtype=np.int64), k,
                            float(min_sine), lines, valid)
    return lines, valid


def unit_arccos(cos: np.ndarray) -> np.ndarray:
    """arccos (radians) of cosines in [0, 1], any shape, by Cephes' acos:
    2·asin(√((1 − c)/2)) above 1/2, π/2 − asin(c) below, with asin from
    ASIN_P / ASIN_Q. Within 1 ulp of libm's acos (3/4 of the values equal;
    checked on 5·10⁶ cosines, tests/test_core_kernels.py).

    Why not np.arccos: the clustering takes the angle of every pair of a
    point's k(k−1)/2 lines, 17,955 at k = 20, and the compiled kernel spent
    six sevenths of its time in libm's acos, a call per value that also keeps
    the loop from being vectorised. This is a few multiplies, a division and
    a square root, the same operations in the same order in
    numba_kernels._unit_arccos, so that both paths get the same angles.
    It also gives the same angles on every CPU: np.arccos does not (on an
    AVX-512 machine numpy takes SVML's arccos, up to 2 ulp from libm).
    """
    c = np.asarray(cos, dtype=np.float64)
    big = c > 0.5
    t = np.where(big, np.sqrt(0.5 * (1.0 - c)), c)
    z = t * t
    p = ASIN_P[0] * z + ASIN_P[1]
    for coef in ASIN_P[2:]:
        p *= z
        p += coef
    q = z + ASIN_Q[0]
    for coef in ASIN_Q[1:]:
        q *= z
        q += coef
    p *= z
    p /= q
    p *= t
    p += t
    return np.where(big, 2.0 * p, ((QUARTER_PI - p) + QUARTER_PI_REST) + QUARTER_PI)


def line_distances(lines: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(B, n, n) float64 angles between lines (eq. 3); +inf on the diagonal and
    for every pair with an invalid line, so that such lines never merge."""
    cos = np.matmul(lines, lines.transpose(0, 2, 1))  # batched BLAS, not einsum
    np.abs(cos, out=cos)
    np.clip(cos, 0.0, 1.0, out=cos)
    dist = unit_arccos(cos)
    bad = ~valid
    dist[bad[:, :, None] | bad[:, None, :]] = np.inf
    n = dist.shape[1]
    dist[:, np.arange(n), np.arange(n)] = np.inf
    return dist
