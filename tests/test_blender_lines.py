"""The Feature Lines operator (bpy.ops.object.sharp_features_to_curves),
headless and through its modal path, on the installed extension."""

import dataclasses
import re
import time

import numpy as np
import pytest

from blender_scenes import (
    Reports,
    attribute,
    busy_points,
    cloud_object,
    drive,
    event,
    hold_at_first_step,
    line_props,
    run_in_progress,
    snapshot,
    wait_for_progress,
)
from core.evaluation import shapes

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def hole_points():
    return shapes.cube_with_hole()[0]


def _spline_points(spline) -> np.ndarray:
    co = np.zeros(4 * len(spline.points), dtype=np.float32)
    spline.points.foreach_get("co", co)
    return co.reshape(-1, 4)[:, :3].astype(np.float64)


def test_curve_object_has_one_poly_spline_per_line_in_world_place(blank, hole_points):
    bpy = blank
    obj = cloud_object(bpy, "Part", hole_points)
    # A transformed source: the detector sees world positions, so must the lines.
    obj.location = (10.0, -4.0, 2.0)
    obj.rotation_euler = (0.0, 0.0, 0.5)
    bpy.context.view_layer.update()
    m = np.array(obj.matrix_world)
    t0 = time.perf_counter()
    assert bpy.ops.object.sharp_features_to_curves() == {"FINISHED"}
    print(f"operator (detect + lines) {time.perf_counter() - t0:.2f} s")
    assert "sharp_feature" in obj.data.attributes      # detection ran first and was written
    lines = bpy.data.objects["Part_feature_lines"]
    assert lines.type == "CURVE" and lines.data.dimensions == "3D"
    assert np.allclose(np.array(lines.matrix_world), np.eye(4))
    splines = lines.data.splines
    assert len(splines) == 14 and {s.type for s in splines} == {"POLY"}
    assert sum(s.use_cyclic_u for s in splines) == 2
    summary = lines.data["sharp_feature_lines"]
    assert summary["lines"] == 14 and summary["closed"] == 2 and summary["corners"] == 8
    # Every spline point lies on a true feature curve of the world-placed part.
    local = np.concatenate([_spline_points(s) for s in splines])
    back = (local - m[:3, 3]) @ np.linalg.inv(m[:3, :3]).T
    spacing = summary["spacing"]
    assert shapes.distance_to_cube_with_hole_features(back).max() < 1.5 * spacing
    assert bpy.context.active_object is obj


def test_existing_results_are_used_and_a_rerun_replaces_the_lines(blank, hole_points):
    bpy = blank
    obj = cloud_object(bpy, "Part", hole_points)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    before = snapshot(obj)
    assert bpy.ops.object.sharp_features_to_curves() == {"FINISHED"}
    assert snapshot(obj) == before                    # the stored results were used
    assert bpy.ops.object.sharp_features_to_curves(bevel=0.6) == {"FINISHED"}
    names = [o.name for o in bpy.data.objects]
    assert names.count("Part_feature_lines") == 1 and not any(".001" in n for n in names)
    assert [c.name for c in bpy.data.curves] == ["Part_feature_lines"]
    curve = bpy.data.objects["Part_feature_lines"].data
    spacing = curve["sharp_feature_lines"]["spacing"]
    assert np.isclose(curve.bevel_depth, 0.6 * spacing, rtol=1e-4)
    assert curve.materials[0].name == "SharpFeatures Ink"
    # Mesh output replaces the curve object of the same name.
    assert bpy.ops.object.sharp_features_to_curves(output="MESH") == {"FINISHED"}
    lines = bpy.data.objects["Part_feature_lines"]
    assert lines.type == "MESH" and len(bpy.data.curves) == 0
    assert [o.name for o in bpy.data.objects].count("Part_feature_lines") == 1


def test_mesh_output_is_loose_edges_with_corner_marks(blank):
    bpy = blank
    points, truth = shapes.cube(24)
    cloud_object(bpy, "Cube", points)
    assert bpy.ops.object.sharp_features_to_curves(output="MESH") == {"FINISHED"}
    mesh = bpy.data.objects["Cube_feature_lines"].data
    assert len(mesh.polygons) == 0 and len(mesh.edges) > 0
    ev = np.zeros(2 * len(mesh.edges), dtype=np.int32)
    mesh.edges.foreach_get("vertices", ev)
    # Loose edges along the 12 edges: each vertex on two cube faces (|x|,|y|,|z| = 0.5 twice).
    co = np.zeros(3 * len(mesh.vertices), dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    on_faces = (np.abs(np.abs(co) - 0.5) < 0.03).sum(axis=1)
    assert (on_faces >= 2).all()
    corner = attribute(mesh, "sharp_corner", bool)
    assert corner.sum() == 8 and (on_faces[corner] == 3).all()
    assert mesh["sharp_feature_lines"]["lines"] == 12


def test_no_features_is_refused_with_a_message_and_no_object(blank):
    bpy = blank
    obj = cloud_object(bpy, "Dome", shapes.sphere_patch()[0])
    before = snapshot(obj)
    objects = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match="no feature lines on 'Dome'"):
        bpy.ops.object.sharp_features_to_curves()
    assert len(bpy.data.objects) == objects and "Dome_feature_lines" not in bpy.data.objects
    assert len(bpy.data.curves) == 0 and snapshot(obj) == before


