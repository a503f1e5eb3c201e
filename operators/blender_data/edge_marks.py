"""Edge marks along the detected features, in the attributes the running
Blender uses.

``sharp_edge`` (BOOLEAN) and ``crease_edge`` (FLOAT) are generic edge
attributes in every supported Blender (4.2+). Seams go through
``MeshEdge.use_seam``, which each version maps to its own storage. Freestyle
marks are ``MeshEdge.use_freestyle_mark`` in 4.2 and the ``freestyle_edge``
attribute from 5.0. Marks are added: edges already marked by the user stay
marked, as with Blender's own Mark Sharp.
"""

from __future__ import annotations

import bpy
import numpy as np

from ...core.detect.feature_edges import edges_along_features


def _edge_vertices(mesh) -> np.ndarray:
    ev = np.empty(2 * len(mesh.edges), dtype=np.int32)
    mesh.edges.foreach_get("vertices", ev)
    return ev.reshape(-1, 2)


def _edge_attribute(mesh, name: str, data_type: str):
    attr = mesh.attributes.get(name)
    if attr is not None and (attr.domain != "EDGE" or attr.data_type != data_type):
        mesh.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = mesh.attributes.new(name, data_type, "EDGE")
    return attr


def _add_bool(mesh, name: str, marks: np.ndarray) -> None:
    attr = _edge_attribute(mesh, name, "BOOLEAN")
    old = np.zeros(len(marks), dtype=bool)
    attr.data.foreach_get("value", old)
    attr.data.foreach_set("value", old | marks)


def _add_edge_property(mesh, prop: str, marks: np.ndarray) -> None:
    old = np.zeros(len(marks), dtype=bool)
    mesh.edges.foreach_get(prop, old)
    mesh.edges.foreach_set(prop, old | marks)


def mark_feature_edges(mesh, points: np.ndarray, is_feature: np.ndarray, kind: np.ndarray,
                       mode: str) -> int:
    """Mark the edges that follow a feature; returns how many follow one.

    mesh: a bpy Mesh (Object Mode); points: (N, 3) positions of its vertices
    (world space, as the detector saw them); mode: SHARP, CREASE, SEAM or
    FREESTYLE.
    """
    if len(mesh.edges) == 0:
        return 0
    marks = edges_along_features(points, _edge_vertices(mesh), is_feature, kind)
    if mode == "SHARP":
        _add_bool(mesh, "sharp_edge", marks)
    elif mode == "CREASE":
        attr = _edge_attribute(mesh, "crease_edge", "FLOAT")
        old = np.zeros(len(marks), dtype=np.float32)
        attr.data.foreach_get("value", old)
        attr.data.foreach_set("value", np.where(marks, np.float32(1.0), old))
    elif mode == "SEAM":
        _add_edge_property(mesh, "use_seam", marks)
    elif mode == "FREESTYLE":
        if "use_freestyle_mark" in bpy.types.MeshEdge.bl_rna.properties:
            _add_edge_property(mesh, "use_freestyle_mark", marks)
        else:
            _add_bool(mesh, "freestyle_edge", marks)
    else:
        raise ValueError(f"unknown edge mark {mode!r}")
    return int(marks.sum())
