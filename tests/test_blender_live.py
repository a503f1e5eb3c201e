"""Live tuning in Blender (issue 19), headless, on the installed extension:
the object's two sliders re-derive its results from what the last Detect
run stored, without running the detector again.

The figures the tests print (the latency at 100k points, Global's agreement
over the sweep) are measured here; bench/live_tuning.py prints the same on
more clouds, and the numbers in the README and docs/results.md come from it.
"""

import dataclasses
import statistics
import time

import numpy as np
import pytest

from blender_scenes import (
    attribute,
    cloud_object,
    grid_mesh,
    group_weights,
    ridged_sheet,
    snapshot,
)
from core import detect
from core.detect.parameters import Parameters
from core.detect.tuning import PREFIX, Tuning
from core.evaluation import shapes

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

#: A clean cloud whose features move with σ (random sampling puts points
#: near an edge at every distance): 367 features at σ/2, 426 at 2σ.
SWEEP_CLOUD = dict(n=6000, seed=1)
#: Slider positions of the sweep, in the run's σ: its ends, the run's and
#: values that are no round factor of it.
SWEEP = (0.5, 0.55, 0.62, 0.7, 0.8, 0.9, 0.987, 1.0, 1.07, 1.2, 1.33, 1.5, 1.75, 1.913, 2.0)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = int((a | b).sum())
    return 1.0 if union == 0 else int((a & b).sum()) / union


def _results(obj):
    data = obj.data
    return (attribute(data, "sharp_feature", bool), attribute(data, "sharp_kind", np.int32),
            attribute(data, "sharp_angle", np.float32))


def _detect(bpy, **options) -> None:
    options = {"method": "GLOBAL", "live_tuning": True, **options}
    assert bpy.ops.object.detect_sharp_features(**options) == {"FINISHED"}


def _world(addon, obj) -> np.ndarray:
    return addon.operators.blender_data.object_data.world_positions(obj)


def _ridge_sheet_cloud(bpy, name="Ridges", columns=48, rows=24):
    points, truth, turn = ridged_sheet(columns, rows)
    return cloud_object(bpy, name, points), truth, turn


@pytest.mark.parametrize("method", ["GLOBAL", "ADAPTIVE"])
def test_a_run_stores_the_answer_and_sets_the_sliders_to_its_sigma(blank, addon, method):
    bpy = blank
    obj, _, _ = _ridge_sheet_cloud(bpy)
    live = addon.operators.live_tuning
    assert live.state(obj) == live.NONE
    _detect(bpy, method=method, sigma=0.08)
    params = Parameters(method=method.lower(), sigma=0.08)
    expected = detect(_world(addon, obj), params, tuning=True)
    blender_types = {np.dtype(np.int32): "INT", np.dtype(np.int8): "INT8",
                     np.dtype(np.float32): "FLOAT"}
    for name, values in expected.tuning.attributes().items():
        attr = obj.data.attributes[name]
        assert (attr.domain, attr.data_type) == ("POINT", blender_types[values.dtype])
        assert np.array_equal(attribute(obj.data, name, values.dtype), values)
    summary = obj.data["sharp_features_summary"].to_dict()
    for key, value in expected.tuning.meta().items():
        assert summary[key] == (pytest.approx(value) if not isinstance(value, str) else value)
    controls = obj.sharp_features
    assert controls.sensitivity == pytest.approx(0.08)
    assert controls.min_sharpness == 0.0
    assert live.state(obj) == live.READY and live.note(obj, live.READY) is None
    # At the run's σ the sliders give the run's own results back.
    before = snapshot(obj)
    controls.sensitivity = controls.sensitivity
    assert snapshot(obj) == before
    assert np.array_equal(attribute(obj.data, "sharp_feature", bool), expected.is_feature)


