"""The numba kernels behind core/detect/kernels.py (see there). Importing
this module imports numba, and core/detect/numba_analysis.py (the cluster
analysis, whose kernel it hands out with its own); nothing else in core/
does.

Every kernel is the numpy stage it replaces, operation for operation, so
that its results are the same: the lines of gauss_map.triangle_lines, the
flatness measure of flatness.flatness_measure, the clusters of
clustering.cluster_lines, the features of classify._analyse.
"""

import math

import numba
import numpy as np

from .gauss_map import ASIN_P, ASIN_Q, COSINE_SLACK, QUARTER_PI, QUARTER_PI_REST
from .numba_analysis import analyse_points  # noqa: F401  (kernels.load hands it out with the rest)
from .numba_eigen import largest, smallest, symmetric_eigen

njit = numba.njit(nogil=True, cache=True, error_model="numpy")


@njit
def _lines(points, centre, nbr, k, min_sine, lines, valid):
    """The Gauss-map lines of one point (core/gauss_map.triangle_lines,
    the same operations in the same order, so the same values)."""
    px, py, pz = points[centre, 0], points[centre, 1], points[centre, 2]
    ox = np.empty(k)
    oy = np.empty(k)
    oz = np.empty(k)
    la = np.empty(k)
    for a in range(k):
        q = nbr[a]
        ox[a] = points[q, 0] - px
        oy[a] = points[q, 1] - py
        oz[a] = points[q, 2] - pz
        la[a] = math.sqrt(ox[a] * ox[a] + oy[a] * oy[a] + oz[a] * oz[a])
    lo = max(min_sine, 1e-12)
    start = 0
    for i in range(k):
        xi, yi, zi, li = ox[i], oy[i], oz[i], la[i]
        # No branch in the row: each value is computed and then selected
        # (the same operations on the same operands, so the same bits).
        # The loop is still not vectorised (its assembly has no packed
        # division or root: the rows are 1 to k - 1 long, indexed from
        # i + 1, and written into (n, 3) rows). A structure-of-arrays form
        # over slices is, and was 15 % faster on the lines alone, about
        # 0.2 s at 1M points; not done (docs/results.md, Speed).
        for j in range(i + 1, k):
            t = start + j - i - 1
            nx = yi * oz[j] - zi * oy[j]
            ny = zi * ox[j] - xi * oz[j]
            nz = xi * oy[j] - yi * ox[j]
            length = math.sqrt(nx * nx + ny * ny + nz * nz)
            scale = li * la[j]
            sine = length / (scale if scale > 0 else 1.0)
            ok = (sine if scale > 0 else 0.0) >= lo
            valid[t] = ok
            inv = 1.0 / (length if length > 0 else 1.0)
            lines[t, 0] = nx * inv if ok else 0.0
            lines[t, 1] = ny * inv if ok else 0.0
            lines[t, 2] = nz * inv if ok else 0.0
        start += k - i - 1


@njit
def triangle_lines(points, centres, neighbours, k, min_sine, lines, valid):
    """lines[b] (n, 3) and valid[b] (n,), n = k(k-1)/2: the Gauss-map lines
    of point centres[b] over its k nearest ``neighbours[b, :k]``, the values
    of gauss_map.triangle_lines (the numpy form took a tenth of the
    clustering's time on noisy clouds, where a few per cent of the points
    are not flat and get clustered)."""
    for b in range(len(centres)):
        _lines(points, centres[b], neighbours[b], k, min_sine, lines[b], valid[b])


@njit
def _select(a, count, kth):
    """a[:count] partly reordered so that a[kth] is the value a full sort
    would put there (Hoare's quickselect): the median without a sort."""
    lo, hi = 0, count - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            break
    return a[kth]


@njit
def _principal_axis(lines, valid, n, tensor, vectors):
    """(count, ax, ay, az): the number of valid lines of one line set and
    the unit principal axis of their orientation tensor (the axis of
    flatness.principal_axes). tensor, vectors: (3, 3) work space. The axis
    comes from Jacobi rotations (core/detect/numba_eigen.py), not LAPACK:
    the same axis within rounding, a quarter of the time. The sums stay in
    scalars, not numba_analysis._add_outer's array: through the array the
    flatness kernel took 10 % longer (5.5 against 5.0 µs a point,
    alternating runs)."""
    xx = yy = zz = xy = xz = yz = 0.0
    count = 0
    for t in range(n):
        if valid[t]:
            x, y, z = lines[t, 0], lines[t, 1], lines[t, 2]
            xx += x * x
            yy += y * y
            zz += z * z
            xy += x * y
            xz += x * z
            yz += y * z
            count += 1
    if count < 3:
        return count, 0.0, 0.0, 0.0
    tensor[0, 0], tensor[1, 1], tensor[2, 2] = xx, yy, zz
    tensor[0, 1] = tensor[1, 0] = xy
    tensor[0, 2] = tensor[2, 0] = xz
    tensor[1, 2] = tensor[2, 1] = yz
    symmetric_eigen(tensor, vectors)
    top = largest(tensor)
    return count, vectors[0, top], vectors[1, top], vectors[2, top]


