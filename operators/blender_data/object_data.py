"""Reading an object's points and writing the results onto its data.

Main thread only (bpy data is never touched from the worker). The results:

- point attributes ``sharp_feature`` (BOOLEAN), ``sharp_kind`` (INT8: 0 none,
  1 edge, 2 corner) and ``sharp_angle`` (FLOAT, dihedral angle in degrees,
  180 where no feature, 0 on a fold);
- on meshes, the vertex group ``SharpFeatures`` (weight 1.0 on the features);
- the run's summary as the data's custom property ``sharp_features_summary``;
- with Live Tuning, the stored answer over σ that the object's sliders
  re-derive the results from (live_results.py).

A rerun removes the old ones first, so nothing stale or ``.001`` is left.
"""

from __future__ import annotations

import bpy
import numpy as np

ATTR_FEATURE = "sharp_feature"
ATTR_KIND = "sharp_kind"
ATTR_ANGLE = "sharp_angle"
GROUP = "SharpFeatures"
SUMMARY = "sharp_features_summary"


def supported_types() -> set[str]:
    types = {"MESH"}
    if hasattr(bpy.types, "PointCloud"):
        types.add("POINTCLOUD")
    return types


def point_count(obj) -> int:
    data = obj.data
    if obj.type == "MESH":
        return len(data.vertices)
    return len(data.points)


def is_editable(id_data) -> bool:
    if id_data.library is not None:
        return False
    return bool(getattr(id_data, "is_editable", True))


def type_refusal(obj):
    """The one-line reason obj (None: no active object) is no mesh or point
    cloud, or None. Cheap: for poll()."""
    if obj is None:
        return "No active object: select a mesh or point cloud first"
    if obj.type not in supported_types():
        kinds = " or ".join(sorted(t.lower().replace("pointcloud", "point cloud")
                                   for t in supported_types()))
        return f"'{obj.name}' is a {obj.type.lower()}; Sharp Features works on a {kinds}"
    return None


def refusal(obj, k: int):
    """The one-line reason this object can't be processed, or None. In Edit
    Mode it flushes the unsaved edits first."""
    reason = type_refusal(obj)
    if reason:
        return reason
    if not is_editable(obj) or not is_editable(obj.data):
        return f"'{obj.name}' has linked data that can't be edited (make it local first)"
    if obj.mode == "EDIT":
        obj.update_from_editmode()  # flush the unsaved edits: detect what the user sees
    n = point_count(obj)
    if n == 0:
        return f"'{obj.name}' has no vertices"
    if n < k + 1:
        return f"'{obj.name}' has {n} vertices; k = {k} needs at least {k + 1}"
    return None


def local_positions(obj) -> np.ndarray:
    """(N, 3) float64 positions in object space, from the original data."""
    data = obj.data
    n = point_count(obj)
    flat = np.empty(3 * n, dtype=np.float32)
    if obj.type == "MESH":
        data.vertices.foreach_get("co", flat)
    else:
        data.attributes["position"].data.foreach_get("vector", flat)
    return flat.reshape(n, 3).astype(np.float64)


