"""The compiled kernels (core/detect/numba_kernels.py) against the numpy stages they
replace: the same flatness deviations, the same clusters with the same
labels, and the same detector results."""

import importlib.util
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from core import Parameters, detect
from core.detect import kernels
from core.detect.clustering import cluster_lines
from core.detect.flatness import flat_lines, line_deviation, mean_line_angle
from core.detect.gauss_map import (
    compiled_triangle_lines,
    pair_indices,
    triangle_lines,
    unit_arccos,
)
from core.detect.neighbourhoods import nearest_neighbours, normalised_frame
from core.evaluation import shapes
from testdata import noisy_sheets, random_line_sets, scipy_clusters

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                reason="numba is not installed (the numpy path runs alone)")


def _numpy(monkeypatch):
    monkeypatch.setenv(kernels.ENV, "numpy")


def _noisy_hole(noise=0.4, spacing=0.5):
    points, _ = shapes.cube_with_hole(spacing=spacing)
    return normalised_frame(shapes.jitter(points, noise, seed=3))


def test_the_dev_environment_runs_the_compiled_kernels(monkeypatch):
    assert kernels.backend().startswith("numba ")
    _numpy(monkeypatch)
    assert kernels.load() is None and kernels.backend() == "numpy"


@pytest.mark.parametrize("k", [20, 8, 3])
def test_the_kernels_gauss_map_lines_equal_the_numpy_lines_exactly(k):
    # Every later stage starts from these lines, so the two paths can only
    # agree if they agree here to the last bit: noisy, flat and rounded
    # (many equal and collinear offsets) neighbourhoods, and a repeated
    # point (a zero offset, so no valid line through it).
    rng = np.random.default_rng(5)
    noisy = _noisy_hole(noise=0.8)
    flat = rng.random((3000, 3)) * [1.0, 1.0, 1e-3]
    rounded = np.round(rng.random((3000, 3)) * 8) / 8
    for points in (noisy, flat, rounded):
        nbr = nearest_neighbours(points, 20)
        which = np.arange(0, len(points), 13)
        rows = np.ascontiguousarray(nbr[which, :k])
        rows[::5, 1] = which[::5]
        lines, valid = triangle_lines(points, which, rows, k, 0.17)
        n = k * (k - 1) // 2
        got_lines, got_valid = np.empty((n, 3)), np.empty(n, dtype=bool)
        compiled_lines = kernels._compiled_jit()._lines  # a helper of numba's module
        for row, centre in enumerate(which):
            compiled_lines(points, centre, rows[row], k, 0.17, got_lines, got_valid)
            assert (got_valid == valid[row]).all()
            assert (got_lines == lines[row]).all()
        # ... and so are the whole block's, as the classification asks for them.
        block_lines, block_valid = compiled_triangle_lines(kernels.load(), points, which, rows, k,
                                                           0.17)
        assert (block_valid == valid).all() and (block_lines == lines).all()
    assert not valid[::5].all()


@pytest.mark.parametrize("k", [20, 12, 8])
def test_deviation_equals_the_numpy_line_deviation(k):
    points = _noisy_hole()
    nbr = nearest_neighbours(points, 20)
    which = np.arange(0, len(points), 7)
    lines, valid = triangle_lines(points, which, nbr[which], k, 0.17)
    expected = line_deviation(lines, valid)
    got = np.empty(len(which))
    kernels.load().deviation(points, which, np.ascontiguousarray(nbr[which, :k]), k, 0.17, got)
    finite = np.isfinite(expected)
    assert (np.isfinite(got) == finite).all()
    np.testing.assert_allclose(got[finite], expected[finite], rtol=0, atol=1e-12)


def test_deviation_levels_equal_the_masked_line_sets():
    points = _noisy_hole(noise=0.8)
    nbr = nearest_neighbours(points, 20)
    which = np.arange(0, len(points), 11)
    ks = np.array([8, 13, 20])
    lines, valid = triangle_lines(points, which, nbr[which], 20, 0.17)
    _, J = pair_indices(20)
    got = np.empty((len(which), len(ks)))
    kernels.load().deviation_levels(points, which, np.ascontiguousarray(nbr[which]), 20, ks, 0.17,
                                    got)
    for col, k in enumerate(ks):
        expected = line_deviation(lines, valid & (J < k))
        np.testing.assert_allclose(got[:, col], expected, rtol=0, atol=1e-12)