@njit
def _median_angle(lines, valid, n, count, ax, ay, az, cos):
    """The median of the valid lines' angles to the axis (ax, ay, az), as
    flatness.line_deviation ranks it; cos: (n,) work space."""
    c = 0
    for t in range(n):
        if valid[t]:
            v = abs(lines[t, 0] * ax + lines[t, 1] * ay + lines[t, 2] * az)
            cos[c] = min(max(v, 0.0), 1.0)
            c += 1
    mid = _select(cos, count, count - 1 - (count - 1) // 2)
    return math.acos(min(max(mid, 0.0), 1.0))


@njit
def _mean_angle(lines, valid, n, count, ax, ay, az, angles):
    """The mean of the valid lines' angles to the axis (ax, ay, az), as
    flatness.mean_line_angle sums them: in line order, an invalid line
    adding 0, each angle by _unit_arccos. angles: (n,) work space. The
    angles first, then their sum: a sum in the same loop is a chain of
    dependent additions, which keeps the angles' loop from being vectorised."""
    for t in range(n):
        v = min(max(abs(lines[t, 0] * ax + lines[t, 1] * ay + lines[t, 2] * az), 0.0), 1.0)
        a = _unit_arccos(v)
        angles[t] = a if valid[t] else 0.0
    total = 0.0
    for t in range(n):
        total += angles[t]
    return total / count


#: _mean_below's bounds hold the mean angle within √2 and π/2 times the
#: mean of √(1 − cos) (arccos(c) / √(1 − c) falls from π/2 at c = 0 to √2
#: at c = 1); this relative slack, far above the rounding of a reordered sum
#: of a few hundred terms, keeps a decision by the bounds the exact one's.
MEAN_BOUND_SLACK = 1e-9


@numba.njit(nogil=True, cache=True, error_model="numpy", fastmath=True)
def _root_sum(lines, valid, n, ax, ay, az):
    """The sum of √(1 − |cos|) of the valid lines' angles to the axis. With
    fastmath the sum may be reordered, so that the loop vectorises; its
    value only bounds the exact mean (MEAN_BOUND_SLACK)."""
    total = 0.0
    for t in range(n):
        v = min(max(abs(lines[t, 0] * ax + lines[t, 1] * ay + lines[t, 2] * az), 0.0), 1.0)
        r = math.sqrt(1.0 - v)
        total += r if valid[t] else 0.0
    return total


@njit
def _mean_below(lines, valid, n, threshold, angles, count, ax, ay, az, top):
    """Whether the mean of the valid lines' angles (count >= 3 of them) to
    their principal axis (ax, ay, az), whose eigenvalue is ``top``, is below
    ``threshold`` (flatness.mean_line_angle < threshold). Decided from
    bounds on the mean where they settle it (most points, which are far
    from the threshold), and by the angles themselves within them: taking
    all 190 arccos of every point, the flatness test took 4.1 µs a point
    instead of 2.4 to 2.9 (100k points, one thread).

    First the bounds that cost nothing: the lines' squared sines to the
    axis sum to count − top, and θ ≤ (π/2)·sin θ, so by Cauchy–Schwarz the
    mean is at most (π/2)·√((count − top) / count); sin²θ ≤ θ, so it is at
    least (count − top) / count. Then those of √(1 − |cos|)."""
    sines = max(count - top, 0.0) / count
    if 0.5 * math.pi * math.sqrt(sines + 1e-12) * (1.0 + MEAN_BOUND_SLACK) < threshold:
        return True
    if sines * (1.0 - MEAN_BOUND_SLACK) - 1e-12 >= threshold:
        return False
    roots = _root_sum(lines, valid, n, ax, ay, az)
    limit = count * threshold
    if 0.5 * math.pi * roots * (1.0 + MEAN_BOUND_SLACK) < limit:
        return True
    if math.sqrt(2.0) * roots * (1.0 - MEAN_BOUND_SLACK) >= limit:
        return False
    return _mean_angle(lines, valid, n, count, ax, ay, az, angles) < threshold


@njit
def _deviation(lines, valid, n, cos, tensor, vectors):
    """core/flatness.line_deviation of one line set (the median angle); cos:
    (n,) and tensor, vectors: (3, 3) work space."""
    count, ax, ay, az = _principal_axis(lines, valid, n, tensor, vectors)
    if count < 3:
        return np.inf
    return _median_angle(lines, valid, n, count, ax, ay, az, cos)


#: flat_flags decides by counting where the median cosine is further than
#: this from the threshold's cosine, and by the median angle itself (the
#: quickselect and arccos of _deviation) within it: far above the rounding
#: of either (1e-16), so both give the same answer.
COUNT_MARGIN = 1e-9


@njit
def _is_flat(lines, valid, n, threshold, cos_above, cos_below, cos, count, ax, ay, az):
    """_deviation(...) < threshold about the lines' principal axis (ax, ay,
    az) of ``count`` valid lines, already found, without the median where
    it can be avoided: the median cosine (the rank (count-1)//2 from the
    top) lies above a bound c exactly when at least count - rank cosines
    do. The median's quickselect and arccos took half of the flatness
    kernel's time (5.4 µs a point, 2.7 without them); by counting it takes
    3.3 to 3.6."""
    if count < 3:
        return False
    need = 1 + (count - 1) // 2
    above = 0
    above_low = 0
    for t in range(n):
        if valid[t]:
            v = min(max(abs(lines[t, 0] * ax + lines[t, 1] * ay + lines[t, 2] * az), 0.0), 1.0)
            above += v > cos_above
            above_low += v > cos_below
    if above >= need:
        return True
    if above_low < need:
        return False
    return _median_angle(lines, valid, n, count, ax, ay, az, cos) < threshold


@njit
def deviation(points, centres, neighbours, k, min_sine, out):
    """out[b] = the flatness measure (radians, flatness.line_deviation) of
    point centres[b]'s lines, over its k nearest ``neighbours[b, :k]``;
    +inf with fewer than 3 valid lines."""
    n = k * (k - 1) // 2
    lines = np.empty((n, 3))
    valid = np.empty(n, dtype=np.bool_)
    cos = np.empty(n)
    tensor, vectors = np.empty((3, 3)), np.empty((3, 3))
    for b in range(len(centres)):
        _lines(points, centres[b], neighbours[b], k, min_sine, lines, valid)
        out[b] = _deviation(lines, valid, n, cos, tensor, vectors)


@njit
def flat_flags(points, centres, neighbours, k, min_sine, threshold, out, by_mean):
    """out[b] = whether point centres[b] is flat: the lines' median angle to
    their principal axis (deviation, decided as _is_flat does) below
    ``threshold`` (radians). by_mean: (B,) to get, where out[b] is True,
    whether their mean angle is below it too (flatness.mean_line_angle;
    False where out[b] is False), or (0,) to skip it. Fewer than 3 valid lines
    are never flat."""
    n = k * (k - 1) // 2
    lines = np.empty((n, 3))
    valid = np.empty(n, dtype=np.bool_)
    cos = np.empty(n)
    tensor, vectors = np.empty((3, 3)), np.empty((3, 3))
    c = math.cos(min(threshold, 0.5 * math.pi))
    mean = len(by_mean) > 0
    for b in range(len(centres)):
        _lines(points, centres[b], neighbours[b], k, min_sine, lines, valid)
        count, ax, ay, az = _principal_axis(lines, valid, n, tensor, vectors)
        out[b] = _is_flat(lines, valid, n, threshold, c + COUNT_MARGIN, c - COUNT_MARGIN, cos,
                          count, ax, ay, az)
        if mean:
            # _principal_axis leaves the tensor's eigenvalues on its diagonal.
            top = max(tensor[0, 0], max(tensor[1, 1], tensor[2, 2]))
            by_mean[b] = out[b] and _mean_below(lines, valid, n, threshold, cos, count, ax, ay,
                                                az, top)


@njit
def deviation_levels(points, centres, neighbours, k_top, ks, min_sine, out):
    """out[b, l] = deviation at k = ks[l] <= k_top: the lines of a smaller
    k are those of k_top whose pair (i, j) has j < k (gauss_map.pair_indices)."""
    n = k_top * (k_top - 1) // 2
    lines = np.empty((n, 3))
    valid = np.empty(n, dtype=np.bool_)
    masked = np.empty(n, dtype=np.bool_)
    cos = np.empty(n)
    tensor, vectors = np.empty((3, 3)), np.empty((3, 3))
    for b in range(len(centres)):
        _lines(points, centres[b], neighbours[b], k_top, min_sine, lines, valid)
        for l in range(len(ks)):
            t = 0
            for i in range(k_top):
                for j in range(i + 1, k_top):
                    masked[t] = valid[t] and j < ks[l]
                    t += 1
            out[b, l] = _deviation(lines, masked, n, cos, tensor, vectors)


@njit
def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@numba.njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _unit_arccos(c):
    """gauss_map.unit_arccos of one cosine in [0, 1], operation for
    operation. Both branches are computed and one is selected, so that a loop
    over a row of cosines compiles to vector instructions."""
    root = math.sqrt(0.5 * (1.0 - c))
    big = c > 0.5
    t = root if big else c
    z = t * t
    p = ((((ASIN_P[0] * z + ASIN_P[1]) * z + ASIN_P[2]) * z + ASIN_P[3]) * z + ASIN_P[4]) * z \
        + ASIN_P[5]
    q = ((((z + ASIN_Q[0]) * z + ASIN_Q[1]) * z + ASIN_Q[2]) * z + ASIN_Q[3]) * z + ASIN_Q[4]
    a = t * (z * p / q) + t
    return 2.0 * a if big else ((QUARTER_PI - a) + QUARTER_PI_REST) + QUARTER_PI


@njit
def _average_linkage(lines, members, size, sigma, D, weight, alive, chain, root, merged,
                     along):
    """Average linkage cut at σ (eq. 4) of the lines ``members[:size]``,
    by the nearest-neighbour chain; root[i] gets the smallest member of
    member i's cluster. Reciprocal nearest neighbours further apart than
    σ leave: nothing joins them within σ any more (Lance–Williams for
    average linkage never goes below the smaller of two distances).

    alive (size,): work space, the clusters still active, in index order,
    so that each scan visits only them and breaks ties as a scan of all
    would (the first of equal distances). along (3, size): work space, the
    members' lines by coordinate. D (at least size² values): work space,
    viewed as the (size, size) distance matrix, so that a small
    component's rows lie together.
    merged (size, 3): row j gets the j-th merge (the two clusters' smallest
    members, as indices into ``members``, and its height); returns their
    count."""
    D = D[:size * size].reshape((size, size))
    lx, ly, lz = along[0, :size], along[1, :size], along[2, :size]
    for a in range(size):
        ia = members[a]
        lx[a], ly[a], lz[a] = lines[ia, 0], lines[ia, 1], lines[ia, 2]
        weight[a] = 1.0
        alive[a] = a
        root[a] = a
    for a in range(size):
        # Each distance once, above the diagonal, and copied below it: the
        # arccos (a root and a division per pair) is the cost, and the
        # clustering took about 10 % less than with both halves computed
        # (the values are the same: D is symmetric to the bit, the dot
        # product's terms being the same products added in the same order).
        x, y, z = lx[a], ly[a], lz[a]
        row = D[a, a + 1:size]
        rx, ry, rz = lx[a + 1:size], ly[a + 1:size], lz[a + 1:size]
        for b in range(row.shape[0]):
            c = abs(x * rx[b] + y * ry[b] + z * rz[b])
            row[b] = _unit_arccos(min(max(c, 0.0), 1.0))
        D[a, a] = np.inf
        for b in range(row.shape[0]):
            D[a + 1 + b, a] = row[b]
    left = size
    top = 0
    count = 0
    while left > 1:
        if top == 0:
            chain[0] = alive[0]
            top = 1
        a = chain[top - 1]
        prev = chain[top - 2] if top >= 2 else -1
        best = np.inf
        nearest = -1
        if prev >= 0:
            best = D[a, prev]
            nearest = prev
        # Selects, not branches: which c is nearer is data, and a
        # mispredicted branch per candidate cost more than the scan itself
        # (D[a, a] is inf, so a is never chosen).
        row = D[a]
        for j in range(left):
            c = alive[j]
            v = row[c]
            better = v < best
            best = v if better else best
            nearest = c if better else nearest
        if nearest < 0:
            break
        if nearest != prev:
            chain[top] = nearest
            top += 1
            continue
        top -= 2
        if best > sigma:
            w = 0
            for j in range(left):
                c = alive[j]
                alive[w] = c
                w += (c != a) & (c != prev)
            left = w
            continue
        x, y = (a, prev) if a < prev else (prev, a)
        wx, wy = weight[x], weight[y]
        w = 0
        rx, ry = D[x], D[y]
        total = wx + wy
        for j in range(left):
            c = alive[j]
            # At c = x and c = y the sum meets D's inf diagonal and gives
            # inf: D[x, x] stays inf, and y leaves. x < y, so D[y, x] is
            # read before it is overwritten.
            d = (wx * rx[c] + wy * ry[c]) / total
            rx[c] = d
            D[c, x] = d
            alive[w] = c
            w += c != y
        left = w
        weight[x] = total
        root[y] = x
        merged[count, 0] = x
        merged[count, 1] = y
        merged[count, 2] = best
        count += 1
    for i in range(size):
        r = i
        while root[r] != r:
            r = root[r]
        root[i] = r
    return count


@njit
def _components(lines, valid, b, limit, parent, edges, comp_size, comp_of, start, fill,
                members, edge_count, along):
    """The connected components of point b's valid lines under the graph
    joining lines whose |cos| >= limit: members[start[r]:start[r] +
    comp_size[r]] are component r's lines in line order, edge_count[r] its
    edges (a clique has s(s-1)/2). along (4, n): work space.

    parent[t] is line t's component so far, labelled by its smallest line;
    a row's edges are only counted, in a vectorised pass, and walked one by
    one only where one of them leaves the row's component (about 40 rows
    of 190 on a noisy cloud, against every edge of every row). Each pass
    runs over slices that start at 0, since a loop from s + 1 indexes with
    a value numba cannot prove non-negative and is not vectorised (a count
    over range(s + 1, n) took twice as long as over the slice)."""
    n = valid.shape[1]
    lx, ly, lz, cos = along[0], along[1], along[2], along[3]
    row = valid[b]
    for t in range(n):
        parent[t] = t
        edges[t] = 0
        comp_size[t] = 0
        lx[t], ly[t], lz[t] = lines[b, t, 0], lines[b, t, 1], lines[b, t, 2]
    for s in range(n):
        if not row[s]:
            continue
        x, y, z = lx[s], ly[s], lz[s]
        rx, ry, rz, rc = lx[s + 1:], ly[s + 1:], lz[s + 1:], cos[s + 1:]
        for j in range(rc.shape[0]):
            rc[j] = abs(x * rx[j] + y * ry[j] + z * rz[j])
        rs = parent[s]
        rv, rp = row[s + 1:], parent[s + 1:]
        e = 0
        apart = 0
        for j in range(rc.shape[0]):
            near = (rc[j] >= limit) & rv[j]
            e += near
            apart += near & (rp[j] != rs)
        edges[s] = e
        if not apart:
            continue
        for j in range(rc.shape[0]):
            if (rc[j] >= limit) & rv[j]:
                p = rp[j]
                if p == s + 1 + j:
                    # A line after s that is its own label is alone (a row
                    # before s that reached it labelled it below s), so it
                    # joins without relabelling the tail: most joins are
                    # such, and the components took a third less time.
                    rp[j] = rs
                elif p != rs:
                    # The two components become one, labelled by the smaller
                    # label; every line of the larger one lies at or after it.
                    lo, hi = (p, rs) if p < rs else (rs, p)
                    tail = parent[hi:]
                    for u in range(tail.shape[0]):
                        v = tail[u]
                        tail[u] = lo if v == hi else v
                    rs = lo
    for t in range(n):
        if row[t]:
            comp_of[t] = parent[t]
            comp_size[comp_of[t]] += 1
    total = 0
    for t in range(n):
        start[t] = total
        total += comp_size[t]
        fill[t] = start[t]
    start[n] = total
    for t in range(n):
        edge_count[t] = 0
    for t in range(n):
        if row[t]:
            r = comp_of[t]
            members[fill[r]] = t
            fill[r] += 1
            edge_count[r] += edges[t]


@njit
def _component_scratch(n):
    """The work arrays of _components for n lines."""
    return (np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64),
            np.empty(n + 1, dtype=np.int64), np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty((4, n)))