def world_positions(obj, local: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) float64 positions through the object's world matrix (so a
    non-uniform object scale is honoured); from ``local`` when given."""
    local = local_positions(obj) if local is None else local
    m = np.array(obj.matrix_world, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite input is refused after
        return local @ m[:3, :3].T + m[:3, 3]


def fingerprint(obj, local: np.ndarray | None = None) -> tuple:
    """Changes when the points change (count or positions); from ``local``
    (the object's local positions) when given."""
    local = local_positions(obj) if local is None else local
    return len(local), hash(local.tobytes())


def non_finite_refusal(obj, points: np.ndarray):
    bad = int((~np.isfinite(points).all(axis=1)).sum())
    if bad:
        return f"'{obj.name}' has {bad} vertices with non-finite coordinates"
    return None


def replace_point_attribute(attributes, name: str, data_type: str, values,
                            field: str = "value") -> None:
    """A new POINT attribute ``name`` of ``data_type`` holding ``values``, in
    place of any old one of that name."""
    old = attributes.get(name)
    if old is not None:
        attributes.remove(old)
    attr = attributes.new(name, data_type, "POINT")
    attr.data.foreach_set(field, values)


def _write_group(obj, is_feature: np.ndarray) -> None:
    old = obj.vertex_groups.get(GROUP)
    if old is not None:
        obj.vertex_groups.remove(old)
    group = obj.vertex_groups.new(name=GROUP)
    members = np.flatnonzero(is_feature).tolist()
    if members:
        group.add(members, 1.0, "REPLACE")


def _select(obj, is_feature: np.ndarray) -> None:
    mesh = obj.data
    mesh.vertices.foreach_set("select", is_feature)
    if len(mesh.edges):
        ev = np.empty(2 * len(mesh.edges), dtype=np.int32)
        mesh.edges.foreach_get("vertices", ev)
        ev = ev.reshape(-1, 2)
        mesh.edges.foreach_set("select", is_feature[ev[:, 0]] & is_feature[ev[:, 1]])
    if len(mesh.polygons):
        mesh.polygons.foreach_set("select", np.zeros(len(mesh.polygons), dtype=bool))


class ObjectMode:
    """Leaves Edit Mode around a write: edit-mode data would overwrite the
    mesh on exit and drop what was written."""

    def __init__(self, context, obj):
        self.context, self.obj, self.was_edit = context, obj, obj.mode == "EDIT"

    def __enter__(self):
        if self.was_edit:
            with self.context.temp_override(active_object=self.obj, object=self.obj):
                bpy.ops.object.mode_set(mode="OBJECT")
        return self

    def __exit__(self, *exc):
        if self.was_edit:
            with self.context.temp_override(active_object=self.obj, object=self.obj):
                bpy.ops.object.mode_set(mode="EDIT")
        return False


def write_results(context, obj, result, spacing: float, select: bool, mark_edges: str,
                  points: np.ndarray, parameters: dict) -> dict:
    """Write a DetectionResult onto obj's data (see the module docstring).

    Returns the summary stored on the data. ``points`` are the world
    positions the run saw; ``mark_edges`` is one of the operator's items.
    With ``result.tuning`` (a run with Live Tuning) the stored answer goes
    with them and the object's sliders are set to the run's σ.
    """
    from . import live_results
    from .edge_marks import mark_feature_edges

    is_feature = np.ascontiguousarray(result.is_feature, dtype=bool)
    kind = np.ascontiguousarray(result.kind, dtype=np.int32)
    angle = np.ascontiguousarray(result.angle, dtype=np.float32)
    with ObjectMode(context, obj):
        data = obj.data
        replace_point_attribute(data.attributes, ATTR_FEATURE, "BOOLEAN", is_feature, "value")
        replace_point_attribute(data.attributes, ATTR_KIND, "INT8", kind, "value")
        replace_point_attribute(data.attributes, ATTR_ANGLE, "FLOAT", angle, "value")
        tuning = result.tuning
        # Any older run's stored answer and record of marks go first.
        live_results.forget(data)
        live = live_results.store(data, tuning) if tuning is not None else {}
        marked = 0
        if obj.type == "MESH":
            _write_group(obj, is_feature)
            if select:
                _select(obj, is_feature)
            if mark_edges != "NONE":
                marked = mark_feature_edges(data, points, is_feature, result.kind, mark_edges,
                                            record=tuning is not None)
        counts = result.counts
        summary = {**counts, "seconds": round(float(result.seconds), 3),
                   "spacing": float(spacing), "marked_edges": int(marked),
                   "mark_edges": mark_edges, **parameters, **live}
        data[SUMMARY] = summary
        if tuning is not None:
            live_results.set_controls(obj, tuning.sigma, 0.0)
        data.update_tag()
    obj.update_tag()
    return summary


def clear_results(obj) -> bool:
    """Remove the attributes, the group, the summary and the stored answer of
    live tuning (the sliders go back to their defaults). True if any was there."""
    from . import live_results
    data = obj.data
    found = live_results.forget(data)
    live_results.reset_controls(obj)
    for name in (ATTR_FEATURE, ATTR_KIND, ATTR_ANGLE):
        attr = data.attributes.get(name)
        if attr is not None:
            data.attributes.remove(attr)
            found = True
    if obj.type == "MESH":
        group = obj.vertex_groups.get(GROUP)
        if group is not None:
            obj.vertex_groups.remove(group)
            found = True
    if SUMMARY in data:
        del data[SUMMARY]
        found = True
    data.update_tag()
    obj.update_tag()
    return found


def summary_of(obj):
    """The last run's summary on obj's data, as a dict, or None."""
    if obj is None or obj.data is None or obj.type not in supported_types():
        return None
    value = obj.data.get(SUMMARY)
    return value.to_dict() if hasattr(value, "to_dict") else value
