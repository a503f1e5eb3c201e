"""The README's main job: the add-on, headless, on a built-in CAD-like part.

1. Builds the extension zip with Blender's own extension CLI and installs it
   into a temporary BLENDER_USER_RESOURCES, as a user's Blender would
   (tools/blender_harness.py; the folder is removed at exit).
2. Makes a part in Blender from primitives and booleans (a block with a
   through hole, a slot and a boss), and samples its surface into a
   vertex-only point cloud (Geometry Nodes, Poisson disk).
3. Runs ``bpy.ops.object.detect_sharp_features()`` on the cloud, turns the
   display on, saves ``build/demo_part.blend`` and renders
   ``build/demo_part.png`` with Cycles on the CPU.
4. Runs ``bpy.ops.object.sharp_features_to_curves()`` on the cloud: the
   feature lines as a Curve object with a bevel and a dark material, and
   renders them as ink over the part (all points grey) into
   ``build/demo_lines.png``.

Run with the repo's venv: ``.venv/bin/python tools/demo.py [--out DIR]``
(``make demo``; DIR defaults to ``build/``).
"""

import argparse
import contextlib
import os
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BUILD = os.path.join(REPO, "build")
sys.path.insert(0, REPO)

from tools.blender_harness import HarnessError, install_from_source, use_temporary_resources  # noqa: E402

# The installed extension, removed at exit (after Blender's own exit handlers).
RESOURCES = use_temporary_resources("sharp-features-demo-")

import bpy  # noqa: E402  (after BLENDER_USER_RESOURCES, which bpy reads on import)

#: The lines' bevel depth, in sample spacings: thin ink strokes over the points.
LINE_BEVEL = 0.8


def _apply_boolean(target, cutter, operation: str) -> None:
    mod = target.modifiers.new(f"{operation} {cutter.name}", "BOOLEAN")
    mod.operation, mod.object, mod.solver = operation, cutter, "EXACT"
    with bpy.context.temp_override(object=target, active_object=target):
        bpy.ops.object.modifier_apply(modifier=mod.name)
    bpy.data.objects.remove(cutter)


def make_part():
    """A machined block: 4 x 3 x 1.2, a through hole, a slot and a round boss."""
    bpy.ops.mesh.primitive_cube_add(size=1.0)
    part = bpy.context.active_object
    part.name = "Part"
    part.scale = (4.0, 3.0, 1.2)
    bpy.ops.object.transform_apply(scale=True)
    bpy.ops.mesh.primitive_cylinder_add(vertices=96, radius=0.55, depth=2.0, location=(-1.1, 0.3, 0))
    _apply_boolean(part, bpy.context.active_object, "DIFFERENCE")
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(1.35, 0, 0.6))
    slot = bpy.context.active_object
    slot.scale = (0.6, 3.4, 0.7)
    _apply_boolean(part, slot, "DIFFERENCE")
    bpy.ops.mesh.primitive_cylinder_add(vertices=96, radius=0.45, depth=0.9, location=(0.1, -0.4, 0.8))
    _apply_boolean(part, bpy.context.active_object, "UNION")
    return part


def sample_cloud(part, spacing: float = 0.035):
    """A vertex-only mesh of Poisson-disk samples of the part's surface."""
    group = bpy.data.node_groups.new("Sample Surface", "GeometryNodeTree")
    group.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    group.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gin, gout = group.nodes.new("NodeGroupInput"), group.nodes.new("NodeGroupOutput")
    scatter = group.nodes.new("GeometryNodeDistributePointsOnFaces")
    scatter.distribute_method = "POISSON"
    scatter.inputs["Distance Min"].default_value = spacing
    scatter.inputs["Density Max"].default_value = 4.0 / spacing ** 2
    scatter.inputs["Seed"].default_value = 7
    to_vertices = group.nodes.new("GeometryNodePointsToVertices")
    group.links.new(gin.outputs["Geometry"], scatter.inputs["Mesh"])
    group.links.new(scatter.outputs["Points"], to_vertices.inputs["Points"])
    group.links.new(to_vertices.outputs["Mesh"], gout.inputs["Geometry"])
    mod = part.modifiers.new("Sample", "NODES")
    mod.node_group = group
    with bpy.context.temp_override(object=part, active_object=part):
        bpy.ops.object.modifier_apply(modifier=mod.name)
    bpy.data.node_groups.remove(group)
    part.name = part.data.name = "Part Scan"
    return part