@njit
def _linkage_scratch(n):
    """The work arrays of _average_linkage for n lines."""
    return (np.empty(n * n), np.empty(n), np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty((n, 3)),
            np.empty((3, n)))


@njit
def cluster_labels(lines, valid, sigma, out):
    """out[b, t] = the smallest line index of line t's cluster, -1 for
    invalid lines: average linkage of each point's valid lines under the
    line-angle distance, cut at sigma[b] (core/clustering.cluster_lines).

    The lines are first split into the connected components of the graph
    joining lines within σ (no cluster at the cut spans two); a component
    whose every pair is within σ is one cluster, the rest are clustered."""
    B, n = valid.shape
    parent, edges, members, comp_size, start, fill, comp_of, edge_count, rows = _component_scratch(n)
    D, weight, alive, chain, root, merged, along = _linkage_scratch(n)
    for b in range(B):
        # Pairs within σ: cos >= cos σ, with the same slack as the numpy path.
        limit = math.cos(min(sigma[b], math.pi / 2)) - COSINE_SLACK
        _components(lines, valid, b, limit, parent, edges, comp_size, comp_of, start, fill,
                    members, edge_count, rows)
        for t in range(n):
            out[b, t] = -1
        for r in range(n):
            s = comp_size[r]
            if s == 0:
                continue
            first = members[start[r]]
            if s <= 2 or edge_count[r] == s * (s - 1) // 2:
                for q in range(start[r], start[r] + s):
                    out[b, members[q]] = first
                continue
            _average_linkage(lines[b], members[start[r]:start[r] + s], s, sigma[b], D, weight,
                             alive, chain, root, merged, along)
            for q in range(s):
                out[b, members[start[r] + q]] = members[start[r] + root[q]]


