"""The kNN rows from cells (core/detect/cell_grid.py) are the kd-tree's rows:
on noisy clouds, where the cells answer nearly every row, on exact grids,
where ties send rows to the tree, and on the shapes that a uniform grid
handles worst."""

import importlib.util
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from core.detect import cell_grid, kernels
from core.detect.neighbourhoods import (
    LazyTree,
    nearest_neighbours,
    nearest_with_wide,
    normalised_frame,
)
from core.evaluation import shapes
from testdata import REPO

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                reason="numba is not installed (the tree answers alone)")


def _reach(points, k=20):
    """(k, the median distance to the k-th nearest), as the detector measures it."""
    d, _ = cKDTree(points).query(points[::50], k=k + 1)
    return k, float(np.median(d[:, -1]))


def _tree_rows(points, width):
    return cKDTree(points).query(points, k=width)[1]


def _counting(points, width):
    """The tree's rows, and a list that records each call for the rows the
    cells left to it."""
    asked = []

    def rest(rows):
        asked.append(len(rows))
        return cKDTree(points).query(points[rows], k=width)[1]

    return rest, asked


@pytest.mark.parametrize("width", [2, 21, 61])
def test_cells_give_the_trees_rows_on_a_noisy_cloud_and_leave_none_to_it(width):
    p = normalised_frame(shapes.jitter(shapes.cube_with_hole(spacing=0.3)[0], 0.8, seed=5))
    rest, asked = _counting(p, width)
    k, r = _reach(p)
    rows = cell_grid.grid_rows(p, width, cell_grid.cell_size(r, k, width), rest, workers=2,
                               dtype=np.int32)
    assert rows is not None and rows.dtype == np.int32
    assert np.array_equal(rows, _tree_rows(p, width))
    assert asked == []  # no ties on a noisy cloud: every row came from the cells
    # Without the point itself: the same rows less the first column.
    near = cell_grid.grid_rows(p, width, cell_grid.cell_size(r, k, width), rest, itself=False)
    assert np.array_equal(near, _tree_rows(p, width)[:, 1:])


def test_any_cell_size_gives_the_same_rows_only_the_time_differs():
    """Cells far too small (rows need the widest reach, or the tree) and far
    too large (every row scans hundreds of candidates) certify the same rows."""
    p = normalised_frame(shapes.jitter(shapes.cube_with_hole(spacing=0.35)[0], 0.5, seed=1))
    k, r = _reach(p)
    want = _tree_rows(p, 21)
    for factor in (0.15, 0.5, 1.0, 3.0, 8.0):
        rest, asked = _counting(p, 21)
        rows = cell_grid.grid_rows(p, 21, factor * cell_grid.cell_size(r, k, 21), rest)
        assert np.array_equal(rows, want), factor
        if factor == 0.15:
            assert asked and asked[0] > 0  # beyond the widest reach: the tree's


def test_ties_on_an_exact_grid_go_to_the_tree():
    """On the paper's grid-sampled cube many neighbours lie at the same
    distance; the cells must not order them, the tree does."""
    p = normalised_frame(shapes.cube_with_hole(spacing=0.3)[0])
    rest, asked = _counting(p, 21)
    k, r = _reach(p)
    rows = cell_grid.grid_rows(p, 21, cell_grid.cell_size(r, k, 21), rest)
    assert np.array_equal(rows, _tree_rows(p, 21))
    assert sum(asked) > 0.5 * len(p)


def test_shapes_that_a_uniform_grid_handles_worst():
    rng = np.random.default_rng(0)
    # A flat sheet (one cell thick), a thin line, and a dense cluster in a
    # sparse cloud: the cluster's rows scan more candidates than a row may,
    # and go to the tree.
    sheet = np.c_[rng.random((3000, 2)), np.zeros(3000)]
    line = np.c_[np.linspace(0, 1, 2000), 1e-3 * rng.random((2000, 2))]
    cluster = np.r_[rng.random((3000, 3)), 0.5 + 1e-3 * rng.random((3000, 3))]
    left = []
    for p in (sheet, line, cluster):
        p = np.ascontiguousarray(p)
        k, r = _reach(p)
        rest, asked = _counting(p, 21)
        rows = cell_grid.grid_rows(p, 21, cell_grid.cell_size(r, k, 21), rest)
        assert rows is not None and np.array_equal(rows, _tree_rows(p, 21))
        left.append(sum(asked))
    assert left[0] == left[1] == 0 and left[2] > 1000  # the cluster's rows
    # Points spread thinly over a large box: the column table would not fit.
    far = np.r_[rng.random((100, 3)), [[1e6, 1e6, 0.0]]]
    assert cell_grid.CellGrid.build(far, 1e-3, kernels.load()) is None
    assert cell_grid.grid_rows(far[:10], 21, 1.0, rest) is None  # fewer points than a row


