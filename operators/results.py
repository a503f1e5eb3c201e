"""Operators on stored results: Clear, and the viewport display toggle."""

from __future__ import annotations

import bpy

from .blender_data import display, object_data
from .failures import Failure, poll_allows


def _type_refusal(obj):
    if obj is None or obj.type not in object_data.supported_types():
        return "Select a mesh or point cloud with Sharp Features results first"
    return None


class _OnActiveResults:
    """Operator mixin: act(context, obj) on the active, editable object."""

    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_allows(cls, _type_refusal(context.active_object))

    def execute(self, context):
        obj = context.active_object
        reason = _type_refusal(obj)
        if reason is None and (not object_data.is_editable(obj)
                               or not object_data.is_editable(obj.data)):
            reason = f"'{obj.name}' has linked data that can't be edited"
        if reason:
            self.report({"ERROR"}, reason)
            return {"CANCELLED"}
        try:
            return self.act(context, obj)
        except Exception as exc:  # a Blender API change, say: one line, the traceback to the console
            Failure(exc).report(self.report, f"{self.bl_label} failed")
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
