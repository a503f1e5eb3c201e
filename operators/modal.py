"""The interactive path shared by Detect and Feature Lines: a worker thread
polled by a modal timer, progress in the status bar, Esc to cancel.

:class:`ModalRun` is the state machine of one run, apart from the operator
so that it can be driven (and tested) with plain event objects;
:class:`BatchRun` runs several in turn; :class:`ModalOperator` is the
operator mixin over either. The runs in progress are kept in
:class:`Session` (one at a time per Blender session): the panel shows them,
and poll() and prepare() refuse a second one.
"""

from __future__ import annotations

import bpy

from .job import DetectionJob, JobRegistry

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


def running_refusal():
    """The one-line reason a new run can't start now (one is running), or None."""
    running = jobs().running()
    if running is None:
        return None
    return (f"Sharp Features is already running on '{running[0]}': wait for it "
            f"to finish or press Esc to cancel it")


def _tag_redraw(context) -> None:
    wm = context.window_manager
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type in {"VIEW_3D", "PROPERTIES"}:
                area.tag_redraw()


class ModalRun:
    """One run on one object: start() launches the worker; handle(context,
    event) answers each event: {'PASS_THROUGH'} while running (the UI stays
    live), done's status once the worker has a result, {'CANCELLED'} on Esc
    / right-click, failure, external stop or the object's removal.

    prepared: the run's input (``obj_name`` names its object); job: the
    :class:`DetectionJob` to run (not started); done: done(context,
    job.result) -> operator status, called on the main thread to write.
    """

    def __init__(self, prepared, report, job: DetectionJob, done):
        self.prepared = prepared
        self.report = report
        self.job = job
        self._done = done
        self.timer = None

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
        if job.failure is not None:
            job.failure.report(self.report, "Sharp Features")
            return {"CANCELLED"}
        return self._done(context, job.result)


class BatchRun:
    """Several objects in turn, one ModalRun after the other, in one modal
    operator run and so one undo step. Same interface as ModalRun.

    ready: the runs' inputs, in order; make_run(prepared, report) -> a
    ModalRun (not started) for one of them.
    """

    def __init__(self, ready: list, report, make_run):
        self.queue = list(ready)
        self.report = report
        self.make_run = make_run
        self.written = 0
        self.current = make_run(self.queue.pop(0), report)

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
                self.current = self.make_run(self.queue.pop(0), self.report)
                self.current.start(context)
                return {"PASS_THROUGH"}
        # Objects already written stay written, and the undo step covers them.
        return {"FINISHED"} if self.written else status

    def cancel(self, context) -> set:
        return self.current.cancel(context)


class ModalOperator:
    """Operator mixin: the interactive tail of invoke() and modal()/cancel()
    over a :class:`ModalRun` or :class:`BatchRun`."""

    _run = None

    def start_modal(self, context, run) -> set:
        self._run = run
        run.start(context)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        return self._run.handle(context, event)

    def cancel(self, context):
        if self._run is not None:
            self._run.cancel(context)
