"""The cluster analysis (paper §3, "Analysis") compiled: classify._analyse
point by point, with the same steps in the same order as its numpy passes
(core/detect/analysis.py and classify.py), so that the same points are
features. Imported by core/detect/numba_kernels.py, which core/detect/kernels.py
loads; nothing else imports it.

Why compiled: the numpy analysis is some forty whole-block passes over
arrays of a few hundred points, and it holds the GIL between them. On noisy
clouds the refinement runs it on blocks of 50 to 3,000 points at a time,
where those passes cost more than their arithmetic and keep a second core
waiting (docs/results.md, Speed).

Sums run in another order here than in numpy (numpy sums pairwise), and
the 3×3 eigenvectors come from Jacobi rotations (core/detect/numba_eigen.py),
not from LAPACK as numpy's do, so the values differ in their last bits; the
tests compare the flags, kinds and angles of both paths on random and real
neighbourhoods.
"""

import math

import numba
import numpy as np

from .numba_eigen import smallest, symmetric_eigen

njit = numba.njit(nogil=True, cache=True, error_model="numpy")

KIND_EDGE = 1
KIND_CORNER = 2


@njit
def _line_angle(u, v):
    """The angle (radians, 0 to π/2) between the lines along u and v
    (analysis.line_angle)."""
    c = abs(u[0] * v[0] + u[1] * v[1] + u[2] * v[2])
    return math.acos(min(max(c, 0.0), 1.0))


@njit
def _add_outer(t, x, y, z):
    """t += (x, y, z)(x, y, z)ᵀ, on the upper triangle of the 3×3 t only."""
    t[0, 0] += x * x
    t[1, 1] += y * y
    t[2, 2] += z * z
    t[0, 1] += x * y
    t[0, 2] += x * z
    t[1, 2] += y * z


@njit
def _eigenvector(t, v, top):
    """Column ``v[:, c]`` is then the unit eigenvector of the symmetric 3×3
    ``t`` (whose upper triangle _add_outer filled; diagonalised in place)
    with the largest eigenvalue (``top``) or the smallest: returns c.
    Jacobi rotations (core/detect/numba_eigen.py), not numba's LAPACK eigh,
    which allocates and calls LAPACK for each 3×3: 40 % of this analysis's
    time (docs/results.md, Speed)."""
    t[1, 0], t[2, 0], t[2, 1] = t[0, 1], t[0, 2], t[1, 2]
    symmetric_eigen(t, v)
    if not top:
        return smallest(t)
    # The last of equal ones, as LAPACK's ascending order leaves a diagonal
    # matrix's: an empty cluster's zero tensor gives (0, 0, 1) either way.
    best = 2
    for i in (1, 0):
        if t[i, i] > t[best, best]:
            best = i
    return best


@njit
def _principal_axis(lines, labels, valid, label, out):
    """out = the principal axis of the lines labelled ``label``
    (flatness.principal_axes with 0/1 weights)."""
    t = np.zeros((3, 3))
    v = np.empty((3, 3))
    for s in range(lines.shape[0]):
        if valid[s] and labels[s] == label:
            _add_outer(t, lines[s, 0], lines[s, 1], lines[s, 2])
    c = _eigenvector(t, v, True)
    out[0], out[1], out[2] = v[0, c], v[1, c], v[2, c]


@njit
def _face_planes(offsets, votes, faces, member, normal, offset, usable, every=True):
    """analysis.face_planes for one point: member (k, m) the faces'
    neighbours (2 votes or more), normal (m, 3) and offset (m,) the planes
    n·x = offset through them, usable (m,) faces with three neighbours.
    Without ``every``, the planes of columns that are no face are not
    fitted (their normal and offset are left as they were): nothing reads
    them then, and each fit is an eigen-solve."""
    k, m = votes.shape
    for c in range(m):
        if not (every or faces[c]):
            for a in range(k):
                member[a, c] = False
            usable[c] = False
            continue
        count = 0.0
        cx = cy = cz = 0.0
        for a in range(k):
            member[a, c] = votes[a, c] >= 2 and faces[c]
            if member[a, c]:
                count += 1.0
                cx += offsets[a, 0]
                cy += offsets[a, 1]
                cz += offsets[a, 2]
        d = max(count, 1.0)
        cx, cy, cz = cx / d, cy / d, cz / d
        cov = np.zeros((3, 3))
        vec = np.empty((3, 3))
        for a in range(k):
            if member[a, c]:
                _add_outer(cov, offsets[a, 0] - cx, offsets[a, 1] - cy, offsets[a, 2] - cz)
        low = _eigenvector(cov, vec, False)
        normal[c, 0], normal[c, 1], normal[c, 2] = vec[0, low], vec[1, low], vec[2, low]
        offset[c] = normal[c, 0] * cx + normal[c, 1] * cy + normal[c, 2] * cz
        usable[c] = faces[c] and count >= 3


