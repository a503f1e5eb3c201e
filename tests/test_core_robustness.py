"""Robustness of the core: degenerate clouds, duplicates, permutations,
determinism whatever the thread count, random input (hypothesis), memory."""

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core import Parameters, detect
from core.evaluation import shapes
from core.formats.points import write_points
from core.memory import check_fits, estimated_bytes
from testdata import REPO


@pytest.fixture(scope="module")
def cube():
    return shapes.cube(20)


@pytest.mark.parametrize("name", ["identical", "collinear", "coplanar"])
def test_degenerate_clouds_have_no_features_and_exit_0(tmp_path, name):
    rng = np.random.default_rng(0)
    points = {"identical": np.full((100, 3), 7.0),
              "collinear": np.c_[np.linspace(0, 1, 100), 2 * np.linspace(0, 1, 100), np.zeros(100)],
              "coplanar": np.c_[rng.random((400, 2)), np.zeros(400)]}[name]
    r = detect(points)
    assert r.is_feature.shape == (len(points),)
    assert not r.is_feature.any() and (r.kind == 0).all() and (r.angle == 180).all()
    src = tmp_path / f"{name}.xyz"
    write_points(str(src), points)
    proc = subprocess.run([sys.executable, "-m", "core", "detect", str(src), "--out",
                           str(tmp_path / "out.txt"), "--quiet"], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert set(open(tmp_path / "out.txt").read().split()) == {"0"}


def test_duplicated_points_get_their_originals_result(cube):
    points, truth = cube
    rng = np.random.default_rng(1)
    picked = rng.choice(len(points), 400, replace=False)
    doubled = np.concatenate([points, points[picked], points[picked[:50]]])
    r = detect(doubled)
    base = detect(points)
    n = len(points)
    assert (r.is_feature[:n] == base.is_feature).all()
    assert (r.is_feature[n:n + 400] == base.is_feature[picked]).all()
    assert (r.kind[n:] == np.concatenate([base.kind[picked], base.kind[picked[:50]]])).all()
    assert (r.is_feature[:n] == truth).all()


def test_permuting_the_points_permutes_the_results(cube):
    points, _ = cube
    perm = np.random.default_rng(2).permutation(len(points))
    base = detect(points)
    moved = detect(points[perm])
    assert (moved.is_feature != base.is_feature[perm]).mean() <= 0.005


@pytest.mark.parametrize("noise, spacing", [(0.8, 0.3), (4.0, 0.45)])
def test_identical_output_run_after_run_and_whatever_the_thread_count(noise, spacing):
    # 4 % takes the noisy path: projection, stride, gap fill and folds.
    points = shapes.jitter(shapes.cube_with_hole(spacing=spacing)[0], noise, seed=4)
    runs = []
    for threads in (1, 2, 8, None, 1):
        r = detect(points, workers=threads)
        runs.append((r.is_feature, r.kind, r.angle, r.k, r.sigma))
    assert runs[0][0].any()
    for other in runs[1:]:
        for a, b in zip(runs[0], other, strict=True):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("threads", [1, 2, 8])
def test_blocks_run_once_each_and_a_failure_stops_the_rest(threads):
    # Every stage writes its blocks' own slices, so each block must run
    # exactly once; a Cancelled (or a bug) in one block must reach the
    # caller and keep the blocks not yet started from starting.
    import threading
    import time

    from core.threads import for_each_block
    ran, lock = [], threading.Lock()

    def work(block):
        with lock:
            ran.append(block)
        time.sleep(0.001)

    for_each_block(work, list(range(200)), threads)
    assert sorted(ran) == list(range(200))
    ran.clear()

    def failing(block):
        work(block)
        if block == 10:
            raise KeyboardInterrupt("stop")

    with pytest.raises(KeyboardInterrupt):
        for_each_block(failing, list(range(200)), threads)
    assert 10 in ran and len(ran) <= 10 + 1 + threads and len(set(ran)) == len(ran)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(0, 90), k=st.integers(3, 12), sigma=st.floats(0.01, 1.5),
       method=st.sampled_from(["adaptive", "global"]), seed=st.integers(0, 2 ** 16),
       shape=st.sampled_from(["blob", "plane", "box"]))
def test_random_small_clouds_never_raise_anything_but_a_clear_value_error(n, k, sigma, method,
                                                                          seed, shape):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(n, 3))
    if shape == "plane":
        points[:, 2] = 0.0
    elif shape == "box":
        points = np.sign(points) * np.minimum(np.abs(points), 0.5)
    params = Parameters(method=method, k=k, sigma=sigma, k_min=min(k, 8),
                        sigma_max=max(sigma, 1.2) if sigma <= 1.2 else 1.5707963)
    try:
        r = detect(points, params)
    except ValueError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert r.is_feature.shape == (n,) and r.is_feature.dtype == bool
    assert r.kind.shape == (n,) and r.kind.dtype == np.int8
    assert r.angle.shape == (n,) and r.angle.dtype == np.float32
    assert ((r.kind > 0) == r.is_feature).all()
    assert np.isfinite(r.angle).all() and ((r.angle >= 0) & (r.angle <= 180)).all()


def test_a_cloud_too_large_for_memory_is_refused_with_the_sizes():
    need = estimated_bytes(50_000_000, 20)
    assert need > 100 * 2 ** 30
    with pytest.raises(ValueError, match=r"50,000,000 points: detection needs about \d+\.\d GiB"):
        check_fits(50_000_000, 20, available=8 * 2 ** 30)
    check_fits(100_000, 20, available=8 * 2 ** 30)  # fits: no error
