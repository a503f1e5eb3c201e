"""The extension's preferences (Edit > Preferences > Add-ons > Sharp Features):
the detector's thread count.

Automatic leaves one core to Blender's interface while a run goes on in the
background (every core under ``--background``, where there is no interface
to keep live); a number caps the run, for a machine shared with a render.
The result does not depend on the count (core/threads.py).
"""

from __future__ import annotations

import bpy

from ..core.threads import available_cores
from .kernel_cache import PACKAGE


class SharpFeaturesPreferences(bpy.types.AddonPreferences):
    bl_idname = PACKAGE

    threads: bpy.props.IntProperty(
        name="Threads", default=0, min=0, max=1024,
        description="Threads a detection runs on. 0 (Automatic): every core but one, so that "
                    "the interface stays live (every core under --background). The result is "
                    "the same for any count")

    def draw(self, context):
        col = self.layout.column()
        col.use_property_split = True
        col.prop(self, "threads")
        col.label(text=f"Automatic uses {run_threads(0)} of {available_cores()} cores",
                  icon="INFO")


def run_threads(setting: int | None = None) -> int:
    """The detector's thread count: ``setting`` when given, else the
    preference; where that is 0 (Automatic), every core but one with an
    interface, every core without one."""
    if setting is None:
        prefs = bpy.context.preferences.addons.get(PACKAGE)
        setting = getattr(prefs.preferences, "threads", 0) if prefs is not None else 0
    if setting > 0:
        return setting
    cores = available_cores()
    return cores if bpy.app.background else max(1, cores - 1)


def register():
    bpy.utils.register_class(SharpFeaturesPreferences)


def unregister():
    bpy.utils.unregister_class(SharpFeaturesPreferences)
