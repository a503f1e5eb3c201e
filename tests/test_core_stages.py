"""Unit tests of each stage of the detector (paper §3, §3.3, §4.3)."""

import ast
import os

import numpy as np
import pytest

from core import Parameters, detect
from core.detect.analysis import significant_clusters
from core.detect.clustering import average_linkage_labels, cluster_lines
from core.detect.flatness import flat_lines, line_deviation, mean_line_angle
from core.detect.gauss_map import line_distances, triangle_lines
from core.detect.neighbourhoods import nearest_neighbours
from core.detect.noise import EXACT_LINE_DEG
from core.evaluation import shapes
from core.evaluation.metrics import precision_recall_mcc
from testdata import REPO, bench_corpus, box_with_normal_noise, noisy_sheets, random_line_sets, scipy_clusters


def _lines_at(points, index, k, min_sine=0.17):
    nbr = nearest_neighbours(points, k)
    return triangle_lines(points, np.array([index]), nbr[[index]], k, min_sine)


def _same_partition(a, b):
    pairs = set(zip(a.tolist(), b.tolist(), strict=True))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


def test_core_never_imports_blender():
    for folder, _, files in os.walk(os.path.join(REPO, "core")):
        for name in files:
            if not name.endswith(".py"):
                continue
            tree = ast.parse(open(os.path.join(folder, name), encoding="utf-8").read())
            for node in ast.walk(tree):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module:
                    names = [node.module]
                for n in names:
                    assert n.split(".")[0] not in ("bpy", "mathutils", "bmesh"), (name, n)


def test_neighbours_exclude_the_point_itself_even_with_duplicates():
    rng = np.random.default_rng(1)
    p = rng.random((200, 3))
    p = np.concatenate([p, p[:50]])                 # 50 exact duplicates
    nbr = nearest_neighbours(p, 10)
    assert nbr.shape == (250, 10)
    assert not (nbr == np.arange(250)[:, None]).any()
    # A duplicate's copy is its nearest neighbour.
    assert (nbr[200:, 0] == np.arange(50)).all()


def test_neighbours_taken_in_the_trees_order_are_each_points_own():
    """The queries run in the tree's order of the points (a cloud stored in
    no spatial order is queried in compact regions), yet every row is the
    neighbours of its own point, as a query of that point alone gives, in
    more chunks than one."""
    from scipy.spatial import cKDTree

    from core.detect import neighbourhoods
    from core.detect.folds import fold_points
    rng = np.random.default_rng(4)
    p = shapes.jitter(shapes.cube_with_hole(spacing=0.22)[0], 0.8, seed=2)
    p = np.ascontiguousarray(p[rng.permutation(len(p))])
    tree = cKDTree(p)
    assert neighbourhoods.tree_order(tree, p) is tree.indices
    nbr = neighbourhoods._chunked_query(tree, p, 11, 11, None, finish=neighbourhoods._drop_self,
                                        out_width=10, order=tree.indices)
    plain = np.stack([row[row != i][:10] for i, row in enumerate(tree.query(p, 11)[1])])
    assert np.array_equal(nbr, plain)
    assert np.array_equal(nearest_neighbours(p, 10, tree), plain)
    assert len(p) > neighbourhoods.QUERY_CHUNK
    # The fold test's blocks follow the same order; a copy of the points
    # (not the tree's own array) is taken in the given order, with the same
    # answer. A noisy thin plate, shuffled: its rims are fold points.
    d = Parameters()
    plate = noisy_sheets(0.9)[0][0]
    plate = np.ascontiguousarray(plate[rng.permutation(len(plate))])
    tree = cKDTree(plate)
    found = fold_points(plate, tree, d.fold_k)
    assert found.sum() > 300
    assert np.array_equal(found, fold_points(plate.copy(), tree, d.fold_k))


def test_one_wide_query_serves_the_nearest_rows_the_fold_rows_and_the_sample():
    """On a noisy cloud that the fold test will see, the detector queries
    each point's fold_k nearest once: its first k (without the point) must
    be nearest_neighbours' rows, and the rest the fold test's own; the
    exactness test and the first noise floor are taken from the sample's
    rows alone, with the same values as from the whole cloud's."""
    from scipy.spatial import cKDTree

    from core.detect import neighbourhoods
    from core.detect.folds import fold_points
    from core.detect.noise import exact_share, noise_floor, noise_sample
    d = Parameters()
    plate = noisy_sheets(0.9)[0][0]
    tree = cKDTree(plate)
    near, rows = neighbourhoods.nearest_with_wide(plate, d.k, d.fold_k, tree)
    plain = nearest_neighbours(plate, d.k, tree)
    assert np.array_equal(near, plain)
    assert rows.shape == (len(plate), d.fold_k + 1) and (rows[:, 0] == np.arange(len(plate))).all()
    args = (d.fold_k,)
    found = fold_points(plate, tree, *args, rows=rows)
    assert found.sum() > 300 and np.array_equal(found, fold_points(plate, tree, *args))
    sample = noise_sample(len(plate))
    probe = neighbourhoods.neighbours_of(plate, sample, d.k, tree)
    assert np.array_equal(probe, plain[sample])
    angle = np.radians(EXACT_LINE_DEG)
    assert exact_share(plate, probe, d.k, 0.17, angle, sample_rows=True) == \
        exact_share(plate, plain, d.k, 0.17, angle)
    assert noise_floor(plate, probe, [8, 20], 0.17, 0.25, sample=sample) == \
        noise_floor(plate, plain, [8, 20], 0.17, 0.25)


