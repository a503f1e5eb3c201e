"""The Blender operators over core/: detect, feature lines, clear, display toggle;
the objects' live-tuning sliders; the extension's preferences (threads) and
the compiled kernels' cache folder.

The operator classes are in detect, lines and results; the modal machinery
they share in modal (its worker thread in job); the properties in
detection_settings and line_settings, remembered per scene in
scene_settings; the sliders in live_tuning; what reads and writes Blender
data in blender_data/.
"""

import bpy

from . import detect, kernel_cache, lines, live_tuning, modal, preferences, results, scene_settings
from .job import JobRegistry

_classes = (*scene_settings.classes, *live_tuning.classes, *detect.classes, *lines.classes,
            *results.classes)


@bpy.app.handlers.persistent
def _cancel_runs(*_args):
    """A file load or the add-on's unregister ends every worker first, so
    none writes to data that is gone."""
    registry = modal.Session.jobs
    if registry is not None:
        registry.cancel_all()


def register():
    kernel_cache.register()
    preferences.register()
    for cls in _classes:
        bpy.utils.register_class(cls)
    scene_settings.register()
    live_tuning.register()
    modal.Session.jobs = JobRegistry()
    bpy.app.handlers.load_pre.append(_cancel_runs)


def unregister():
    _cancel_runs()
    modal.Session.jobs = None
    if _cancel_runs in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_cancel_runs)
    live_tuning.unregister()
    scene_settings.unregister()
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
    preferences.unregister()
    kernel_cache.unregister()