@njit
def _one_sided(offsets, votes, normals, faces, max_mix, out):
    """analysis.face_one_sided for one point: out (m,) the faces whose
    plane has the other faces' neighbours on one side."""
    k, m = votes.shape
    for c in range(m):
        pos = 0.0
        neg = 0.0
        for a in range(k):
            mine = votes[a, c] >= 2 and faces[c]
            other = False
            for q in range(m):
                if q != c and votes[a, q] >= 2 and faces[q]:
                    other = True
            if other and not mine:
                d = (offsets[a, 0] * normals[c, 0] + offsets[a, 1] * normals[c, 1]
                     + offsets[a, 2] * normals[c, 2])
                if d > 0:
                    pos += d
                else:
                    neg -= d
        total = pos + neg
        mix = min(pos, neg) / total if total > 0 else 0.0
        out[c] = faces[c] and mix <= max_mix


@njit
def _edge_distance(normal, offset, usable):
    """analysis.edge_distance for one point: the distance from p to the
    nearest line where two usable face planes meet (inf for none)."""
    m = usable.shape[0]
    best = np.inf
    for a in range(m):
        for b in range(a + 1, m):
            if not (usable[a] and usable[b]):
                continue
            c = normal[a, 0] * normal[b, 0] + normal[a, 1] * normal[b, 1] + normal[a, 2] * normal[b, 2]
            det = 1.0 - c * c
            if det <= 1e-6:
                continue
            da, db = offset[a], offset[b]
            q = (da * da - 2 * c * da * db + db * db) / det
            best = min(best, math.sqrt(max(q, 0.0)))
    return best


@njit
def _distinct(normals, faces, min_angle, out):
    """analysis.distinct_face_mask for one point: out (m,) each face but
    those within min_angle of a larger counted one; returns their count."""
    m = faces.shape[0]
    for c in range(m):
        out[c] = faces[c]
    duplicate = np.zeros(m, dtype=np.bool_)
    for b in range(1, m):
        for a in range(b):
            if (faces[a] and not duplicate[a] and faces[b]
                    and _line_angle(normals[a], normals[b]) < min_angle):
                duplicate[b] = True
    n = 0
    for c in range(m):
        out[c] = faces[c] and not duplicate[c]
        n += out[c]
    return n


@njit
def _face_direction(offsets, owner, owned, face, normal, e, out):
    """analysis._face_direction for one point: the unit mean direction,
    within the face and across the edge e, of the neighbours it owns."""
    vx = vy = vz = 0.0
    for a in range(offsets.shape[0]):
        if owned[a] and owner[a] == face:
            vx += offsets[a, 0]
            vy += offsets[a, 1]
            vz += offsets[a, 2]
    d = vx * e[0] + vy * e[1] + vz * e[2]
    vx, vy, vz = vx - d * e[0], vy - d * e[1], vz - d * e[2]
    d = vx * normal[0] + vy * normal[1] + vz * normal[2]
    vx, vy, vz = vx - d * normal[0], vy - d * normal[1], vz - d * normal[2]
    length = math.sqrt(vx * vx + vy * vy + vz * vz)
    scale = length if length > 1e-12 else np.inf
    out[0], out[1], out[2] = vx / scale, vy / scale, vz / scale


@njit
def _dihedral(offsets, normals, faces, votes):
    """analysis.dihedral_angles for one point: the smallest dihedral angle
    (degrees) over its pairs of counted faces, 180 with fewer than two."""
    k, m = votes.shape
    owner = np.zeros(k, dtype=np.int64)
    owned = np.zeros(k, dtype=np.bool_)
    for a in range(k):
        best = 0.0
        for c in range(m):
            v = votes[a, c] if faces[c] else 0.0
            if c == 0 or v > best:
                best = v
                owner[a] = c
        owned[a] = best > 0
    angle = 180.0
    e = np.empty(3)
    ta = np.empty(3)
    tb = np.empty(3)
    for a in range(m):
        for b in range(a + 1, m):
            if not (faces[a] and faces[b]):
                continue
            na, nb = normals[a], normals[b]
            e[0] = na[1] * nb[2] - na[2] * nb[1]
            e[1] = na[2] * nb[0] - na[0] * nb[2]
            e[2] = na[0] * nb[1] - na[1] * nb[0]
            e_len = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            if e_len <= 1e-6:
                continue
            e[0], e[1], e[2] = e[0] / e_len, e[1] / e_len, e[2] / e_len
            _face_direction(offsets, owner, owned, a, na, e, ta)
            _face_direction(offsets, owner, owned, b, nb, e, tb)
            if (ta[0] * ta[0] + ta[1] * ta[1] + ta[2] * ta[2] <= 0
                    or tb[0] * tb[0] + tb[1] * tb[1] + tb[2] * tb[2] <= 0):
                continue
            c = min(max(ta[0] * tb[0] + ta[1] * tb[1] + ta[2] * tb[2], -1.0), 1.0)
            angle = min(angle, math.degrees(math.acos(c)))
    return angle