def test_global_sensitivity_matches_a_fresh_global_run_over_the_sweep(blank, addon):
    """For s from σ/2 to 2σ, the features after ``sensitivity = s`` are
    exactly those of a fresh Global run at s (the issue asks for an
    intersection over union of 0.98; the stored flips give 1)."""
    bpy = blank
    points, _ = shapes.random_box(**SWEEP_CLOUD)
    obj = cloud_object(bpy, "Box", points)
    _detect(bpy)
    world = _world(addon, obj)
    sigma = Parameters().sigma
    ious, counts = {}, {}
    for factor in SWEEP:
        obj.sharp_features.sensitivity = factor * sigma
        s = obj.sharp_features.sensitivity  # as Blender holds it (float32)
        fresh = detect(world, Parameters(method="global", sigma=s)).is_feature
        feature, kind, angle = _results(obj)
        ious[factor] = _iou(feature, fresh)
        counts[factor] = int(feature.sum())
        assert sorted(group_weights(obj, "SharpFeatures")) == np.flatnonzero(feature).tolist()
        summary = obj.data["sharp_features_summary"]
        assert (summary["features"], summary["edges"], summary["corners"]) == (
            feature.sum(), (kind == 1).sum(), (kind == 2).sum())
        assert (angle[~feature] == 180).all() and (kind[~feature] == 0).all()
    print("\nGlobal sweep, IoU against a fresh run (features):",
          ", ".join(f"{f}σ {ious[f]:.3f} ({counts[f]})" for f in SWEEP))
    assert counts[0.5] < counts[2.0], "the sweep moves the features"
    failed = {f: round(v, 4) for f, v in ious.items() if v < 1.0}
    assert not failed, f"IoU below 1 at {failed}"


def test_min_sharpness_keeps_what_the_attribute_rule_keeps(blank, addon):
    """A feature stays where 180 − sharp_angle ≥ min_sharpness; a fold
    (angle 0) stays at any value."""
    bpy = blank
    obj, truth, turn = _ridge_sheet_cloud(bpy)
    _detect(bpy)
    # One ridge point made a fold in the stored answer, as a noisy thin
    # sheet's rim would be.
    fold = int(np.flatnonzero(truth)[0])
    stored = obj.data.attributes[PREFIX + "angle"]
    angles = attribute(obj.data, stored.name, np.float32)
    angles[fold] = 0.0
    stored.data.foreach_set("value", angles)
    obj.sharp_features.min_sharpness = 0.0
    base, _, base_angle = _results(obj)
    assert base[fold] and base_angle[fold] == 0.0 and (base == truth).all()
    others = np.arange(len(truth)) != fold
    for m in (10.0, 40.0, 50.0, 77.0, 100.0, 121.0, 180.0):
        obj.sharp_features.min_sharpness = m
        feature, kind, angle = _results(obj)
        rule = base & ((base_angle == 0) | (180.0 - base_angle >= m))
        assert np.array_equal(feature, rule), m
        assert feature[fold]
        # Ridge by ridge: those that turn by m or more stay.
        assert np.array_equal(feature & others, truth & (turn >= m) & others), m
        assert (angle[~feature] == 180).all() and (kind[~feature] == 0).all()
        assert obj.data["sharp_features_summary"]["features"] == feature.sum()
    obj.sharp_features.min_sharpness = 0.0
    assert np.array_equal(_results(obj)[0], base)


def test_feature_lines_use_the_live_result(blank, addon):
    bpy = blank
    obj, truth, turn = _ridge_sheet_cloud(bpy)
    _detect(bpy)
    ridges = len(np.unique(turn[truth]))
    assert bpy.ops.object.sharp_features_to_curves() == {"FINISHED"}
    assert bpy.data.objects["Ridges_feature_lines"].data["sharp_feature_lines"]["lines"] == ridges
    bpy.context.view_layer.objects.active = obj
    obj.sharp_features.min_sharpness = 80.0
    kept = len(np.unique(turn[truth & (turn >= 80.0)]))
    assert 0 < kept < ridges
    assert bpy.ops.object.sharp_features_to_curves() == {"FINISHED"}
    lines = bpy.data.objects["Ridges_feature_lines"]
    assert lines.data["sharp_feature_lines"]["lines"] == kept
    # Every line runs along a ridge the slider kept.
    kept_x = np.unique(_world(addon, obj)[truth & (turn >= 80.0), 0])
    for spline in lines.data.splines:
        xs = np.array([p.co[0] for p in spline.points])
        assert np.abs(xs[:, None] - kept_x[None, :]).min(axis=1).max() < 0.5


