"""Live tuning's stored answer (core/detect/tuning.py): what the Blender
sliders re-derive the features from, without running the detector again."""

import dataclasses

import numpy as np
import pytest

from core import detect
from core.detect.parameters import Parameters
from core.detect.tuning import PREFIX, RANGE, Tuning
from core.evaluation import shapes


@pytest.fixture(scope="module")
def noisy_box():
    points, _ = shapes.random_box(4000, seed=3)
    return shapes.jitter(points, 0.3, seed=3)


@pytest.fixture(scope="module")
def tuned_global(noisy_box):
    params = Parameters(method="global", k=16)
    return params, detect(noisy_box, params, tuning=True)


def test_the_range_runs_from_half_to_twice_the_run_sigma(tuned_global):
    params, tuned = tuned_global
    t = tuned.tuning
    assert (t.low, t.high) == (pytest.approx(params.sigma / RANGE), pytest.approx(params.sigma * RANGE))
    assert RANGE == 2.0
    assert np.all((t.flips > t.low) & (t.flips <= t.high))
    assert len(t.flips) > 100


def test_a_tuned_run_gives_the_same_flags_as_an_untuned_one(noisy_box, tuned_global):
    params, tuned = tuned_global
    plain = detect(noisy_box, params)
    assert np.array_equal(tuned.is_feature, plain.is_feature)
    assert plain.tuning is None
    feature, kind, angle = tuned.tuning.live(params.sigma)
    assert np.array_equal(feature, tuned.is_feature)
    assert np.array_equal(kind, tuned.kind)
    assert np.array_equal(angle, tuned.angle)


@pytest.mark.parametrize("s", [0.05, 0.0613, 0.0777, 0.0951, 0.1049, 0.1337, 0.1702, 0.2])
def test_global_at_any_sigma_of_the_range_is_a_fresh_global_run_there(noisy_box, tuned_global,
                                                                       s):
    """Exactly, between any two σ: the stored flips are where the test's
    answer changes, not samples of it."""
    params, tuned = tuned_global
    fresh = detect(noisy_box, dataclasses.replace(params, sigma=s))
    feature, kind, _ = tuned.tuning.live(s)
    assert fresh.is_feature.sum() > 50
    assert np.array_equal(feature, fresh.is_feature)
    # The kind is stored once, from the σ nearest the run's.
    assert np.all((kind > 0) == feature)


def test_outside_the_range_the_answer_is_that_of_its_end(tuned_global):
    params, tuned = tuned_global
    t = tuned.tuning
    assert np.array_equal(t.features(0.001), t.features(t.low))
    assert np.array_equal(t.features(1.0), t.features(t.high))


def test_sigma_changes_the_answer(tuned_global):
    """The sweep is no copy of the run: half and twice σ find other sets."""
    params, tuned = tuned_global
    low = tuned.tuning.live(params.sigma / 2)[0]
    high = tuned.tuning.live(params.sigma * 2)[0]
    assert not np.array_equal(low, high)


def test_min_sharpness_keeps_what_turns_at_least_that_much_and_every_fold(tuned_global):
    params, tuned = tuned_global
    tuning = tuned.tuning
    # A fold among the stored angles, to check that it survives any filter.
    tuning = dataclasses.replace(tuning, angle=tuning.angle.copy())
    some = np.flatnonzero(tuned.is_feature)[0]
    tuning.angle[some] = 0.0
    feature, _, angle = tuning.live(params.sigma, min_sharpness=80.0)
    base, _, base_angle = tuning.live(params.sigma)
    assert np.array_equal(feature, base & ((base_angle == 0) | (180 - base_angle >= 80.0)))
    assert feature[some]
    assert 0 < feature.sum() < base.sum()
    assert np.all(angle[~feature] == 180.0)


def test_the_stored_form_gives_the_same_answer(tuned_global):
    params, tuned = tuned_global
    t = tuned.tuning
    back = Tuning.from_stored({k: v.copy() for k, v in t.attributes().items()},
                              {k: v.copy() for k, v in t.arrays().items()}, dict(t.meta()))
    for s in (0.04, 0.07, 0.1, 0.13, 0.3):
        for a, b in zip(back.live(s, 20.0), t.live(s, 20.0), strict=True):
            assert np.array_equal(a, b)
    assert set(t.meta()) == {"tuning_range", "tuning_sigma", "tuning_method", "tuning_floor"}
    assert {v.dtype for v in t.attributes().values()} == {np.dtype(np.int8), np.dtype(np.float32)}
    broken = dict(t.arrays())
    broken[PREFIX + "offsets"] = broken[PREFIX + "offsets"][:-1]
    with pytest.raises(ValueError):
        Tuning.from_stored(t.attributes(), broken, t.meta())
    with pytest.raises(KeyError):
        Tuning.from_stored({}, t.arrays(), t.meta())


def test_adaptive_keeps_the_run_at_its_sigma_and_thins_above(noisy_box):
    params = Parameters(k=16)
    tuned = detect(noisy_box, params, tuning=True)
    assert tuned.tuning.method == "adaptive"
    assert np.array_equal(tuned.tuning.live(params.sigma)[0], tuned.is_feature)
    high = tuned.tuning.live(2 * params.sigma)[0]
    assert not (high & ~tuned.is_feature).any()


def test_copies_of_a_point_get_its_answer(noisy_box):
    """Stitched scans repeat points; each copy tunes as its original."""
    params = Parameters(method="global", k=16)
    doubled = np.concatenate([noisy_box, noisy_box[:500]])
    tuned = detect(doubled, params, tuning=True).tuning
    for s in (0.05, 0.08, 0.17):
        f = tuned.features(s)
        assert np.array_equal(f[len(noisy_box):], f[:500])


def test_below_the_noise_floor_nothing_changes(tuned_global):
    """A run raises σ to the noise floor's (core/detect/noise.py); the
    stored answer says where that is, and is one set below it."""
    params, tuned = tuned_global
    t = tuned.tuning
    assert t.low < t.floor < t.high
    below = [t.features(s) for s in np.linspace(t.low, t.floor * 0.999, 5)]
    assert all(np.array_equal(b, below[0]) for b in below)
    assert np.array_equal(below[0], t.features(t.floor))


def test_an_exact_cloud_has_no_noise_floor():
    points, _ = shapes.cube(20)
    assert detect(points, Parameters(method="global"), tuning=True).tuning.floor == 0.0


def test_more_clusters_than_the_default_tune_exactly(noisy_box):
    """The faces' separations are as many as max_clusters allows (its
    pairs), not the default's 10."""
    params = Parameters(method="global", k=16, max_clusters=5)
    tuned = detect(noisy_box, params, tuning=True).tuning
    for s in (0.13, 0.171):
        fresh = detect(noisy_box, dataclasses.replace(params, sigma=s))
        assert np.array_equal(tuned.features(s), fresh.is_feature)