def test_fewer_than_three_lines_have_no_direction():
    # p, two neighbours in line with it and one off the line: two valid triangles.
    points = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0.0]])
    which, nbr = np.array([0]), np.array([[1, 2, 3]])
    got = np.empty(1)
    kernels.load().deviation(points, which, nbr, 3, 0.17, got)
    lines, valid = triangle_lines(points, which, nbr, 3, 0.17)
    assert valid.sum() == 2
    assert got[0] == np.inf == line_deviation(lines, valid)[0]


@pytest.mark.parametrize("k", [20, 8])
def test_flat_flags_decide_as_the_median_angle_does_even_at_the_threshold(k):
    """The counting test (no median) must flag exactly the points whose
    measure is below the threshold, also where a point's measure is the
    threshold itself or within the counting margin of it (the median's
    fallback), and for thresholds beyond 90° (every point with lines is flat)."""
    points = _noisy_hole(noise=0.8)
    nbr = nearest_neighbours(points, 20)
    which = np.arange(0, len(points), 5)
    compiled = kernels.load()
    measure = np.empty(len(which))
    compiled.deviation(points, which, np.ascontiguousarray(nbr[which, :k]), k, 0.17, measure)
    finite = measure[np.isfinite(measure)]
    at = finite[len(finite) // 2]
    thresholds = [np.radians(13.5), np.radians(30.0), 2.0, at, np.nextafter(at, np.inf),
                  at + 0.5e-9, at - 0.5e-9]
    for threshold in thresholds:
        got = np.empty(len(which), dtype=bool)
        compiled.flat_flags(points, which, np.ascontiguousarray(nbr[which, :k]), k, 0.17,
                            threshold, got, np.empty(0, dtype=bool))
        assert (got == (measure < threshold)).all(), threshold
    assert 0 < (measure < np.radians(30.0)).sum() < len(which)


@pytest.mark.parametrize("k", [20, 8])
def test_flat_flags_by_the_mean_angle_equal_the_numpy_test(k):
    """The flatness test by the lines' mean angle too (where no noise remedy
    acts) flags the same points on either path, at the paper's threshold,
    within 1e-9 of one point's measure (where the kernel's bounds cannot
    decide and it takes the angles themselves), and beyond 90°: flat by the
    mean only where flat by the median as well; fewer than 3 valid lines
    are never flat."""
    points = _noisy_hole(noise=0.4)
    nbr = nearest_neighbours(points, 20)
    which = np.arange(0, len(points), 5)
    rows = np.ascontiguousarray(nbr[which, :k])
    lines, valid = triangle_lines(points, which, rows, k, 0.17)
    measure = mean_line_angle(lines, valid)
    median_flat, _ = flat_lines(lines, valid, np.radians(13.5))
    at = np.sort(measure[median_flat & np.isfinite(measure)])[median_flat.sum() // 2]
    compiled = kernels.load()
    for threshold in (np.radians(13.5), at - 1e-9, at + 1e-9, 2.0):
        flat, by_mean = np.empty(len(which), dtype=bool), np.empty(len(which), dtype=bool)
        compiled.flat_flags(points, which, rows, k, 0.17, threshold, flat, by_mean)
        numpy_flat, numpy_by_mean = flat_lines(lines, valid, threshold, mean=True)
        assert (flat == numpy_flat).all(), threshold
        assert (by_mean == (flat & (measure < threshold))).all(), threshold
        assert (numpy_by_mean == by_mean).all()
    # The two measures differ, so the second flag says something.
    assert (median_flat & (measure >= np.radians(13.5))).any()
    assert 0 < (measure < np.radians(13.5)).sum() < len(which)
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0.0]])
    flat, by_mean = np.ones(1, dtype=bool), np.ones(1, dtype=bool)
    compiled.flat_flags(line, np.array([0]), np.array([[1, 2, 3]]), 3, 0.17, 2.0, flat, by_mean)
    assert not flat[0] and not by_mean[0]


def test_the_clusterings_arccos_is_within_one_ulp_of_libm_and_equal_on_either_path():
    """The clustering's angles (gauss_map.unit_arccos, a rational
    approximation that vectorises) against libm's acos (math.acos: np.arccos
    is SVML's on AVX-512 CPUs, 2 ulp from libm), over the whole range and
    where the Gauss-map cosines crowd: near 1 (nearly parallel lines) and at
    the branch point 1/2."""
    rng = np.random.default_rng(5)
    cos = np.concatenate([rng.random(200_000), 1 - rng.random(50_000) ** 3 * 1e-6,
                          np.cos(rng.random(50_000) * 0.3), 0.5 + (rng.random(1000) - 0.5) * 1e-12,
                          [0.0, 0.5, 1.0, np.nextafter(0.5, 1), np.nextafter(1, 0), 5e-324]])
    expected = np.frompyfunc(math.acos, 1, 1)(cos).astype(np.float64)
    got = unit_arccos(cos)
    assert (np.abs(got - expected) <= np.spacing(expected)).all()
    assert (got == expected).mean() > 0.6
    assert unit_arccos(np.array([1.0]))[0] == 0.0
    # The kernel's scalar form, operation for operation: equal to the bit.
    scalar = kernels._compiled_jit()._unit_arccos  # a helper of numba's module
    some = cos[::97]
    assert np.array_equal(np.array([scalar(c) for c in some]), got[::97])