def test_a_point_cloud_object_tunes_live_too(blank, addon):
    bpy = blank
    if not hasattr(bpy.types, "PointCloud"):
        pytest.skip("this Blender has no PointCloud object type")
    obj, _, _ = _ridge_sheet_cloud(bpy)
    convert = bpy.ops.object.convert
    if not (convert.poll() and "POINTCLOUD" in {
            i.identifier for i in convert.get_rna_type().properties["target"].enum_items}):
        pytest.skip("this Blender can't convert a mesh to a point cloud")
    convert(target="POINTCLOUD")
    obj = bpy.context.active_object
    assert obj.type == "POINTCLOUD"
    _detect(bpy)
    turn = 180.0 - attribute(obj.data, "sharp_angle", np.float32)
    base = attribute(obj.data, "sharp_feature", bool)
    obj.sharp_features.min_sharpness = 80.0
    assert np.array_equal(attribute(obj.data, "sharp_feature", bool), base & (turn >= 80.0))
    assert obj.data["sharp_features_summary"]["features"] == (base & (turn >= 80.0)).sum()


def test_one_undo_step_restores_the_state_before_a_change(blank, addon):
    """A slider edit in the UI pushes one undo step (an RNA property of an
    ID); headless, the steps are pushed here as the UI does."""
    bpy = blank
    _ridge_sheet_cloud(bpy)
    _detect(bpy)
    bpy.ops.ed.undo_push(message="start")
    bpy.ops.ed.undo_push(message="before")
    obj = bpy.data.objects["Ridges"]
    before = snapshot(obj), obj.sharp_features.min_sharpness, obj.sharp_features.sensitivity
    obj.sharp_features.min_sharpness = 90.0
    obj.sharp_features.sensitivity = 0.15
    bpy.ops.ed.undo_push(message="Min Sharpness")
    obj = bpy.data.objects["Ridges"]
    after = snapshot(obj), obj.sharp_features.min_sharpness, obj.sharp_features.sensitivity
    assert after[0] != before[0] and after[1] == 90.0
    bpy.ops.ed.undo()
    obj = bpy.data.objects["Ridges"]
    assert (snapshot(obj), obj.sharp_features.min_sharpness,
            obj.sharp_features.sensitivity) == before
    bpy.ops.ed.redo()
    obj = bpy.data.objects["Ridges"]
    assert (snapshot(obj), obj.sharp_features.min_sharpness,
            obj.sharp_features.sensitivity) == after


def test_tuning_survives_save_and_reload(blank, addon, tmp_path):
    bpy = blank
    points, _ = shapes.random_box(**SWEEP_CLOUD)
    obj = cloud_object(bpy, "Box", points)
    _detect(bpy)
    world = _world(addon, obj)
    path = str(tmp_path / "tuned.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Box"]
    live = addon.operators.live_tuning
    assert live.state(obj) == live.READY
    obj.sharp_features.sensitivity = 1.6 * Parameters().sigma
    obj.sharp_features.min_sharpness = 90.0
    reference = detect(world, Parameters(method="global"), tuning=True).tuning
    expected = reference.live(obj.sharp_features.sensitivity, obj.sharp_features.min_sharpness)
    for written, wanted in zip(_results(obj), expected, strict=True):
        assert np.array_equal(written, wanted)
    assert not np.array_equal(expected[0], reference.live(reference.sigma)[0])


