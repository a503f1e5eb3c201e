"""The feature-line parameters as Blender properties, and back.

One mixin holds them, so the Feature Lines operator and the per-scene
settings (``scene.sharp_features.lines``, the panel's values) share names,
ranges and defaults; its annotations are the list of names everything else
reads, and the defaults come from ``core.lines.parameters.LineParameters``.
Lengths are in units of the cloud's sample spacing, so they fit any scale.
"""

from __future__ import annotations

from dataclasses import fields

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


#: Every property of the mixin, in the panel's order.
LINE_PROPERTY_NAMES = tuple(LineProperties.__annotations__)
#: Those that are LineParameters fields (a new one takes one edit: a property
#: of the mixin) ...
LINE_PARAMETER_NAMES = tuple(name for name in LINE_PROPERTY_NAMES
                             if name in {f.name for f in fields(LineParameters)})
#: ... and the others: what becomes of the lines, and whether to detect first.
LINE_OPTION_NAMES = tuple(name for name in LINE_PROPERTY_NAMES
                          if name not in LINE_PARAMETER_NAMES)


def line_parameters_from(props) -> LineParameters:
    """LineParameters from an operator's or the scene settings' properties
    (the core's defaults for the fields that are no property)."""
    return LineParameters(**{name: type(getattr(_D, name))(getattr(props, name))
                             for name in LINE_PARAMETER_NAMES})
