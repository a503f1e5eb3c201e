"""Writing feature lines into Blender data: a Curve object or a mesh of loose edges.

Main thread only. The object is named ``<source>_feature_lines``; a rerun
removes the previous object of that name (and its data, when nothing else
uses it) first, so no ``.001`` is ever left. The lines' vertices are world
positions (the detector saw world positions), so the object sits at the
identity transform, in the source's place in the world.
"""

from __future__ import annotations

import bpy
import numpy as np

from .display import material

SUFFIX = "_feature_lines"
#: The lines' summary, a custom property of the new object's data.
SUMMARY = "sharp_feature_lines"
#: On the mesh output: the vertices where lines meet (BOOLEAN, POINT).
ATTR_CORNER = "sharp_corner"
MATERIAL = "SharpFeatures Ink"
INK = (0.02, 0.02, 0.025, 1.0)


def lines_name(source_name: str) -> str:
    return source_name + SUFFIX


def remove_lines_object(name: str) -> bool:
    """Remove the object ``name`` and its data (when unused elsewhere). True if one was there."""
    obj = bpy.data.objects.get(name)
    if obj is None:
        return False
    data = obj.data
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        if isinstance(data, bpy.types.Curve):
            bpy.data.curves.remove(data)
        elif isinstance(data, bpy.types.Mesh):
            bpy.data.meshes.remove(data)
    return True


def _free_data_name(collection, name: str) -> None:
    """An unused data block holding ``name`` (left by undo, say) would push ours to .001."""
    old = collection.get(name)
    if old is not None and old.users == 0:
        collection.remove(old)


def ink_material() -> bpy.types.Material:
    """A dark, matte material: the lines as ink in renders and Solid mode."""
    return material(MATERIAL, INK, roughness=0.9)


def _curve_data(name: str, lines, bevel_depth: float) -> bpy.types.Curve:
    _free_data_name(bpy.data.curves, name)
    curve = bpy.data.curves.new(name, "CURVE")
    curve.dimensions = "3D"
    for line in lines:
        closed = len(line) > 3 and np.array_equal(line[0], line[-1])
        pts = line[:-1] if closed else line
        spline = curve.splines.new("POLY")
        spline.points.add(len(pts) - 1)
        co = np.ones((len(pts), 4), dtype=np.float32)   # x y z w
        co[:, :3] = pts
        spline.points.foreach_set("co", co.ravel())
        spline.use_cyclic_u = bool(closed)
    if bevel_depth > 0:
        curve.bevel_depth = bevel_depth
        curve.bevel_resolution = 2
        curve.use_fill_caps = True
        curve.materials.append(ink_material())
    return curve


def _mesh_data(name: str, vertices: np.ndarray, lines, corners: np.ndarray) -> bpy.types.Mesh:
    _free_data_name(bpy.data.meshes, name)
    mesh = bpy.data.meshes.new(name)
    edges = np.concatenate([np.stack([l[:-1], l[1:]], axis=1) for l in lines]).astype(np.int32)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", np.asarray(vertices, dtype=np.float32).ravel())
    mesh.edges.add(len(edges))
    mesh.edges.foreach_set("vertices", edges.ravel())
    mesh.update()
    corner = np.zeros(len(vertices), dtype=bool)
    corner[corners] = True
    attr = mesh.attributes.new(ATTR_CORNER, "BOOLEAN", "POINT")
    attr.data.foreach_set("value", corner)
    return mesh


def write_lines_object(context, source, lines, output: str, bevel_depth: float,
                       summary: dict) -> bpy.types.Object:
    """Make ``<source>_feature_lines`` from a core FeatureLines, replacing any old one.

    output: "CURVE" (one POLY spline per line, cyclic when closed; a bevel
    of ``bevel_depth`` world units and the ink material when > 0) or "MESH"
    (loose edges, with the ``sharp_corner`` point attribute). The object is
    linked to the source's first collection (else the scene's).
    """
    name = lines_name(source.name)
    remove_lines_object(name)
    if output == "MESH":
        data = _mesh_data(name, lines.vertices, lines.lines, lines.corners)
    else:
        data = _curve_data(name, lines.polylines(), bevel_depth)
    data[SUMMARY] = summary
    obj = bpy.data.objects.new(name, data)
    collections = [c for c in source.users_collection if c.library is None]
    (collections[0] if collections else context.scene.collection).objects.link(obj)
    obj.matrix_world.identity()
    return obj