def test_opposite_normals_are_one_line():
    u = np.array([[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]])
    d = line_distances(u, np.ones((1, 3), bool))
    assert d[0, 0, 1] == pytest.approx(0.0, abs=1e-12)
    assert d[0, 0, 2] == pytest.approx(np.pi / 2)


def test_degenerate_triangles_are_dropped_whatever_the_scale():
    # p, two neighbours on a line through p, and one off it.
    for scale in (1e-4, 1.0, 1e4):
        pts = scale * np.array([[0, 0, 0], [1, 0, 0], [-2, 0, 0], [0, 1, 0.0]])
        nbr = np.array([[1, 2, 3]])
        lines, valid = triangle_lines(pts, np.array([0]), nbr, 3, 0.17)
        # pairs (1,2) collinear; (1,3) and (2,3) fine
        assert valid.tolist() == [[False, True, True]]
        assert np.allclose(np.abs(lines[0, 1]), [0, 0, 1])


def test_a_plane_is_flat_and_an_edge_is_not():
    g = np.arange(-10, 11) * 0.1
    x, y = np.meshgrid(g, g)
    plane = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    centre = int(np.argmin(np.linalg.norm(plane, axis=1)))
    lines, valid = _lines_at(plane, centre, 20)
    assert flat_lines(lines, valid, np.radians(13.5))[0][0]
    assert line_deviation(lines, valid, 0.75)[0] < 1e-6

    points, truth = shapes.cube(20)
    edge = int(np.flatnonzero(truth & (np.abs(points[:, 0]) < 0.03))[0])
    lines, valid = _lines_at(points, edge, 20)
    assert not flat_lines(lines, valid, np.radians(13.5))[0][0]


