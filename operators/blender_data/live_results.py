"""Live tuning on an object's data: the stored answer over σ, and the
results re-derived from it without running the detector again.

A Detect run with Live Tuning keeps, beside its results (object_data.py):

- core's per-point arrays (``Tuning.attributes()``, core/detect/tuning.py)
  as POINT attributes of the Blender type of their dtype, under the names
  core gives them (the prefix ``sharp_tuning_``);
- core's arrays of other lengths (``Tuning.arrays()``: the flips) as
  ID-property arrays of the data, under their names (numpy hands them
  over as buffers, about 1 ms each way for 100k values);
- in the summary (``sharp_features_summary``): core's run-wide values
  (``Tuning.meta()``), the names of those attributes and arrays
  (``tuning_attributes``, ``tuning_arrays``) and the slider values the
  results now stand at (``live_sensitivity``, radians;
  ``live_min_sharpness``, degrees);
- on a mesh whose run marked edges, the record of its own marks
  (edge_marks.py).

All of it is Blender data, so it is saved with the file and restored by
undo. :func:`write_live` rewrites the results at other slider values: the
attributes, the ``SharpFeatures`` group, the summary's counts and the edge
marks; the display reads the attributes, so a tag redraws it. Main thread,
Object Mode only (Edit Mode's mesh would overwrite the writes on exit).
"""

from __future__ import annotations

import numpy as np

from ...core.detect.tuning import PREFIX, Tuning
from . import edge_marks
from .object_data import (
    ATTR_ANGLE,
    ATTR_FEATURE,
    ATTR_KIND,
    GROUP,
    SUMMARY,
    point_count,
    replace_point_attribute,
    world_positions,
)

#: The object's live controls, registered by operators/live_tuning.py:
#: ``Object.sharp_features.sensitivity`` and ``.min_sharpness``.
CONTROLS = "sharp_features"
#: Summary keys: the stored attributes' names, and the controls' values the
#: results stand at.
NAMES_KEY = "tuning_attributes"
ARRAYS_KEY = "tuning_arrays"
SENSITIVITY_KEY = "live_sensitivity"
MIN_SHARPNESS_KEY = "live_min_sharpness"
#: numpy dtype of a stored array -> Blender attribute type, and back.
BLENDER_TYPES = {np.dtype(np.int32): "INT", np.dtype(np.int8): "INT8",
                 np.dtype(np.float32): "FLOAT", np.dtype(np.bool_): "BOOLEAN"}
NUMPY_TYPES = {blender: dtype for dtype, blender in BLENDER_TYPES.items()}
#: An ID-property array's typecode -> numpy dtype (Blender stores float,
#: double, int and bool arrays).
ARRAY_TYPES = {"f": np.float32, "d": np.float64, "i": np.int32, "b": np.bool_}


def _summary(data) -> dict:
    value = data.get(SUMMARY)
    return value.to_dict() if hasattr(value, "to_dict") else dict(value or {})


def _stored_names(data) -> list[str]:
    """The tuning attributes' names: those the summary lists and any other
    of core's prefix (a summary can be lost while its attributes stay)."""
    listed = list(_summary(data).get(NAMES_KEY, ()))
    prefixed = [a.name for a in data.attributes if a.name.startswith(PREFIX)]
    return list(dict.fromkeys(listed + prefixed))


def _stored_arrays(data) -> list[str]:
    """The tuning arrays' names: those the summary lists and any other ID
    property of core's prefix."""
    listed = list(_summary(data).get(ARRAYS_KEY, ()))
    prefixed = [key for key in data.keys() if key.startswith(PREFIX)]
    return list(dict.fromkeys(listed + prefixed))


def _array(data, name: str) -> np.ndarray | None:
    """The ID-property array ``name`` of data as numpy, or None."""
    value = data.get(name)
    dtype = ARRAY_TYPES.get(getattr(value, "typecode", None))
    if dtype is None:
        return None
    return np.frombuffer(value, dtype=dtype).copy() if len(value) else np.zeros(0, dtype)


def store(data, tuning: Tuning) -> dict:
    """Write the tuning's arrays as POINT attributes of ``data`` (a Mesh or
    PointCloud, Object Mode; after :func:`forget`); returns the entries for
    its summary."""
    arrays = tuning.attributes()
    for name, values in arrays.items():
        values = np.ascontiguousarray(values)
        replace_point_attribute(data.attributes, name, BLENDER_TYPES[values.dtype], values)
    others = tuning.arrays()
    for name, values in others.items():
        data[name] = np.ascontiguousarray(values)
    meta = dict(tuning.meta())
    # The run's σ as the slider holds it (single precision).
    return {**meta, NAMES_KEY: list(arrays), ARRAYS_KEY: list(others),
            SENSITIVITY_KEY: float(np.float32(tuning.sigma)), MIN_SHARPNESS_KEY: 0.0}


def forget(data) -> bool:
    """Remove the tuning attributes and the record of the run's marks (the
    summary is the caller's). True if any was there."""
    found = False
    for name in _stored_names(data):
        attr = data.attributes.get(name)
        if attr is not None:
            data.attributes.remove(attr)
            found = True
    for name in _stored_arrays(data):
        if name in data:
            del data[name]
            found = True
    if hasattr(data, "edges"):
        found = edge_marks.forget_run_marks(data) or found
    return found


