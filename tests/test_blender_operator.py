"""The Detect Sharp Features operator, headless, on the installed extension."""

import dataclasses
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from blender_scenes import (
    attribute,
    cloud_object,
    detector_props,
    group_weights,
    link_object,
    run_in_progress,
    snapshot,
    subdivided_cube,
)
from core import detect
from core.detect.parameters import Parameters
from core.evaluation import shapes
from testdata import REPO, shared_path

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def cube_cloud():
    points, truth = shapes.cube(24)
    return points, truth


def _place_in_world(bpy, obj, points):
    """Set obj's vertices so that its world positions are ``points``; returns
    the local coordinates that takes, through obj's (and its parents') matrix."""
    bpy.context.view_layer.update()
    m = np.array(obj.matrix_world)
    local = (points - m[:3, 3]) @ np.linalg.inv(m[:3, :3]).T
    obj.data.vertices.foreach_set("co", local.astype(np.float32).ravel())
    obj.data.update()
    return local


def _results(obj):
    data = obj.data
    return (attribute(data, "sharp_feature", bool), attribute(data, "sharp_kind", np.int32),
            attribute(data, "sharp_angle", np.float32))


def test_vertex_cloud_gets_group_and_attributes_with_kinds_and_angles(blank, cube_cloud):
    bpy = blank
    points, truth = cube_cloud
    obj = cloud_object(bpy, "Cube Cloud", points)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    attrs = {a.name: (a.data_type, a.domain) for a in obj.data.attributes}
    assert attrs["sharp_feature"] == ("BOOLEAN", "POINT")
    assert attrs["sharp_kind"] == ("INT8", "POINT")
    assert attrs["sharp_angle"] == ("FLOAT", "POINT")
    feature, kind, angle = _results(obj)
    assert (feature == truth).all()
    corners = shapes.cube_corners_mask(points)
    assert (kind[corners] == 2).all() and (kind[truth & ~corners] == 1).all() and (kind[~truth] == 0).all()
    assert np.abs(angle[truth & ~corners] - 90).max() < 10
    assert (angle[~truth] == 180).all()
    weights = group_weights(obj, "SharpFeatures")
    assert sorted(weights) == np.flatnonzero(truth).tolist()
    assert set(weights.values()) == {1.0}
    summary = obj.data["sharp_features_summary"]
    assert summary["features"] == truth.sum() and summary["corners"] == 8
    assert summary["points"] == len(points) and summary["seconds"] > 0


def test_the_vote_over_scales_gives_the_cores_flags_kinds_and_angles(blank):
    """Scales 3 (the Advanced sub-panel's vote over k, k·√2 and 2k) in
    Blender, live tuning on: the flags, kinds and angles of core's detect."""
    bpy = blank
    points, _ = shapes.random_box(3000, seed=4)
    points = shapes.jitter(points, 0.3, seed=4)
    obj = cloud_object(bpy, "Box Cloud", points)
    assert bpy.ops.object.detect_sharp_features(scales=3) == {"FINISHED"}
    feature, kind, angle = _results(obj)
    core = detect(points.astype(np.float32).astype(np.float64), Parameters(scales=3))
    assert feature.sum() > 100
    assert np.array_equal(feature, core.is_feature)
    assert np.array_equal(kind, core.kind) and np.allclose(angle, core.angle)
    assert obj.data["sharp_features_summary"]["features"] == core.is_feature.sum()


def test_non_uniform_object_scale_is_honoured(blank):
    """The detector sees world positions: a cloud whose *world* shape is the
    grid cube, under a rotated, non-uniformly scaled object, gives exactly
    the cube's features (its local coordinates, squashed 3 : 1, would not)."""
    bpy = blank
    points, truth = shapes.cube(16)
    obj = cloud_object(bpy, "Stretched", points)
    obj.scale = (1.0, 3.0, 0.5)
    obj.rotation_euler = (0.3, 0.2, 0.1)
    obj.location = (5, -2, 1)
    local = _place_in_world(bpy, obj, points)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    feature, kind, _ = _results(obj)
    assert (feature == truth).all()
    assert (kind[shapes.cube_corners_mask(points)] == 2).all()
    squashed = detect(local).is_feature
    assert (squashed != truth).sum() > 50