def _uneven_crease(ratio, interior_deg=120.0, length=40, width=12):
    """Two faces meeting at ``interior_deg`` along the x axis: face A (z = 0,
    y >= 0) on a unit grid, face B sampled ``ratio`` times coarser across
    the edge, so that an edge sample's neighbours lie mostly on face A.
    Returns the points and the edge samples (y = z = 0)."""
    xs = np.arange(length, dtype=float)
    x, y = np.meshgrid(xs, np.arange(width, dtype=float), indexing="ij")
    a = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    x, t = np.meshgrid(xs, np.arange(1, width // ratio + 1) * ratio, indexing="ij")
    turn = np.radians(interior_deg)
    b = (np.c_[x.ravel(), np.zeros(x.size), np.zeros(x.size)]
         + t.ravel()[:, None] * np.array([0.0, np.cos(turn), np.sin(turn)]))
    return np.r_[a, b], np.r_[a[:, 1] == 0, np.zeros(len(b), dtype=bool)]


def test_a_crease_seen_mostly_from_one_face_is_not_flat_by_the_mean(monkeypatch):
    """The median of a crease sample's lines is a line of the face that
    holds most of its neighbours, so it passes the flatness test; the mean
    of all its lines does not. Such a point is deferred: neither flat nor
    clustered in the first pass, it is tested at the smallest k."""
    from core.detect import adaptive, detector

    points, edge = _uneven_crease(3)
    centre = int(np.flatnonzero(edge & (points[:, 0] == 20))[0])
    lines, valid = _lines_at(points, centre, 20)
    threshold = np.radians(Parameters().flatness_deg)
    assert line_deviation(lines, valid)[0] < threshold < mean_line_angle(lines, valid)[0]
    by_median, by_mean = flat_lines(lines, valid, threshold, mean=True)
    assert by_median[0] and not by_mean[0]

    firsts, tested = [], {}
    real_classify, real_ensure = detector.classify_points, adaptive.LevelCache.ensure

    def classify(*args, **kwargs):
        result = real_classify(*args, **kwargs)
        if kwargs.get("flatness") is not None:
            firsts.append(result)
        return result

    def ensure(cache, level, which):
        tested.setdefault(level, set()).update(which.tolist())
        return real_ensure(cache, level, which)

    monkeypatch.setattr(detector, "classify_points", classify)
    monkeypatch.setattr(adaptive.LevelCache, "ensure", ensure)
    detect(points)
    first, = firsts
    deferred = np.flatnonzero(first.deferred)
    assert centre in deferred
    assert not first.flat[deferred].any() and not first.is_feature[deferred].any()
    assert set(deferred.tolist()) <= tested[max(tested)]


def test_the_mean_angle_is_taken_only_where_no_noise_remedy_acts(monkeypatch):
    """On clean and lightly jittered clouds the lines' mean angle must pass
    the flatness test too; a cloud whose noise floor raises the threshold
    (0.8 %), and a projected one (1.5 %, whose threshold is the paper's
    again once projected), take their median alone (core/detect/flatness.py)."""
    from core.detect import detector

    taken = []
    real = detector.classify_points

    def recording(*args, **kwargs):
        if kwargs.get("flatness") is not None:
            taken.append(kwargs["mean_flatness"])
        return real(*args, **kwargs)

    monkeypatch.setattr(detector, "classify_points", recording)
    cube, _ = shapes.cube(30)
    for percent, mean in ((0.0, True), (0.4, True), (0.8, False), (1.5, False)):
        cloud = shapes.jitter(cube, percent, seed=0)
        taken.clear()
        detect(cloud)
        assert taken == [mean]


def _clusters(points, index, k=20, sigma=0.3):
    lines, valid = _lines_at(points, index, k)
    labels = cluster_lines(lines, valid, sigma)
    count, _, _ = significant_clusters(labels, valid, Parameters().min_cluster_share, 4)
    return int(count[0])


def test_a_90_degree_edge_gives_two_clusters_and_a_corner_three():
    points, truth = shapes.cube(20)
    edge = int(np.flatnonzero(truth & (np.abs(points[:, 0]) < 0.03))[0])
    assert _clusters(points, edge) == 2
    corner = int(np.flatnonzero(shapes.cube_corners_mask(points))[0])
    assert _clusters(points, corner) == 3


def test_a_sphere_patch_has_no_feature():
    points, _ = shapes.sphere_patch(3000, cap_deg=70)
    result = detect(points)
    assert result.is_feature.sum() == 0


@pytest.mark.parametrize("seed", range(3))
def test_clustering_equals_scipy_average_linkage(seed):
    lines, valid, sigma = random_line_sets(seed)
    ours = cluster_lines(lines, valid, sigma)
    plain = average_linkage_labels(line_distances(lines, valid), sigma)
    for b in range(len(lines)):
        v = valid[b]
        ref = scipy_clusters(lines[b], v, sigma[b])
        assert _same_partition(ours[b][v], ref)
        assert _same_partition(plain[b][v], ref)
        assert (ours[b][~v] == -1).all()


def test_cluster_share_rule_is_scale_free_and_drops_small_clusters():
    # 100 valid lines: clusters of 60, 30, 6 and four singletons.
    labels = np.array([[0] * 60 + [60] * 30 + [90] * 6 + [96, 97, 98, 99]])
    valid = np.ones_like(labels, dtype=bool)
    count, top, ok = significant_clusters(labels, valid, 0.05, 4)
    assert count[0] == 3 and top[0, :3].tolist() == [0, 60, 90]
    count, _, _ = significant_clusters(labels, valid, 0.07, 4)
    assert count[0] == 2


def test_levels_follow_the_paper_schedule():
    levels = Parameters().levels()
    assert levels[0] == (20, 0.1)
    assert levels[1][0] == 19 and levels[1][1] == pytest.approx(0.11)
    assert levels[-1][0] == 8                         # k_min reached before σ_max
    assert len(levels) == 13
    assert Parameters(method="global").levels() == [(20, 0.1)]
    capped = Parameters(k=30, k_min=3, sigma=1.0, sigma_max=1.2).levels()
    assert max(s for _, s in capped) <= 1.2


def test_bad_parameters_are_refused_with_a_reason():
    with pytest.raises(ValueError, match="method"):
        Parameters(method="magic").validated()
    with pytest.raises(ValueError, match="k must"):
        Parameters(k=2).validated()
    with pytest.raises(ValueError, match="sigma"):
        Parameters(sigma=0).validated()
    with pytest.raises(ValueError, match="k_min"):
        Parameters(k=6).validated()
    with pytest.raises(ValueError, match="min_cluster_relative"):
        Parameters(min_cluster_relative=1.5).validated()
    with pytest.raises(ValueError, match="edge_min_angle_factor"):
        Parameters(edge_min_angle_factor=-1.0).validated()
    with pytest.raises(ValueError, match="exact_line_share"):
        Parameters(exact_line_share=0.0).validated()
    with pytest.raises(ValueError, match="fold_k"):
        Parameters(fold_k=3).validated()
    # The adaptive bounds do not apply to the global method.
    assert Parameters(method="global", k=6, sigma=1.3).validated().k == 6


def test_exact_clouds_are_told_from_noisy_ones():
    """Samples exactly on planes share triangle normals; any noise breaks
    every such tie (noise.EXACT_LINE_DEG)."""
    from core.detect.neighbourhoods import normalised_frame
    from core.detect.noise import exact_share
    d = Parameters()
    def share(points):
        frame = normalised_frame(points)
        nbr = nearest_neighbours(frame, d.k)
        return exact_share(frame, nbr, d.k, d.min_triangle_sine, np.radians(EXACT_LINE_DEG))
    # The median point's share of repeated lines, against exact_line_share (0.2).
    hole, _ = shapes.cube_with_hole()
    assert share(hole) >= 0.5
    assert share(shapes.cube(20)[0]) >= 0.5
    assert share(shapes.jitter(hole, 0.05, seed=0)) < 0.1      # noise of 0.02 spacings
    assert share(shapes.sphere_patch(3000)[0]) < 0.1       # exact, but curved: no tie
    # float32 coordinates, as in PLY files, are still exact
    assert share(hole.astype(np.float32).astype(np.float64) + 1000.0) >= 0.5


def test_the_exactness_decision_from_half_the_sample_is_the_medians(monkeypatch):
    """noise.is_exact stops once half the sample agrees (issue 18); its
    answer is exact_share's median against the threshold, on exact, noisy
    and mixed clouds and at every threshold, and on a noisy cloud it reads
    just over half of the sample."""
    from core.detect import noise
    from core.detect.neighbourhoods import normalised_frame
    d = Parameters()
    hole, _ = shapes.cube_with_hole()
    noisy = shapes.jitter(hole, 0.4, seed=1)
    rng = np.random.default_rng(0)
    clouds = [hole, noisy, shapes.sphere_patch(3000)[0]]
    for exact_part in (0.45, 0.5, 0.55):  # mixed, shuffled: the first half disagrees
        take = rng.random(len(hole)) < exact_part
        mixed = np.where(take[:, None], hole, noisy + [0.0, 0.0, 50.0])
        clouds.append(mixed[rng.permutation(len(mixed))])
    read = []
    real = noise._repeated_shares

    def counted(points, sample, *args, **kwargs):
        read.append(len(sample))
        return real(points, sample, *args, **kwargs)

    monkeypatch.setattr(noise, "_repeated_shares", counted)
    angle = np.radians(EXACT_LINE_DEG)
    for points in clouds:
        frame = normalised_frame(points)
        nbr = nearest_neighbours(frame, d.k)
        median = noise.exact_share(frame, nbr, d.k, d.min_triangle_sine, angle)
        for threshold in (0.0, 0.1, 0.2, median, 0.5, 0.9, 1.0):
            read.clear()
            got = noise.is_exact(frame, nbr, d.k, d.min_triangle_sine, angle, threshold)
            assert got == (median >= threshold), (len(points), threshold, median)
    everyone = len(noise.noise_sample(len(noisy))[::2])
    frame = normalised_frame(noisy)
    read.clear()
    assert not noise.is_exact(frame, nearest_neighbours(frame, d.k), d.k, d.min_triangle_sine,
                              angle, d.exact_line_share)
    assert read == [everyone // 2 + 1]


#: shapes.random_box's default size.
BOX_SIZE = np.array([4.0, 3.0, 1.2])


def _noisy_box():
    """A random box (20,000 samples) and the same samples moved by Gaussian
    noise of 0.01 a coordinate, about 0.3 spacings."""
    box, _ = shapes.random_box(20000, seed=3)
    return box, box + np.random.default_rng(1).normal(scale=0.01, size=box.shape)


def _off_box_surface(p):
    """(N,) each point's distance to the surface of the box of BOX_SIZE."""
    inside = np.all((p >= 0) & (p <= BOX_SIZE), axis=1)
    outside = np.linalg.norm(np.maximum(0.0, np.maximum(-p, p - BOX_SIZE)), axis=1)
    return np.where(inside, np.minimum(p, BOX_SIZE - p).min(axis=1), outside)


def test_the_crease_keeping_projection_keeps_the_edges_on_the_surface():
    """The plain projection cuts a noisy box's edges to chamfers; keeping
    creases (the detector's first projection at moderate noise) leaves the
    edge samples nearer the true surface than the noise had, and still takes
    most of the noise off the faces."""
    from scipy.spatial import cKDTree

    from core.detect.noise import project_to_local_planes
    box, noisy = _noisy_box()
    tree = cKDTree(noisy)
    plain = project_to_local_planes(noisy, tree, 16)
    kept = project_to_local_planes(noisy, tree, 16, keep_creases=True)
    edge = shapes.distance_to_box_edges(box)
    h = np.median(tree.query(box, k=2)[0][:, 1])
    for where, near in (("edges", edge < h), ("faces", edge > 3 * h)):
        before, cut, keep = (np.median(_off_box_surface(p)[near]) for p in (noisy, plain, kept))
        if where == "edges":
            assert keep < 0.5 * cut and keep < before, (before, cut, keep)  # measured 0.28, 0.64, 0.22 h
        else:
            assert keep < 0.5 * before and keep < 1.5 * cut, (before, cut, keep)  # 0.31, 0.09, 0.11 h
    # Most of a cloud exact (its median residual is rounding, 5e-32) and the rest noisy:
    # every point still moves to a finite place.
    mixed = box.copy()
    mixed[:1000] = noisy[:1000]
    moved = project_to_local_planes(mixed, cKDTree(mixed), 16, keep_creases=True)
    assert np.isfinite(moved).all() and np.abs(moved[1000:] - box[1000:]).max() < 0.05


def test_the_last_crease_keeping_round_moves_the_given_points_onto_their_faces():
    """After a plain round (the detector's rounds where the noise is
    heavier), the crease-keeping round weighs the plain-projected points'
    planes and moves the given points over them: the edge samples end
    nearer the true surface than when it moves the plain-projected points
    (which the plain round had cut to a chamfer), and the faces as near."""
    from scipy.spatial import cKDTree

    from core.detect.noise import project_to_local_planes
    box, noisy = _noisy_box()
    plain = project_to_local_planes(noisy, cKDTree(noisy), 16)
    tree = cKDTree(plain)
    rows = nearest_neighbours(plain, 20, tree)
    projected = project_to_local_planes(plain, tree, 16, neighbours=rows, keep_creases=True)
    given = project_to_local_planes(noisy, tree, 16, neighbours=rows, keep_creases=True,
                                    guide=plain)
    # The tree gives the guide's rows where none are handed in: the same points.
    assert np.array_equal(given, project_to_local_planes(noisy, tree, 16, keep_creases=True,
                                                         guide=plain))
    # A plain round has no weights for a guide to set: refused, not ignored.
    with pytest.raises(ValueError, match="keep_creases"):
        project_to_local_planes(noisy, tree, 16, neighbours=rows, guide=plain)
    edge = shapes.distance_to_box_edges(box)
    h = np.median(cKDTree(box).query(box, k=2)[0][:, 1])
    edges, faces = edge < h, edge > 3 * h
    cut, before, after = (np.median(_off_box_surface(p)[edges]) / h
                          for p in (plain, projected, given))
    assert after < 0.8 * before and after < 0.8 * cut, (cut, before, after)  # 0.64, 0.58, 0.43
    before, after = (np.median(_off_box_surface(p)[faces]) / h for p in (projected, given))
    assert after < 1.05 * before, (before, after)  # 0.078 both


def test_a_shallow_crease_under_light_noise_survives_the_projection(monkeypatch):
    """The paper's two sheets, their edge at 120° to 140°, with noise of a
    fifth of a spacing: the projection's chamfer would read the crease
    flatter than the 150° bound (a twelfth of the edge found); keeping
    creases at the first projection finds most of it. A plain first round
    followed by the crease-keeping last round finds most of it too, since
    that round moves the given points, not the plain round's (which has cut
    the crease already: 0.376 of it found when the last round moved those),
    and plain rounds alone hardly any."""
    from core.detect import detector
    points, truth, _ = shapes.planes(spacing=0.02, angle_start=120.0, angle_end=140.0)
    noisy = points + np.random.default_rng(0).normal(scale=0.004, size=points.shape)
    found = detect(noisy, Parameters()).is_feature
    assert found[truth].mean() >= 0.8 and found[~truth].mean() < 0.01  # measured 0.871, 20 points
    monkeypatch.setattr(detector, "CREASE_KEEPING_NOISE", 0.0)
    recall = detect(noisy, Parameters()).is_feature[truth].mean()
    assert 0.6 < recall < 0.8, recall  # measured 0.644
    plain = detector.project_to_local_planes
    monkeypatch.setattr(detector, "project_to_local_planes",
                        lambda *args, keep_creases=False, guide=None, **kw: plain(*args, **kw))
    assert detect(noisy, Parameters()).is_feature[truth].mean() < 0.2  # measured 0.000


def test_the_normals_filter_takes_the_noise_off_the_faces():
    """noise.filtered_normals on a random box with noise along the normals
    at 0.2, 0.4 and 0.8 % of the diagonal: on the faces (three spacings
    from an edge) the planes' normals lie at less than half their angle to
    the true normal once filtered (measured 4.0° → 1.7°, 8.6° → 3.6°,
    19.9° → 8.7°), and at the edges the filter does not pull them further
    towards the bisector (the angle to the nearer face 33.5° → 31.4°,
    33.0° → 26.9°, 30.9° → 32.6°)."""
    from core.detect import kernels
    from core.detect.noise import filtered_normals, local_planes, noise_sample
    corpus = bench_corpus()
    size = (4.0, 3.0, 1.2)
    clean, _ = shapes.random_box(20000, size, seed=1)
    true = corpus._box_normals(clean, size)
    to_each_face = np.minimum(clean, np.asarray(size) - clean)
    to_faces = np.sort(to_each_face, axis=1)
    nearer = np.argsort(to_each_face, axis=1)[:, :2]
    face = to_faces[:, 1] > 0.09
    edge = (to_faces[:, 1] < 0.015) & (to_faces[:, 2] > 0.09)

    def degrees(a, b):
        return np.degrees(np.arccos(np.minimum(np.abs((a * b).sum(axis=1)), 1.0)))

    for percent in (0.2, 0.4, 0.8):
        points = corpus.along_normals(clean, true, percent, np.random.default_rng(5))
        n = len(points)
        rows = np.concatenate([np.arange(n)[:, None], nearest_neighbours(points, 15)], axis=1)

        def blocks(work, rows=rows, n=n):
            work(0, n, rows)

        compiled = kernels.load()
        _, planes, _ = local_planes(points, blocks, compiled)
        filtered = filtered_normals(planes, blocks, rows[noise_sample(n)], compiled)
        before, after = (np.median(degrees(v[face], true[face])) for v in (planes, filtered))
        assert after < 0.5 * before, (percent, before, after)

        def to_nearer(v):
            axes = np.eye(3)
            return np.minimum(degrees(v[edge], axes[nearer[edge, 0]]),
                              degrees(v[edge], axes[nearer[edge, 1]]))
        before, after = (np.median(to_nearer(v)) for v in (planes, filtered))
        assert after < before + 3.0, (percent, before, after)


def test_quality_across_the_seam_between_one_plain_round_and_two():
    """Random boxes, two draws, at 0.4 to 0.7 % of the diagonal of noise
    along the normals. Up to 0.6 % one plain projection (its normals
    filtered) brings the noise floor under the target, at 0.7 % two do;
    then a round of the crease-keeping planes takes off the faces what they
    left. The quality falls from 0.4 to 0.6 %, and across the seam it moves
    by less than the draws differ (measured 0.392, 0.375, 0.314 and 0.320
    from 0.4 to 0.7 %, the draws 0.017 to 0.038 apart; over six draws
    0.394, 0.346, 0.298 and 0.305, the standard deviations 0.021 to 0.035).
    Before the normals were filtered the seam lay between 0.5 and 0.6 %,
    and six draws rose across it by 0.009 (0.327 to 0.336)."""
    mean = {}
    for percent in (0.4, 0.5, 0.6, 0.7):
        scores = []
        for seed in (1, 2):
            points, truth = box_with_normal_noise(seed, percent)
            scores.append(precision_recall_mcc(detect(points).is_feature, truth)[2])
        mean[percent] = float(np.mean(scores))
    assert mean[0.4] > mean[0.5] > mean[0.6], mean
    assert mean[0.6] >= 0.28 and abs(mean[0.7] - mean[0.6]) < 0.02 and mean[0.7] < mean[0.5], mean


def test_projection_onto_local_planes_is_the_same_from_the_known_neighbours():
    """The detector hands its kNN to the projection instead of a second
    kd-tree query (issue 18): the moved points must be the same to the bit,
    and they must lie closer to the surface than the noisy ones."""
    from scipy.spatial import cKDTree

    from core.detect.noise import project_to_local_planes
    box, _ = shapes.random_box(6000, seed=3)
    rng = np.random.default_rng(1)
    noisy = box + rng.normal(scale=0.004, size=box.shape)
    tree = cKDTree(noisy)
    queried = project_to_local_planes(noisy, tree, 16)
    known = project_to_local_planes(noisy, tree, 16, neighbours=nearest_neighbours(noisy, 20, tree))
    assert np.array_equal(queried, known)
    # Too few known columns for k: the tree is asked, with the same result.
    assert np.array_equal(queried, project_to_local_planes(
        noisy, tree, 16, neighbours=nearest_neighbours(noisy, 8, tree)))
    # On the bottom and top faces (z = 0 and 1.2), away from the edges.
    inner = ((box[:, 0] > 0.4) & (box[:, 0] < 3.6) & (box[:, 1] > 0.4) & (box[:, 1] < 2.6)
             & ((box[:, 2] == 0.0) | (box[:, 2] == 1.2)))
    def height(p):
        return np.minimum(np.abs(p[inner, 2]), np.abs(p[inner, 2] - 1.2)).mean()
    before, after = height(noisy), height(known)
    assert after < 0.5 * before, (before, after)


def test_gap_fill_closes_holes_in_a_line_without_extending_or_thickening_it():
    """core/detect/gap_fill.py: on a plane sampled at random, the samples near the
    line y = 0 are the detections, with holes cut into them; the filling
    closes most of the holes (pooled over three samplings, since a hole
    holds only about six samples on the line), adds nothing beyond the
    line's ends or far from it, and leaves a blob of detections (no line)
    alone."""
    from core.detect.gap_fill import fill_gaps
    from core.detect.neighbourhoods import local_spacing
    d = Parameters()
    closed = []
    for seed in (3, 4, 5):
        rng = np.random.default_rng(seed)
        p = np.c_[rng.random(20000) * 4 - 2, rng.random(20000) * 2 - 1, np.zeros(20000)]
        nbr = nearest_neighbours(p, 20)
        h = local_spacing(p, nbr)
        near = np.abs(p[:, 1]) < 0.8 * h.mean()                      # a band about two rows wide
        inside = np.abs(p[:, 0]) < 1.5
        # holes 1.5 spacings long, which the neighbourhoods span
        holes = (np.abs(((p[:, 0] + 1.25) % 0.5) - 0.25) < 0.75 * h.mean()) & (np.abs(p[:, 0]) < 1.3)
        detected = near & inside & ~holes
        out = fill_gaps(p, detected, nbr, h, d.gap_distance, d.gap_reach)
        assert (out >= detected).all()
        on_line = np.abs(p[:, 1]) < 0.3 * h.mean()
        closed.append(out[on_line & holes & inside])
        assert not out[np.abs(p[:, 0]) > 1.5 + 2 * h.mean()].any()   # not past the ends
        added = out & ~detected
        # not beside the line: a point within 0.35 spacings of the line its
        # neighbours fit, which strays within the detections' band where a
        # hole leaves few of them on one side (measured: up to 0.92 mean
        # spacings from y = 0, for a band of 0.8)
        assert (np.abs(p[added, 1]) <= 0.8 * h.mean() + d.gap_distance * h[added]).all()
        blob = np.hypot(p[:, 0], p[:, 1]) < 0.15
        assert np.array_equal(fill_gaps(p, blob, nbr, h, d.gap_distance, d.gap_reach), blob)
    closed = np.concatenate(closed)
    assert closed.size >= 12
    assert closed.mean() >= 0.65                                      # holes closed (measured 0.71)


def test_gap_fill_runs_on_noisy_clouds_only():
    """The filling acts on every cloud that is not exact, and adds edge or
    corner points near the features; an exact cloud keeps its holes."""
    hole, _ = shapes.cube_with_hole()
    assert np.array_equal(detect(hole).is_feature, detect(hole, Parameters(gap_distance=0.0)).is_feature)
    for percent in (0.8, 3.0):
        noisy = shapes.jitter(hole, percent, seed=0)
        on, off = detect(noisy), detect(noisy, Parameters(gap_distance=0.0))
        assert (on.is_feature >= off.is_feature).all() and on.is_feature.sum() > off.is_feature.sum()
        added = on.is_feature & ~off.is_feature
        assert (on.kind[added] > 0).all() and (on.k[added] > 0).all()


def test_a_refinement_failure_must_be_confirmed_at_every_later_level(monkeypatch):
    """adaptive._confirmed: on irregular, noisy samples a true edge point
    may fail at one level and pass at a later one; kept, it adds to the
    edges' recall and little to the distance from them (measured on this
    box: recall 0.924 against 0.854, mean distance 0.057 against 0.062, the
    farthest the same), and it keeps the kind and angle of the level where
    it passed (a failed level has none). The paper's pseudocode, where one
    failure removes the candidate, is the same function without the later
    levels. (On the clean box the rule now adds recall, 0.839 against
    0.827, but also distance, 1.2 times the mean, since the points that
    only the mean angle's flatness test keeps from being flat are tested at
    the smallest k; over the corpus the rule is worth 0.016 and 0.027 of
    the folds' scores, docs/results.md.)"""
    from core.detect import adaptive
    points, truth = shapes.random_box(20000, seed=1)
    points = shapes.jitter(points, 0.3, seed=1)
    ours = detect(points)
    with monkeypatch.context() as m:
        m.setattr(adaptive, "_confirmed", lambda cache, level, pts: (
            cache.feature[level, pts].copy(), np.full(len(pts), level)))
        paper = detect(points)
    assert ours.is_feature[truth].mean() > paper.is_feature[truth].mean() + 0.01
    d_paper = shapes.distance_to_box_edges(points[paper.is_feature])
    d_ours = shapes.distance_to_box_edges(points[ours.is_feature])
    assert d_ours.mean() <= 1.15 * d_paper.mean()
    assert d_ours.max() <= d_paper.max() + 1e-12
    f = ours.is_feature
    assert (ours.kind[f] > 0).all() and (ours.k[f] > 0).all()
    # The box's 90° edges, read shallower under noise (measured 102°;
    # docs/results.md, "The dihedral angle under noise").
    assert np.median(ours.angle[f]) < 110


def test_every_feature_on_an_irregular_box_gets_an_angle():
    """A neighbour voting mostly for a cluster that failed the face tests
    still belongs to a counted face when it votes for one: before, such
    votes left a face without neighbours, and 16 of the random box's 535
    features had no angle (180, "flat")."""
    points, _ = shapes.random_box(20000, seed=1)
    result = detect(points)
    edges = result.is_feature & (result.kind == 1)
    assert (result.angle[result.is_feature] < 180).all()
    assert abs(np.median(result.angle[edges]) - 90) < 10


def _without_one_face_split(monkeypatch, points) -> np.ndarray:
    """The defaults' flags with the one-face split off (classify.ONE_FACE_MARGIN 0)."""
    from core.detect import classify
    with monkeypatch.context() as patch:
        patch.setattr(classify, "ONE_FACE_MARGIN", 0.0)
        return detect(points).is_feature


def test_one_face_split_finds_edge_samples_whose_other_face_smears(monkeypatch):
    """On a box sampled uniformly at random, a sample a fraction of a spacing
    beside an edge sees only its own face as a cluster (classify.
    _one_face_split). Pooled over three samplings, the test lifts the recall
    of the samples within half a spacing of an edge (measured 0.715 / 0.731 /
    0.710 without, 0.798 / 0.807 / 0.812 with; 96 % of the 460 points it
    adds lie within 1.5 spacings of an edge), at their true 90°."""
    found, found_without, added, near, angles = 0, 0, 0, 0, []
    truths = 0
    for seed in (0, 1, 2):
        points, truth = shapes.random_box(20000, seed=seed)
        h = shapes.nearest_spacing(points)
        d = shapes.distance_to_box_edges(points)
        result = detect(points)
        without = _without_one_face_split(monkeypatch, points)
        new = result.is_feature & ~without
        truths += truth.sum()
        found += (result.is_feature & truth).sum()
        found_without += (without & truth).sum()
        added += new.sum()
        near += (d[new] < 1.5 * h).sum()
        angles.append(result.angle[new & (result.kind == 1)])
    assert found / truths >= 0.8
    assert found_without / truths <= 0.77
    assert added >= 300 and near / added >= 0.93
    assert abs(np.median(np.concatenate(angles)) - 90) < 5


def test_one_face_split_leaves_fillets_alone_and_holds_under_noise(monkeypatch):
    """Fillets of 9 spacings meet their faces tangentially: the one-face test
    adds nothing there (nor does the rest of the detector at 13 spacings).
    With noise the second face must stand out of the first face's own
    scatter (noise_factor times its RMS): on the box moved by noise of 0.1
    spacings the edge recall rises (measured 0.81 to 0.91; 0.76 to 0.91
    before issue 17's ablations), and a noisy sphere gets almost no
    feature: none at 0.1 spacings of noise, 36 of its 20,000 points at 0.6
    (none before issue 17 removed the split-gain and face-extent tests,
    which noise-split planes failed; 7 with either one back)."""
    from testdata import rounded_slab
    for radius in (0.1, 0.15):
        points = rounded_slab(30000, radius)
        with_test = detect(points).is_feature
        assert np.array_equal(with_test, _without_one_face_split(monkeypatch, points))
    assert not with_test.any()  # the fillets of 13 spacings (radius 0.15)
    points, truth = shapes.random_box(20000, seed=0)
    h = shapes.nearest_spacing(points)
    noisy = shapes.jitter(points, 100 * 0.1, seed=0, radius=h)
    with_test = detect(noisy).is_feature[truth].mean()
    assert with_test >= 0.85
    assert _without_one_face_split(monkeypatch, noisy)[truth].mean() <= with_test - 0.05
    rng = np.random.default_rng(0)
    sphere = rng.normal(size=(20000, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    h = shapes.nearest_spacing(sphere)
    for level, most in ((0.1, 0), (0.6, 0.005 * len(sphere))):
        assert detect(shapes.jitter(sphere, 100 * level, seed=1, radius=h)).is_feature.sum() <= most


def test_faces_meeting_nearly_flat_are_no_crease():
    """max_dihedral_deg: the rims of a fillet of 9 spacings, where it meets
    its faces tangentially, gave 151 features with the bound off (median
    angle 156°), 102 at 160° and 8 at 150° (the default); edges of 130° to
    148° all stay."""
    from testdata import rounded_slab
    points = rounded_slab(30000, 0.1)
    assert detect(points, Parameters(max_dihedral_deg=180.0)).is_feature.sum() >= 100
    assert detect(points).is_feature.sum() <= 20
    points, truth, _ = shapes.planes(angle_start=130.0, angle_end=148.0)
    result = detect(points)
    assert result.is_feature[truth].all()
    assert (result.angle[result.is_feature] < 150.0).all()
    with pytest.raises(ValueError, match="max_dihedral_deg"):
        Parameters(max_dihedral_deg=0.0).validated()


def test_fold_test_finds_a_noisy_thin_plates_rims_and_no_open_sheets_border():
    """core/detect/folds.py: the rims of a plate thinner than the neighbourhood,
    where the Gauss map sees one line for both sides; not the border of one
    open sheet, which is one-sided too but has one sheet."""
    from scipy.spatial import cKDTree

    from core.detect.folds import fold_points
    d = Parameters()
    (plate, flat, cylinder), size, h = noisy_sheets(0.9)

    def folds(points):
        return fold_points(points, cKDTree(points), d.fold_k)

    found = folds(plate)
    dist = shapes.distance_to_box_edges(plate, size) / h
    assert found.sum() > 300
    assert (dist[found] <= 1.5).mean() >= 0.95                 # on the rims
    assert found[dist <= 0.5].mean() >= 0.35                   # and much of them
    for sheet in (flat, cylinder):
        assert folds(sheet).sum() <= 0.001 * len(sheet)


def test_the_detector_reports_thin_plate_rims_as_folds_on_heavy_noise_only():
    """Parameters.fold_k: on a heavily noisy thin plate the clustering finds
    no rim (its side wall is two scattered rows); the fold test does, as
    edges with angle 0 (the surface turns back) and the fold test's k. On a
    clean cloud it does not run."""
    (plate, _, _), size, h = noisy_sheets(0.9)
    on, off = detect(plate), detect(plate, Parameters(fold_k=0))
    assert off.is_feature.sum() < 0.1 * on.is_feature.sum()
    folds = on.is_feature & ~off.is_feature
    assert (on.kind[folds] == 1).all() and (on.angle[folds] == 0).all()
    assert (on.k[folds] == Parameters().fold_k).all()
    assert (shapes.distance_to_box_edges(plate[on.is_feature], size) <= 1.5 * h).mean() >= 0.95
    clean, _ = shapes.random_box(20000, size, seed=1)
    assert np.array_equal(detect(clean).is_feature, detect(clean, Parameters(fold_k=0)).is_feature)