def test_the_detectors_queries_from_cells_equal_the_trees(monkeypatch):
    """nearest_neighbours and nearest_with_wide with a reach (the detector's
    noisy path) give the rows they give without one; the tree after a
    projection is built only if a row needs it; with the numpy path forced,
    the tree answers."""
    p = normalised_frame(shapes.jitter(shapes.cube_with_hole(spacing=0.3)[0], 0.8, seed=7))
    tree = cKDTree(p)
    reach = _reach(p)
    assert np.array_equal(nearest_neighbours(p, 20, tree, reach=reach),
                          nearest_neighbours(p, 20, tree))
    near, wide = nearest_with_wide(p, 20, 60, tree, reach=reach)
    plain_near, plain_wide = nearest_with_wide(p, 20, 60, tree)
    assert np.array_equal(near, plain_near) and np.array_equal(wide, plain_wide)
    assert wide.dtype == np.int32
    built = []
    lazy = LazyTree(p, lambda points: built.append(1) or cKDTree(points))
    assert np.array_equal(nearest_neighbours(p, 20, lazy, reach=reach), plain_near)
    assert built == []
    # Cells this small leave rows to the tree, which is then built once.
    monkeypatch.setattr(cell_grid, "CELL_PER_REACH", 0.15)
    assert cell_grid.CellGrid.build(p, cell_grid.cell_size(reach[1], reach[0], 21), kernels.load()) is not None
    assert np.array_equal(nearest_neighbours(p, 20, lazy, reach=reach), plain_near)
    assert built == [1] and lazy.n == len(p)
    monkeypatch.setenv(kernels.ENV, "numpy")
    assert cell_grid.grid_rows(p, 21, 1.0, None) is None
    assert np.array_equal(nearest_neighbours(p, 20, tree, reach=reach), plain_near)


def test_the_sample_from_cells_and_a_run_that_never_builds_a_tree(monkeypatch):
    """The noise sample's rows from cells sized by the bounding box are the
    tree's, on a noisy and on an exact cloud; a run on a noisy cloud gets
    every row from the cells and builds no kd-tree, and its flags are those
    of a run on the tree alone (the numpy path's queries)."""
    from core import Parameters, detect
    from core.detect import detector
    from core.detect.neighbourhoods import neighbours_of
    from core.detect.noise import noise_sample
    noisy = normalised_frame(shapes.jitter(shapes.cube_with_hole(spacing=0.3)[0], 0.4, seed=2))
    exact = normalised_frame(shapes.cube_with_hole(spacing=0.3)[0])
    for p in (noisy, exact):
        tree = cKDTree(p)
        sample = noise_sample(len(p))
        assert np.array_equal(neighbours_of(p, sample, 20, tree, cells=True),
                              neighbours_of(p, sample, 20, tree))
    builds = []

    def counted(points, *args, **kwargs):
        builds.append(len(points))
        return cKDTree(points, *args, **kwargs)

    monkeypatch.setattr(detector, "kd_tree", counted)
    found = detect(noisy, Parameters())
    assert builds == []
    detect(exact, Parameters())
    assert builds == [len(exact)]  # ties: the tree orders them
    from core.detect import neighbourhoods
    monkeypatch.setattr(neighbourhoods, "grid_rows", lambda *args, **kwargs: None)
    assert np.array_equal(detect(noisy, Parameters()).is_feature, found.is_feature)
    assert builds == [len(exact), len(noisy)]  # this time the tree answered


def test_the_detector_imports_scipy_spatial_only_for_a_tree():
    """Where the cells answer every query, the command line's start does not
    pay for importing scipy.spatial (0.12 s): the detector imports it at
    its first kd-tree."""
    script = ("import sys; import core.detect.detector; "
              "print('scipy.spatial' in sys.modules, 'scipy.sparse' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["False", "False"]