@njit
def cluster_merges(lines, valid, low, centre, sigma, base, mid, mx, my, mh, count, first):
    """Every merge of height at most sigma of each point's average-linkage
    dendrogram (the clustering of cluster_labels), lowest first: merge j of
    point b joins the clusters labelled mx[b, j] and my[b, j] (each its
    smallest line, mx the smaller) at height mh[b, j]; count[b] merges, of
    which the first first[b] are at most ``low``; base[b] and mid[b] the
    labels cut at low and at centre (-1 for invalid lines). Average linkage
    is reducible, so its clusters cut at any σ up to sigma are those of the
    merges up to σ: one dendrogram gives every cut."""
    B, n = valid.shape
    parent, edges, members, comp_size, start, fill, comp_of, edge_count, rows = _component_scratch(n)
    D, weight, alive, chain, root, merged, along = _linkage_scratch(n)
    ax = np.empty(n, dtype=np.int64)
    ay = np.empty(n, dtype=np.int64)
    ah = np.empty(n)
    for b in range(B):
        limit = math.cos(min(sigma, math.pi / 2)) - COSINE_SLACK
        _components(lines, valid, b, limit, parent, edges, comp_size, comp_of, start, fill,
                    members, edge_count, rows)
        m = 0
        for r in range(n):
            s = comp_size[r]
            if s < 2:
                continue
            got = _average_linkage(lines[b], members[start[r]:start[r] + s], s, sigma, D,
                                   weight, alive, chain, root, merged, along)
            for j in range(got):
                ax[m] = members[start[r] + int(merged[j, 0])]
                ay[m] = members[start[r] + int(merged[j, 1])]
                ah[m] = merged[j, 2]
                m += 1
        order = np.argsort(ah[:m], kind="mergesort")
        # In height order, a merge's clusters are labelled by their smallest
        # lines as of then: resolve each recorded pair through the merges
        # before it.
        for t in range(n):
            parent[t] = t
        at_low = False
        at_centre = False
        for j in range(m + 1):
            # Before merge j (or after the last), the cuts that fall here.
            h = ah[order[j]] if j < m else np.inf
            if not at_low and h > low:
                at_low = True
                first[b] = j
                _cut_labels(parent, valid, b, base)
            if not at_centre and h > centre:
                at_centre = True
                _cut_labels(parent, valid, b, mid)
            if j == m:
                break
            x, y = _find(parent, ax[order[j]]), _find(parent, ay[order[j]])
            if y < x:
                x, y = y, x
            parent[y] = x
            mx[b, j] = x
            my[b, j] = y
            mh[b, j] = h
        count[b] = m


