"""The development corpus's generators (bench/corpus.py): the folds split by
model, the benchmark's noise model, thinning, and the simulated scan."""

import os
import sys

import numpy as np
import pytest

from testdata import REPO

sys.path.insert(0, os.path.join(REPO, "bench"))
import corpus  # noqa: E402


def test_every_model_is_in_exactly_one_fold_and_every_set_in_both():
    sets = {"abc": corpus.ABC_MODELS, "shrec": corpus.SHREC_MODELS,
            "scan": tuple(corpus.SCAN_MESHES),
            "shapes": tuple(f"box{s}" for s in corpus.BOX_SEEDS) + ("cube", "cube_with_hole")}
    for name, models in sets.items():
        a, b = corpus.FOLDS[name]["A"], corpus.FOLDS[name]["B"]
        assert a and b and not set(a) & set(b), name
        assert sorted(a + b) == sorted(models), name
        assert all(corpus.fold_of(name, m) in "AB" for m in models)
    # PCEDNet's own noisy clouds go with their clean model.
    assert corpus.fold_of("abc_noise", "0133") == corpus.fold_of("abc", "0133")


def test_noise_moves_points_along_their_normals_by_the_given_share_of_the_diagonal():
    rng = np.random.default_rng(0)
    points = rng.random((20000, 3)) * [4.0, 3.0, 0.0]  # a plane, diagonal 5
    normals = np.tile([0.0, 0.0, 2.0], (len(points), 1))  # not unit: normalised inside
    moved = corpus.along_normals(points, normals, 0.4, np.random.default_rng(1))
    assert np.array_equal(moved[:, :2], points[:, :2])
    sigma = 0.004 * corpus.diagonal(points)
    assert abs(moved[:, 2].std() / sigma - 1) < 0.02  # 20k samples: the std within 2 %
    assert np.array_equal(corpus.along_normals(points, normals, 0.0, rng), points)


def test_variants_are_the_same_whichever_others_are_built():
    a = corpus._rng("abc", "0133", 0.4, 0).random(3)
    corpus._rng("abc", "7009", 0.4, 0).random(3)
    assert np.array_equal(a, corpus._rng("abc", "0133", 0.4, 0).random(3))
    points = np.arange(30.0).reshape(10, 3)
    p, t = corpus.thinned(points, np.arange(10) % 2 == 0, 0.5, np.random.default_rng(2))
    assert len(p) == 5 and np.array_equal(t, (p[:, 0] / 3) % 2 == 0)


def test_a_simulated_scan_sees_only_the_outside_and_varies_in_density():
    pytest.importorskip("bpy")
    # A closed box with a smaller box floating inside it: no ray reaches the inner one.
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [(q[0], q[1], q[2]) for q in quads] + [(q[0], q[2], q[3]) for q in quads]
    outer, inner = corners * 4.0, corners * 1.0 + 1.5
    vertices = np.concatenate([outer, inner])
    faces = np.array(tris + [tuple(i + 8 for i in t) for t in tris], dtype=np.int64)
    hits, dirs = corpus.ray_scan(vertices, faces, rays_across=60)
    assert len(hits) > 1000
    on_outer = np.isclose(hits, 0.0, atol=1e-5) | np.isclose(hits, 4.0, atol=1e-5)
    assert on_outer.any(axis=1).all()  # every hit lies on the outer box
    assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0)
    # Stations at different distances: the faces' sample densities differ.
    per_face = [int(np.isclose(hits[:, axis], value, atol=1e-5).sum())
                for axis in range(3) for value in (0.0, 4.0)]
    assert max(per_face) > 1.3 * min(f for f in per_face if f > 0)


def test_the_protocol_scores_each_folds_choice_on_the_other_and_each_folds_loss_held_out():
    import generalization
    # value, fold A, fold B: A prefers 16, B prefers 24; 20 ties 16 on A
    # (the first of the best is chosen).
    rows = [("16", 0.50, 0.40), ("20", 0.50, 0.44), ("24", 0.45, 0.46)]
    chosen = generalization.protocol(rows)
    assert chosen == {"A": ("16", 0.50, 0.40), "B": ("24", 0.46, 0.45)}
    gaps = generalization.held_out_gaps(rows)
    # A held out gets B's choice, 24: 0.45 against its own best 0.50.
    assert gaps["A"] == (0.50, 0.45)
    assert gaps["B"] == (0.46, 0.40)
