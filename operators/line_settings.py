"""The feature-line parameters as Blender properties, and back.

One mixin holds them, so the Feature Lines operator and the per-scene
settings (``scene.sharp_features_lines``, the panel's values) share names,
ranges and defaults; the defaults come from ``core.lines.parameters.LineParameters``.
Lengths are in units of the cloud's sample spacing, so they fit any scale.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

from ..core.lines.parameters import LineParameters

_D = LineParameters()

OUTPUT_ITEMS = (
    ("CURVE", "Curve", "A Curve object with one poly spline per line"),
    ("MESH", "Mesh Edges", "A mesh of loose edges: Line Art draws them with 'Loose Edges'"),
)


class LineProperties:
    """Mixin: the line parameters users set, and the output."""

    output: EnumProperty(name="Output", items=OUTPUT_ITEMS, default="CURVE",
                         description="What the lines become")
    gap: FloatProperty(name="Bridge Gaps", default=_D.gap, min=0.0, max=50.0,
                       description="Join line ends across gaps up to this many sample "
                                   "spacings, along their direction")
    spur_length: FloatProperty(name="Prune Spurs", default=_D.spur_length, min=0.0, max=50.0,
                               description="Cut off side branches shorter than this many "
                                           "sample spacings")
    min_length: FloatProperty(name="Min Length", default=_D.min_length, min=0.0, max=500.0,
                              description="Drop lone lines shorter than this many sample spacings")
    split_angle_deg: FloatProperty(name="Split Angle (°)", default=_D.split_angle_deg,
                                   min=5.0, max=180.0,
                                   description="A line that turns more than this many degrees "
                                               "is split there, as at a corner")
    smooth_iterations: IntProperty(name="Smoothing", default=_D.smooth_iterations, min=0, max=100,
                                   description="Smoothing steps (0 for none)")
    smooth_tolerance: FloatProperty(name="Smoothing Tolerance", default=_D.smooth_tolerance,
                                    min=0.0, max=5.0,
                                    description="Smoothing moves no point further than this "
                                                "many sample spacings off the feature")
    bevel: FloatProperty(name="Bevel", default=0.0, min=0.0, max=10.0,
                         description="Curve output: bevel depth in sample spacings "
                                     "(0: a thin line; about 0.6 draws the lines as ink)")
    redetect: BoolProperty(name="Detect Again", default=False,
                           description="Run the detector first even if the object has results")


LINE_PARAMETER_NAMES = ("gap", "spur_length", "min_length", "split_angle_deg",
                        "smooth_iterations", "smooth_tolerance")
LINE_OPTION_NAMES = ("output", "bevel", "redetect")


def line_parameters_from(props) -> LineParameters:
    """LineParameters from an operator's or the scene settings' properties."""
    return LineParameters(**{name: getattr(props, name) for name in LINE_PARAMETER_NAMES})


def copy_line_settings(source, target, only_unset: bool = False) -> None:
    """Copy the line properties; with only_unset, keep those set on target."""
    for name in LINE_PARAMETER_NAMES + LINE_OPTION_NAMES:
        if only_unset and getattr(target, "properties", target).is_property_set(name):
            continue
        setattr(target, name, getattr(source, name))


class SHARPFEATURES_PG_line_settings(LineProperties, bpy.types.PropertyGroup):
    """The panel's line values, remembered per scene (``scene.sharp_features_lines``)."""

    show_lines: BoolProperty(name="Line Options", default=False)


classes = (SHARPFEATURES_PG_line_settings,)


def register():
    bpy.types.Scene.sharp_features_lines = bpy.props.PointerProperty(
        type=SHARPFEATURES_PG_line_settings)


def unregister():
    del bpy.types.Scene.sharp_features_lines