@pytest.mark.parametrize("seed", range(3))
def test_compiled_clusters_equal_numpy_and_scipy(seed, monkeypatch):
    lines, valid, sigma = random_line_sets(seed)
    compiled = cluster_lines(lines, valid, sigma)
    _numpy(monkeypatch)
    plain = cluster_lines(lines, valid, sigma)
    # The same clusters under the same labels (each cluster's smallest line).
    assert (compiled == plain).all()
    for b in range(len(lines)):
        v = valid[b]
        ref = scipy_clusters(lines[b], v, sigma[b])
        pairs = set(zip(compiled[b][v].tolist(), ref.tolist(), strict=True))
        assert len(pairs) == len(set(ref.tolist())) == len(set(compiled[b][v].tolist()))
        members = np.flatnonzero(v)
        assert all(label == members[compiled[b][members] == label].min()
                   for label in set(compiled[b][v].tolist()))


def test_compiled_clusters_of_real_noisy_neighbourhoods(monkeypatch):
    points = _noisy_hole(noise=0.8)
    nbr = nearest_neighbours(points, 20)
    which = np.arange(0, len(points), 5)
    lines, valid = triangle_lines(points, which, nbr[which], 20, 0.17)
    sigma = np.full(len(which), 0.25)
    compiled = cluster_lines(lines, valid, sigma)
    _numpy(monkeypatch)
    assert (compiled == cluster_lines(lines, valid, sigma)).all()


@pytest.mark.parametrize("shape", ["hole_noisy", "planes", "cube"])
def test_detector_results_are_the_same_on_either_path(shape, monkeypatch):
    if shape == "hole_noisy":
        points = shapes.jitter(shapes.cube_with_hole(spacing=0.5)[0], 0.8, seed=1)
    elif shape == "planes":
        points = shapes.planes()[0]
    else:
        points = shapes.cube(20)[0]
    for method in ("adaptive", "global"):
        fast = detect(points, Parameters(method=method))
        monkeypatch.setenv(kernels.ENV, "numpy")
        slow = detect(points, Parameters(method=method))
        monkeypatch.delenv(kernels.ENV)
        assert fast.is_feature.sum() > 0
        assert (fast.is_feature == slow.is_feature).all()
        assert (fast.kind == slow.kind).all()
        np.testing.assert_allclose(fast.angle, slow.angle, atol=1e-3)
        assert (fast.k == slow.k).all()


def test_jacobi_eigenvectors_equal_lapack_on_line_tensors_and_scatters():
    """core/detect/numba_eigen.py, which the flatness test, the projection
    and the fold test use for LAPACK's 3×3 eigh: the same eigenvalues and,
    where the eigenvalue is apart from the others, the same axis."""
    from core.detect.numba_eigen import largest, smallest, symmetric_eigen
    rng = np.random.default_rng(2)
    mats = []
    for spread in (0.02, 0.2, 0.6, 3.0):       # lines about a normal: flat to scattered
        n = rng.normal(size=3)
        lines = n / np.linalg.norm(n) + spread * rng.normal(size=(300, 190, 3))
        lines /= np.linalg.norm(lines, axis=2)[..., None]
        mats.append(np.einsum("bni,bnj->bij", lines, lines))
    offsets = rng.normal(size=(300, 16, 3)) * [1.0, 0.7, 0.01]   # a noisy plane's scatter
    offsets -= offsets.mean(axis=1)[:, None]
    mats.append(np.einsum("bki,bkj->bij", offsets, offsets))
    mats.append(np.array([np.diag([1.0, 2.0, 3.0]), np.eye(3), np.diag([2.0, 2.0, 0.5])]))
    mats = np.concatenate(mats)
    values, vectors = np.linalg.eigh(mats)
    a, v = np.empty((3, 3)), np.empty((3, 3))
    scale = np.abs(values).max(axis=1)
    for b, m in enumerate(mats):
        a[:] = m
        symmetric_eigen(a, v)
        np.testing.assert_allclose(np.sort(np.diag(a)), values[b], rtol=0, atol=1e-13 * scale[b])
        np.testing.assert_allclose(v.T @ v, np.eye(3), atol=1e-14)
        for pick, col in ((largest(a), 2), (smallest(a), 0)):
            others = np.delete(values[b], col)
            if np.abs(others - values[b, col]).min() > 1e-3 * scale[b]:
                sine = np.linalg.norm(np.cross(v[:, pick], vectors[b, :, col]))
                assert sine < 1e-12