def stage(scene) -> None:
    """Camera, sun, a light grey world and Cycles on the CPU, kept fast."""
    cam_data = bpy.data.cameras.new("Camera")
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (6.2, -7.4, 5.6)
    direction = -cam.location.normalized()
    cam.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
    cam_data.lens = 55
    scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.5
    sun.rotation_euler = (0.7, 0.15, 0.6)
    scene.collection.objects.link(sun)
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.color = (0.8, 0.8, 0.82)
    if world.node_tree is not None:
        bg = world.node_tree.nodes.get("Background")
        if bg is not None:
            bg.inputs["Color"].default_value = (0.8, 0.8, 0.82, 1.0)
            bg.inputs["Strength"].default_value = 0.6
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 24
    scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y = 720, 450
    scene.render.resolution_percentage = 100


def render(scene, path: str) -> float:
    """Render the scene's camera to ``path``; returns the seconds taken."""
    scene.render.filepath = path
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - t0


@contextlib.contextmanager
def neutral_points():
    """All points drawn grey for a while, so the ink lines stand out alone."""
    flat = bpy.data.materials["SharpFeatures Flat"]
    grey = tuple(flat.diffuse_color)
    saved = []
    for name in ("SharpFeatures Edge", "SharpFeatures Corner"):
        mat = bpy.data.materials[name]
        bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
        saved.append((mat, tuple(mat.diffuse_color), tuple(bsdf.inputs["Base Color"].default_value)))
        mat.diffuse_color = grey
        bsdf.inputs["Base Color"].default_value = grey
    try:
        yield
    finally:
        for mat, diffuse, base in saved:
            mat.diffuse_color = diffuse
            next(n for n in mat.node_tree.nodes
                 if n.type == "BSDF_PRINCIPLED").inputs["Base Color"].default_value = base


def install() -> bool:
    """Install this repo's extension into RESOURCES; False, after saying
    why on stderr, when it could not be built or installed."""
    try:
        install_from_source(RESOURCES)
    except (FileNotFoundError, HarnessError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return False
    return True


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=BUILD,
                        help="folder for demo_part.blend, demo_part.png and demo_lines.png")
    out = parser.parse_args().out
    os.makedirs(out, exist_ok=True)
    if not install():
        return 2
    bpy.ops.wm.read_homefile(use_empty=True)
    part = sample_cloud(make_part())
    bpy.context.view_layer.objects.active = part
    t0 = time.perf_counter()
    result = bpy.ops.object.detect_sharp_features()
    seconds = time.perf_counter() - t0
    if result != {"FINISHED"}:
        print("error: detection did not finish", file=sys.stderr)
        return 1
    bpy.ops.object.sharp_features_display()
    summary = dict(part.data["sharp_features_summary"])
    blend = os.path.join(out, "demo_part.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    png = os.path.join(out, "demo_part.png")
    scene = bpy.context.scene
    stage(scene)
    render_seconds = render(scene, png)
    print(f"part: {summary['points']} points, {summary['features']} features "
          f"({summary['edges']} edge, {summary['corners']} corner); "
          f"operator {seconds:.2f} s; render {render_seconds:.1f} s")

    t0 = time.perf_counter()
    result = bpy.ops.object.sharp_features_to_curves(output="CURVE", bevel=LINE_BEVEL)
    seconds = time.perf_counter() - t0
    if result != {"FINISHED"}:
        print("error: the feature lines did not finish", file=sys.stderr)
        return 1
    lines = bpy.data.objects[part.name + "_feature_lines"]
    info = dict(lines.data["sharp_feature_lines"])
    lines_png = os.path.join(out, "demo_lines.png")
    with neutral_points():
        render_seconds = render(scene, lines_png)
    bpy.ops.wm.save_mainfile()
    print(f"lines: {info['lines']} lines ({info['closed']} closed), total length "
          f"{info['length']:.2f}, {info['corners']} corners; operator {seconds:.2f} s; "
          f"render {render_seconds:.1f} s")
    print(f"wrote {blend}")
    print(f"wrote {png}")
    print(f"wrote {lines_png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