def test_an_old_file_greys_the_sliders_and_ignores_them(blank, addon, tmp_path):
    """Results written without a stored answer (an older version of the
    add-on, or Live Tuning off): the sliders do nothing and say why."""
    bpy = blank
    _ridge_sheet_cloud(bpy)
    _detect(bpy, live_tuning=False)
    path = str(tmp_path / "old.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Ridges"]
    assert not any(a.name.startswith(PREFIX) for a in obj.data.attributes)
    live = addon.operators.live_tuning
    assert live.state(obj) == live.OLD
    assert live.note(obj, live.OLD) == "Run Detect again to tune live"
    before = snapshot(obj)
    obj.sharp_features.sensitivity = 0.05
    obj.sharp_features.min_sharpness = 150.0
    assert snapshot(obj) == before
    # A run with Live Tuning makes the sliders work again.
    bpy.context.view_layer.objects.active = obj
    _detect(bpy)
    assert live.state(obj) == live.READY


def test_a_stored_answer_missing_an_attribute_is_an_old_one(blank, addon):
    bpy = blank
    obj, _, _ = _ridge_sheet_cloud(bpy)
    _detect(bpy)
    obj.data.attributes.remove(obj.data.attributes[PREFIX + "base"])
    live = addon.operators.live_tuning
    assert live.state(obj) == live.OLD
    before = snapshot(obj)
    obj.sharp_features.min_sharpness = 100.0
    assert snapshot(obj) == before


def test_a_stored_answer_missing_its_flips_is_an_old_one(blank, addon):
    bpy = blank
    obj, _, _ = _ridge_sheet_cloud(bpy)
    _detect(bpy)
    del obj.data[PREFIX + "flips"]
    live = addon.operators.live_tuning
    assert live.state(obj) == live.OLD
    before = snapshot(obj)
    obj.sharp_features.sensitivity = 0.06
    assert snapshot(obj) == before


@pytest.mark.parametrize("mode", ["SHARP", "CREASE", "SEAM", "FREESTYLE"])
def test_edge_marks_follow_the_sliders_and_the_users_own_marks_stay(blank, addon, mode):
    bpy = blank
    columns, rows = 48, 12
    points, truth, turn = ridged_sheet(columns, rows)
    obj = grid_mesh(bpy, "Ridged Grid", points, columns, rows)
    edge_marks = addon.operators.blender_data.edge_marks
    mesh = obj.data
    ev = np.array([e.vertices[:] for e in mesh.edges])
    along = truth[ev[:, 0]] & truth[ev[:, 1]]  # the ridges' edges
    sharpest = along & (turn[ev[:, 0]] >= 100.0)
    # The user's own marks: one on a gentle ridge, one off every ridge.
    gentle = int(np.flatnonzero(along & ~sharpest)[0])
    elsewhere = int(np.flatnonzero(~along)[0])
    user = np.zeros(len(ev), dtype=bool)
    user[[gentle, elsewhere]] = True
    old = np.where(user, 0.3, 0.0).astype(np.float32) if mode == "CREASE" else user
    edge_marks._write_marks(mesh, mode, old)
    _detect(bpy, mark_edges=mode)
    marks = edge_marks._read_marks(obj.data, mode)
    on = (lambda m: m == 1.0) if mode == "CREASE" else (lambda m: m)
    assert np.array_equal(on(marks), along | (user & (mode != "CREASE")))
    obj.sharp_features.min_sharpness = 100.0
    marks = edge_marks._read_marks(obj.data, mode)
    assert np.array_equal(on(marks), sharpest | (user & (mode != "CREASE")))
    if mode == "CREASE":
        assert np.allclose(marks[user], 0.3)  # back to the user's own crease
        assert (marks[~sharpest & ~user] == 0).all()
    assert obj.data["sharp_features_summary"]["marked_edges"] == sharpest.sum()
    obj.sharp_features.min_sharpness = 0.0
    assert np.array_equal(on(edge_marks._read_marks(obj.data, mode)),
                          along | (user & (mode != "CREASE")))
    # Clear keeps the marks (ordinary mesh edits now) and drops the record.
    assert bpy.ops.object.clear_sharp_features() == {"FINISHED"}
    assert edge_marks.RUN_MARKS not in obj.data.attributes
    assert np.array_equal(on(edge_marks._read_marks(obj.data, mode)),
                          along | (user & (mode != "CREASE")))


