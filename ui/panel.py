"""The "Sharp Features" sidebar tab of the 3D Viewport (Object and Edit Mode)."""

from __future__ import annotations

import bpy

from ..operators.blender_data import display, object_data
from ..operators.detection_settings import (
    ADAPTIVE_ONLY,
    ADVANCED_PARAMETERS,
    BASIC_PARAMETERS,
    OPTION_NAMES,
    PARAMETER_NAMES,
)
from ..operators.line_settings import LINE_PARAMETER_NAMES, LINE_PROPERTY_NAMES
from ..operators.live_tuning import READY
from ..operators.live_tuning import note as live_note
from ..operators.live_tuning import state as live_state
from ..operators.modal import jobs
from ..operators.runtime import core_problem


def _wrapped(layout, text: str, icon: str = "NONE", width: int = 42) -> None:
    words, line, first = text.split(), "", True
    col = layout.column(align=True)
    for word in words:
        if line and len(line) + 1 + len(word) > width:
            col.label(text=line, icon=icon if first else "BLANK1")
            line, first = word, False
        else:
            line = f"{line} {word}".strip()
    if line:
        col.label(text=line, icon=icon if first else "BLANK1")


class VIEW3D_PT_sharp_features(bpy.types.Panel):
    bl_label = "Sharp Features"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Sharp Features"

    @classmethod
    def poll(cls, context):
        return context.mode in {"OBJECT", "EDIT_MESH"}

    def draw(self, context):
        layout = self.layout
        settings = context.scene.sharp_features
        problem = core_problem()
        if problem:
            box = layout.box()
            _wrapped(box, problem, icon="ERROR")
            return
        obj = context.active_object
        if obj is None or obj.type not in object_data.supported_types():
            layout.label(text="Select a mesh or point cloud", icon="INFO")
        else:
            row = layout.row()
            row.label(text=f"{obj.name}: {object_data.point_count(obj):,} points",
                      icon="OUTLINER_OB_MESH" if obj.type == "MESH" else "OUTLINER_OB_POINTCLOUD")
            others = [m for m in obj.modifiers if m.name != display.MODIFIER]
            if others:
                _wrapped(layout, "Modifiers are ignored: the original mesh is used", icon="INFO")

        col = layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        for name in BASIC_PARAMETERS:
            col.prop(settings, name)
        col.separator()
        for name in OPTION_NAMES:
            col.prop(settings, name)
        if settings.mark_edges == "SHARP":
            _wrapped(layout, "Line Art draws them with 'Crease on Sharp'", icon="INFO")
        elif settings.mark_edges == "FREESTYLE":
            _wrapped(layout, "Line Art and Freestyle draw them with 'Edge Marks'", icon="INFO")

        running = jobs().running()
        if running is not None:
            name, job = running
            layout.progress(factor=job.fraction, type="BAR",
                            text=f"{name}: {100 * job.fraction:.0f} %, {job.elapsed:.1f} s")
            layout.label(text="Esc to cancel", icon="CANCEL")
        else:
            row = layout.row(align=True)
            op = row.operator("object.detect_sharp_features", text="Detect", icon="SHARPCURVE")
            _pass_on(op, settings, PARAMETER_NAMES + OPTION_NAMES)
            op = row.operator("object.sharp_features_to_curves", text="Feature Lines",
                              icon="CURVE_DATA")
            _pass_on(op, settings.lines, LINE_PROPERTY_NAMES)
        _draw_line_options(layout, settings.lines)

        summary = object_data.summary_of(obj)
        if summary:
            box = layout.box()
            box.label(text="Last run", icon="INFO")
            grid = box.grid_flow(columns=2, align=True)
            for label, key in (("Points", "points"), ("Features", "features"),
                               ("Edges", "edges"), ("Corners", "corners")):
                grid.label(text=label)
                grid.label(text=f"{summary.get(key, 0):,}")
            grid.label(text="Seconds")
            grid.label(text=f"{summary.get('seconds', 0.0):.2f}")
            _draw_live_tuning(box, obj)
            row = layout.row(align=True)
            shown = display.has_display(obj)
            row.operator("object.sharp_features_display", text="Display",
                         icon="HIDE_OFF" if shown else "HIDE_ON", depress=shown)
            row.operator("object.clear_sharp_features", text="Clear", icon="X")


class VIEW3D_PT_sharp_features_advanced(bpy.types.Panel):
    """Every other detector parameter, closed by default: the defaults are
    the paper's or measured (core/detect/parameters.py), and Detect passes
    these values on as the main panel's."""

    bl_label = "Advanced"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Sharp Features"
    bl_parent_id = "VIEW3D_PT_sharp_features"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return context.mode in {"OBJECT", "EDIT_MESH"} and core_problem() is None

    def draw(self, context):
        settings = context.scene.sharp_features
        col = self.layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        adaptive = settings.method == "ADAPTIVE"
        for name in ADVANCED_PARAMETERS:
            row = col.row()
            row.active = adaptive or name not in ADAPTIVE_ONLY
            row.prop(settings, name)
        col.operator("scene.sharp_features_reset_parameters", icon="LOOP_BACK")


def _draw_live_tuning(layout, obj) -> None:
    """The object's two live sliders, under the run's summary: greyed, with
    the reason, where they can't work (operators/live_tuning.py)."""
    current = live_state(obj)
    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = False
    col.enabled = current == READY
    controls = obj.sharp_features
    col.prop(controls, "sensitivity")
    col.prop(controls, "min_sharpness")
    text = live_note(obj, current)
    if text:
        _wrapped(layout, text, icon="INFO")


def _pass_on(op, settings, names) -> None:
    """The button's operator properties: the scene's values, set explicitly."""
    for name in names:
        setattr(op, name, getattr(settings, name))


def _draw_line_options(layout, lines) -> None:
    """The Feature Lines operator's values (lengths in sample spacings), folded."""
    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = False
    col.prop(lines, "output")
    col.prop(lines, "show_lines")
    if lines.show_lines:
        sub = col.column(align=True)
        for name in LINE_PARAMETER_NAMES:
            sub.prop(lines, name)
        if lines.output == "CURVE":
            col.prop(lines, "bevel")
        col.prop(lines, "redetect")
    if lines.output == "MESH":
        _wrapped(layout, "Line Art draws the lines with 'Loose Edges'", icon="INFO")


def draw_object_menu(self, context):
    self.layout.separator()
    self.layout.operator("object.detect_sharp_features", icon="SHARPCURVE")
    self.layout.operator("object.sharp_features_to_curves", icon="CURVE_DATA")


def draw_select_menu(self, context):
    self.layout.separator()
    op = self.layout.operator("object.detect_sharp_features", text="Select Sharp Features")
    op.select = True


classes = (VIEW3D_PT_sharp_features, VIEW3D_PT_sharp_features_advanced)
MENUS = (("VIEW3D_MT_object", draw_object_menu), ("VIEW3D_MT_select_edit_mesh", draw_select_menu))
