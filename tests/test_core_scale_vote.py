"""Agreement over neighbourhood sizes (core/detect/scale_vote.py): the
detector at k, k·√2 and 2k, a point a feature where most runs find it."""

import os
import sys
from itertools import pairwise

import numpy as np
import pytest

from core import Parameters, detect
from core.detect.classify import clustered_lines
from core.detect.detector import _detect_at
from core.detect.scale_vote import majority, run_parameters, run_spans
from core.evaluation import shapes
from core.evaluation.metrics import precision_recall_mcc
from testdata import REPO, box_with_normal_noise

sys.path.insert(0, os.path.join(REPO, "bench"))
import corpus  # noqa: E402


@pytest.fixture(scope="module")
def noisy_hole():
    """The cube with a hole, moved along its true normals by Gaussian noise
    of σ = 0.8 % of its diagonal (the development corpus's noise, PCEDNet's
    model at twice its level)."""
    points, truth = shapes.cube_with_hole()
    normals = corpus._cube_with_hole_normals(points)
    return corpus.along_normals(points, normals, 0.8, np.random.default_rng(1)), truth


@pytest.fixture(scope="module")
def voted(noisy_hole):
    points, _ = noisy_hole
    seen = []
    result = detect(points, Parameters(scales=3), progress=seen.append, tuning=True)
    return result, seen


def test_the_sizes_grow_by_root_two_and_most_runs_decide():
    assert Parameters(scales=3).scale_ks() == [20, 28, 40]
    assert Parameters(k=16, scales=2).scale_ks() == [16, 23]
    assert Parameters().scale_ks() == [20]
    # Each run is the detector on neighbourhoods f times as large: its
    # smallest k and k step scale too, σ's schedule stays.
    runs = run_parameters(Parameters(scales=3))
    assert [(p.k, p.k_min, p.k_step, p.sigma, p.scales) for p in runs] == [
        (20, 8, 1, 0.1, 1), (28, 11, 1, 0.1, 1), (40, 16, 2, 0.1, 1)]
    assert [len(p.levels()) for p in runs] == [13, 18, 13]
    assert [majority(n) for n in (1, 2, 3)] == [1, 2, 2]
    spans = run_spans(3)
    assert spans[0][0] == 0.0 and spans[-1][1] == 1.0
    assert all(a[1] == b[0] for a, b in pairwise(spans))


def test_the_vote_is_the_majority_of_its_runs(noisy_hole, voted):
    """Each run is the whole detector at its k, the larger ones clustering
    190 of their lines (k = 20's count); the vote keeps the points two of
    the three find, with the kind, angle and k of the first that found
    them."""
    points, _ = noisy_hole
    result, seen = voted
    runs, skip = _runs(points)
    found = np.stack([r.is_feature for r in runs]).sum(axis=0)
    assert np.array_equal(result.is_feature, (found >= 2) & ~skip)
    # The larger runs do not test the smallest run's flat points, and find
    # none of them (the gap fill may still add one).
    assert skip.mean() > 0.5
    assert (runs[1].is_feature[skip].mean() < 0.01) and (runs[2].is_feature[skip].mean() < 0.01)
    # The runs disagree on many points, so the vote is no copy of one of them.
    assert ((found == 1) | (found == 2)).sum() > 0.2 * result.is_feature.sum()
    first = np.where(runs[0].is_feature, 20, np.where(runs[1].is_feature, 28, 40))
    assert np.array_equal(result.k > 0, result.is_feature)
    f = result.is_feature
    assert (np.where(first[f] == 20, result.k[f] <= 20, True)).all()
    assert (result.kind[f] > 0).all() and (result.angle[~f] == 180).all()
    assert result.params.scales == 3
    assert seen[-1] == 1.0 and all(b >= a for a, b in pairwise(seen))


def _runs(points):
    """The vote's three runs as detect() makes them, and the points it
    leaves out: flat and no feature at k = 20."""
    report = {}
    first, *larger = run_parameters(Parameters(scales=3))
    runs = [_detect_at(points, first, None, None, None, False, 0.0, report=report)]
    skip = report["flat"] & ~runs[0].is_feature
    for p in larger:
        runs.append(_detect_at(points, p, None, None, None, False, 0.0, line_budget=190,
                               exact=report["exact"], skip=skip))
    return runs, skip


def test_the_vote_finds_the_noisy_features_better_than_one_size(noisy_hole, voted):
    """At 0.8 % noise the vote's MCC is above the single run's on a random
    box: 0.323 against 0.289 (seed 1; seeds 0 and 2: 0.283 / 0.266, 0.301 /
    0.289), and on the cube with a hole it holds its own, 0.662 against
    0.652 (seed 2: 0.640 / 0.652). Before the projections filtered their
    planes' normals (noise.filtered_normals) the single runs scored less,
    0.244 on the box and 0.602 on the cube, and the vote 0.286 and 0.604:
    the filter gains the single run more than the vote gained it. At
    0.4 % the vote is below on the cube (0.829 and 0.814 before the
    filter), though the development corpus's clouds gain on average
    (the README, The `scales` 3 option)."""
    points, truth = noisy_hole
    single = precision_recall_mcc(detect(points).is_feature, truth)[2]
    vote = precision_recall_mcc(voted[0].is_feature, truth)[2]
    assert vote > single - 0.01, (vote, single)
    points, truth = box_with_normal_noise(1, 0.8)
    single = precision_recall_mcc(detect(points).is_feature, truth)[2]
    vote = precision_recall_mcc(detect(points, Parameters(scales=3)).is_feature, truth)[2]
    assert vote > single + 0.015, (vote, single)


def test_live_tuning_of_the_vote_moves_the_smallest_runs_sigma():
    """The slider re-derives the vote with the smallest run's answer at its
    σ: where the larger runs agree the answer stays, where they split it is
    the smallest run's own tuned answer."""
    points, _ = shapes.random_box(4000, seed=3)
    points = shapes.jitter(points, 0.3, seed=3)
    result = detect(points, Parameters(scales=3), tuning=True)
    small = detect(points, tuning=True)
    runs, skip = _runs(points)
    larger = runs[1:]
    split = (larger[0].is_feature != larger[1].is_feature) & ~skip
    agreed = larger[0].is_feature & larger[1].is_feature & ~skip
    t, ts = result.tuning, small.tuning
    assert np.array_equal(t.features(result.params.sigma), result.is_feature)
    moved = 0
    for sigma in np.linspace(t.low, t.high, 7):
        here = t.features(sigma)
        assert np.array_equal(here[split], ts.features(sigma)[split])
        assert here[agreed].all() and not here[~split & ~agreed].any()
        moved += (here != result.is_feature).sum()
    assert moved > 0


def test_a_larger_size_clusters_a_fixed_choice_of_its_lines():
    keep = clustered_lines(40, 190)
    assert keep.shape == (780,) and keep.sum() == 190
    assert np.array_equal(keep, clustered_lines(40, 190))
    assert clustered_lines(20, 190) is None and clustered_lines(28, None) is None


def test_bad_scales_are_refused_with_a_reason():
    with pytest.raises(ValueError, match="scales must be"):
        Parameters(scales=4).validated()
    with pytest.raises(ValueError, match="lower k to at most 32"):
        Parameters(k=40, scales=3).validated()
    with pytest.raises(ValueError, match="k = 40, which needs at least 41"):
        detect(np.random.default_rng(0).random((30, 3)), Parameters(scales=3))