def test_rerun_replaces_everything(blank, cube_cloud):
    bpy = blank
    points, _ = cube_cloud
    obj = cloud_object(bpy, "Cube Cloud", points)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    first = attribute(obj.data, "sharp_feature", bool).sum()
    assert bpy.ops.object.detect_sharp_features(method="GLOBAL", k=12, sigma=0.3) == {"FINISHED"}
    names = [a.name for a in obj.data.attributes]
    for name in ("sharp_feature", "sharp_kind", "sharp_angle"):
        assert names.count(name) == 1
    assert not any(n.startswith("sharp_") and "." in n for n in names)
    assert [g.name for g in obj.vertex_groups] == ["SharpFeatures"]
    summary = obj.data["sharp_features_summary"]
    assert summary["method"] == "global" and summary["k"] == 12
    feature = attribute(obj.data, "sharp_feature", bool)
    assert sorted(group_weights(obj, "SharpFeatures")) == np.flatnonzero(feature).tolist()
    assert first > 0


def _cube_edge_marks_expected(mesh):
    co = np.array([v.co for v in mesh.vertices])
    ev = np.array([e.vertices[:] for e in mesh.edges])
    mid = co[ev].mean(axis=1)
    on_cube_edge = (np.isclose(np.abs(mid), 1.0, atol=1e-5).sum(axis=1) >= 2)
    return on_cube_edge


@pytest.mark.parametrize("mode", ["SHARP", "CREASE", "SEAM", "FREESTYLE"])
def test_mark_edges_marks_the_twelve_cube_edges(blank, mode):
    bpy = blank
    obj = subdivided_cube(bpy, cuts=11)
    mesh = obj.data
    expected = _cube_edge_marks_expected(mesh)
    assert expected.sum() == 12 * 12
    assert bpy.ops.object.detect_sharp_features(mark_edges=mode) == {"FINISHED"}
    if mode == "SHARP":
        marks = attribute(mesh, "sharp_edge", bool)
    elif mode == "CREASE":
        marks = attribute(mesh, "crease_edge", np.float32) == 1.0
    elif mode == "SEAM":
        marks = np.array([e.use_seam for e in mesh.edges])
    else:
        if "use_freestyle_mark" in bpy.types.MeshEdge.bl_rna.properties:
            marks = np.array([e.use_freestyle_mark for e in mesh.edges])
        else:
            marks = attribute(mesh, "freestyle_edge", bool)
    assert (marks == expected).all(), (marks.sum(), expected.sum())
    assert mesh["sharp_features_summary"]["marked_edges"] == 144


def test_mark_edges_keeps_the_users_own_marks(blank):
    bpy = blank
    obj = subdivided_cube(bpy, cuts=11)
    mesh = obj.data
    attr = mesh.attributes.new("sharp_edge", "BOOLEAN", "EDGE")
    own = np.zeros(len(mesh.edges), dtype=bool)
    own[:3] = True
    attr.data.foreach_set("value", own)
    assert bpy.ops.object.detect_sharp_features(mark_edges="SHARP") == {"FINISHED"}
    marks = attribute(mesh, "sharp_edge", bool)
    assert marks[:3].all() and (marks | _cube_edge_marks_expected(mesh)).sum() == marks.sum()


def test_select_selects_exactly_the_features(blank, cube_cloud):
    bpy = blank
    points, truth = cube_cloud
    obj = cloud_object(bpy, "Cube Cloud", points)
    assert bpy.ops.object.detect_sharp_features(select=True) == {"FINISHED"}
    selected = np.array([v.select for v in obj.data.vertices])
    assert (selected == truth).all()


