"""``bpy.ops.object.detect_sharp_features``: the detector on the active object.

Interactive (INVOKE with a window): the positions are copied on the main
thread, ``core.detect`` runs in a worker thread, and a modal timer polls it,
showing progress in the status bar; Esc or right-click cancels. Headless
(EXEC, or INVOKE under ``--background`` where timers never fire) it runs
synchronously. Either way the results are written on the main thread, in
one go, as one undo step; a run that fails or is cancelled writes nothing.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty

from . import object_data
from .display import update_display
from .job import DetectionJob, JobRegistry
from .runtime import CoreUnavailable, load_detector
from .settings import MARK_EDGE_ITEMS, DetectionProperties, copy_parameters, parameters_from

#: Seconds between the modal timer's polls of the worker.
POLL_SECONDS = 0.1


class Session:
    """The add-on's runtime state between register() and unregister():
    the runs in progress. Not saved anywhere."""
    jobs = None


def jobs() -> JobRegistry:
    if Session.jobs is None:
        Session.jobs = JobRegistry()
    return Session.jobs


def _detect_with_spacing(detect, typical_spacing):
    def run(points, params, progress=None, cancel=None):
        result = detect(points, params, progress=progress, cancel=cancel)
        return result, typical_spacing(points)
    return run


def _tag_redraw(context) -> None:
    wm = context.window_manager
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type in {"VIEW_3D", "PROPERTIES"}:
                area.tag_redraw()


class Prepared:
    """A run's input, read and checked on the main thread: the world
    positions, and the fingerprint of the local ones they came from."""

    def __init__(self, obj, points, params, options, fingerprint):
        self.obj_name = obj.name
        self.points = points
        self.params = params
        self.options = options
        self.fingerprint = fingerprint


def targets(context) -> list:
    """The objects a run works on: the active one, then the other selected
    meshes and point clouds, each once, in selection order."""
    active = context.active_object
    out = [active] if active is not None else []
    for obj in getattr(context, "selected_objects", None) or ():
        if obj is not active and obj.type in object_data.supported_types():
            out.append(obj)
    return out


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
    running = jobs().running()
    if running is not None:
        return None, (f"Sharp Features is already running on '{running[0]}': wait for it "
                      f"to finish or press Esc to cancel it")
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
    options = {"select": bool(props.select), "mark_edges": props.mark_edges}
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
    except Exception as exc:  # never half the results, never a traceback
        object_data.clear_results(obj)
        report({"ERROR"}, f"Sharp Features could not write the results: {exc}")
        return {"CANCELLED"}
    text = (f"Sharp Features on '{obj.name}': {summary['features']} of {summary['points']} "
            f"points ({summary['edges']} edge, {summary['corners']} corner), "
            f"{summary['seconds']:.2f} s")
    if prepared.options["mark_edges"] != "NONE":
        text += f", {summary['marked_edges']} edges marked {prepared.options['mark_edges'].lower()}"
    report({"INFO"}, text)
    return {"FINISHED"}


class ModalRun:
    """The interactive path's state machine, apart from the operator so that
    it can be driven (and tested) with plain event objects.

    start() launches the worker; handle(context, event) answers each event:
    {'PASS_THROUGH'} while running (the UI stays live), {'FINISHED'} after
    writing, {'CANCELLED'} on Esc / right-click, failure or external stop.
    """

    def __init__(self, prepared: Prepared, report, job=None, done=None):
        """job: the worker to run (default: detection on prepared); done:
        done(context, job.result) -> status, on the main thread when the job
        has a result (default: :func:`finish`)."""
        self.prepared = prepared
        self.report = report
        if job is None:
            detect, cancelled, typical_spacing = load_detector()
            job = DetectionJob(prepared.points, prepared.params,
                               _detect_with_spacing(detect, typical_spacing), cancelled)
        self.job = job
        self._done = done if done is not None else self._finish_detection
        self.timer = None

    def _finish_detection(self, context, job_result) -> set:
        result, spacing = job_result
        return finish(context, self.prepared, result, spacing, self.report)

    def start(self, context) -> None:
        jobs().add(self.prepared.obj_name, self.job)
        self.job.start()
        wm = context.window_manager
        if context.window is not None:
            self.timer = wm.event_timer_add(POLL_SECONDS, window=context.window)
        wm.progress_begin(0, 100)
        self._show(context)

    def _show(self, context) -> None:
        context.window_manager.progress_update(int(100 * self.job.fraction))
        if context.workspace is not None:
            context.workspace.status_text_set(self.job.status_text())
        _tag_redraw(context)

    def _end(self, context) -> None:
        wm = context.window_manager
        if self.timer is not None:
            wm.event_timer_remove(self.timer)
            self.timer = None
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        jobs().remove(self.prepared.obj_name)
        _tag_redraw(context)

    def cancel(self, context) -> set:
        stopped = self.job.cancel(wait=0.5)
        self._end(context)
        note = "" if stopped else " (the worker is finishing its last block)"
        self.report({"INFO"}, f"Sharp Features cancelled; '{self.prepared.obj_name}' is unchanged{note}")
        return {"CANCELLED"}

    def handle(self, context, event) -> set:
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value in {"PRESS", "NOTHING", "ANY"}:
            return self.cancel(context)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        job = self.job
        if jobs().get(self.prepared.obj_name) is not job:  # stopped from outside
            job.cancel(wait=0.5)
            self._end(context)
            return {"CANCELLED"}
        if bpy.data.objects.get(self.prepared.obj_name) is None:
            # The object was deleted: its run has nothing left to write to.
            job.cancel(wait=0.5)
            self._end(context)
            self.report({"WARNING"}, f"'{self.prepared.obj_name}' was removed during the run; "
                                     f"nothing written")
            return {"CANCELLED"}
        if not job.done:
            self._show(context)
            return {"PASS_THROUGH"}
        self._end(context)
        if job.cancelled:
            return {"CANCELLED"}
        if job.error:
            self.report({"ERROR"}, f"Sharp Features: {job.error}")
            return {"CANCELLED"}
        return self._done(context, job.result)


class BatchRun:
    """The selected objects in turn, one ModalRun after the other, in one
    modal operator run and so one undo step. Same interface as ModalRun."""

    def __init__(self, ready: list, report):
        self.queue = list(ready)
        self.report = report
        self.written = 0
        self.current = ModalRun(self.queue.pop(0), report)

    @property
    def job(self):
        return self.current.job

    def start(self, context) -> None:
        self.current.start(context)

    def handle(self, context, event) -> set:
        status = self.current.handle(context, event)
        if status == {"PASS_THROUGH"}:
            return status
        if status == {"FINISHED"}:
            self.written += 1
            if self.queue:
                self.current = ModalRun(self.queue.pop(0), self.report)
                self.current.start(context)
                return {"PASS_THROUGH"}
        # Objects already written stay written, and the undo step covers them.
        return {"FINISHED"} if self.written else status

    def cancel(self, context) -> set:
        return self.current.cancel(context)


class ModalOperator:
    """Operator mixin: the interactive tail of invoke() and modal()/cancel()
    over a :class:`ModalRun` (shared by Detect and Feature Lines)."""

    _run = None

    def start_modal(self, context, run: ModalRun) -> set:
        self._run = run
        run.start(context)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        return self._run.handle(context, event)

    def cancel(self, context):
        if self._run is not None:
            self._run.cancel(context)


class OBJECT_OT_detect_sharp_features(ModalOperator, DetectionProperties, bpy.types.Operator):
    """Find the sharp edges and corners of the active object from its vertex
    positions alone (no faces or normals needed)"""

    bl_idname = "object.detect_sharp_features"
    bl_label = "Detect Sharp Features"
    bl_options = {"REGISTER", "UNDO"}

    mark_edges: EnumProperty(name="Mark Edges", items=MARK_EDGE_ITEMS, default="NONE",
                             description="Also mark the mesh edges that follow a feature")
    select: BoolProperty(name="Select Features", default=False,
                         description="Select the detected vertices")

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
                result = detect(prepared.points, prepared.params)
            except ValueError as exc:
                self.report({"ERROR"}, f"Sharp Features on '{prepared.obj_name}': {exc}")
                continue
            spacing = typical_spacing(prepared.points)
            written += finish(context, prepared, result, spacing, self.report) == {"FINISHED"}
        return {"FINISHED"} if written else {"CANCELLED"}

    def invoke(self, context, event):
        settings = getattr(context.scene, "sharp_features", None)
        if settings is not None:
            # From the panel, menu or F3: the scene's remembered values, except
            # what the caller set explicitly.
            copy_parameters(settings, self, only_unset=True)
            for name in ("mark_edges", "select"):
                if not self.properties.is_property_set(name):
                    setattr(self, name, getattr(settings, name))
        if bpy.app.background or context.window is None:
            return self.execute(context)
        ready = self._start_batch(context)
        if not ready:
            return {"CANCELLED"}
        return self.start_modal(context, BatchRun(ready, self.report))

classes = (OBJECT_OT_detect_sharp_features,)
