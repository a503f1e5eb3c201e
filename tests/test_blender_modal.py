"""The interactive path (worker thread, modal timer, Esc), undo, the display
modifier, Clear, and headless runs from a separate bpy process."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from blender_scenes import (
    ADDON_MODULE,
    Reports,
    attribute,
    busy_points,
    cloud_object,
    detector_props,
    hold_at_first_step,
    link_object,
    snapshot,
    subdivided_cube,
    wait_for_progress,
)
from blender_scenes import drive as _drive
from blender_scenes import event as _event
from core.evaluation import shapes

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _start(addon, bpy, **overrides):
    detect = addon.operators.detect
    prepared, reason = detect.prepare(bpy.context, detector_props(**overrides))
    assert reason is None
    reports = Reports()
    run = detect.detection_run(prepared, reports)
    run.start(bpy.context)
    return run, reports


def test_modal_run_polls_progress_and_writes_on_finish(blank, addon, monkeypatch):
    bpy = blank
    points, truth = shapes.cube(30)
    obj = cloud_object(bpy, "Cube Cloud", points)
    seen = hold_at_first_step(addon, monkeypatch)
    run, reports = _start(addon, bpy)
    assert addon.operators.modal.jobs().running()[0] == "Cube Cloud"
    assert "sharp_feature" not in obj.data.attributes  # nothing before the end
    assert "Esc to cancel" in run.job.status_text() and "%" in run.job.status_text()
    status, fractions = _drive(bpy, run, seen=seen)
    assert status == {"FINISHED"}, reports.text()
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert any(0.0 < f < 1.0 for f in fractions), "progress moves during the run"
    assert (attribute(obj.data, "sharp_feature", bool) == truth).all()
    assert addon.operators.modal.jobs().running() is None
    assert run.timer is None
    assert "Sharp Features on 'Cube Cloud'" in reports.text()


def test_escape_stops_the_worker_fast_and_leaves_the_object_unchanged(blank, addon):
    bpy = blank
    points = busy_points()
    obj = cloud_object(bpy, "Big Cube", points)
    before = snapshot(obj)
    run, reports = _start(addon, bpy)
    wait_for_progress(run.job)
    assert run.handle(bpy.context, _event("TIMER")) == {"PASS_THROUGH"}
    t0 = time.monotonic()
    assert run.handle(bpy.context, _event("ESC", "PRESS")) == {"CANCELLED"}
    stopped_after = time.monotonic() - t0
    assert stopped_after < 0.5 and run.job.done and run.job.cancelled
    assert not run.job._thread.is_alive()
    assert snapshot(obj) == before
    assert addon.operators.modal.jobs().running() is None
    assert "cancelled" in reports.text()


def test_right_click_cancels_too(blank, addon):
    bpy = blank
    obj = cloud_object(bpy, "Big Cube", busy_points())
    before = snapshot(obj)
    run, _ = _start(addon, bpy)
    assert run.handle(bpy.context, _event("RIGHTMOUSE", "PRESS")) == {"CANCELLED"}
    assert snapshot(obj) == before


def test_object_removed_during_the_run_ends_the_worker_and_writes_nothing(blank, addon):
    bpy = blank
    obj = cloud_object(bpy, "Doomed", busy_points())
    run, reports = _start(addon, bpy)
    bpy.data.objects.remove(obj)
    t0 = time.monotonic()
    status, _ = _drive(bpy, run)
    assert status == {"CANCELLED"} and "removed during the run" in reports.text()
    assert run.job.cancelled and time.monotonic() - t0 < 1.0  # not run to its end


def test_points_changed_during_the_run_are_not_overwritten(blank, addon):
    bpy = blank
    obj = cloud_object(bpy, "Moving", shapes.cube(24)[0])
    run, reports = _start(addon, bpy)
    obj.data.vertices[0].co.x += 0.1
    status, _ = _drive(bpy, run)
    assert status == {"CANCELLED"} and "changed during the run" in reports.text()
    assert "sharp_feature" not in obj.data.attributes


def test_file_load_ends_the_worker(blank, addon):
    bpy = blank
    cloud_object(bpy, "Big Cube", busy_points())
    run, _ = _start(addon, bpy)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert run.job.wait(0.5) and run.job.cancelled
    assert addon.operators.modal.jobs().running() is None


def test_a_bug_in_the_worker_is_one_line_and_its_traceback_goes_to_the_console(
        blank, addon, monkeypatch, capfd):
    """The worker hands its formatted traceback to the main thread, which
    prints it to stderr and reports one line; nothing is written."""
    bpy = blank
    obj = cloud_object(bpy, "Cube Cloud", shapes.cube(16)[0])
    before = snapshot(obj)

    def broken(*args, **kwargs):
        raise RuntimeError("a bug in the worker")

    detector = sys.modules[addon.__name__ + ".core.detect.detector"]
    monkeypatch.setattr(detector, "detect", broken)
    capfd.readouterr()
    run, reports = _start(addon, bpy)
    status, _ = _drive(bpy, run)
    assert status == {"CANCELLED"}
    ((kinds, text),) = reports.items
    assert kinds == {"ERROR"} and "\n" not in text and "Traceback" not in text
    assert "RuntimeError: a bug in the worker" in text and "system console" in text
    err = capfd.readouterr().err
    assert "Traceback (most recent call last)" in err and "in broken" in err
    assert "RuntimeError: a bug in the worker" in err
    assert snapshot(obj) == before
    assert addon.operators.modal.jobs().running() is None


def test_undo_and_redo_restore_the_states(blank):
    """Every write is Blender data, so the undo system restores the state
    before the run and redoes it. (Headless Blender pushes no undo step for
    operators called from Python; the steps are pushed here as the UI does.)"""
    bpy = blank
    points, truth = shapes.cube(20)
    cloud_object(bpy, "Cube Cloud", points)
    bpy.ops.ed.undo_push(message="start")
    bpy.ops.ed.undo_push(message="before")
    before = snapshot(bpy.data.objects["Cube Cloud"])
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    bpy.ops.ed.undo_push(message="Detect Sharp Features")
    after = snapshot(bpy.data.objects["Cube Cloud"])
    assert after != before
    bpy.ops.ed.undo()
    assert snapshot(bpy.data.objects["Cube Cloud"]) == before
    bpy.ops.ed.redo()
    assert snapshot(bpy.data.objects["Cube Cloud"]) == after
    assert (attribute(bpy.data.objects["Cube Cloud"].data, "sharp_feature", bool) == truth).all()


def _display_parts(bpy, obj):
    """What the display draws, read at once while the evaluated data lives:
    ({material name: (N,) point radii}, face count of the evaluated mesh)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    geometry = obj.evaluated_get(depsgraph).evaluated_geometry()
    parts = {}
    refs = geometry.instance_references()
    for ref in refs:
        cloud = ref.pointcloud
        if cloud is not None:
            (material,) = [m.name for m in cloud.materials]
            radius = np.zeros(len(cloud.points), dtype=np.float32)
            cloud.attributes["radius"].data.foreach_get("value", radius)
            parts[material] = radius
    faces = len(geometry.mesh.polygons) if geometry.mesh is not None else 0
    return parts, faces