@njit
def _cut_labels(parent, valid, b, out):
    """out[b, t] = the label of line t under the merges made so far (its
    cluster's smallest line), -1 for invalid lines."""
    for t in range(valid.shape[1]):
        out[b, t] = _find(parent, t) if valid[b, t] else -1


@njit
def repeated_share(points, centres, neighbours, k, min_sine, cos_limit, out):
    """out[b] = the share of point centres[b]'s valid lines that have another
    of its lines with |cos| >= cos_limit (core/noise.exact_share); 0 with no
    valid line."""
    n = k * (k - 1) // 2
    lines = np.empty((n, 3))
    valid = np.empty(n, dtype=np.bool_)
    for b in range(len(centres)):
        _lines(points, centres[b], neighbours[b], k, min_sine, lines, valid)
        count = 0
        repeated = 0
        for s in range(n):
            if not valid[s]:
                continue
            count += 1
            for t in range(n):
                if t != s and valid[t] and abs(lines[s, 0] * lines[t, 0] + lines[s, 1] * lines[t, 1]
                                               + lines[s, 2] * lines[t, 2]) >= cos_limit:
                    repeated += 1
                    break
        out[b] = repeated / count if count else 0.0


@numba.njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _scatter_about(points, row, m, cx, cy, cz, divisor, scatter):
    """scatter (3, 3): the sums of products of the points ``row[:m]``
    indexes, about (cx, cy, cz), over ``divisor``. Scalar sums, as in
    _deviation (with _add_outer the fold moments took 4 % longer)."""
    xx = yy = zz = xy = xz = yz = 0.0
    for j in range(m):
        q = row[j]
        dx, dy, dz = points[q, 0] - cx, points[q, 1] - cy, points[q, 2] - cz
        xx += dx * dx
        yy += dy * dy
        zz += dz * dz
        xy += dx * dy
        xz += dx * dz
        yz += dy * dz
    scatter[0, 0], scatter[1, 1], scatter[2, 2] = xx / divisor, yy / divisor, zz / divisor
    scatter[0, 1] = scatter[1, 0] = xy / divisor
    scatter[0, 2] = scatter[2, 0] = xz / divisor
    scatter[1, 2] = scatter[2, 1] = yz / divisor


@numba.njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _centred_scatter(points, row, divisor, scatter):
    """The centroid (x, y, z) of the points ``row`` (M,) indexes, and their
    scatter about it over ``divisor`` into scatter (3, 3): 1 gives the sums
    of products (a division by 1 is exact), M their covariance."""
    m = row.shape[0]
    cx = cy = cz = 0.0
    for j in range(m):
        q = row[j]
        cx += points[q, 0]
        cy += points[q, 1]
        cz += points[q, 2]
    cx /= m
    cy /= m
    cz /= m
    _scatter_about(points, row, m, cx, cy, cz, divisor, scatter)
    return cx, cy, cz


@numba.njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _least_squares_plane(points, row, scatter, vectors):
    """The centroid (x, y, z) and unit normal (x, y, z) of the least-squares
    plane of the points ``row`` indexes: the scatter's least principal
    direction, by Jacobi rotations (scatter and vectors (3, 3) are work)."""
    cx, cy, cz = _centred_scatter(points, row, 1.0, scatter)
    nx, ny, nz = _least_axis(scatter, vectors)
    return cx, cy, cz, nx, ny, nz


@numba.njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _least_axis(scatter, vectors):
    """The unit direction (x, y, z) of the least principal axis of the
    symmetric (3, 3) ``scatter``, by Jacobi rotations (scatter is
    diagonalised in place; vectors (3, 3) is work)."""
    symmetric_eigen(scatter, vectors)
    low = smallest(scatter)
    return vectors[0, low], vectors[1, low], vectors[2, low]


