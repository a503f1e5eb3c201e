"""``bpy.ops.object.detect_sharp_features``: the detector on the active object,
then on the other selected meshes and point clouds, in turn.

poll() makes the cheap checks (a target of a supported type, no run in
progress) and gives the reason; execute() makes them again with the rest
(linked data, too few points, bad values), for calls that poll() does not
guard, and reports the one-line reason.

Interactive (INVOKE with a window): the positions are copied on the main
thread, ``core.detect`` runs in a worker thread, and a modal timer polls it,
showing progress in the status bar; Esc or right-click cancels. Headless
(EXEC, or INVOKE under ``--background`` where timers never fire) it runs
synchronously. Either way the results are written on the main thread, in
one go, as one undo step; a run that fails or is cancelled writes nothing.
"""

from __future__ import annotations

import bpy

from .blender_data import object_data
from .blender_data.display import update_display
from .detection_settings import (
    BASIC_PARAMETERS,
    OPTION_NAMES,
    PARAMETER_NAMES,
    DetectionOptions,
    DetectionProperties,
    parameters_from,
)
from .failures import Failure, poll_allows
from .job import DetectionJob
from .modal import BatchRun, ModalOperator, ModalRun, running_refusal
from .preferences import run_threads
from .runtime import CoreUnavailable, load_detector
from .scene_settings import copy_unset


def _detect_with_spacing(detect, typical_spacing, workers, tuning):
    def run(points, params, progress=None, cancel=None):
        result = detect(points, params, progress=progress, cancel=cancel, workers=workers,
                        tuning=tuning)
        return result, typical_spacing(points, workers=workers)
    return run


class Prepared:
    """A run's input, read and checked on the main thread: the world
    positions, the fingerprint of the local ones they came from, and the
    threads to run on (the preference, read here since the worker may not
    touch bpy)."""

    def __init__(self, obj, points, params, options, fingerprint):
        self.obj_name = obj.name
        self.points = points
        self.params = params
        self.options = options
        self.fingerprint = fingerprint
        self.workers = run_threads()


def targets(context) -> list:
    """The objects a run works on: the active one, then the other selected
    meshes and point clouds, each once, in selection order."""
    active = context.active_object
    out = [active] if active is not None else []
    for obj in getattr(context, "selected_objects", None) or ():
        if obj is not active and obj.type in object_data.supported_types():
            out.append(obj)
    return out


def target_refusal(context):
    """The one-line reason there is nothing to run on (no target is a mesh or
    point cloud), or None. Cheap: for poll()."""
    if any(obj.type in object_data.supported_types() for obj in targets(context)):
        return None
    return object_data.type_refusal(context.active_object)


def prepare_all(context, props):
    """([Prepared], [skip reasons], None) for the targets that can run, or
    ([], [], the one-line reason) when none can (the active object's)."""
    objects = targets(context) or [None]
    ready, reasons = [], []
    for obj in objects:
        prepared, reason = prepare(context, props, obj)
        if prepared is not None:
            ready.append(prepared)
        else:
            reasons.append(reason)
    if not ready:
        return [], [], reasons[0]
    return ready, reasons, None


def prepare(context, props, obj=...):
    """(Prepared, None) or (None, one-line reason) for obj (default: the
    active object)."""
    try:
        load_detector()
    except CoreUnavailable as exc:
        return None, str(exc)
    reason = running_refusal()
    if reason:
        return None, reason
    try:
        params = parameters_from(props).validated()
    except ValueError as exc:
        return None, str(exc)
    if obj is ...:
        obj = context.active_object
    reason = object_data.refusal(obj, params.k)
    if reason:
        return None, reason
    local = object_data.local_positions(obj)
    points = object_data.world_positions(obj, local)
    reason = object_data.non_finite_refusal(obj, points)
    if reason:
        return None, reason
    options = {name: getattr(props, name) for name in OPTION_NAMES}
    return Prepared(obj, points, params, options, object_data.fingerprint(obj, local)), None


def unchanged_target(prepared: Prepared, report):
    """The run's object if it still exists with the points the run saw, else
    None (after saying why): a finished run writes to nothing else."""
    obj = bpy.data.objects.get(prepared.obj_name)
    if obj is None:
        report({"WARNING"}, f"'{prepared.obj_name}' was removed during the run; nothing written")
        return None
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    if object_data.fingerprint(obj) != prepared.fingerprint:
        report({"WARNING"}, f"'{obj.name}' changed during the run; nothing written (run again)")
        return None
    return obj