def is_stored(obj) -> bool:
    """True when obj's data holds a complete stored answer (cheap: no values read)."""
    data = obj.data
    summary = data.get(SUMMARY)
    if summary is None or NAMES_KEY not in summary:
        return False
    n = point_count(obj)
    for name in summary[NAMES_KEY]:
        attr = data.attributes.get(name)
        if attr is None or attr.domain != "POINT" or attr.data_type not in NUMPY_TYPES \
                or len(attr.data) != n:
            return False
    return ARRAYS_KEY in summary and all(
        getattr(data.get(name), "typecode", None) in ARRAY_TYPES for name in summary[ARRAYS_KEY])


def stored(obj) -> Tuning | None:
    """The stored answer of obj's data, or None where there is none (an old
    file, a run without Live Tuning, cleared) or it is incomplete."""
    if not is_stored(obj):
        return None
    data = obj.data
    summary = _summary(data)
    n = point_count(obj)
    arrays = {}
    for name in summary[NAMES_KEY]:
        attr = data.attributes[name]
        values = np.zeros(n, dtype=NUMPY_TYPES[attr.data_type])
        attr.data.foreach_get("value", values)
        arrays[name] = values
    others = {name: _array(data, name) for name in summary[ARRAYS_KEY]}
    try:
        return Tuning.from_stored(arrays, others, summary)
    except (KeyError, ValueError, TypeError):  # another version's, or damaged: run Detect again
        return None


def applied(obj) -> tuple[float, float] | None:
    """(sensitivity radians, min_sharpness degrees) the results stand at, or None."""
    summary = _summary(obj.data)
    if SENSITIVITY_KEY not in summary:
        return None
    return float(summary[SENSITIVITY_KEY]), float(summary.get(MIN_SHARPNESS_KEY, 0.0))


def set_controls(obj, sensitivity: float, min_sharpness: float) -> None:
    """The object's sliders at these values, without their update (which
    would re-derive what is already written)."""
    controls = getattr(obj, CONTROLS, None)
    if controls is not None:
        controls["sensitivity"] = float(sensitivity)
        controls["min_sharpness"] = float(min_sharpness)


def reset_controls(obj) -> None:
    """The object's sliders back to their defaults, without their update."""
    controls = getattr(obj, CONTROLS, None)
    if controls is not None:
        for name in ("sensitivity", "min_sharpness"):
            controls.property_unset(name)


def _set_point_attribute(data, name: str, data_type: str, values: np.ndarray) -> None:
    attr = data.attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != data_type \
            or len(attr.data) != len(values):
        if attr is not None:
            data.attributes.remove(attr)
        data.attributes.new(name, data_type, "POINT")
        attr = data.attributes[name]
    attr.data.foreach_set("value", values)


def _rewrite_group(obj, is_feature: np.ndarray, was_feature: np.ndarray | None) -> None:
    """The ``SharpFeatures`` group holds exactly ``is_feature``: only the
    vertices that changed are touched, so the group keeps its place."""
    group = obj.vertex_groups.get(GROUP)
    if group is None or was_feature is None:
        if group is not None:
            obj.vertex_groups.remove(group)
        group = obj.vertex_groups.new(name=GROUP)
        was_feature = np.zeros_like(is_feature)
    gone = np.flatnonzero(was_feature & ~is_feature).tolist()
    new = np.flatnonzero(is_feature & ~was_feature).tolist()
    if gone:
        group.remove(gone)
    if new:
        group.add(new, 1.0, "REPLACE")


def _current_features(data, n: int) -> np.ndarray | None:
    attr = data.attributes.get(ATTR_FEATURE)
    if attr is None or attr.domain != "POINT" or attr.data_type != "BOOLEAN" or len(attr.data) != n:
        return None
    values = np.zeros(n, dtype=bool)
    attr.data.foreach_get("value", values)
    return values


def write_live(obj, tuning: Tuning, sensitivity: float, min_sharpness: float) -> dict:
    """Rewrite obj's results at σ = ``sensitivity`` (radians), keeping only
    the features whose faces turn by ``min_sharpness`` degrees or more
    (folds always); returns the summary now stored.

    Everything is computed before the first write, so that a failure leaves
    the data as it was.
    """
    from ...core.detect.analysis import KIND_CORNER, KIND_EDGE  # needs scipy, as the run did
    data = obj.data
    n = point_count(obj)
    is_feature, kind, angle = tuning.live(sensitivity, min_sharpness)
    is_feature = np.ascontiguousarray(is_feature, dtype=bool)
    summary = _summary(data)
    mesh = obj.type == "MESH"
    mode = summary.get("mark_edges", "NONE")
    remark = mesh and mode != "NONE" and len(data.edges) > 0 and edge_marks.has_run_marks(data)
    follows = edge_marks.feature_edges(data, world_positions(obj), is_feature, kind) if remark else None
    was_feature = _current_features(data, n) if mesh else None

    _set_point_attribute(data, ATTR_FEATURE, "BOOLEAN", is_feature)
    _set_point_attribute(data, ATTR_KIND, "INT8", np.ascontiguousarray(kind, dtype=np.int8))
    _set_point_attribute(data, ATTR_ANGLE, "FLOAT", np.ascontiguousarray(angle, dtype=np.float32))
    if mesh:
        _rewrite_group(obj, is_feature, was_feature)
    if follows is not None:
        summary["marked_edges"] = edge_marks.remark_feature_edges(data, follows, mode)
    summary.update({"features": int(is_feature.sum()), "edges": int((kind == KIND_EDGE).sum()),
                    "corners": int((kind == KIND_CORNER).sum()),
                    SENSITIVITY_KEY: float(sensitivity), MIN_SHARPNESS_KEY: float(min_sharpness)})
    data[SUMMARY] = summary
    data.update_tag()
    obj.update_tag()
    return summary