@njit
def plane_fits(points, neighbourhoods, centre, normal, residual):
    """For each row b of ``neighbourhoods``, the least-squares plane of the
    points it indexes (noise.local_planes, whose numpy path it replaces;
    the normal from Jacobi rotations, so the same within rounding): its
    centroid centre[b], unit normal normal[b] (either sign), and the mean
    squared height of the points above it, residual[b]."""
    m = neighbourhoods.shape[1]
    scatter, vectors = np.empty((3, 3)), np.empty((3, 3))
    for b in range(neighbourhoods.shape[0]):
        cx, cy, cz, nx, ny, nz = _least_squares_plane(points, neighbourhoods[b], scatter, vectors)
        total = 0.0
        for j in range(m):
            q = neighbourhoods[b, j]
            h = (points[q, 0] - cx) * nx + (points[q, 1] - cy) * ny + (points[q, 2] - cz) * nz
            total += h * h
        centre[b, 0], centre[b, 1], centre[b, 2] = cx, cy, cz
        normal[b, 0], normal[b, 1], normal[b, 2] = nx, ny, nz
        residual[b] = total / m


@njit
def filter_normals(normal, start, rows, kappa, out):
    """One pass of noise.filtered_normals, whose numpy path it replaces (the
    same operations in the same order, but libm's exp: the two paths agree
    within rounding, not to the bit), for the points start .. start +
    len(rows): out[i] the unit mean of the normals of the points rows[i],
    each turned to the side of the point's own and weighed exp(kappa (cos θ
    - 1)) by its angle θ to it."""
    b, k = rows.shape
    for i in range(b):
        p = start + i
        px, py, pz = normal[p, 0], normal[p, 1], normal[p, 2]
        sx, sy, sz = 0.0, 0.0, 0.0
        for j in range(k):
            q = rows[i, j]
            qx, qy, qz = normal[q, 0], normal[q, 1], normal[q, 2]
            c = (px * qx + py * qy) + pz * qz
            s = 1.0
            if c < 0.0:
                s = -1.0
                c = -c
            w = s * np.exp((c - 1.0) * kappa)
            sx += w * qx
            sy += w * qy
            sz += w * qz
        length = np.sqrt((sx * sx + sy * sy) + sz * sz)
        out[i, 0], out[i, 1], out[i, 2] = sx / length, sy / length, sz / length


@njit
def crease_keeping_heights(points, start, rows, centre, normal, residual, scale, height, exponent):
    """The first half of noise.crease_keeping_moves (the crease-keeping
    projection's step), whose numpy path it replaces, for the points start
    .. start + len(rows):
    height[i, j] the point's height over the plane (centre, normal,
    residual: noise.local_planes) of the point rows[i, j], and exponent[i,
    j] its weight's log, -residual / 2 scale - height² / 8 scale, less the
    row's largest. The same operations in the same order as the numpy path,
    and the caller takes numpy's exp of it, so both paths give the same bits."""
    b, k = rows.shape
    for i in range(b):
        p = start + i
        px, py, pz = points[p, 0], points[p, 1], points[p, 2]
        top = -np.inf
        for j in range(k):
            q = rows[i, j]
            # numpy's einsum sums a row of three as (x + z) + y.
            h = ((px - centre[q, 0]) * normal[q, 0] + (pz - centre[q, 2]) * normal[q, 2]) \
                + (py - centre[q, 1]) * normal[q, 1]
            height[i, j] = h
            v = -(residual[q] / (2.0 * scale)) - h ** 2 / (8.0 * scale)
            exponent[i, j] = v
            top = max(top, v)
        for j in range(k):
            exponent[i, j] -= top


@njit
def crease_keeping_moves(points, start, rows, normal, height, weight, out):
    """The second half: out[i] = the point moved by the weighted mean of its
    heights over the planes, weight = exp(exponent) (unnormalised). The sum
    of a row's weights is numpy's pairwise sum of a short row (eight running
    sums, then a tree), and the mean's terms are added in the numpy path's
    order, so both paths give the same bits."""
    b, k = rows.shape
    partial = np.empty(8)
    for i in range(b):
        w = weight[i]
        if k < 8:
            total = 0.0
            for j in range(k):
                total += w[j]
        else:
            for u in range(8):
                partial[u] = w[u]
            j = 8
            while j + 8 <= k:
                for u in range(8):
                    partial[u] += w[j + u]
                j += 8
            total = ((partial[0] + partial[1]) + (partial[2] + partial[3])) \
                + ((partial[4] + partial[5]) + (partial[6] + partial[7]))
            while j < k:
                total += w[j]
                j += 1
        sx, sy, sz = 0.0, 0.0, 0.0
        for j in range(k):
            q = rows[i, j]
            wh = (w[j] / total) * height[i, j]
            sx += wh * normal[q, 0]
            sy += wh * normal[q, 1]
            sz += wh * normal[q, 2]
        p = start + i
        out[i, 0] = points[p, 0] - sx
        out[i, 1] = points[p, 1] - sy
        out[i, 2] = points[p, 2] - sz


@njit
def plane_moments(points, neighbourhoods, sheet_rank, offset, ratio):
    """folds._plane_moments, whose numpy path it replaces (the plane from
    Jacobi rotations, so the same within rounding): for each row b of
    ``neighbourhoods`` (the point first, then its neighbours, nearest first),
    offset[b] the point's in-plane offset from their centroid over their
    in-plane RMS radius, and ratio[b] the plane's density over the own
    sheet's, from the distance to the ``sheet_rank``-th neighbour."""
    m = neighbourhoods.shape[1]
    scatter, vectors = np.empty((3, 3)), np.empty((3, 3))
    for b in range(neighbourhoods.shape[0]):
        cx, cy, cz = _centred_scatter(points, neighbourhoods[b], m, scatter)
        symmetric_eigen(scatter, vectors)
        low = smallest(scatter)
        nx, ny, nz = vectors[0, low], vectors[1, low], vectors[2, low]
        radius2 = 0.0
        for i in range(3):
            if i != low:
                radius2 += scatter[i, i]
        p = neighbourhoods[b, 0]
        ox, oy, oz = points[p, 0] - cx, points[p, 1] - cy, points[p, 2] - cz
        h = ox * nx + oy * ny + oz * nz
        ox, oy, oz = ox - h * nx, oy - h * ny, oz - h * nz
        s = neighbourhoods[b, sheet_rank]
        rx, ry, rz = points[s, 0] - points[p, 0], points[s, 1] - points[p, 1], \
            points[s, 2] - points[p, 2]
        if radius2 > 0:
            offset[b] = math.sqrt((ox * ox + oy * oy + oz * oz) / max(radius2, 1e-300))
            ratio[b] = m * (rx * rx + ry * ry + rz * rz) / max(2 * radius2 * sheet_rank, 1e-300)
        else:
            offset[b] = 0.0
            ratio[b] = 0.0


