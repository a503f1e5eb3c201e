"""Operators on stored results: Clear, and the viewport display toggle."""

from __future__ import annotations

import bpy

from . import display, object_data


def _active(context, report):
    obj = context.active_object
    if obj is None or obj.type not in object_data.supported_types():
        report({"ERROR"}, "Select a mesh or point cloud with Sharp Features results first")
        return None
    if not object_data.is_editable(obj) or not object_data.is_editable(obj.data):
        report({"ERROR"}, f"'{obj.name}' has linked data that can't be edited")
        return None
    return obj


class _OnActiveResults:
    """Operator mixin: act(context, obj) on the active, editable object."""

    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = _active(context, self.report)
        if obj is None:
            return {"CANCELLED"}
        try:
            return self.act(context, obj)
        except Exception as exc:  # a Blender API change, say: a message, not a traceback
            self.report({"ERROR"}, f"{self.bl_label} failed: {type(exc).__name__}: {exc}")
            return {"CANCELLED"}


class OBJECT_OT_clear_sharp_features(_OnActiveResults, bpy.types.Operator):
    """Remove the Sharp Features results (vertex group, attributes, display)
    from the active object. Edge marks stay: they are ordinary mesh edits now"""

    bl_idname = "object.clear_sharp_features"
    bl_label = "Clear Sharp Features"

    def act(self, context, obj):
        with object_data.ObjectMode(context, obj):
            removed = display.remove_display(obj)
            removed = object_data.clear_results(obj) or removed
        if not removed:
            self.report({"INFO"}, f"'{obj.name}' has no Sharp Features results")
            return {"CANCELLED"}
        return {"FINISHED"}


class OBJECT_OT_sharp_features_display(_OnActiveResults, bpy.types.Operator):
    """Show or hide the detected features in the viewport (a Geometry Nodes
    modifier: edges orange, corners blue)"""

    bl_idname = "object.sharp_features_display"
    bl_label = "Toggle Sharp Features Display"

    def act(self, context, obj):
        if display.has_display(obj):
            display.remove_display(obj)
        elif object_data.summary_of(obj) is None:
            self.report({"ERROR"}, f"'{obj.name}' has no results yet: run Detect first")
            return {"CANCELLED"}
        else:
            display.add_display(obj)
        return {"FINISHED"}


classes = (OBJECT_OT_clear_sharp_features, OBJECT_OT_sharp_features_display)