def _refused_by_poll(bpy, addon, match):
    """poll() refused with the reason as its message, and prepare_lines(),
    which execute() calls, gives the same one-line reason."""
    assert not bpy.ops.object.sharp_features_to_curves.poll()
    with pytest.raises(RuntimeError, match=r"sharp_features_to_curves\.poll\(\) .*" + match):
        bpy.ops.object.sharp_features_to_curves()
    ready, reason = addon.operators.lines.prepare_lines(bpy.context, line_props())
    assert ready is None and re.search(match, reason) and "\n" not in reason


def test_bad_targets_are_refused_with_one_line(blank, addon):
    bpy = blank
    _refused_by_poll(bpy, addon, "No active object")
    cloud_object(bpy, "Cube", shapes.cube(16)[0])
    assert bpy.ops.object.sharp_features_to_curves(output="MESH") == {"FINISHED"}
    bpy.context.view_layer.objects.active = bpy.data.objects["Cube_feature_lines"]
    _refused_by_poll(bpy, addon, "holds feature lines already")
    curve = bpy.data.curves.new("C", "CURVE")
    cloud = bpy.data.objects.new("A Curve", curve)
    bpy.context.scene.collection.objects.link(cloud)
    bpy.context.view_layer.objects.active = cloud
    _refused_by_poll(bpy, addon, "is a curve")


def test_a_run_in_progress_is_refused(blank, addon):
    bpy = blank
    cloud_object(bpy, "Cube", shapes.cube(16)[0])
    with run_in_progress("Other"):
        _refused_by_poll(bpy, addon, "already running on 'Other'")
    assert "Cube_feature_lines" not in bpy.data.objects


def test_line_parameter_names_have_one_source(blank, addon):
    """The mixin's properties are the names the operator, the scene settings,
    line_parameters_from and the panel use; the parameters are core fields."""
    bpy = blank
    settings = addon.operators.line_settings
    names = settings.LINE_PROPERTY_NAMES
    assert names == tuple(settings.LineProperties.__annotations__)
    assert sorted(settings.LINE_PARAMETER_NAMES + settings.LINE_OPTION_NAMES) == sorted(names)
    assert settings.LINE_OPTION_NAMES == ("output", "bevel", "redetect")
    core = settings.LineParameters
    assert set(settings.LINE_PARAMETER_NAMES) <= {f.name for f in dataclasses.fields(core)}
    operator = bpy.ops.object.sharp_features_to_curves.get_rna_type().properties
    scene = bpy.context.scene.sharp_features.lines.bl_rna.properties
    for name in names:
        assert name in operator and name in scene, name
    changed = {name: getattr(core(), name) + 1 for name in settings.LINE_PARAMETER_NAMES}
    params = dataclasses.replace(core(), **changed)
    assert settings.line_parameters_from(line_props(**changed)) == params


def test_modal_run_shows_progress_and_writes_at_the_end(blank, addon, monkeypatch):
    bpy = blank
    seen = hold_at_first_step(addon, monkeypatch)
    cloud_object(bpy, "Cube", shapes.cube(40)[0])
    lines = addon.operators.lines
    ready, reason = lines.prepare_lines(bpy.context, line_props())
    assert reason is None
    reports = Reports()
    run = lines.modal_run(*ready, reports)
    run.start(bpy.context)
    assert "Feature lines" in run.job.status_text() and "Esc to cancel" in run.job.status_text()
    assert "Cube_feature_lines" not in bpy.data.objects
    status, fractions = drive(bpy, run, seen=seen)
    assert status == {"FINISHED"}, reports.text()
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert any(0.0 < f < 1.0 for f in fractions), "progress moves during the run"
    assert len(bpy.data.objects["Cube_feature_lines"].data.splines) == 12
    assert "Feature lines of 'Cube': 12 lines" in reports.text()
    assert addon.operators.modal.jobs().running() is None


def test_escape_cancels_the_lines_run_and_writes_nothing(blank, addon):
    bpy = blank
    obj = cloud_object(bpy, "Big Cube", busy_points())
    before = snapshot(obj)
    lines = addon.operators.lines
    ready, _ = lines.prepare_lines(bpy.context, line_props())
    run = lines.modal_run(*ready, Reports())
    run.start(bpy.context)
    wait_for_progress(run.job)
    t0 = time.monotonic()
    assert run.handle(bpy.context, event("ESC", "PRESS")) == {"CANCELLED"}
    assert time.monotonic() - t0 < 0.5 and run.job.cancelled
    assert snapshot(obj) == before and "Big Cube_feature_lines" not in bpy.data.objects


def test_panel_has_feature_lines_beside_detect(blank, addon):
    bpy = blank
    cloud_object(bpy, "Cube", shapes.cube(10)[0])
    from test_blender_ui import _draw
    log = _draw(bpy, addon).log
    ops = [t for k, t in log if k == "operator"]
    i = ops.index("object.detect_sharp_features")
    assert ops[i + 1] == "object.sharp_features_to_curves"
    assert ("prop", "output") in log and ("prop", "show_lines") in log
    bpy.context.scene.sharp_features.lines.show_lines = True
    log = _draw(bpy, addon).log
    for name in ("gap", "spur_length", "smooth_tolerance", "bevel", "redetect"):
        assert ("prop", name) in log
