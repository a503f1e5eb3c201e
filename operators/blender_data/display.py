"""The viewport display of the results: a Geometry Nodes modifier.

It draws the points as small spheres (point-cloud points, which Solid,
Material Preview and Cycles all draw), features in a colour by kind: edges
orange, corners blue, the rest grey. On a vertex-only cloud every point is
drawn; on a mesh with faces only the features are, over the surface.
Removing it removes its node group and materials too when nothing else uses
them, so no orphan data is left behind.
"""

from __future__ import annotations

import bpy

from .object_data import ATTR_FEATURE, ATTR_KIND, summary_of

MODIFIER = "SharpFeatures Display"
NODE_GROUP = "SharpFeatures Display"
#: (material name, kind value, base colour): viewport and render alike.
MATERIALS = (
    ("SharpFeatures Flat", 0, (0.55, 0.55, 0.58, 1.0)),
    ("SharpFeatures Edge", 1, (1.0, 0.32, 0.02, 1.0)),
    ("SharpFeatures Corner", 2, (0.05, 0.28, 1.0, 1.0)),
)
#: Point radius in units of the cloud's sample spacing; features drawn larger.
RADIUS_IN_SPACINGS = 0.4
FEATURE_SCALE = 1.5


def material(name: str, colour, roughness: float = 0.45) -> bpy.types.Material:
    """The material ``name`` (made if missing) in ``colour``, for Solid mode and renders."""
    mat = bpy.data.materials.get(name)
    if mat is None:
        mat = bpy.data.materials.new(name)
    mat.diffuse_color = colour  # Solid mode's "Material" colour
    if mat.node_tree is None and hasattr(mat, "use_nodes"):
        mat.use_nodes = True
    bsdf = next((n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED"), None)
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = colour
        bsdf.inputs["Roughness"].default_value = roughness
    return mat


def _operands(node):
    """Compare's A and B for its data type: Blender 4.2-5.0 keep one pair per
    type (A_INT, B_INT, ...) with the others disabled; 5.1+ keeps one pair."""
    a, b = [s for s in node.inputs if s.enabled][:2]
    return a, b


def _build_group() -> bpy.types.NodeTree:
    ng = bpy.data.node_groups.new(NODE_GROUP, "GeometryNodeTree")
    iface = ng.interface
    iface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    radius = iface.new_socket("Radius", in_out="INPUT", socket_type="NodeSocketFloat")
    radius.default_value, radius.min_value = 0.01, 0.0
    iface.new_socket("Show All Points", in_out="INPUT", socket_type="NodeSocketBool")
    iface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = ng.nodes, ng.links

    def node(kind, x, y, **settings):
        n = nodes.new(kind)
        n.location = (x, y)
        for key, value in settings.items():
            setattr(n, key, value)
        return n

    gin = node("NodeGroupInput", -1200, 0)
    gout = node("NodeGroupOutput", 1200, 0)
    split = node("GeometryNodeSeparateComponents", -950, 150)
    links.new(gin.outputs["Geometry"], split.inputs["Geometry"])
    feature = node("GeometryNodeInputNamedAttribute", -950, -200, data_type="BOOLEAN")
    feature.inputs["Name"].default_value = ATTR_FEATURE
    shown = node("FunctionNodeBooleanMath", -700, -200, operation="OR")
    links.new(gin.outputs["Show All Points"], shown.inputs[0])
    links.new(feature.outputs["Attribute"], shown.inputs[1])
    hidden = node("FunctionNodeBooleanMath", -700, -380, operation="NOT")
    links.new(shown.outputs[0], hidden.inputs[0])

    # Mesh vertices become points; a point cloud's own points are kept.
    to_points = node("GeometryNodeMeshToPoints", -450, 250, mode="VERTICES")
    links.new(split.outputs["Mesh"], to_points.inputs["Mesh"])
    links.new(shown.outputs[0], to_points.inputs["Selection"])
    cull = node("GeometryNodeDeleteGeometry", -450, 0, domain="POINT")
    links.new(split.outputs["Point Cloud"], cull.inputs["Geometry"])
    links.new(hidden.outputs[0], cull.inputs["Selection"])
    points = node("GeometryNodeJoinGeometry", -200, 150)
    links.new(cull.outputs["Geometry"], points.inputs["Geometry"])
    links.new(to_points.outputs["Points"], points.inputs["Geometry"])

    base = node("GeometryNodeSetPointRadius", 0, 150)
    links.new(points.outputs["Geometry"], base.inputs["Points"])
    links.new(gin.outputs["Radius"], base.inputs["Radius"])
    bigger = node("ShaderNodeMath", 0, -100, operation="MULTIPLY")
    links.new(gin.outputs["Radius"], bigger.inputs[0])
    bigger.inputs[1].default_value = FEATURE_SCALE
    feature_radius = node("GeometryNodeSetPointRadius", 200, 150)
    links.new(base.outputs["Points"], feature_radius.inputs["Points"])
    links.new(feature.outputs["Attribute"], feature_radius.inputs["Selection"])
    links.new(bigger.outputs[0], feature_radius.inputs["Radius"])

    # Set Material ignores its selection on point clouds, and joining point
    # clouds keeps one material, so the points are split by kind, each part
    # painted whole and kept apart as an instance of its own.
    kind = node("GeometryNodeInputNamedAttribute", 200, -250, data_type="INT")
    kind.inputs["Name"].default_value = ATTR_KIND
    painted = node("GeometryNodeGeometryToInstance", 900, 150)
    for i, (name, value, colour) in enumerate(MATERIALS):
        is_kind = node("FunctionNodeCompare", 400, -250 - 200 * i, data_type="INT",
                       operation="EQUAL")
        a, b = _operands(is_kind)
        links.new(kind.outputs["Attribute"], a)
        b.default_value = value
        part = node("GeometryNodeSeparateGeometry", 600, 150 - 200 * i, domain="POINT")
        links.new(feature_radius.outputs["Points"], part.inputs["Geometry"])
        links.new(is_kind.outputs["Result"], part.inputs["Selection"])
        paint = node("GeometryNodeSetMaterial", 750, 150 - 200 * i)
        paint.inputs["Material"].default_value = material(name, colour)
        links.new(part.outputs["Selection"], paint.inputs["Geometry"])
        links.new(paint.outputs["Geometry"], painted.inputs["Geometry"])
    last = painted.outputs["Instances"]

    out = node("GeometryNodeJoinGeometry", 1000, 0)
    links.new(last, out.inputs["Geometry"])
    links.new(split.outputs["Mesh"], out.inputs["Geometry"])
    links.new(out.outputs["Geometry"], gout.inputs["Geometry"])
    return ng


def _socket_id(ng, name: str) -> str:
    return next(item.identifier for item in ng.interface.items_tree
                if getattr(item, "in_out", None) == "INPUT" and item.name == name)


def _set_input(mod, identifier: str, value) -> None:
    """A modifier input: RNA properties from Blender 5.2 (``mod.properties.
    inputs``), ID properties on the modifier before."""
    inputs = getattr(getattr(mod, "properties", None), "inputs", None)
    if inputs is not None:
        getattr(inputs, identifier).value = value
    else:
        mod[identifier] = value


def has_display(obj) -> bool:
    return obj is not None and obj.modifiers.get(MODIFIER) is not None


def update_display(obj) -> None:
    """Size the points to the last run's spacing (no-op without the display)."""
    mod = obj.modifiers.get(MODIFIER)
    if mod is None or mod.node_group is None:
        return
    summary = summary_of(obj) or {}
    spacing = float(summary.get("spacing", 0.0)) or 0.01 * max(obj.dimensions) or 0.01
    _set_input(mod, _socket_id(mod.node_group, "Radius"), RADIUS_IN_SPACINGS * spacing)
    faces = obj.type == "MESH" and len(obj.data.polygons) > 0
    _set_input(mod, _socket_id(mod.node_group, "Show All Points"), not faces)
    obj.update_tag()  # the 5.2+ RNA inputs tag nothing themselves


def add_display(obj) -> bpy.types.Modifier:
    mod = obj.modifiers.get(MODIFIER)
    if mod is None:
        mod = obj.modifiers.new(MODIFIER, "NODES")
    ng = bpy.data.node_groups.get(NODE_GROUP)
    if ng is None or ng.library is not None:
        ng = _build_group()
    mod.node_group = ng
    update_display(obj)
    return mod


def remove_display(obj) -> bool:
    """Remove the modifier, and its node group and materials once unused."""
    mod = obj.modifiers.get(MODIFIER)
    if mod is None:
        return False
    ng = mod.node_group
    obj.modifiers.remove(mod)
    if ng is not None and ng.users == 0:
        bpy.data.node_groups.remove(ng)
    for name, _, _ in MATERIALS:
        mat = bpy.data.materials.get(name)
        if mat is not None and mat.users == 0:
            bpy.data.materials.remove(mat)
    obj.update_tag()
    return True