@njit
def _tested_faces(offsets, votes, faces, normals, h, max_mix, max_edge_distance, member,
                  plane_normal, plane_offset, usable, one_sided, every=True):
    """classify._face_tests for one point: one_sided (m,) the faces left by
    the one-sided test; returns whether p lies within max_edge_distance·h of
    the line where two of them meet (the planes fitted first, from faces;
    ``every`` as _face_planes takes it)."""
    _face_planes(offsets, votes, faces, member, plane_normal, plane_offset, usable, every)
    _one_sided(offsets, votes, normals, faces, max_mix, one_sided)
    for c in range(faces.shape[0]):
        usable[c] = usable[c] and one_sided[c]
    return _edge_distance(plane_normal, plane_offset, usable) <= max_edge_distance * h


@njit
def analyse_points(points, spacing, nbr, centres, lines, valid, labels, sigma, I, J,
                   min_share, max_clusters, min_relative, one_face_residual, noise_factor,
                   max_face_mix, max_edge_distance, edge_factor, corner_factor,
                   max_dihedral, out, feat, kind, angle, separations, with_separations):
    """classify._analyse for B points: nbr (B, k) and centres (B,) as
    tested, lines and valid (B, n) their Gauss maps, labels (B, n) the
    clusters at sigma (B,); the rest are Parameters' fields. Writes feat,
    kind and angle at ``out`` (B,), and, with_separations, each point's
    angles between its candidate faces into separations (B, columns)."""
    B, k = nbr.shape
    n = labels.shape[1]
    m = min(max_clusters + 1, n)
    sizes = np.zeros(n, dtype=np.int64)
    taken = np.zeros(n, dtype=np.bool_)
    top = np.empty(m, dtype=np.int64)
    top_ok = np.zeros(m, dtype=np.bool_)
    offsets = np.empty((k, 3))
    votes = np.zeros((k, m))
    faces = np.zeros(m, dtype=np.bool_)
    normals = np.empty((m, 3))
    member = np.zeros((k, m), dtype=np.bool_)
    plane_normal = np.empty((m, 3))
    plane_offset = np.empty(m)
    usable = np.zeros(m, dtype=np.bool_)
    one_sided = np.zeros(m, dtype=np.bool_)
    edge_faces = np.zeros(m, dtype=np.bool_)
    distinct = np.zeros(m, dtype=np.bool_)
    two = np.zeros((k, 2))
    face1 = np.zeros(1, dtype=np.bool_)
    votes1 = np.zeros((k, 1))
    member1 = np.zeros((k, 1), dtype=np.bool_)
    normal1 = np.empty((1, 3))
    offset1 = np.empty(1)
    usable1 = np.zeros(1, dtype=np.bool_)
    faces2 = np.zeros(2, dtype=np.bool_)
    member2 = np.zeros((k, 2), dtype=np.bool_)
    normal2 = np.empty((2, 3))
    offset2 = np.empty(2)
    usable2 = np.zeros(2, dtype=np.bool_)
    sided2 = np.zeros(2, dtype=np.bool_)
    edge2 = np.zeros(2, dtype=np.bool_)
    for b in range(B):
        # analysis.significant_clusters
        nvalid = 0
        for t in range(n):
            sizes[t] = 0
        for t in range(n):
            if valid[b, t]:
                nvalid += 1
                sizes[labels[b, t]] += 1
        largest = 0
        for t in range(n):
            largest = max(largest, sizes[t])
        need = max(max(min_share * nvalid, 3.0), min_relative * largest)
        count = 0
        for t in range(n):
            if sizes[t] >= need:
                count += 1
        # The m largest, ties by the smaller label, as np.argsort(-sizes,
        # kind="stable")[:m] gives them.
        for c in range(m):
            pick = -1
            for t in range(n):
                if not taken[t] and (pick < 0 or sizes[t] > sizes[pick]):
                    pick = t
            taken[pick] = True
            top[c] = pick
            top_ok[c] = sizes[pick] >= need
        for c in range(m):
            taken[top[c]] = False
        if not (count >= 1 and count <= max_clusters + 1):
            continue
        if count == 1 and one_face_residual <= 0:
            continue
        centre = centres[b]
        for a in range(k):
            for d in range(3):
                offsets[a, d] = points[nbr[b, a], d] - points[centre, d]
        h = spacing[centre]
        if count == 1:
            # classify._one_face_split
            face1[0] = top_ok[0]
            for a in range(k):
                votes1[a, 0] = 0.0
            if face1[0]:
                for t in range(n):
                    if valid[b, t] and labels[b, t] == top[0]:
                        votes1[I[t], 0] += 1.0
                        votes1[J[t], 0] += 1.0
            _face_planes(offsets, votes1, face1, member1, normal1, offset1, usable1)
            own = 0.0
            square = 0.0
            for a in range(k):
                height = abs(offsets[a, 0] * normal1[0, 0] + offsets[a, 1] * normal1[0, 1]
                             + offsets[a, 2] * normal1[0, 2] - offset1[0])
                two[a, 0] = height
                if member1[a, 0]:
                    own += 1.0
                    square += height * height
            rms = math.sqrt(square / max(own, 1.0))
            limit = one_face_residual * h + noise_factor * rms
            above = 0
            for a in range(k):
                off = two[a, 0] > limit
                two[a, 0] = 0.0 if off else 2.0
                two[a, 1] = 2.0 if off else 0.0
                above += off
            faces2[0] = usable1[0] and k - above >= 3
            faces2[1] = usable1[0] and above >= 3
            # Each of these faces has its three neighbours, so its plane is
            # usable, and _tested_faces fits it: a fit here as well would be
            # the same fit twice.
            usable2[0], usable2[1] = faces2[0], faces2[1]
            hit = _tested_faces(offsets, two, usable2, normal2, h, max_face_mix,
                                max_edge_distance, member2, normal2, offset2, usable2, sided2,
                                with_separations)
            if with_separations:
                separations[b, 0] = _line_angle(normal2[0], normal2[1])
            if not (hit and sided2[0] and sided2[1]):
                continue
            if _distinct(normal2, sided2, edge_factor * sigma[b], edge2) < 2:
                continue
            found = _dihedral(offsets, normal2, edge2, two)
            if found < max_dihedral:
                feat[out[b]] = True
                kind[out[b]] = KIND_EDGE
                angle[out[b]] = found
            continue
        # count from 2 to max_clusters + 1: the faces of the Gauss map
        for a in range(k):
            for c in range(m):
                votes[a, c] = 0.0
        for t in range(n):
            if not valid[b, t]:
                continue
            for c in range(m):
                if top_ok[c] and labels[b, t] == top[c]:
                    votes[I[t], c] += 1.0
                    votes[J[t], c] += 1.0
        for c in range(m):
            carried = 0
            for a in range(k):
                carried += votes[a, c] >= 2
            faces[c] = top_ok[c] and carried >= 3
            # A column that is no face needs its direction only for the
            # separations: every later test reads faces' directions alone.
            if faces[c] or with_separations:
                _principal_axis(lines[b], labels[b], valid[b], top[c], normals[c])
        if with_separations:
            col = 0
            for q in range(1, m):
                for p in range(q):
                    separations[b, col] = _line_angle(normals[p], normals[q])
                    col += 1
        hit = _tested_faces(offsets, votes, faces, normals, h, max_face_mix, max_edge_distance,
                            member, plane_normal, plane_offset, usable, one_sided,
                            with_separations)
        n_faces = count
        for c in range(m):
            n_faces -= top_ok[c] and not one_sided[c]
        if not (hit and n_faces >= 2 and n_faces <= max_clusters):
            continue
        if _distinct(normals, one_sided, edge_factor * sigma[b], edge_faces) < 2:
            continue
        found = _dihedral(offsets, normals, edge_faces, votes)
        if found < max_dihedral:
            feat[out[b]] = True
            angle[out[b]] = found
            corner = _distinct(normals, one_sided, corner_factor * sigma[b], distinct) >= 3
            kind[out[b]] = KIND_CORNER if corner else KIND_EDGE
