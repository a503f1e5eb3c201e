"""core/detect/sheets.py: a neighbourhood that holds two parallel sheets
keeps its own one, and the detector's answer on a noisy thin plate."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from core import detect
from core.detect import kernels, sheets
from core.evaluation import shapes
from testdata import noisy_sheets


def _wide(points, m=60):
    return cKDTree(points).query(points, m + 1)[1]


def _plate_interior(noise):
    (plate, flat, cylinder), size, h = noisy_sheets(noise)
    inside = shapes.distance_to_box_edges(plate, size) > 4 * h
    top = plate[:, 2] > size[2] / 2
    return plate, inside, top, flat, cylinder, h


def test_the_split_measure_tells_two_sheets_from_one_surface():
    """r (module docstring): about 0.3 on one noisy sheet, flat or curved,
    and across a noisy box's edges; far under MAX_SPLIT inside a plate two
    spacings thick, under noise of 0.3 and 0.5 spacings."""
    for noise in (0.3, 0.5):
        plate, inside, _, flat, cylinder, _ = _plate_interior(noise)
        r, _, _ = sheets.two_planes(plate, _wide(plate)[inside])
        assert np.quantile(r, 0.99) < sheets.MAX_SPLIT
        for sheet in (flat, cylinder):
            r, _, _ = sheets.two_planes(sheet, _wide(sheet))
            assert 0.25 < np.median(r) < 0.33
            assert np.quantile(r, 0.01) > 1.5 * sheets.MAX_SPLIT
    box, _ = shapes.random_box(20000, (1, 1, 1), seed=3)
    h = np.sqrt(6 / 20000)
    box = shapes.jitter(box, 30, seed=1, radius=h)
    edge = shapes.distance_to_box_edges(box, (1, 1, 1)) < 1.5 * h
    r, _, _ = sheets.two_planes(box, _wide(box)[edge])
    assert np.quantile(r, 0.01) > 1.5 * sheets.MAX_SPLIT


def test_a_plates_rows_keep_the_points_own_sheet():
    """Inside a noisy plate every row of k = 20 holds the point's own
    sheet alone (the plain rows hold about two of the far one); a noisy
    sheet's rows are the plain ones, and no point holds two sheets."""
    plate, inside, top, flat, _, _ = _plate_interior(0.3)
    wide = _wide(plate)
    rows, count = sheets.own_sheet_rows(plate, wide, 20)
    far = top[rows] != top[:, None]
    plain_far = top[wide[:, 1:21]] != top[:, None]
    assert plain_far[inside].sum(axis=1).mean() > 1.5
    assert far[inside].any(axis=1).mean() < 0.01
    assert count > 0.8 * len(plate)
    wide = _wide(flat)
    rows, count = sheets.own_sheet_rows(flat, wide, 20)
    assert count == 0 and np.array_equal(rows, wide[:, 1:21])
    assert not sheets.cloud_holds_sheets(flat, wide[::5])
    assert sheets.cloud_holds_sheets(plate, _wide(plate)[::5])


def test_the_rows_are_the_same_on_either_path(monkeypatch):
    """The compiled kernel and the numpy path: the same rows and the same
    count, on a noisy plate (most points hold two sheets) and on a noisy
    cube with a hole (none do)."""
    if kernels.load() is None:
        pytest.skip("numba is not available")
    plate = noisy_sheets(0.3)[0][0]
    hole = shapes.jitter(shapes.cube_with_hole(spacing=0.5)[0], 0.4, seed=0)
    for points in (plate, hole):
        wide = _wide(points)
        fast = sheets.own_sheet_rows(points, wide, 20)
        monkeypatch.setenv(kernels.ENV, "numpy")
        slow = sheets.own_sheet_rows(points, wide, 20)
        monkeypatch.delenv(kernels.ENV)
        assert fast[1] == slow[1]
        assert (fast[0] == slow[0]).all(axis=1).mean() > 0.999


@pytest.mark.parametrize("noise, found", [(0.2, 0.55), (0.3, 0.75), (0.5, 0.75)])
def test_a_noisy_thin_plate_is_flat_inside_and_found_on_its_rims(noise, found, monkeypatch):
    """The test plate two spacings thick under noise a ball of 0.2 to 0.5
    spacings (none projected at 0.2, the crease-keeping projection at 0.3
    and 0.5): nearly every detection lies on a rim, and most of the rims
    are found. Without the sheets' rows the clustering fired across the
    plate (docs/results.md, Two sheets in a neighbourhood: at 0.3 spacings
    3,194 detections, 0.394 of them on a rim)."""
    (plate, _, _), size, h = noisy_sheets(noise)
    rim = shapes.distance_to_box_edges(plate, size)
    got = detect(plate).is_feature
    assert (rim[got] <= 1.5 * h).mean() >= 0.95
    assert got[rim <= 0.5 * h].mean() >= found
    monkeypatch.setattr(sheets, "MAX_SPLIT", 0.0)
    without = detect(plate).is_feature
    assert (rim[without] <= 1.5 * h).mean() < 0.93


def test_a_cloud_without_thin_parts_is_detected_as_before(monkeypatch):
    """The noisy cube with a hole holds no two sheets anywhere: the same
    flags with the sheets' test turned off."""
    hole = shapes.jitter(shapes.cube_with_hole(spacing=0.5)[0], 0.4, seed=0)
    got = detect(hole).is_feature
    monkeypatch.setattr(sheets, "MAX_SPLIT", 0.0)
    assert np.array_equal(got, detect(hole).is_feature)


def test_after_plain_rounds_the_rows_are_plain(monkeypatch):
    """Under 0.9 spacings of noise the plain projection pulls the plate's
    sheets together (the fold test then finds its rims): no row keeps a
    sheet. The sheets' test acts there only by keeping the plain rounds'
    normals unfiltered (core/detect/noise.py): without the test, and with
    those rounds unfiltered, the flags are the same."""
    from core.detect import detector
    (plate, _, _), _, _ = noisy_sheets(0.9)
    got = detect(plate).is_feature
    monkeypatch.setattr(sheets, "MAX_SPLIT", 0.0)
    project = detector.project_to_local_planes
    monkeypatch.setattr(detector, "project_to_local_planes",
                        lambda *a, keep_creases=False, filter_normals=True, **kw: project(
                            *a, keep_creases=keep_creases, filter_normals=keep_creases, **kw))
    assert np.array_equal(got, detect(plate).is_feature)