def finish(context, prepared: Prepared, result, spacing: float, report) -> set:
    """Write a finished run's results (main thread). Returns the operator's status."""
    obj = unchanged_target(prepared, report)
    if obj is None:
        return {"CANCELLED"}
    p = prepared.params
    parameters = {"method": p.method, "k": p.k, "sigma": p.sigma}
    try:
        summary = object_data.write_results(context, obj, result, spacing,
                                            prepared.options["select"],
                                            prepared.options["mark_edges"], prepared.points,
                                            parameters)
        update_display(obj)
    except Exception as exc:  # never half the results
        object_data.clear_results(obj)
        Failure(exc).report(report, "Sharp Features could not write the results")
        return {"CANCELLED"}
    text = (f"Sharp Features on '{obj.name}': {summary['features']} of {summary['points']} "
            f"points ({summary['edges']} edge, {summary['corners']} corner), "
            f"{summary['seconds']:.2f} s")
    if prepared.options["mark_edges"] != "NONE":
        text += f", {summary['marked_edges']} edges marked {prepared.options['mark_edges'].lower()}"
    report({"INFO"}, text)
    return {"FINISHED"}


def detection_run(prepared: Prepared, report) -> ModalRun:
    """The interactive path for one object: a ModalRun (not started) whose
    worker runs the detector and whose end calls :func:`finish`."""
    detect, cancelled, typical_spacing = load_detector()
    job = DetectionJob(prepared.points, prepared.params,
                       _detect_with_spacing(detect, typical_spacing, prepared.workers,
                                            prepared.options["live_tuning"]), cancelled)
    return ModalRun(prepared, report, job,
                    lambda context, job_result: finish(context, prepared, *job_result, report))


# Blender orders the properties from the last base to the first: the
# parameters, then the options, as the panel draws them.
class OBJECT_OT_detect_sharp_features(ModalOperator, DetectionOptions, DetectionProperties,
                                      bpy.types.Operator):
    """Find the sharp edges and corners of the active object from its vertex
    positions alone (no faces or normals needed)"""

    bl_idname = "object.detect_sharp_features"
    bl_label = "Detect Sharp Features"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_allows(cls, running_refusal() or target_refusal(context))

    def draw(self, context):
        # The redo panel: the panel's basic parameters and the options; the
        # Advanced values stay as the sidebar set them.
        col = self.layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        for name in BASIC_PARAMETERS + OPTION_NAMES:
            col.prop(self, name)

    def _start_batch(self, context):
        ready, skipped, reason = prepare_all(context, self)
        if reason:
            self.report({"ERROR"}, reason)
        for why in skipped:
            self.report({"WARNING"}, f"Skipped: {why}")
        return ready

    def execute(self, context):
        ready = self._start_batch(context)
        if not ready:
            return {"CANCELLED"}
        detect, cancelled, typical_spacing = load_detector()
        written = 0
        for prepared in ready:
            try:
                result = detect(prepared.points, prepared.params, workers=prepared.workers,
                                tuning=prepared.options["live_tuning"])
                spacing = typical_spacing(prepared.points, workers=prepared.workers)
            except Exception as exc:  # one line for the user, a bug's traceback to the console
                Failure(exc).report(self.report, f"Sharp Features on '{prepared.obj_name}'")
                continue
            written += finish(context, prepared, result, spacing, self.report) == {"FINISHED"}
        return {"FINISHED"} if written else {"CANCELLED"}

    def invoke(self, context, event):
        settings = getattr(context.scene, "sharp_features", None)
        if settings is not None:
            # From the panel, menu or F3: the scene's remembered values, except
            # what the caller set explicitly.
            copy_unset(settings, self, PARAMETER_NAMES + OPTION_NAMES)
        if bpy.app.background or context.window is None:
            return self.execute(context)
        ready = self._start_batch(context)
        if not ready:
            return {"CANCELLED"}
        return self.start_modal(context, BatchRun(ready, self.report, detection_run))


classes = (OBJECT_OT_detect_sharp_features,)
