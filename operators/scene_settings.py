"""The panel's values, remembered per scene and saved with the file: one
namespace, ``scene.sharp_features`` (Detect's properties), holding
``scene.sharp_features.lines`` (Feature Lines' properties).

The operators' invoke() starts from these values (:func:`copy_unset`); the
panel's buttons pass them on explicitly.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, PointerProperty

from .detection_settings import PARAMETER_NAMES, DetectionOptions, DetectionProperties
from .line_settings import LineProperties


class SHARPFEATURES_PG_line_settings(LineProperties, bpy.types.PropertyGroup):
    """Feature Lines' values (``scene.sharp_features.lines``)."""

    show_lines: BoolProperty(name="Line Options", default=False)


# Blender orders the properties from the last base to the first (see detect.py).
class SHARPFEATURES_PG_settings(DetectionOptions, DetectionProperties, bpy.types.PropertyGroup):
    """Detect's values (``scene.sharp_features``) and the lines' (``.lines``)."""

    lines: PointerProperty(type=SHARPFEATURES_PG_line_settings)


class SCENE_OT_sharp_features_reset_parameters(bpy.types.Operator):
    """Set every detector parameter of the panel back to its default (the
    paper's value, or the measured one: core/detect/parameters.py)"""

    bl_idname = "scene.sharp_features_reset_parameters"
    bl_label = "Reset Parameters"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings = context.scene.sharp_features
        for name in PARAMETER_NAMES:
            settings.property_unset(name)
        return {"FINISHED"}


#: In registration order: a group before the group that points to it.
classes = (SHARPFEATURES_PG_line_settings, SHARPFEATURES_PG_settings,
           SCENE_OT_sharp_features_reset_parameters)


def copy_unset(source, operator, names) -> None:
    """Copy the properties ``names`` from source (scene settings) to an
    operator, except those its caller set explicitly."""
    for name in names:
        if not operator.properties.is_property_set(name):
            setattr(operator, name, getattr(source, name))


def register():
    bpy.types.Scene.sharp_features = PointerProperty(type=SHARPFEATURES_PG_settings)


def unregister():
    del bpy.types.Scene.sharp_features
