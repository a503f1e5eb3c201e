"""The eigenvectors of a symmetric 3×3 matrix by cyclic Jacobi rotations,
for the compiled kernels (core/detect/numba_kernels.py): the principal axis
of a neighbourhood's Gauss-map lines in the flatness test (§3, "Flatness")
and of each cluster's lines in the cluster analysis (§3, "Analysis";
core/detect/numba_analysis.py), and the normal of a least-squares plane:
a face's in that analysis, a neighbourhood's in the denoising projection
(core/detect/noise.py) and the fold test (core/detect/folds.py).

Why not numba's ``np.linalg.eigh``: for a 3×3 matrix it allocates its
result and work arrays and calls LAPACK, which took 60 % of the flatness
test's time a point (docs/results.md, Speed). Jacobi rotations on a work
array the caller owns take a quarter of that. They are as accurate:
Jacobi's eigenvectors are good to a few units of rounding relative to the
eigenvalue gap (Demmel & Veselić 1992), and on 100,000 line tensors like
the flatness test's the principal axes agree with LAPACK's within a sine of
2·10⁻¹⁵ (tests/test_core_kernels.py).
"""

import math

import numba

njit = numba.njit(nogil=True, cache=True, error_model="numpy")

#: Sweeps at most; a 3×3 matrix converges in 4 to 6 (quadratically).
MAX_SWEEPS = 50


@njit
def symmetric_eigen(a, v):
    """Diagonalise the symmetric (3, 3) ``a`` in place: its diagonal ends as
    the eigenvalues (unordered) and the columns of ``v`` (3, 3) as their
    unit eigenvectors. Numerical Recipes' ``jacobi`` (Press et al., §11.1),
    including its rule that zeroes an off-diagonal entry once it is below
    the rounding of both diagonal entries it couples."""
    for i in range(3):
        for j in range(3):
            v[i, j] = 1.0 if i == j else 0.0
    for sweep in range(MAX_SWEEPS):
        if a[0, 1] == 0.0 and a[0, 2] == 0.0 and a[1, 2] == 0.0:
            return
        for p in range(2):
            for q in range(p + 1, 3):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                g = 100.0 * abs(apq)
                if sweep > 3 and abs(a[p, p]) + g == abs(a[p, p]) \
                        and abs(a[q, q]) + g == abs(a[q, q]):
                    a[p, q] = 0.0
                    a[q, p] = 0.0
                    continue
                h = a[q, q] - a[p, p]
                if abs(h) + g == abs(h):
                    t = apq / h
                else:
                    theta = 0.5 * h / apq
                    t = 1.0 / (abs(theta) + math.sqrt(1.0 + theta * theta))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                tau = s / (1.0 + c)
                r = 3 - p - q
                arp, arq = a[r, p], a[r, q]
                a[r, p] = a[p, r] = arp - s * (arq + arp * tau)
                a[r, q] = a[q, r] = arq + s * (arp - arq * tau)
                a[p, p] -= t * apq
                a[q, q] += t * apq
                a[p, q] = 0.0
                a[q, p] = 0.0
                for i in range(3):
                    vip, viq = v[i, p], v[i, q]
                    v[i, p] = vip - s * (viq + vip * tau)
                    v[i, q] = viq + s * (vip - viq * tau)


@njit
def largest(a):
    """The column of symmetric_eigen's ``v`` with the largest eigenvalue
    (the first of equal ones)."""
    best = 0
    for i in range(1, 3):
        if a[i, i] > a[best, best]:
            best = i
    return best


@njit
def smallest(a):
    """The column of symmetric_eigen's ``v`` with the smallest eigenvalue
    (the first of equal ones)."""
    best = 0
    for i in range(1, 3):
        if a[i, i] < a[best, best]:
            best = i
    return best
