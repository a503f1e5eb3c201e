"""The paper's test shapes (§5), sampled with exact ground truth.

Each generator returns ``(points (N, 3) float64, truth (N,) bool)``: the truth
marks the samples that lie on a sharp feature. Units are arbitrary; the grid
spacing is ``spacing``. Noise is added separately with :func:`jitter`, as in
Table 2: a random vector uniform in a ball whose radius is a percentage of
the model's bounding radius.
"""

from __future__ import annotations

import numpy as np


def cube(n: int = 42, size: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A grid-sampled cube surface, n intervals per edge (n=42: 10,088 points).

    The features are the samples on its 12 edges and 8 corners (§5, Table 1).
    """
    ijk, extreme = _cube_lattice(n)
    points = (ijk / n - 0.5) * size
    truth = extreme.sum(axis=1) >= 2
    return points.astype(np.float64), truth


def _cube_lattice(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The integer lattice points (M, 3) on the surface of the cube [0, n]³, and
    per point and axis (M, 3) whether it sits on that axis' min or max face."""
    g = np.arange(n + 1)
    i, j, l = np.meshgrid(g, g, g, indexing="ij")
    ijk = np.stack([i.ravel(), j.ravel(), l.ravel()], axis=1)
    extreme = (ijk == 0) | (ijk == n)
    on_surface = extreme.any(axis=1)
    return ijk[on_surface], extreme[on_surface]


def cube_corners_mask(points: np.ndarray, size: float = 1.0, tol: float = 1e-9) -> np.ndarray:
    """Samples at the cube's 8 corners (for kind tests)."""
    return (np.abs(np.abs(points) - size / 2) < tol).all(axis=1)


def planes(spacing: float = 0.02, length: float = 2.0, width: float = 0.6,
           angle_start: float = 45.0, angle_end: float = 140.0):
    """Two sheets joined along a straight edge whose dihedral angle varies
    from ``angle_start`` to ``angle_end`` degrees along it (§4.2, Fig. 6; §5).

    The first sheet is the flat strip {y in [0, width], z = 0}; the second is
    the bilinear patch spanned by the edge (x from 0 to length) and the rays at
    the end angles, so it is ruled with a slight twist, as in the paper's
    "piecewise bilinear surface". Returns (points, truth, angle_deg), where
    angle_deg (N,) is the true dihedral angle at the edge samples (180 elsewhere).
    """
    xs = np.arange(0.0, length + 1e-9, spacing)
    us = np.arange(0.0, width + 1e-9, spacing)
    X, U = np.meshgrid(xs, us, indexing="ij")
    X, U = X.ravel(), U.ravel()
    sheet1 = np.stack([X, U, np.zeros_like(X)], axis=1)
    t = X / length
    a0, a1 = np.radians(angle_start), np.radians(angle_end)
    dy = (1 - t) * np.cos(a0) + t * np.cos(a1)
    dz = (1 - t) * np.sin(a0) + t * np.sin(a1)
    norm = np.hypot(dy, dz)
    # Sample along the rule at arc length U (the rule through the edge is straight).
    sheet2 = np.stack([X, U * dy / norm, U * dz / norm], axis=1)
    keep2 = U > 0                                  # the edge row belongs to sheet 1 already
    points = np.concatenate([sheet1, sheet2[keep2]])
    truth = np.concatenate([U == 0, np.zeros(int(keep2.sum()), dtype=bool)])
    edge_angle = np.degrees(np.arctan2(dz, dy))
    angle = np.concatenate([np.where(U == 0, edge_angle, 180.0),
                            np.full(int(keep2.sum()), 180.0)])
    return points, truth, angle


def cube_with_hole(spacing: float = 0.25, size: float = 12.0, radius: float = 3.5):
    """A cube with a cylindrical hole through two opposite faces (§5, Tables 1–2).

    Faces are grid-sampled at ``spacing``; the hole's wall is sampled in rings
    at the same spacing, and each rim circle (where wall meets face) is a ring
    of samples. Features: the cube's edges and corners and both rim circles.
    The defaults give about 17,000 points, the density of Table 2.
    """
    n = int(round(size / spacing))
    h = size / n
    ijk, extreme = _cube_lattice(n)
    pts = ijk * h - size / 2
    truth = extreme.sum(axis=1) >= 2
    on_cap = extreme[:, 2]
    r_xy = np.hypot(pts[:, 0], pts[:, 1])
    keep = ~(on_cap & (r_xy < radius + 0.5 * h))
    pts, truth = pts[keep], truth[keep]

    rings = np.arange(n + 1) * h - size / 2
    m = int(round(2 * np.pi * radius / h))
    theta = 2 * np.pi * np.arange(m) / m
    wall = []
    wall_truth = []
    for z_i, z in enumerate(rings):
        # Alternate rings are rotated by half a step, as a scanner would not align them.
        phase = 0.5 * (z_i % 2) * (2 * np.pi / m)
        ring = np.stack([radius * np.cos(theta + phase), radius * np.sin(theta + phase),
                         np.full(m, z)], axis=1)
        wall.append(ring)
        wall_truth.append(np.full(m, z_i in (0, n)))
    points = np.concatenate([pts, *wall])
    truth = np.concatenate([truth, *wall_truth])
    return points.astype(np.float64), truth


def distance_to_cube_with_hole_features(points: np.ndarray, size: float = 12.0,
                                        radius: float = 3.5) -> np.ndarray:
    """(N,) exact distance of each point to the feature curves of
    :func:`cube_with_hole`: its 12 edges (segments) and its 2 rim circles."""
    h = size / 2
    p = np.asarray(points, dtype=np.float64)
    best = np.full(len(p), np.inf)
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        t = np.clip(p[:, axis], -h, h)
        for su in (-h, h):
            for sv in (-h, h):
                d = np.sqrt((p[:, axis] - t) ** 2 + (p[:, u] - su) ** 2 + (p[:, v] - sv) ** 2)
                best = np.minimum(best, d)
    rho = np.hypot(p[:, 0], p[:, 1])
    for z in (-h, h):
        best = np.minimum(best, np.hypot(rho - radius, p[:, 2] - z))
    return best


def random_box(n: int = 20000, size: tuple = (4.0, 3.0, 1.2), seed: int = 0):
    """A box surface sampled uniformly at random (n points, by face area):
    the irregular sampling of a scan, where few samples lie on an edge, unlike
    the paper's grids. Returns (points, truth), truth marking the samples
    within half the median nearest-neighbour spacing of one of the 12 edges;
    :func:`distance_to_box_edges` gives the exact distance."""
    rng = np.random.default_rng(seed)
    a, b, c = size
    faces = [((0, 1), 2, 0.0), ((0, 1), 2, c), ((0, 2), 1, 0.0), ((0, 2), 1, b),
             ((1, 2), 0, 0.0), ((1, 2), 0, a)]
    areas = np.array([size[u] * size[v] for (u, v), _, _ in faces])
    counts = rng.multinomial(n, areas / areas.sum())
    out = []
    for ((u, v), w, value), m in zip(faces, counts, strict=True):
        pts = np.empty((m, 3))
        pts[:, u] = rng.random(m) * size[u]
        pts[:, v] = rng.random(m) * size[v]
        pts[:, w] = value
        out.append(pts)
    points = np.concatenate(out)
    return points, distance_to_box_edges(points, size) < 0.5 * nearest_spacing(points)


def nearest_spacing(points: np.ndarray) -> float:
    """The median distance from each point to its nearest other point, in
    the unit of ``points``: the spacing of an irregular sampling as the
    truth of :func:`random_box` and the tests measure it."""
    # Imported here: the rest of this module is numpy only, and
    # tools/matrix_check.py imports it inside Blender before scipy is there.
    from scipy.spatial import cKDTree
    return float(np.median(cKDTree(points).query(points, 2)[0][:, 1]))


def distance_to_box_edges(points: np.ndarray, size: tuple = (4.0, 3.0, 1.2)) -> np.ndarray:
    """(N,) distance of each point on the surface of :func:`random_box` to the
    nearest of its 12 edges: the second smallest of its distances to the
    six face planes (exact on the surface)."""
    p = np.asarray(points, dtype=np.float64)
    s = np.asarray(size, dtype=np.float64)
    to_face = np.minimum(np.abs(p), np.abs(p - s))
    return np.sort(to_face, axis=1)[:, 1]


def sphere_patch(n: int = 2000, radius: float = 1.0, cap_deg: float = 60.0, seed: int = 0):
    """Points spread evenly (Fibonacci lattice) on a spherical cap: curved, no feature."""
    k = np.arange(n) + 0.5
    z = 1 - (1 - np.cos(np.radians(cap_deg))) * k / n
    phi = np.pi * (1 + 5 ** 0.5) * k
    rho = np.sqrt(1 - z ** 2)
    pts = radius * np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
    return pts, np.zeros(n, dtype=bool)


def bounding_radius(points: np.ndarray) -> float:
    """Radius of the ball around the centroid that holds every point."""
    c = points.mean(axis=0)
    return float(np.sqrt(((points - c) ** 2).sum(axis=1).max()))


#: Table 2's model: "All points are lying in a ball of radius R = 8.5 ...
#: Distance between neighboring points is 0.25", so R is 34 spacings.
PAPER_RADIUS_IN_SPACINGS = 8.5 / 0.25


def jitter(points: np.ndarray, percent: float, seed: int = 0,
           radius: float | None = None) -> np.ndarray:
    """Move each point by a random vector uniform in a ball of radius
    ``percent`` % of ``radius`` (Table 2's noise model). ``radius`` defaults
    to the cloud's bounding radius; pass ``PAPER_RADIUS_IN_SPACINGS * spacing``
    for the paper's absolute noise at a given spacing."""
    rng = np.random.default_rng(seed)
    r = percent / 100.0 * (bounding_radius(points) if radius is None else radius)
    d = rng.normal(size=points.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return points + d * (r * rng.random(len(points)) ** (1 / 3))[:, None]
