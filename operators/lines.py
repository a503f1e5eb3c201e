"""``bpy.ops.object.sharp_features_to_curves``: feature lines of the active object.

It uses the object's detection results (the ``sharp_feature`` and
``sharp_kind`` attributes and the summary that Detect writes, as the
live-tuning sliders last re-derived them), or runs the
detector first when there are none (or with Detect Again), writing those
results too. The lines become ``<object>_feature_lines``: a Curve object
with one poly spline per line, or a mesh of loose edges (Output: Mesh
Edges) that Line Art draws with "Loose Edges". A rerun replaces it.

poll() makes the cheap checks (the active object's type, no run in
progress) and gives the reason; execute() makes them again with the rest,
for calls that poll() does not guard.

Interactive (INVOKE with a window) the work runs in a worker thread with
progress in the status bar and Esc to cancel, as for Detect; headless (EXEC,
or INVOKE under ``--background``) it runs synchronously. Everything is
written on the main thread, in one go; a run that fails, is cancelled or
finds no lines writes nothing.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import detect
from .blender_data import line_objects, object_data
from .failures import Failure, poll_allows
from .job import DetectionJob
from .line_settings import LINE_PROPERTY_NAMES, LineProperties, line_parameters_from
from .modal import ModalOperator, ModalRun, running_refusal
from .runtime import CoreUnavailable, load_detector, load_lines
from .scene_settings import copy_unset


class LinesInput:
    """What a run needs besides the detection's Prepared: the line
    parameters and options, the stored results (None: detect first) and
    whether a detection here keeps live tuning (the scene's Live Tuning)."""

    def __init__(self, line_params, output, bevel, stored, tuning=False):
        self.line_params = line_params
        self.output = output
        self.bevel = bevel
        self.stored = stored  # (is_feature, kind, spacing) or None
        self.tuning = tuning


def _stored_results(obj):
    """(is_feature, kind, spacing) from the object's data, or None."""
    data = obj.data
    summary = object_data.summary_of(obj)
    n = object_data.point_count(obj)
    attrs = data.attributes
    if summary is None or object_data.ATTR_FEATURE not in attrs or object_data.ATTR_KIND not in attrs:
        return None
    feature, kind = attrs[object_data.ATTR_FEATURE], attrs[object_data.ATTR_KIND]
    if len(feature.data) != n or len(kind.data) != n or feature.domain != "POINT":
        return None
    is_feature = np.zeros(n, dtype=bool)
    feature.data.foreach_get("value", is_feature)
    kinds = np.zeros(n, dtype=np.int32)
    kind.data.foreach_get("value", kinds)
    return is_feature, kinds, float(summary.get("spacing", 0.0)) or None


def lines_object_refusal(obj):
    """The one-line reason when obj is a feature-lines object itself, or None."""
    if obj is not None and obj.data is not None and line_objects.SUMMARY in obj.data:
        return f"'{obj.name}' holds feature lines already: select the cloud it came from"
    return None


def prepare_lines(context, props):
    """((Prepared, LinesInput), None) or (None, one-line reason) for the active object."""
    try:
        load_lines()
        line_params = line_parameters_from(props).validated()
    except (CoreUnavailable, ValueError) as exc:
        return None, str(exc)
    reason = lines_object_refusal(context.active_object)
    if reason:
        return None, reason
    obj = context.active_object
    # Detection's own checks (scipy, a run in progress, the object, its points),
    # with the panel's detection parameters.
    prepared, reason = detect.prepare(context, context.scene.sharp_features)
    if prepared is None:
        return None, reason
    prepared.options = {**prepared.options, "select": False, "mark_edges": "NONE"}
    stored = None if props.redetect else _stored_results(obj)
    return (prepared, LinesInput(line_params, props.output, float(props.bevel), stored,
                                 prepared.options["live_tuning"])), None


def run_lines(points, work, progress=None, cancel=None):
    """The worker's job (no bpy): detect when needed, then chain the lines.

    work: (detection Parameters, LinesInput, threads). Returns
    (DetectionResult or None when the stored results were used, spacing,
    FeatureLines).
    """
    params, lines_input, workers = work
    detect_fn, _, typical_spacing = load_detector()
    feature_lines, _ = load_lines()
    result = None
    if lines_input.stored is None:
        result = detect_fn(points, params, cancel=cancel, workers=workers,
                           progress=(lambda f: progress(0.9 * f)) if progress else None,
                           tuning=lines_input.tuning)
        is_feature, kind, spacing = result.is_feature, result.kind, None
    else:
        is_feature, kind, spacing = lines_input.stored
    spacing = spacing or typical_spacing(points, workers=workers)
    lines = feature_lines(points, is_feature, kind, lines_input.line_params, spacing=spacing,
                          cancel=cancel,
                          progress=(lambda f: progress(0.9 + 0.1 * f)) if progress else None)
    return result, spacing, lines


def finish_lines(context, prepared, lines_input, job_result, report) -> set:
    """Write a finished run (main thread): detection results if it detected,
    then the lines object. Returns the operator's status."""
    result, spacing, lines = job_result
    if not lines.lines:
        # Bad input for lines: say so and write nothing, not even the detection.
        features = int(result.is_feature.sum()) if result is not None \
            else int(lines_input.stored[0].sum())
        report({"ERROR"}, f"Sharp Features: no feature lines on '{prepared.obj_name}' "
                          f"({features} feature points); nothing made. Try Detect with a "
                          f"higher sensitivity σ or a smaller k")
        return {"CANCELLED"}
    if result is not None:
        status = detect.finish(context, prepared, result, spacing, report)
        if status != {"FINISHED"}:
            return status
    # detect.finish has checked the object when it wrote the detection.
    source = bpy.data.objects.get(prepared.obj_name) if result is not None \
        else detect.unchanged_target(prepared, report)
    if source is None:
        return {"CANCELLED"}
    lengths = lines.lengths()
    summary = {"lines": len(lines.lines), "closed": int(lines.closed.sum()),
               "length": float(lengths.sum()), "corners": int(len(lines.corners)),
               "spacing": float(lines.spacing), "seconds": round(float(lines.seconds), 3),
               "source": source.name, "output": lines_input.output}
    try:
        obj = line_objects.write_lines_object(context, source, lines, lines_input.output,
                                              lines_input.bevel * lines.spacing, summary)
    except Exception as exc:  # never half an object
        line_objects.remove_lines_object(line_objects.lines_name(source.name))
        Failure(exc).report(report, "Sharp Features could not make the lines")
        return {"CANCELLED"}
    report({"INFO"}, f"Feature lines of '{source.name}': {summary['lines']} lines "
                     f"({summary['closed']} closed), total length {summary['length']:.4g}, "
                     f"{summary['corners']} corners -> '{obj.name}'")
    return {"FINISHED"}


def modal_run(prepared, lines_input, report) -> ModalRun:
    """The interactive path: a ModalRun (not started) whose worker runs
    :func:`run_lines` and whose end calls :func:`finish_lines`."""
    _, cancelled, _ = load_detector()
    job = DetectionJob(prepared.points, (prepared.params, lines_input, prepared.workers),
                       run_lines, cancelled,
                       label="Feature lines")
    return ModalRun(prepared, report, job,
                    lambda context, job_result: finish_lines(context, prepared, lines_input,
                                                             job_result, report))


class OBJECT_OT_sharp_features_to_curves(ModalOperator, LineProperties, bpy.types.Operator):
    """Chain the active object's sharp feature points into lines: a Curve
    object (or a mesh of loose edges for Line Art), detecting first if needed"""

    bl_idname = "object.sharp_features_to_curves"
    bl_label = "Feature Lines"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return poll_allows(cls, running_refusal() or object_data.type_refusal(obj)
                           or lines_object_refusal(obj))

    def execute(self, context):
        ready, reason = prepare_lines(context, self)
        if ready is None:
            self.report({"ERROR"}, reason)
            return {"CANCELLED"}
        prepared, lines_input = ready
        try:
            job_result = run_lines(prepared.points,
                                   (prepared.params, lines_input, prepared.workers))
        except Exception as exc:  # one line for the user, a bug's traceback to the console
            Failure(exc).report(self.report, "Sharp Features")
            return {"CANCELLED"}
        return finish_lines(context, prepared, lines_input, job_result, self.report)

    def invoke(self, context, event):
        settings = getattr(getattr(context.scene, "sharp_features", None), "lines", None)
        if settings is not None:
            copy_unset(settings, self, LINE_PROPERTY_NAMES)
        if bpy.app.background or context.window is None:
            return self.execute(context)
        ready, reason = prepare_lines(context, self)
        if ready is None:
            self.report({"ERROR"}, reason)
            return {"CANCELLED"}
        return self.start_modal(context, modal_run(*ready, self.report))


classes = (OBJECT_OT_sharp_features_to_curves,)
