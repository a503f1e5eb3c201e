"""The Blender operators over core/: detect, feature lines, clear, display toggle."""

import bpy

from . import detect, line_settings, lines, results, settings

_classes = (*settings.classes, *line_settings.classes, *detect.classes, *lines.classes,
            *results.classes)


@bpy.app.handlers.persistent
def _cancel_runs(*_args):
    """A file load or the add-on's unregister ends every worker first, so
    none writes to data that is gone."""
    registry = detect.Session.jobs
    if registry is not None:
        registry.cancel_all()


def register():
    for cls in _classes:
        bpy.utils.register_class(cls)
    settings.register()
    line_settings.register()
    detect.Session.jobs = detect.JobRegistry()
    bpy.app.handlers.load_pre.append(_cancel_runs)


def unregister():
    _cancel_runs()
    detect.Session.jobs = None
    if _cancel_runs in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_cancel_runs)
    line_settings.unregister()
    settings.unregister()
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
