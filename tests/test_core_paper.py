"""The paper's results on its own shapes (§5): Table 1 (exact shapes, the
local-adaptive method) and Table 2 (the cube with a hole under noise)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from core import Parameters, detect
from core.evaluation import shapes
from core.evaluation.metrics import precision_recall_mcc


def _precision_recall(points, truth, params=Parameters()):
    result = detect(points, params)
    precision, recall, _ = precision_recall_mcc(result.is_feature, truth)
    return result, precision, recall


@pytest.mark.parametrize("name", ["cube", "planes", "cube_with_hole"])
def test_table1_adaptive_method_finds_the_exact_features(name):
    points, truth = getattr(shapes, name)()[:2]
    _, precision, recall = _precision_recall(points, truth)
    assert recall >= 0.99, (name, recall)
    assert precision >= 0.95, (name, precision)


def test_cube_kinds_edges_and_corners():
    points, truth = shapes.cube()
    result = detect(points)
    corners = shapes.cube_corners_mask(points)
    assert (result.kind[corners] == 2).all()
    on_edges = truth & ~corners
    # Edge samples are edges; a few next to a corner may see the third face.
    assert (result.kind[on_edges] == 1).mean() >= 0.95
    assert (result.kind[~result.is_feature] == 0).all()
    # A cube's edges are 90°.
    assert np.abs(result.angle[on_edges & result.is_feature] - 90).max() < 5
    assert (result.angle[~result.is_feature] == 180).all()


def test_angle_estimate_follows_the_planes_from_45_to_140_degrees():
    points, truth, true_angle = shapes.planes()
    result = detect(points)
    found = truth & result.is_feature
    assert found.sum() >= 0.99 * truth.sum()
    assert np.abs(result.angle[found] - true_angle[found]).max() <= 10


@pytest.mark.parametrize("angle", [45.0, 135.0])
def test_acute_and_obtuse_edges_are_told_apart(angle):
    # The Gauss map's lines alone cannot tell 45° from 135°; positions can.
    points, truth, _ = shapes.planes(angle_start=angle, angle_end=angle)
    result = detect(points)
    found = truth & result.is_feature
    assert found.sum() >= 0.9 * truth.sum()
    assert np.abs(np.median(result.angle[found]) - angle) < 5


def test_global_method_with_the_papers_values_on_the_cube():
    points, truth = shapes.cube()
    _, precision, recall = _precision_recall(points, truth, Parameters(method="global"))
    assert recall >= 0.99 and precision >= 0.95


def _table2(percent):
    points, truth = shapes.cube_with_hole()
    spacing = 0.25
    noisy = shapes.jitter(points, percent, seed=1,
                          radius=shapes.PAPER_RADIUS_IN_SPACINGS * spacing)
    result = detect(noisy)
    found = noisy[result.is_feature]
    to_curve = shapes.distance_to_cube_with_hole_features(found) / spacing
    back, _ = cKDTree(found).query(points[truth])
    coverage = float((back <= 1.5 * spacing).mean())
    return result, to_curve, coverage


def test_table2_at_08_percent_noise_detections_stay_on_the_features():
    # Table 2's noise: a ball of 0.8 % of R = 8.5 at spacing 0.25 (34 spacings).
    result, to_curve, coverage = _table2(0.8)
    assert to_curve.mean() <= 0.2, to_curve.mean()
    assert to_curve.max() <= 1.5, to_curve.max()
    assert coverage >= 0.9, coverage


def test_table2_at_04_percent_noise_no_flat_point_is_flagged():
    result, to_curve, coverage = _table2(0.4)
    assert to_curve.max() <= 1.5
    assert coverage >= 0.95
    assert result.is_feature.sum() < 1.1 * 748


def test_cube_with_hole_rims_are_edges_and_only_cube_corners_are_corners():
    points, truth = shapes.cube_with_hole()
    result = detect(points)
    rim = truth & (np.hypot(points[:, 0], points[:, 1]) < 4.0)
    assert (result.kind[rim] == 1).all()
    corner_region = (np.abs(points) > 6.0 - 0.3).sum(axis=1) == 3
    assert (result.kind == 2).sum() >= 8
    assert corner_region[result.kind == 2].all()
    # The rim is a 90° edge, convex at the cap and the wall alike.
    assert np.abs(np.median(result.angle[rim]) - 90) < 5
