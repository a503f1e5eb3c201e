"""Edge marks along the detected features, in the attributes the running
Blender uses.

``sharp_edge`` (BOOLEAN) and ``crease_edge`` (FLOAT) are generic edge
attributes in every supported Blender (4.2+). Seams go through
``MeshEdge.use_seam``, which each version maps to its own storage. Freestyle
marks are ``MeshEdge.use_freestyle_mark`` in 4.2 and the ``freestyle_edge``
attribute from 5.0. Marks are added: edges already marked by the user stay
marked, as with Blender's own Mark Sharp.

A run that stores live tuning also records which edges it marked that were
not marked before (:data:`RUN_MARKS`), and for creases the value each edge
had before (:data:`CREASE_BEFORE`): a slider then replaces those marks, and
only those, by the edges that follow the live features
(:func:`remark_feature_edges`), so the user's own marks stay as they were.
"""

from __future__ import annotations

import bpy
import numpy as np

#: EDGE BOOLEAN: the edges the run (or the last live change) marked that
#: were not marked before it.
RUN_MARKS = "sharp_run_marks"
#: EDGE FLOAT, Crease only: each edge's crease before the run marked it.
CREASE_BEFORE = "sharp_crease_before_run"
MODES = ("SHARP", "CREASE", "SEAM", "FREESTYLE")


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


def _freestyle_property() -> bool:
    """True where Freestyle marks are ``MeshEdge.use_freestyle_mark`` (4.2),
    False where they are the ``freestyle_edge`` attribute (5.0+)."""
    return "use_freestyle_mark" in bpy.types.MeshEdge.bl_rna.properties


def _read_marks(mesh, mode: str) -> np.ndarray:
    """(E,) the edges' marks of ``mode``: float32 creases for CREASE, else bool."""
    count = len(mesh.edges)
    if mode == "CREASE":
        values = np.zeros(count, dtype=np.float32)
        attr = mesh.attributes.get("crease_edge")
        if attr is not None and attr.domain == "EDGE" and attr.data_type == "FLOAT":
            attr.data.foreach_get("value", values)
        return values
    values = np.zeros(count, dtype=bool)
    if mode == "SEAM" or (mode == "FREESTYLE" and _freestyle_property()):
        mesh.edges.foreach_get("use_seam" if mode == "SEAM" else "use_freestyle_mark", values)
        return values
    name = "sharp_edge" if mode == "SHARP" else "freestyle_edge"
    attr = mesh.attributes.get(name)
    if attr is not None and attr.domain == "EDGE" and attr.data_type == "BOOLEAN":
        attr.data.foreach_get("value", values)
    return values


def _write_marks(mesh, mode: str, values: np.ndarray) -> None:
    """Set the edges' marks of ``mode`` to ``values`` (as :func:`_read_marks` gives)."""
    if mode == "CREASE":
        _edge_attribute(mesh, "crease_edge", "FLOAT").data.foreach_set("value", values)
    elif mode == "SEAM" or (mode == "FREESTYLE" and _freestyle_property()):
        mesh.edges.foreach_set("use_seam" if mode == "SEAM" else "use_freestyle_mark", values)
    else:
        name = "sharp_edge" if mode == "SHARP" else "freestyle_edge"
        _edge_attribute(mesh, name, "BOOLEAN").data.foreach_set("value", values)


def _marked(before: np.ndarray, follows: np.ndarray, mode: str) -> np.ndarray:
    """The marks with the edges that follow a feature added to ``before``."""
    if mode == "CREASE":
        return np.where(follows, np.float32(1.0), before)
    return before | follows


def _record(mesh, before: np.ndarray, follows: np.ndarray, mode: str) -> None:
    """Keep which edges this marking turned on (and, for creases, every
    edge's value before it), for :func:`remark_feature_edges`."""
    own = follows & ((before < 1.0) if mode == "CREASE" else ~before)
    _edge_attribute(mesh, RUN_MARKS, "BOOLEAN").data.foreach_set("value", own)
    if mode == "CREASE":
        _edge_attribute(mesh, CREASE_BEFORE, "FLOAT").data.foreach_set("value", before)


def forget_run_marks(mesh) -> bool:
    """Remove the record of the run's own marks (the marks stay). True if one was there."""
    found = False
    for name in (RUN_MARKS, CREASE_BEFORE):
        attr = mesh.attributes.get(name)
        if attr is not None:
            mesh.attributes.remove(attr)
            found = True
    return found


def has_run_marks(mesh) -> bool:
    attr = mesh.attributes.get(RUN_MARKS)
    return attr is not None and attr.domain == "EDGE" and attr.data_type == "BOOLEAN"


def feature_edges(mesh, points: np.ndarray, is_feature: np.ndarray, kind: np.ndarray) -> np.ndarray:
    """(E,) bool: the mesh's edges that follow a feature (core/detect/feature_edges.py).

    points: (N, 3) positions of its vertices (world space, as the detector
    saw them); is_feature, kind: (N,) as in the detection result.
    """
    # Here, not at the top: core's module needs scipy, and the add-on loads
    # (and explains) without it; the record's helpers do not need it.
    from ...core.detect.feature_edges import edges_along_features
    return edges_along_features(points, _edge_vertices(mesh), is_feature, kind)


def mark_feature_edges(mesh, points: np.ndarray, is_feature: np.ndarray, kind: np.ndarray,
                       mode: str, record: bool = False) -> int:
    """Mark the edges that follow a feature; returns how many follow one.

    mesh: a bpy Mesh (Object Mode); points, is_feature, kind: as for
    :func:`feature_edges`; mode: SHARP, CREASE, SEAM or FREESTYLE. Every
    mark there was before stays. ``record``: keep which edges this run
    marked, for live tuning; otherwise an older record is removed.
    """
    if mode not in MODES:
        raise ValueError(f"unknown edge mark {mode!r}")
    forget_run_marks(mesh)
    if len(mesh.edges) == 0:
        return 0
    follows = feature_edges(mesh, points, is_feature, kind)
    before = _read_marks(mesh, mode)
    _write_marks(mesh, mode, _marked(before, follows, mode))
    if record:
        _record(mesh, before, follows, mode)
    return int(follows.sum())


def remark_feature_edges(mesh, follows: np.ndarray, mode: str) -> int:
    """Replace the marks that the run (or the last live change) made by
    ``follows`` ((E,) bool, from :func:`feature_edges`); returns how many
    edges follow a feature. Marks the user made stay: those that were there
    before the run, and any made since on other edges. Needs the run's
    record (:func:`has_run_marks`)."""
    own = np.zeros(len(mesh.edges), dtype=bool)
    mesh.attributes[RUN_MARKS].data.foreach_get("value", own)
    current = _read_marks(mesh, mode)
    if mode == "CREASE":
        stored = np.zeros(len(mesh.edges), dtype=np.float32)
        attr = mesh.attributes.get(CREASE_BEFORE)
        if attr is not None:
            attr.data.foreach_get("value", stored)
        before = np.where(own, stored, current)
    else:
        before = current & ~own
    _write_marks(mesh, mode, _marked(before, follows, mode))
    _record(mesh, before, follows, mode)
    return int(follows.sum())