@njit
def _sorted_nearest(cand_d, cand_j, count, keep, worst, bins, sorted_d, sorted_j):
    """sorted_d/sorted_j[:keep]: the keep smallest of the squared distances
    cand_d[:count] (all below ``worst``) with their cand_j, ascending,
    equal distances in scan order (count >= keep). A counting sort by
    squared distance, which a surface spreads evenly over its bins (the
    area within r grows as r²), then an insertion sort of the few that
    share a bin; bins past the one holding the keep-th are left out. An
    insertion of every candidate into the kept rows, as before, took three
    quarters of a 62-wide row's time. bins (count + 1,): work space."""
    scale = count / worst
    for b in range(count + 1):
        bins[b] = 0
    for a in range(count):
        bins[min(int(cand_d[a] * scale), count - 1) + 1] += 1
    for b in range(count):
        bins[b + 1] += bins[b]
    last = 0
    while bins[last + 1] < keep:
        last += 1
    limit = bins[last + 1]
    for a in range(count):
        b = min(int(cand_d[a] * scale), count - 1)
        if b <= last:
            t = bins[b]
            sorted_d[t] = cand_d[a]
            sorted_j[t] = cand_j[a]
            bins[b] = t + 1
    for a in range(1, limit):
        d = sorted_d[a]
        if sorted_d[a - 1] <= d:
            continue
        j = sorted_j[a]
        t = a
        while t > 0 and sorted_d[t - 1] > d:
            sorted_d[t] = sorted_d[t - 1]
            sorted_j[t] = sorted_j[t - 1]
            t -= 1
        sorted_d[t] = d
        sorted_j[t] = j


@njit
def grid_nearest(cells, order, cell_z, cell_start, column_start, low, size, dims, ring_x,
                 ring_y, points, rows, at, width, skip, most, out, failed):
    """For each point q = rows[r] of ``points`` (N, 3): out[at[r]] (width - skip,)
    its ``width`` nearest points, itself first, nearest first, as the
    kd-tree's query gives them, less the first ``skip`` (1: the point
    itself); failed[at[r]] where the cells cannot certify that
    (core/detect/cell_grid.py): the caller asks the kd-tree for those rows.

    cells (N, 3): the points sorted by cell, order (N,) the index in
    ``points`` of each; low (3,), size, dims (3,): the grid's corner, cell
    side and cells per axis; cell_z, cell_start: each
    occupied cell's z and first row in ``cells`` (one more start at the
    end); column_start: each (x, y) column's first occupied cell; ring_x,
    ring_y: the (x, y) offsets of the columns within each reach.

    A row is certified when its width + 1 nearest candidates all lie closer
    than the searched block's nearest face (no point outside the block can
    come between them), the first is the point itself, and no two of those
    width + 1 distances are within 1e-12 of each other (with ties the
    order is the tree's business). Reaches 1, 2, 3 cells are tried; a
    point with more than ``most`` candidates fails instead (a cluster far
    denser than the cells are sized for). The candidates within the face
    are gathered, then the width + 1 nearest sorted (_sorted_nearest)."""
    nx, ny = dims[0], dims[1]
    keep = width + 1
    cand_d = np.empty(most)
    cand_j = np.empty(most, dtype=np.int64)
    sorted_d = np.empty(most)
    sorted_j = np.empty(most, dtype=np.int64)
    bins = np.empty(most + 1, dtype=np.int64)
    for r in range(len(rows)):
        q = rows[r]
        x, y, z = points[q, 0], points[q, 1], points[q, 2]
        cx = int(math.floor((x - low[0]) / size))
        cy = int(math.floor((y - low[1]) / size))
        cz = int(math.floor((z - low[2]) / size))
        certified = False
        for reach in range(1, ring_x.shape[0]):
            face = min(x - (low[0] + (cx - reach) * size), low[0] + (cx + reach + 1) * size - x,
                       y - (low[1] + (cy - reach) * size), low[1] + (cy + reach + 1) * size - y,
                       z - (low[2] + (cz - reach) * size), low[2] + (cz + reach + 1) * size - z)
            # Only candidates inside the face's sphere can be certified.
            worst = face * face * (1.0 - 1e-9)
            count = 0
            scanned = 0
            side = 2 * reach + 1
            for o in range(side * side):
                ix = cx + ring_x[reach, o]
                iy = cy + ring_y[reach, o]
                if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
                    continue
                column = ix * ny + iy
                c = column_start[column]
                end = column_start[column + 1]
                while c < end and cell_z[c] < cz - reach:
                    c += 1
                while c < end and cell_z[c] <= cz + reach:
                    first, stop = cell_start[c], cell_start[c + 1]
                    scanned += stop - first
                    if scanned > most:
                        # count <= scanned: the buffers cannot overflow.
                        break
                    for j in range(first, stop):
                        dx = cells[j, 0] - x
                        dy = cells[j, 1] - y
                        dz = cells[j, 2] - z
                        d = dx * dx + dy * dy + dz * dz
                        cand_d[count] = d
                        cand_j[count] = j
                        count += d < worst
                    c += 1
                if scanned > most:
                    break
            if scanned > most:
                break
            if count >= keep:
                _sorted_nearest(cand_d, cand_j, count, keep, worst, bins, sorted_d, sorted_j)
                certified = True
                break
        if certified:
            certified = order[sorted_j[0]] == q and sorted_d[1] > 0.0
        if certified:
            for t in range(1, keep):
                if sorted_d[t] - sorted_d[t - 1] <= 1e-12 * sorted_d[t]:
                    certified = False
                    break
        failed[at[r]] = not certified
        if certified:
            for t in range(skip, width):
                out[at[r], t - skip] = order[sorted_j[t]]