def test_display_draws_every_cloud_point_coloured_by_kind_and_removes_cleanly(blank):
    bpy = blank
    points, truth = shapes.cube(20)
    obj = cloud_object(bpy, "Cube Cloud", points)
    with pytest.raises(RuntimeError, match="run Detect first"):
        bpy.ops.object.sharp_features_display()
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    materials_before = set(bpy.data.materials.keys())
    assert bpy.ops.object.sharp_features_display() == {"FINISHED"}
    assert [m.type for m in obj.modifiers] == ["NODES"]
    parts, _ = _display_parts(bpy, obj)
    kinds = attribute(obj.data, "sharp_kind", np.int32)
    counts = {name: len(radius) for name, radius in parts.items()}
    assert counts == {"SharpFeatures Flat": (kinds == 0).sum(),
                      "SharpFeatures Edge": (kinds == 1).sum(),
                      "SharpFeatures Corner": (kinds == 2).sum()}
    colours = {tuple(round(c, 2) for c in bpy.data.materials[n].diffuse_color) for n in parts}
    assert len(colours) == 3, "three distinct viewport colours"
    spacing = obj.data["sharp_features_summary"]["spacing"]
    flat, edge = parts["SharpFeatures Flat"], parts["SharpFeatures Edge"]
    assert 0.1 * spacing < flat.min() < edge.min() and edge.max() < spacing
    assert bpy.ops.object.sharp_features_display() == {"FINISHED"}
    assert len(obj.modifiers) == 0
    assert "SharpFeatures Display" not in bpy.data.node_groups
    assert set(bpy.data.materials.keys()) == materials_before