def test_edit_mode_edits_are_flushed_and_edit_mode_kept(blank, cube_cloud):
    """Unsaved Edit Mode edits are what the user sees, so they are detected;
    the results survive leaving Edit Mode, and so do the edits."""
    import bmesh
    bpy = blank
    points, _ = cube_cloud
    obj = cloud_object(bpy, "Cube Cloud", points)
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    bmesh.ops.delete(bm, geom=[v for v in bm.verts if v.co.x > 0.2], context="VERTS")
    bmesh.update_edit_mesh(obj.data)
    kept = points[points[:, 0] <= 0.2]
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    assert obj.mode == "EDIT"
    bpy.ops.object.mode_set(mode="OBJECT")
    assert len(obj.data.vertices) == len(kept)
    feature, _, _ = _results(obj)
    world = np.array([v.co for v in obj.data.vertices], dtype=np.float64)
    assert (feature == detect(world).is_feature).all()
    assert obj.data["sharp_features_summary"]["points"] == len(kept)


def test_point_cloud_object_gets_attributes(blank, cube_cloud):
    bpy = blank
    if not hasattr(bpy.types, "PointCloud"):
        pytest.skip("this Blender has no PointCloud object type")
    points, truth = cube_cloud
    obj = cloud_object(bpy, "Cube Cloud", points)
    if bpy.ops.object.convert.poll() and "POINTCLOUD" in {
            i.identifier for i in bpy.ops.object.convert.get_rna_type().properties["target"].enum_items}:
        bpy.ops.object.convert(target="POINTCLOUD")
    else:
        pytest.skip("this Blender can't convert a mesh to a point cloud")
    obj = bpy.context.active_object
    assert obj.type == "POINTCLOUD" and len(obj.data.points) == len(points)
    order = np.zeros(3 * len(points), dtype=np.float32)
    obj.data.attributes["position"].data.foreach_get("vector", order)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    feature = attribute(obj.data, "sharp_feature", bool)
    expected = detect(order.reshape(-1, 3).astype(np.float64)).is_feature
    assert (feature == expected).all() and feature.sum() == truth.sum()
    assert "sharp_kind" in obj.data.attributes and "sharp_angle" in obj.data.attributes


def test_ply_imported_with_blenders_importer_works(blank, tmp_path):
    bpy = blank
    from core.formats.points import write_points
    points, truth = shapes.cube(20)
    path = str(tmp_path / "cube.ply")
    write_points(path, points)
    assert bpy.ops.wm.ply_import(filepath=path) == {"FINISHED"}
    obj = bpy.context.active_object
    assert obj.type == "MESH" and len(obj.data.vertices) == len(points)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    world = np.array([obj.matrix_world @ v.co for v in obj.data.vertices])
    feature = attribute(obj.data, "sharp_feature", bool)
    assert (feature == detect(world).is_feature).all()
    assert feature.sum() == truth.sum()