def test_clear_removes_the_stored_answer_and_resets_the_sliders(blank, addon):
    bpy = blank
    obj, _, _ = _ridge_sheet_cloud(bpy)
    before = snapshot(obj)
    _detect(bpy, sigma=0.07)
    obj.sharp_features.min_sharpness = 60.0
    assert bpy.ops.object.clear_sharp_features() == {"FINISHED"}
    assert snapshot(obj) == before
    assert obj.sharp_features.min_sharpness == 0.0
    assert obj.sharp_features.sensitivity == pytest.approx(Parameters().sigma)
    live = addon.operators.live_tuning
    assert live.state(obj) == live.NONE
    obj.sharp_features.min_sharpness = 10.0  # nothing to re-derive: no error, no write
    assert snapshot(obj) == before


def test_edit_mode_keeps_the_data_and_the_sliders(blank, addon):
    """In Edit Mode the sliders are greyed: a value set from Python is put
    back, since the edit mesh would overwrite the writes on leaving it."""
    bpy = blank
    obj, _, _ = _ridge_sheet_cloud(bpy)
    _detect(bpy)
    bpy.ops.object.mode_set(mode="EDIT")
    live = addon.operators.live_tuning
    assert live.state(obj) == live.EDIT
    assert live.note(obj, live.EDIT) == "Leave Edit Mode to tune live"
    obj.sharp_features.min_sharpness = 100.0
    assert obj.sharp_features.min_sharpness == 0.0
    bpy.ops.object.mode_set(mode="OBJECT")
    before = snapshot(obj)
    assert live.state(obj) == live.READY
    obj.sharp_features.min_sharpness = 100.0
    assert snapshot(obj) != before


def test_a_failed_live_write_never_raises_and_puts_the_slider_back(blank, addon, monkeypatch,
                                                                   capfd):
    bpy = blank
    obj, _, _ = _ridge_sheet_cloud(bpy)
    _detect(bpy)
    before = snapshot(obj)
    live_results = addon.operators.blender_data.live_results

    def broken(*args, **kwargs):
        raise RuntimeError("a Blender API change")

    monkeypatch.setattr(live_results, "write_live", broken)
    capfd.readouterr()
    obj.sharp_features.min_sharpness = 100.0
    assert obj.sharp_features.min_sharpness == 0.0
    assert snapshot(obj) == before
    out = capfd.readouterr()
    assert "Traceback (most recent call last)" in out.err and "RuntimeError" in out.err


def test_the_slider_beyond_the_stored_range_says_so(blank, addon):
    bpy = blank
    obj, _, _ = _ridge_sheet_cloud(bpy)
    _detect(bpy, sigma=0.1)
    live = addon.operators.live_tuning
    for s, beyond in ((0.05, False), (0.2, False), (0.04, True), (0.3, True)):
        obj.sharp_features.sensitivity = s
        assert (live.note(obj, live.READY) == live.BEYOND_RANGE) == beyond, s
    obj.sharp_features.sensitivity = 0.3
    at_end = _results(obj)
    obj.sharp_features.sensitivity = 0.2
    assert all(np.array_equal(a, b) for a, b in zip(at_end, _results(obj), strict=True))