def test_display_on_a_mesh_with_faces_draws_only_the_features(blank):
    bpy = blank
    obj = subdivided_cube(bpy, cuts=11)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    assert bpy.ops.object.sharp_features_display() == {"FINISHED"}
    parts, faces = _display_parts(bpy, obj)
    kinds = attribute(obj.data, "sharp_kind", np.int32)
    assert len(parts["SharpFeatures Edge"]) == (kinds == 1).sum()
    assert len(parts["SharpFeatures Corner"]) == (kinds == 2).sum() == 8
    assert len(parts.get("SharpFeatures Flat", ())) == 0
    assert faces == len(obj.data.polygons)


def test_clear_removes_results_and_display(blank):
    bpy = blank
    obj = subdivided_cube(bpy, cuts=11)
    before = snapshot(obj)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    assert bpy.ops.object.sharp_features_display() == {"FINISHED"}
    assert bpy.ops.object.clear_sharp_features() == {"FINISHED"}
    assert snapshot(obj) == before
    assert "SharpFeatures Display" not in bpy.data.node_groups
    assert bpy.ops.object.clear_sharp_features() == {"CANCELLED"}  # nothing left to clear


def test_clear_and_display_need_a_mesh_or_point_cloud(blank):
    bpy = blank
    link_object(bpy, "Cam", bpy.data.cameras.new("Cam"))
    for op in (bpy.ops.object.clear_sharp_features, bpy.ops.object.sharp_features_display):
        assert not op.poll()
        with pytest.raises(RuntimeError, match=r"\.poll\(\) Select a mesh or point cloud"):
            op()


def test_results_survive_save_and_reload(blank, tmp_path):
    bpy = blank
    points, truth = shapes.cube(20)
    cloud_object(bpy, "Cube Cloud", points)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    path = str(tmp_path / "saved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Cube Cloud"]
    assert (attribute(obj.data, "sharp_feature", bool) == truth).all()
    assert "SharpFeatures" in obj.vertex_groups
    assert obj.data["sharp_features_summary"]["features"] == truth.sum()


def test_headless_batch_in_a_separate_bpy_process(blank, tmp_path):
    """What a pipeline runs: open a .blend, detect, save; here with the bpy
    module (``blender -b file.blend --python-expr ...`` runs the same code)."""
    bpy = blank
    points, truth = shapes.cube(20)
    cloud_object(bpy, "Scan", points)
    path = str(tmp_path / "scan.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    script = ("import bpy; bpy.ops.wm.read_userpref(); "
              f"bpy.ops.wm.open_mainfile(filepath={path!r}); "
              "print(bpy.ops.object.detect_sharp_features('INVOKE_DEFAULT')); "
              "bpy.ops.wm.save_mainfile()")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=dict(os.environ), timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "{'FINISHED'}" in proc.stdout
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Scan"]
    assert (attribute(obj.data, "sharp_feature", bool) == truth).all()


def test_disabling_the_addon_during_a_run_stops_the_worker(blank, addon):
    bpy = blank
    cloud_object(bpy, "Big Cube", busy_points())
    run, _ = _start(addon, bpy)
    bpy.ops.preferences.addon_disable(module=ADDON_MODULE)
    try:
        assert run.job.wait(0.5) and run.job.cancelled
        assert not hasattr(bpy.types.Scene, "sharp_features")
        assert not hasattr(bpy.types, "SHARPFEATURES_PG_settings")
        assert not hasattr(bpy.types, "SHARPFEATURES_PG_line_settings")
        assert "detect_sharp_features" not in dir(bpy.ops.object)
    finally:
        bpy.ops.preferences.addon_enable(module=ADDON_MODULE)
    assert hasattr(bpy.types.Scene, "sharp_features")
    assert bpy.context.scene.sharp_features.lines.gap > 0  # the nested group, registered again