def test_operator_and_command_line_give_the_same_flags_on_an_abc_part(blank, tmp_path):
    """ABC 0133 written as a plain binary PLY (x y z only), imported with
    Blender's own importer and detected with the defaults, against
    ``python -m core detect`` on the same file: the same flag on every point."""
    bpy = blank
    from core.formats.points import read_points, write_points
    points = read_points(shared_path("pcednet", "abc", "GT", "0133.ply"))
    path = str(tmp_path / "0133.ply")
    write_points(path, points)
    assert bpy.ops.wm.ply_import(filepath=path) == {"FINISHED"}
    obj = bpy.context.active_object
    assert len(obj.data.vertices) == len(points)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    feature = attribute(obj.data, "sharp_feature", bool)
    out = tmp_path / "flags.txt"
    proc = subprocess.run([sys.executable, "-m", "core", "detect", path, "--out", str(out),
                           "--quiet"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    cli = np.loadtxt(out, dtype=np.int64).astype(bool)
    assert feature.sum() > 1000
    assert np.array_equal(feature, cli), f"{int((feature != cli).sum())} points differ"


# ---- bad states: a clear report and CANCELLED, and nothing written

def _refused(bpy, match, **kwargs):
    """The operator ran and reported the one-line reason as an error."""
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.object.detect_sharp_features(**kwargs)


def _refused_by_poll(bpy, match, **kwargs):
    """poll() refused, with the reason as its message: the operator did not run."""
    assert not bpy.ops.object.detect_sharp_features.poll()
    with pytest.raises(RuntimeError, match=r"detect_sharp_features\.poll\(\) .*" + match):
        bpy.ops.object.detect_sharp_features(**kwargs)


def test_no_active_object_is_refused(blank, addon):
    bpy = blank
    _refused_by_poll(bpy, "No active object")
    # execute()'s own check, for calls that poll() does not guard.
    prepared, reason = addon.operators.detect.prepare(bpy.context, detector_props())
    assert prepared is None and reason.startswith("No active object")


def test_non_mesh_object_is_refused(blank, addon):
    bpy = blank
    cam = bpy.data.cameras.new("Cam")
    link_object(bpy, "Cam", cam)
    _refused_by_poll(bpy, "is a camera")
    prepared, reason = addon.operators.detect.prepare(bpy.context, detector_props())
    assert prepared is None and "'Cam' is a camera" in reason and "\n" not in reason


def test_empty_mesh_is_refused(blank):
    bpy = blank
    obj = link_object(bpy, "Empty Mesh", bpy.data.meshes.new("Empty Mesh"))
    _refused(bpy, "has no vertices")
    assert "sharp_feature" not in obj.data.attributes


def test_too_few_vertices_are_refused(blank):
    bpy = blank
    obj = cloud_object(bpy, "Few", np.random.default_rng(0).random((15, 3)))
    _refused(bpy, "needs at least 21")
    before = snapshot(obj)
    _refused(bpy, "needs at least 16", k=15)
    assert snapshot(obj) == before


def test_non_finite_coordinates_are_refused(blank, cube_cloud):
    bpy = blank
    points, _ = cube_cloud
    bad = points.copy()
    bad[5] = np.nan
    bad[9, 1] = np.inf
    obj = cloud_object(bpy, "Bad", bad)
    before = snapshot(obj)
    _refused(bpy, "2 vertices with non-finite")
    assert snapshot(obj) == before


def test_bad_parameters_are_refused(blank, cube_cloud):
    bpy = blank
    obj = cloud_object(bpy, "Cube Cloud", cube_cloud[0])
    before = snapshot(obj)
    _refused(bpy, "k_min", k=10, k_min=12)
    _refused(bpy, "lower k to at most 32", k=40, scales=3)
    assert snapshot(obj) == before


def test_linked_data_is_refused(blank, tmp_path, cube_cloud):
    bpy = blank
    cloud_object(bpy, "Linked Cloud", cube_cloud[0][:200])
    lib = str(tmp_path / "library.blend")
    bpy.ops.wm.save_as_mainfile(filepath=lib)
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(lib, link=True) as (src, dst):
        dst.objects = ["Linked Cloud"]
    obj = dst.objects[0]
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    _refused(bpy, "linked data")


def test_second_run_while_one_runs_is_refused(blank, addon, cube_cloud):
    bpy = blank
    obj = cloud_object(bpy, "Cube Cloud", cube_cloud[0])
    with run_in_progress("Other"):
        before = snapshot(obj)
        _refused_by_poll(bpy, "already running on 'Other'")
        assert snapshot(obj) == before
        # execute()'s own check, for calls that poll() does not guard.
        prepared, reason = addon.operators.detect.prepare(bpy.context, detector_props())
        assert prepared is None and "already running on 'Other'" in reason


def _broken(exc):
    def detect(*args, **kwargs):
        raise exc
    return detect


@pytest.mark.parametrize("exc, traced", [(RuntimeError("a bug in the detector"), True),
                                         (ValueError("the cloud is bad"), False)])
def test_a_failed_run_is_one_line_and_a_bugs_traceback_goes_to_the_console(
        blank, addon, cube_cloud, monkeypatch, capfd, exc, traced):
    """A bug: one line for the user, the traceback on stderr, as Blender's own
    add-ons do; a user error: its one line only. Either way nothing is written."""
    bpy = blank
    obj = cloud_object(bpy, "Cube Cloud", cube_cloud[0])
    before = snapshot(obj)
    detector = sys.modules[addon.__name__ + ".core.detect.detector"]
    monkeypatch.setattr(detector, "detect", _broken(exc))
    capfd.readouterr()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.object.detect_sharp_features()
    message = str(info.value).strip()
    assert "\n" not in message and "Traceback" not in message
    assert "Sharp Features on 'Cube Cloud': " in message and str(exc) in message
    assert snapshot(obj) == before
    err = capfd.readouterr().err
    if traced:
        assert "RuntimeError: a bug in the detector" in message and "system console" in message
        assert "Traceback (most recent call last)" in err and "in detect" in err
        assert "RuntimeError: a bug in the detector" in err
    else:
        assert "Traceback" not in err


def test_a_failed_write_is_one_line_writes_nothing_and_traces_on_the_console(
        blank, addon, cube_cloud, monkeypatch, capfd):
    bpy = blank
    obj = cloud_object(bpy, "Cube Cloud", cube_cloud[0])
    before = snapshot(obj)
    object_data = addon.operators.blender_data.object_data
    real = object_data.write_results

    def half_then_fail(*args, **kwargs):
        real(*args, **kwargs)  # everything written, then a failure: none of it may stay
        raise KeyError("a Blender API change")

    monkeypatch.setattr(object_data, "write_results", half_then_fail)
    capfd.readouterr()
    with pytest.raises(RuntimeError, match="could not write the results: KeyError") as info:
        bpy.ops.object.detect_sharp_features()
    assert "\n" not in str(info.value).strip()
    assert snapshot(obj) == before
    err = capfd.readouterr().err
    assert "Traceback (most recent call last)" in err and "half_then_fail" in err


def test_modifiers_are_ignored_and_the_original_mesh_used(blank):
    bpy = blank
    obj = subdivided_cube(bpy, cuts=7)
    n = len(obj.data.vertices)
    obj.modifiers.new("Subdivision", "SUBSURF")
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    assert len(attribute(obj.data, "sharp_feature", bool)) == n
    assert obj.data["sharp_features_summary"]["points"] == n


def test_scene_settings_are_saved_with_the_file(blank, tmp_path):
    bpy = blank
    settings = bpy.context.scene.sharp_features
    assert settings.k == Parameters().k and settings.method == "ADAPTIVE"
    settings.k, settings.method, settings.mark_edges = 14, "GLOBAL", "CREASE"
    path = str(tmp_path / "settings.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    settings = bpy.context.scene.sharp_features
    assert (settings.k, settings.method, settings.mark_edges) == (14, "GLOBAL", "CREASE")


def test_operator_defaults_are_the_core_defaults(blank):
    bpy = blank
    props = bpy.ops.object.detect_sharp_features.get_rna_type().properties
    d = Parameters()
    assert props["method"].default == "ADAPTIVE"
    assert props["k"].default == d.k and props["k_min"].default == d.k_min
    assert props["sigma"].default == pytest.approx(d.sigma)
    assert props["sigma_max"].default == pytest.approx(d.sigma_max)
    assert props["max_iterations"].default == d.max_iterations
    assert props["candidate_share"].default == pytest.approx(d.candidate_share)
    assert props["max_clusters"].default == d.max_clusters
    assert props["flatness_deg"].default == pytest.approx(d.flatness_deg)
    assert props["max_dihedral_deg"].default == pytest.approx(d.max_dihedral_deg)
    for field in dataclasses.fields(Parameters):
        if field.name != "method":
            assert props[field.name].default == pytest.approx(getattr(d, field.name)), field.name
    assert {i.identifier for i in props["mark_edges"].enum_items} == {
        "NONE", "SHARP", "CREASE", "SEAM", "FREESTYLE"}
    assert props["select"].default is False


def test_parameter_names_have_one_source(blank, addon):
    """The mixin's properties are the names the operator, the scene settings,
    parameters_from and the panel use; each a core field, every one passed on."""
    bpy = blank
    settings = addon.operators.detection_settings
    names = settings.PARAMETER_NAMES
    assert names == tuple(settings.DetectionProperties.__annotations__)
    assert settings.OPTION_NAMES == ("mark_edges", "select", "live_tuning")
    core = settings.Parameters
    # Every core parameter is one: the panel's Advanced sub-panel holds the
    # rest, so any run of the command line can be repeated in Blender.
    assert set(names) == {f.name for f in dataclasses.fields(core)}
    operator = bpy.ops.object.detect_sharp_features.get_rna_type().properties
    scene = bpy.context.scene.sharp_features.bl_rna.properties
    for name in names + settings.OPTION_NAMES:
        assert name in operator and name in scene, name
    # Adjust Last Operation lists them as the panel does: parameters, then options.
    assert tuple(operator.keys())[1:] == names + settings.OPTION_NAMES
    # Every parameter changed at once comes back through the properties,
    # exactly as typed: Blender keeps floats in single precision, and the
    # value read back is the decimal the user typed, which the command line
    # parses from the same text (so both paths run the same parameters).
    changed = {}
    for name in names:
        value = getattr(core(), name)
        changed[name] = "global" if isinstance(value, str) else (
            value + 1 if isinstance(value, int) else round(value * 1.1, 4))
    params = dataclasses.replace(core(), **changed)
    props = SimpleNamespace(**settings.property_values(params))
    assert props.method == "GLOBAL"
    assert settings.parameters_from(props) == params
    scene_settings = bpy.context.scene.sharp_features
    for name, value in settings.property_values(params).items():
        setattr(scene_settings, name, value)
    assert settings.parameters_from(scene_settings) == params
    assert settings.parameters_from(scene_settings).sigma == 0.11  # float32 holds 0.109999999


def test_parent_with_non_uniform_scale_is_honoured(blank):
    """The world matrix includes the parents': a child under a 1 x 3 x 0.5
    parent whose world shape is the grid cube gives the cube's features."""
    bpy = blank
    points, truth = shapes.cube(16)
    parent = link_object(bpy, "Parent", None, active=False)
    parent.scale = (1.0, 3.0, 0.5)
    parent.rotation_euler = (0.0, 0.4, 0.0)
    obj = cloud_object(bpy, "Child", points)
    obj.parent = parent
    _place_in_world(bpy, obj, points)
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    assert (_results(obj)[0] == truth).all()


def test_shape_keys_use_the_basis_shape(blank, cube_cloud):
    """Documented: the original mesh is read, and with shape keys that is the
    basis; a key that squashes the cloud flat does not change the result."""
    bpy = blank
    points, truth = cube_cloud
    obj = cloud_object(bpy, "Keyed", points)
    obj.shape_key_add(name="Basis")
    flat = obj.shape_key_add(name="Flat")
    for point in flat.data:
        point.co.z = 0.0
    flat.value = 1.0
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    assert (_results(obj)[0] == truth).all()


def test_several_selected_objects_are_run_in_turn(blank, cube_cloud):
    bpy = blank
    points, truth = cube_cloud
    first = cloud_object(bpy, "First", points)
    second = cloud_object(bpy, "Second", points + 5.0, active=False)
    second.select_set(True)
    camera = link_object(bpy, "Cam", bpy.data.cameras.new("Cam"), active=False)
    camera.select_set(True)  # not a mesh or point cloud: not a target, not an error
    few = cloud_object(bpy, "Few", points[:10], active=False)
    few.select_set(True)
    bpy.context.view_layer.objects.active = first
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    for obj in (first, second):
        assert (_results(obj)[0] == truth).all(), obj.name
    assert "sharp_feature" not in few.data.attributes  # skipped, with a warning


def test_only_unusable_objects_selected_is_refused(blank):
    bpy = blank
    empty = link_object(bpy, "Empty Mesh", bpy.data.meshes.new("Empty Mesh"))
    other = link_object(bpy, "Other", bpy.data.meshes.new("Other"), active=False)
    other.select_set(True)
    bpy.context.view_layer.objects.active = empty
    _refused(bpy, "'Empty Mesh' has no vertices")