def test_the_slider_below_the_noise_floor_says_so(blank, addon):
    """On a noisy cloud a run raises σ to its noise floor's: below it the
    slider changes nothing, and the panel's note says why."""
    bpy = blank
    points, _ = shapes.random_box(4000, seed=3)
    obj = cloud_object(bpy, "Noisy", shapes.jitter(points, 0.3, seed=3))
    _detect(bpy, sigma=0.1)
    live = addon.operators.live_tuning
    floor = obj.data["sharp_features_summary"]["tuning_floor"]
    assert 0.05 < floor < 0.2
    obj.sharp_features.sensitivity = 0.06
    low = _results(obj)
    assert live.note(obj, live.READY).startswith("Below the noise floor")
    obj.sharp_features.sensitivity = floor * 0.99
    assert all(np.array_equal(a, b) for a, b in zip(low, _results(obj), strict=True))
    obj.sharp_features.sensitivity = 0.19
    assert live.note(obj, live.READY) is None


def test_a_rerun_replaces_the_stored_answer(blank, addon):
    bpy = blank
    obj, _, _ = _ridge_sheet_cloud(bpy)
    _detect(bpy, sigma=0.1)
    obj.sharp_features.min_sharpness = 90.0
    _detect(bpy, sigma=0.06)
    assert obj.sharp_features.sensitivity == pytest.approx(0.06)
    assert obj.sharp_features.min_sharpness == 0.0
    summary = obj.data["sharp_features_summary"]
    assert summary["tuning_sigma"] == pytest.approx(0.06)
    _detect(bpy, live_tuning=False)
    assert not any(a.name.startswith(PREFIX) for a in obj.data.attributes)
    assert "tuning_sigma" not in obj.data["sharp_features_summary"]


def _latency(bpy, obj, settings, repeats: int = 10) -> list[float]:
    """Seconds from each property set to the data written, over ``settings``
    (property name, value) applied in turn ``repeats`` times."""
    times = []
    for _ in range(repeats):
        for name, value in settings:
            t0 = time.perf_counter()
            setattr(obj.sharp_features, name, value)
            times.append(time.perf_counter() - t0)
    return times


def test_latency_at_100k_points(blank, addon):
    """From the property set to the data written, at 100k points (a clean
    corrugated sheet: 9 ridges, about 2.9k feature points, that both
    sliders change). Printed; the bound asserted is generous (a timed test
    must not flake on a shared machine): bench/live_tuning.py measures it."""
    bpy = blank
    points, truth, _ = ridged_sheet(316, 316, period=32)
    obj = cloud_object(bpy, "Sheet 100k", points)
    _detect(bpy)
    assert len(obj.data.vertices) > 100_000
    sigma = Parameters().sigma
    times = _latency(bpy, obj, [("sensitivity", 0.6 * sigma), ("min_sharpness", 80.0),
                                ("sensitivity", 1.7 * sigma), ("min_sharpness", 0.0)], repeats=5)
    print(f"\nlive tuning at {len(points)} points, {truth.sum()} on ridges: median "
          f"{1000 * statistics.median(times):.1f} ms, max {1000 * max(times):.1f} ms "
          f"over {len(times)} sets")
    assert statistics.median(times) < 1.0
    assert obj.data["sharp_features_summary"]["features"] == truth.sum()


def test_the_stored_answer_reads_back_as_core_stored_it(blank, addon):
    """What the sliders read is Tuning.from_stored of what the run wrote."""
    bpy = blank
    obj, _, _ = _ridge_sheet_cloud(bpy)
    _detect(bpy)
    live_results = addon.operators.blender_data.live_results
    back = live_results.stored(obj)
    expected = detect(_world(addon, obj), Parameters(method="global"), tuning=True).tuning
    again = Tuning.from_stored(expected.attributes(), expected.arrays(), expected.meta())
    for name in ("base", "kind", "angle", "points", "offsets", "flips"):
        assert np.array_equal(getattr(back, name), getattr(again, name)), name
    assert back.method == "global" and back.sigma == pytest.approx(expected.sigma)
    assert dataclasses.asdict(back).keys() == dataclasses.asdict(again).keys()