def test_the_projection_and_the_fold_measures_are_the_same_on_either_path(monkeypatch):
    """noise.project_to_local_planes and folds.fold_points, compiled and in
    numpy: the same points within rounding, and the same fold points (a
    noisy thin plate's rims)."""
    from scipy.spatial import cKDTree

    from core.detect.folds import _plane_moments, fold_points
    from core.detect.noise import project_to_local_planes
    points = _noisy_hole(noise=0.8)
    tree = cKDTree(points)
    nbr = nearest_neighbours(points, 20, tree)
    fast = project_to_local_planes(points, tree, 16, neighbours=nbr)
    _numpy(monkeypatch)
    slow = project_to_local_planes(points, tree, 16, neighbours=nbr)
    monkeypatch.delenv(kernels.ENV)
    assert np.abs(slow - points).max() > 1e-3                 # they moved
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-13)
    fast = project_to_local_planes(points, tree, 16, neighbours=nbr, keep_creases=True)
    _numpy(monkeypatch)
    slow = project_to_local_planes(points, tree, 16, neighbours=nbr, keep_creases=True)
    monkeypatch.delenv(kernels.ENV)
    assert np.abs(slow - points).max() > 1e-3
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)

    d = Parameters()
    plate = noisy_sheets(0.9)[0][0]
    tree = cKDTree(plate)
    _, nb = tree.query(plate, d.fold_k + 1)
    offset, ratio = np.empty(len(plate)), np.empty(len(plate))
    kernels.load().plane_moments(plate, nb.astype(np.int64), 6, offset, ratio)
    expected = _plane_moments(plate, nb)
    np.testing.assert_allclose(offset, expected[0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ratio, expected[1], rtol=1e-12, atol=1e-15)
    found = fold_points(plate, tree, d.fold_k)
    _numpy(monkeypatch)
    assert found.sum() > 300
    assert np.array_equal(found, fold_points(plate, tree, d.fold_k))


def test_exact_share_is_the_same_on_either_path(monkeypatch):
    from core.detect.noise import exact_share
    hole, _ = shapes.cube_with_hole()
    clouds = [hole, shapes.jitter(hole, 0.05, seed=0), shapes.planes()[0],
              shapes.sphere_patch(3000)[0]]
    for points in clouds:
        frame = normalised_frame(points)
        nbr = nearest_neighbours(frame, 20)
        fast = exact_share(frame, nbr, 20, 0.17, 1e-4)
        monkeypatch.setenv(kernels.ENV, "numpy")
        assert exact_share(frame, nbr, 20, 0.17, 1e-4) == fast
        monkeypatch.delenv(kernels.ENV)


def test_live_tuning_flips_are_the_same_on_either_path(monkeypatch):
    """The compiled dendrograms (numba_kernels.cluster_merges) and scipy's
    average linkage give the same flips of every point over σ."""
    points, _ = shapes.random_box(2500, seed=5)
    points = shapes.jitter(points, 0.3, seed=5)
    params = Parameters(method="global", k=16)
    fast = detect(points, params, tuning=True).tuning
    monkeypatch.setenv(kernels.ENV, "numpy")
    slow = detect(points, params, tuning=True).tuning
    monkeypatch.delenv(kernels.ENV)
    assert len(fast.flips) > 50
    assert np.array_equal(fast.base, slow.base)
    assert np.array_equal(fast.points, slow.points)
    assert np.array_equal(fast.offsets, slow.offsets)
    np.testing.assert_allclose(fast.flips, slow.flips, rtol=1e-9)


@pytest.mark.parametrize("case", ["box", "hole", "small_k", "two_clusters"])
def test_compiled_cluster_analysis_equals_numpy(case, monkeypatch):
    """numba_analysis.analyse_points against classify._analyse's numpy passes,
    point by point on real neighbourhoods: the same features, kinds and
    dihedral angles, with the one-face split and without it."""
    from core.detect.classify import classify_points
    from core.detect.neighbourhoods import local_spacing
    from core.progress import Progress
    if case == "hole":
        points = _noisy_hole(noise=0.4)
    else:
        points = normalised_frame(shapes.jitter(shapes.random_box(6000, seed=2)[0], 0.2, seed=2))
    k = 10 if case == "small_k" else 20
    params = Parameters(max_clusters=2) if case == "two_clusters" else Parameters()
    nbr = nearest_neighbours(points, 20)
    spacing = local_spacing(points, nbr)
    which = np.arange(len(points))
    from core.detect import classify
    runs = []
    for backend in ("numba", "numpy"):
        if backend == "numpy":
            _numpy(monkeypatch)
        run = []
        for sigma in (0.1, 0.25):
            for margin in (classify.ONE_FACE_MARGIN, 0.0):  # 0: the split off
                with monkeypatch.context() as patch:
                    patch.setattr(classify, "ONE_FACE_MARGIN", margin)
                    run.append(classify_points(points, nbr, spacing, which, k, sigma, params,
                                               Progress(None, None)))
        runs.append(run)
    for fast, slow in zip(*runs, strict=True):
        assert fast.is_feature.sum() > 50
        assert np.array_equal(fast.is_feature, slow.is_feature)
        assert np.array_equal(fast.kind, slow.kind)
        np.testing.assert_allclose(fast.angle, slow.angle, rtol=0, atol=1e-4)
    # The one-face split is exercised: it adds features of its own.
    assert runs[0][0].is_feature.sum() > runs[0][1].is_feature.sum()


SIGNATURES_AFTER_RUNS = """
import json
import os
import sys
import numpy as np
from core import Parameters, detect
from core.detect import kernels
from core.detect.neighbourhoods import normalised_frame
from core.evaluation import shapes

def signatures(compiled):
    return {name: set(getattr(compiled, name).signatures) for name in dir(compiled)
            if hasattr(getattr(compiled, name), "signatures")}

def noisy(noise):
    points, _ = shapes.cube_with_hole(spacing=0.5)
    return normalised_frame(shapes.jitter(points, noise, seed=3))

os.environ[kernels.ENV] = sys.argv[1]
compiled = kernels.load()
loaded = signatures(compiled)
clean, _ = shapes.cube_with_hole(spacing=0.5)
frozen = noisy(0.8)
frozen.setflags(write=False)
runs = [(clean, {}), (noisy(0.4), {"tuning": True}), (noisy(3.0), {}),
        (noisy(0.4), {"params": Parameters(method="global")}), (frozen, {}),
        (np.asfortranarray(noisy(0.4)), {}), (noisy(0.4).astype(np.float32), {})]
found = [bool(detect(points, **options).is_feature.any()) for points, options in runs]
added = {name: sorted(map(str, sigs - loaded[name]))
         for name, sigs in signatures(compiled).items() if sigs - loaded[name]}
print(json.dumps({"found": found, "added": added, "backend": kernels.backend(),
                  "misses": getattr(compiled, "misses", [])}))
"""


def _runs_in_a_fresh_process(mode):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.run([sys.executable, "-c", SIGNATURES_AFTER_RUNS, mode],
                          capture_output=True, text=True, cwd=root, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.splitlines()[-1])
    assert all(result["found"]), result["found"]
    return result


def test_runs_call_the_kernels_only_with_the_types_that_load_compiled():
    # numba compiles once per argument type, and a read-only or strided
    # array is another type. A run that met one would compile in its own
    # process, with the GIL held, after load() had compiled the rest in a
    # child Python: the stall in Blender's interface and in the cancel
    # poll that the child is there to avoid. So no kind of run or input
    # adds a signature to what load() compiled: clean and noisy, heavy
    # noise (the projection and the strided rows), live tuning, the global
    # method, read-only, float32 and Fortran-order points. In a fresh
    # process, since this one's earlier tests have called the kernels.
    # These signatures are the ones that tools/build_kernels.py compiles
    # ahead of time.
    result = _runs_in_a_fresh_process("jit")
    assert result["backend"].startswith("numba ") and "ahead" not in result["backend"]
    assert not result["added"], result["added"]


def test_the_same_runs_fit_the_kernels_built_ahead_of_time():
    # The ahead-of-time module's wrappers would read a float32 array as
    # float64, past its end: every call is checked against the exported
    # signatures, and one that fits none goes to numba's kernel and is
    # counted. No kind of run makes such a call.
    if kernels._ahead_of_time() is None:
        pytest.skip("the kernels are not built ahead of time here (make kernels)")
    result = _runs_in_a_fresh_process("")
    assert result["backend"].endswith(", ahead of time"), result["backend"]
    assert result["misses"] == []


def test_the_warm_marker_is_named_by_all_the_kernels_sources(tmp_path, monkeypatch):
    # numba's cache checks only the file a kernel is defined in, so an
    # upgrade that changed a constant of gauss_map.py or a helper of
    # numba_eigen.py alone would run the old machine code from the kept
    # user folder. So the sources are numba_kernels.py and every module it
    # imports, and a change of any of them names another marker: the cache
    # is cold, it is emptied of these kernels, and they compile again.
    sources = kernels.kernel_sources()
    assert {"numba_kernels.py", "numba_analysis.py", "numba_eigen.py", "gauss_map.py",
            "kernels.py"} <= set(sources)
    assert "detector.py" not in sources  # a change elsewhere keeps the compiled kernels
    marker = kernels._warm_marker(str(tmp_path))
    assert marker is not None and os.path.dirname(marker) == str(tmp_path)
    assert kernels._MARKER.match(os.path.basename(marker))
    assert kernels._warm_marker(str(tmp_path)) == marker
    assert not os.path.exists(marker)  # naming it writes nothing
    # A folder that cannot be made: no marker, so no child (numba then
    # falls back to a folder of its own, and the compile is done in the process).
    (tmp_path / "a file").write_text("")
    assert kernels._warm_marker(str(tmp_path / "a file" / "kernels")) is None
    markers = {}
    for changed in sources:
        copy = tmp_path / "sources" / changed
        copy.mkdir(parents=True)
        for name in os.listdir(kernels._HERE):
            if name.endswith(".py"):
                with open(os.path.join(kernels._HERE, name), "rb") as source:
                    text = source.read()
                (copy / name).write_bytes(text + (b"X = 1\n" if name == changed else b""))
        monkeypatch.setattr(kernels, "_HERE", str(copy))
        markers[changed] = kernels._warm_marker(str(tmp_path))
    assert marker not in markers.values() and len(set(markers.values())) == len(sources), markers


def test_the_kernels_sources_follow_every_form_of_relative_import(tmp_path, monkeypatch):
    # A module the kernels import is one of their sources however it is
    # imported; absolute imports (numba, math) and names that are not
    # modules of the package are not.
    (tmp_path / "numba_kernels.py").write_text(
        "import math\nfrom .consts import C\n    from . import (helpers,\n        more)\n"
        "from .consts import D  # again\nfrom . import not_a_module\n")
    (tmp_path / "consts.py").write_text("C = 1\nD = 2\n")
    (tmp_path / "helpers.py").write_text("from .deep import E\n")
    (tmp_path / "deep.py").write_text("E = 3\n")
    (tmp_path / "more.py").write_text("")
    (tmp_path / "unused.py").write_text("")
    monkeypatch.setattr(kernels, "_HERE", str(tmp_path))
    assert kernels.kernel_sources() == ["consts.py", "deep.py", "helpers.py", "kernels.py",
                                        "more.py", "numba_kernels.py"]


def test_a_cold_cache_is_emptied_of_these_kernels_and_of_nothing_else(tmp_path):
    # What an earlier version compiled would be loaded for every kernel
    # whose own file is unchanged. So before a cold compile numba's files
    # of these kernels go, beside the sources (numba's default) and in
    # numba's folders in a given cache folder, with the old markers and a
    # write's leftover temporary file; others' files, and numba's folders
    # that hold them, stay.
    ours = ["numba_kernels.grid_nearest-653.py311.nbi", "numba_eigen.largest-30.py311.1.nbc",
            "numba_analysis.analyse_points-247.py311.nbi",
            "numba_kernels.bounds-751.py311.1.nbc.tmp.0123456789abcdef"]
    for name in ours + ["sharp_features_kernels_0123456789abcdef.warm"]:
        (tmp_path / name).write_text("")
    alone = tmp_path / f"detect_{'a' * 40}"
    shared = tmp_path / f"detect_{'b' * 40}"
    for folder in (alone, shared):
        folder.mkdir()
        for name in ours:
            (folder / name).write_text("")
    (shared / "someone_else.f-1.py311.nbi").write_text("")
    kept = ["other_module.f-1.py311.nbi", "notes.warm", "kernels.cpython-311.pyc",
            "sharp_features_kernels_notes.txt"]
    for name in kept:
        (tmp_path / name).write_text("")
    (tmp_path / "detect_not_numbas").mkdir()
    kernels._forget_stale_kernels(str(tmp_path))
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(kept + [shared.name, "detect_not_numbas"])
    assert [p.name for p in shared.iterdir()] == ["someone_else.f-1.py311.nbi"]


def test_without_a_python_executable_the_kernels_compile_in_the_process(monkeypatch):
    # An embedding whose sys.executable is not a Python (or is missing)
    # starts no child; load() then compiles in its own process, as before.
    monkeypatch.setattr(sys, "executable", "/opt/blender/blender")
    assert kernels._compile_in_child() is False
    monkeypatch.setattr(sys, "executable", "/nonexistent/bin/python3")
    assert kernels._compile_in_child() is False


def test_the_crease_keeping_step_gives_the_same_bits_on_either_path():
    """noise.crease_keeping_moves from the same planes, compiled and in
    numpy: equal to the bit (the kernel follows numpy's einsum order and
    pairwise sum, and leaves the exp to numpy), so moving the step into a
    kernel changed no flag."""
    from core.detect.noise import crease_keeping_moves
    compiled = kernels.load()
    points = _noisy_hole(noise=0.8)
    n = len(points)
    rows = np.concatenate([np.arange(n)[:, None], nearest_neighbours(points, 15)], axis=1)
    centre, normal, residual = np.empty((n, 3)), np.empty((n, 3)), np.empty(n)
    compiled.plane_fits(points, rows.astype(np.int64), centre, normal, residual)
    scale = float(np.median(residual))
    start = 1000
    block = rows[start:start + 5000]
    fast = crease_keeping_moves(points, start, block, (centre, normal, residual), scale, compiled)
    slow = crease_keeping_moves(points, start, block, (centre, normal, residual), scale, None)
    assert np.abs(slow - points[start:start + 5000]).max() > 1e-3   # they moved
    assert np.array_equal(fast, slow)
    # The detector's last round: the weights from a guide (here the points
    # moved once), the heights that move the given points'.
    guide = np.ascontiguousarray(points.copy())
    guide[start:start + 5000] = slow
    fast = crease_keeping_moves(points, start, block, (centre, normal, residual), scale, compiled,
                                guide=guide)
    slow_guided = crease_keeping_moves(points, start, block, (centre, normal, residual), scale,
                                       None, guide=guide)
    assert np.array_equal(fast, slow_guided)
    assert not np.array_equal(slow_guided, slow)                 # the guide's weights differ


def test_the_normals_filter_agrees_on_either_path():
    """noise.filtered_normals, compiled and in numpy, from the same planes:
    the same operations in the same order, but libm's exp in the kernel,
    so within rounding (measured 3e-14); and the filter did act."""
    from core.detect.noise import filtered_normals, local_planes, noise_sample
    compiled = kernels.load()
    points = _noisy_hole(noise=0.8)
    n = len(points)
    rows = np.concatenate([np.arange(n)[:, None], nearest_neighbours(points, 15)], axis=1)

    def blocks(work):
        for start in range(0, n, 5000):
            work(start, min(start + 5000, n), rows[start:start + 5000])

    _, normal, _ = local_planes(points, blocks, compiled)
    sample_rows = rows[noise_sample(n)]
    fast = filtered_normals(normal, blocks, sample_rows, compiled)
    slow = filtered_normals(normal, blocks, sample_rows, None)
    assert np.abs(fast - slow).max() < 1e-12
    assert np.allclose(np.linalg.norm(slow, axis=1), 1.0)
    assert np.median(np.abs(np.abs((fast * normal).sum(axis=1)) - 1.0)) > 1e-4   # they turned



def _ahead_of_time():
    ahead = kernels._ahead_of_time()  # a fresh instance: its misses are this test's own
    if ahead is None:
        pytest.skip("the kernels are not built ahead of time here (make kernels)")
    return ahead


def test_the_kernels_built_ahead_of_time_give_numbas_results_to_the_bit(monkeypatch):
    # The same functions with the same options, compiled by the same LLVM
    # for the platform's generic CPU rather than this one: the same flags,
    # kinds, angles, k and σ, on a clean cloud, a noisy one (the
    # refinement), a heavily noisy one (the projection's kernels), in live
    # tuning and by the global method.
    _ahead_of_time()
    clean, _ = shapes.cube_with_hole(spacing=0.5)
    cases = [(clean, {}), (_noisy_hole(0.4), {"tuning": True}), (_noisy_hole(3.0), {}),
             (_noisy_hole(0.4), {"params": Parameters(method="global")})]
    runs = {}
    for mode in ("", "jit"):
        monkeypatch.setenv(kernels.ENV, mode)
        assert kernels.backend().endswith(", ahead of time") == (mode == "")
        runs[mode] = [detect(points, **options) for points, options in cases]
    for ahead, jit in zip(runs[""], runs["jit"], strict=True):
        assert ahead.is_feature.any()
        for field in ("is_feature", "kind", "angle", "k", "sigma"):
            assert np.array_equal(getattr(ahead, field), getattr(jit, field)), field
    ahead, jit = runs[""][1].tuning, runs["jit"][1].tuning
    for field in ("base", "points", "offsets", "flips"):
        assert np.array_equal(getattr(ahead, field), getattr(jit, field)), field


def test_a_call_that_fits_no_signature_built_ahead_of_time_goes_to_numba():
    # float32 points read as float64 would read past the array's end, so the
    # check stops them: numba's kernel takes the call (compiling for the
    # new type) and it is counted.
    ahead = _ahead_of_time()
    points = np.random.default_rng(2).random((50, 3))
    low, high = np.empty(3), np.empty(3)
    ahead.bounds(points, low, high)
    assert ahead.misses == [] and np.array_equal(low, points.min(axis=0))
    for odd in (points.astype(np.float32), np.asfortranarray(points), points[::2]):
        low32, high32 = np.empty(3), np.empty(3)
        ahead.bounds(odd, low32, high32)
        np.testing.assert_allclose(high32, odd.max(axis=0), rtol=1e-6)
    frozen = points.copy()
    frozen.setflags(write=False)
    ahead.bounds(frozen, low, high)
    assert ahead.misses == ["bounds"] * 4


def test_the_argument_checks_follow_numbas_types():
    # numba types a Python int or np.int64 as int64, a float or np.float64 as
    # float64, a bool as boolean; an np.int32 or a bool is another type.
    number, real, flag = (kernels._argument_check(s) for s in ("int", "float", "bool"))
    assert number(3) and number(np.int64(3)) and not number(True) and not number(np.int32(3))
    assert not number(3.0) and real(3.0) and real(np.float64(3)) and not real(3)
    assert not real(np.float32(3)) and flag(True) and flag(np.bool_(False)) and not flag(1)
    rows = kernels._argument_check("<i8:2")
    good = np.zeros((4, 3), dtype=np.int64)
    assert rows(good) and not rows(good[:, :2]) and not rows(good.T) and not rows(good[0])
    assert not rows(good.astype(np.int32)) and not rows(good.tolist())


def test_a_module_built_from_other_sources_is_never_imported(monkeypatch, tmp_path):
    # The module's name is the digest of the kernels' sources: after a change
    # (an upgrade, an edit) the old module is passed over and numba's
    # kernels run; a table without its module, or a module whose table is
    # missing, loads nothing either.
    name = kernels.ahead_of_time_name()
    assert name is not None and name.startswith(kernels.AOT_PREFIX) and len(name) == 31
    assert kernels.ahead_of_time_name() == name
    monkeypatch.setattr(kernels, "kernel_sources", lambda: ["detector.py"])
    assert kernels.ahead_of_time_name() != name
    assert kernels._ahead_of_time() is None
    monkeypatch.undo()
    here = tmp_path / "detect"
    here.mkdir()
    built = os.path.join(kernels._HERE, f"{name}.json")
    table = json.load(open(built)) if os.path.exists(built) else None
    (here / f"{name}.json").write_text('{"numba": "0.67.0", "cpu": "generic", "kernels": {}}')
    monkeypatch.setattr(kernels, "_HERE", str(here))
    monkeypatch.setattr(kernels, "ahead_of_time_name", lambda: name)
    assert kernels._ahead_of_time() is None
    if table is None:
        return
    # Built for this machine's processor, the module loads only where the
    # processor is the same (its instructions may be missing elsewhere).
    assert table["cpu"] in ("generic", kernels.this_cpu())
    (here / f"{name}.json").write_text(json.dumps(table))
    assert kernels._ahead_of_time() is not None
    (here / f"{name}.json").write_text(json.dumps(dict(table, cpu="0123456789abcdef")))
    assert kernels._ahead_of_time() is None


def test_a_module_for_an_instruction_set_level_loads_where_the_processor_has_it():
    # The zips' kernels are built for x86-64-v3: a processor without its
    # flags (AVX2, FMA, ...) runs numba's kernels instead of dying on an
    # illegal instruction.
    have = kernels._cpu_flags(kernels._cpu_lines())
    if not have:
        pytest.skip("no /proc/cpuinfo flags here")
    some = sorted(have)[:3]
    assert kernels._cpu_fits({"cpu": "x86-64-v3", "flags": some})
    assert not kernels._cpu_fits({"cpu": "x86-64-v3", "flags": [*some, "no_such_flag"]})
    assert not kernels._cpu_fits({"cpu": "x86-64-v3"})
    assert kernels._cpu_fits({"cpu": "generic"}) and kernels._cpu_fits({"cpu": kernels.this_cpu()})