@njit
def bounds(points, low, high):
    """low, high (3,): the smallest and largest coordinates of points (N, 3),
    in one pass (numpy's reductions down the columns of an (N, 3) array
    take ten times as long)."""
    for d in range(3):
        low[d] = np.inf
        high[d] = -np.inf
    for a in range(points.shape[0]):
        for d in range(3):
            v = points[a, d]
            if v < low[d]:
                low[d] = v
            if v > high[d]:
                high[d] = v


@njit
def cell_keys(points, axes, low, size, dims, moved, key):
    """moved (N, 3): points (N, 3) with their axes in the order ``axes``;
    key (N,): the index of each one's cell (side ``size`` from the corner
    ``low``, already in that order; ``dims`` cells per axis), x slowest and
    z fastest, so that a column of cells is one run of keys."""
    for a in range(points.shape[0]):
        k = 0
        for d in range(3):
            v = points[a, axes[d]]
            moved[a, d] = v
            c = min(int(math.floor((v - low[d]) / size)), dims[d] - 1)
            k = k * dims[d] + c
        key[a] = k


@njit
def _half_heights(t, m, tau):
    """The mean height above the split tau and below it (0 for an empty half)."""
    su = sd = 0.0
    cu = 0
    for j in range(m):
        if t[j] > tau:
            su += t[j]
            cu += 1
        else:
            sd += t[j]
    return su / max(cu, 1), sd / max(m - cu, 1)


@njit
def own_sheet_rows(points, wide, k, rounds, max_split, max_offset, out, two):
    """sheets.own_sheet_rows' rows, whose numpy path (sheets.two_planes)
    it replaces (the normals from Jacobi rotations, so the same within
    rounding): for each row b of ``wide`` (the point first, then its
    neighbours, nearest first), two[b] whether it holds two sheets and
    out[b] (k,) the point's neighbours, its own sheet's first where two."""
    m = wide.shape[1]
    d = np.empty((m, 3))
    e = np.empty((m, 3))
    ident = np.arange(m)
    t = np.empty(m)
    scatter, vectors = np.empty((3, 3)), np.empty((3, 3))
    for b in range(wide.shape[0]):
        row = wide[b]
        cx, cy, cz, nx, ny, nz = _least_squares_plane(points, row, scatter, vectors)
        for j in range(m):
            q = row[j]
            d[j, 0], d[j, 1], d[j, 2] = points[q, 0] - cx, points[q, 1] - cy, points[q, 2] - cz
        tau = 0.0
        for _ in range(rounds):
            for j in range(m):
                t[j] = d[j, 0] * nx + d[j, 1] * ny + d[j, 2] * nz
            for _ in range(2):
                mu, md = _half_heights(t, m, tau)
                tau = 0.5 * (mu + md)
            ux = uy = uz = lx = ly = lz = 0.0
            cu = 0
            for j in range(m):
                if t[j] > tau:
                    ux += d[j, 0]
                    uy += d[j, 1]
                    uz += d[j, 2]
                    cu += 1
                else:
                    lx += d[j, 0]
                    ly += d[j, 1]
                    lz += d[j, 2]
            cu1, cl1 = max(cu, 1), max(m - cu, 1)
            ux, uy, uz, lx, ly, lz = ux / cu1, uy / cu1, uz / cu1, lx / cl1, ly / cl1, lz / cl1
            for j in range(m):
                if t[j] > tau:
                    e[j, 0], e[j, 1], e[j, 2] = d[j, 0] - ux, d[j, 1] - uy, d[j, 2] - uz
                else:
                    e[j, 0], e[j, 1], e[j, 2] = d[j, 0] - lx, d[j, 1] - ly, d[j, 2] - lz
            _scatter_about(e, ident, m, 0.0, 0.0, 0.0, 1.0, scatter)
            ax, ay, az = _least_axis(scatter, vectors)
            if ax * nx + ay * ny + az * nz < 0:
                ax, ay, az = -ax, -ay, -az
            nx, ny, nz = ax, ay, az
        mean = 0.0
        for j in range(m):
            t[j] = d[j, 0] * nx + d[j, 1] * ny + d[j, 2] * nz
            mean += t[j]
        mean /= m
        mu, md = _half_heights(t, m, tau)
        inside = total = spread = 0.0
        for j in range(m):
            fx, fy, fz = d[j, 0] - t[j] * nx, d[j, 1] - t[j] * ny, d[j, 2] - t[j] * nz
            spread += fx * fx + fy * fy + fz * fz
            if t[j] > tau:
                inside += (t[j] - mu) ** 2
            else:
                inside += (t[j] - md) ** 2
            total += (t[j] - mean) ** 2
        r = inside / max(total, 2.2250738585072014e-308)
        rms = math.sqrt(max(spread / m, 2.2250738585072014e-308))
        fx, fy, fz = d[0, 0] - t[0] * nx, d[0, 1] - t[0] * ny, d[0, 2] - t[0] * nz
        offset = math.sqrt(fx * fx + fy * fy + fz * fz) / rms
        is_two = r < max_split and offset < max_offset
        two[b] = is_two
        if not is_two:
            for j in range(k):
                out[b, j] = row[j + 1]
            continue
        side = t[0] > tau
        filled = 0
        for j in range(1, m):
            if filled < k and (t[j] > tau) == side:
                out[b, filled] = row[j]
                filled += 1
        for j in range(1, m):
            if filled < k and (t[j] > tau) != side:
                out[b, filled] = row[j]
                filled += 1