# Not later than 0.75: the refinement (0.7 to 1) ends when no candidate is
# dense any more, often in a few of its steps, and its progress then jumps to 1.
@pytest.mark.parametrize("at", [0.1, 0.5, 0.75])
def test_cancel_at_any_point_of_a_run_leaves_the_data_byte_for_byte(blank, addon, at):
    bpy = blank
    obj = cloud_object(bpy, "Big Cube", busy_points())
    obj.data.attributes.new("user_weight", "FLOAT", "POINT")
    obj.vertex_groups.new(name="UserGroup")
    before = snapshot(obj)
    run, _ = _start(addon, bpy)
    deadline = time.monotonic() + 120
    while run.job.fraction < at and not run.job.done and time.monotonic() < deadline:
        assert run.handle(bpy.context, _event("TIMER")) == {"PASS_THROUGH"}
        time.sleep(0.02)
    assert not run.job.done, "the run ended before the cancel point"
    reached = run.job.fraction
    assert run.handle(bpy.context, _event("ESC", "PRESS")) == {"CANCELLED"}
    assert run.job.cancelled and reached >= at
    assert snapshot(obj) == before


def test_two_runs_then_undo_and_redo_step_through_them(blank):
    bpy = blank
    points, truth = shapes.cube(20)
    cloud_object(bpy, "Cube Cloud", points)
    bpy.ops.ed.undo_push(message="start")
    bpy.ops.ed.undo_push(message="before")
    states = [snapshot(bpy.data.objects["Cube Cloud"])]
    for kwargs in ({}, {"method": "GLOBAL", "k": 12}):
        assert bpy.ops.object.detect_sharp_features(**kwargs) == {"FINISHED"}
        bpy.ops.ed.undo_push(message="Detect Sharp Features")
        states.append(snapshot(bpy.data.objects["Cube Cloud"]))
    assert states[0] != states[1] != states[2]
    bpy.ops.ed.undo()
    assert snapshot(bpy.data.objects["Cube Cloud"]) == states[1]
    bpy.ops.ed.undo()
    assert snapshot(bpy.data.objects["Cube Cloud"]) == states[0]
    bpy.ops.ed.redo()
    bpy.ops.ed.redo()
    assert snapshot(bpy.data.objects["Cube Cloud"]) == states[2]


def test_modal_batch_runs_the_selected_objects_in_turn_and_esc_keeps_the_done_ones(blank, addon):
    bpy = blank
    detect = addon.operators.detect
    points, truth = shapes.cube(24)
    objs = [cloud_object(bpy, name, points + i, active=(i == 0))
            for i, name in enumerate(("A", "B", "C"))]
    for obj in objs:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = objs[0]
    ready, skipped, reason = detect.prepare_all(bpy.context, detector_props())
    assert reason is None and not skipped and [p.obj_name for p in ready] == ["A", "B", "C"]
    batch = addon.operators.modal.BatchRun(ready, Reports(), detect.detection_run)
    batch.start(bpy.context)
    status, _ = _drive(bpy, batch)
    assert status == {"FINISHED"}
    for obj in objs:
        assert (attribute(obj.data, "sharp_feature", bool) == truth).all(), obj.name
    # Esc during the second object: the first keeps its results, the rest is untouched.
    for obj in objs:
        bpy.context.view_layer.objects.active = obj
        bpy.ops.object.clear_sharp_features()
    bpy.context.view_layer.objects.active = objs[0]
    before = [snapshot(o) for o in objs[1:]]
    batch = addon.operators.modal.BatchRun(detect.prepare_all(bpy.context, detector_props())[0],
                                           Reports(), detect.detection_run)
    batch.start(bpy.context)
    while batch.current.prepared.obj_name == "A":
        assert batch.handle(bpy.context, _event("TIMER")) == {"PASS_THROUGH"}
        time.sleep(0.02)
    assert batch.handle(bpy.context, _event("ESC", "PRESS")) == {"FINISHED"}
    assert "sharp_feature" in objs[0].data.attributes
    assert [snapshot(o) for o in objs[1:]] == before
