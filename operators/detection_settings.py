"""The detector's parameters as Blender properties, and back.

One mixin holds the properties, so the Detect operator and the per-scene
settings (``scene.sharp_features``, the panel's values) share names, ranges
and defaults; its annotations are the list of names everything else reads.
The defaults are read from ``core.detect.parameters.Parameters``, which
cites the paper for each.
"""

from __future__ import annotations

from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

from ..core.detect.parameters import Parameters

_D = Parameters()

METHOD_ITEMS = (
    ("ADAPTIVE", "Adaptive", "Local-adaptive k and σ per point (paper §4.3), the default"),
    ("GLOBAL", "Global", "One k and σ for the whole cloud (paper §3)"),
)

MARK_EDGE_ITEMS = (
    ("NONE", "None", "Leave the mesh's edges as they are"),
    ("SHARP", "Sharp", "Mark Sharp (sharp_edge): Line Art 'Crease on Sharp', Auto Smooth"),
    ("CREASE", "Crease", "Edge crease 1.0 (crease_edge): Subdivision Surface keeps the edge"),
    ("SEAM", "Seam", "UV seams"),
    ("FREESTYLE", "Freestyle", "Freestyle edge marks: Line Art and Freestyle 'Edge Marks'"),
)


class DetectionProperties:
    """Mixin: the core parameters that users set, with the core's defaults."""

    method: EnumProperty(name="Method", items=METHOD_ITEMS, default=_D.method.upper(),
                         description="How k and σ are chosen")
    k: IntProperty(name="Neighbours k", default=_D.k, min=3, max=64,
                   description="Neighbourhood size (the start value for Adaptive; paper §5: 20)")
    sigma: FloatProperty(name="Sensitivity σ", default=_D.sigma, min=1e-3, max=1.5707963,
                         subtype="ANGLE", precision=3,
                         description="Clusters of triangle normals further apart than this are "
                                     "separate faces (the start value for Adaptive; paper §5: 0.1 rad)")
    sigma_max: FloatProperty(name="σ Max", default=_D.sigma_max, min=1e-3, max=1.5707963,
                             subtype="ANGLE", precision=3,
                             description="Adaptive: σ grows no further (paper §4.3: 1.2 rad)")
    k_min: IntProperty(name="k Min", default=_D.k_min, min=3, max=64,
                       description="Adaptive: k shrinks no further (paper §4.3: 8)")
    max_iterations: IntProperty(name="Max Iterations", default=_D.max_iterations, min=0, max=200,
                                description="Adaptive: most refinement steps per point")
    candidate_share: FloatProperty(name="Candidate Share", default=_D.candidate_share,
                                   min=0.01, max=1.0, subtype="FACTOR",
                                   description="Adaptive: refine a candidate while this share of its "
                                               "neighbours are candidates too (paper §4.3: 30 %)")
    max_clusters: IntProperty(name="Max Faces", default=_D.max_clusters, min=2, max=8,
                              description="Most faces that meet at a feature point (paper §3: 4)")
    flatness_deg: FloatProperty(name="Flatness (°)", default=_D.flatness_deg, min=0.5, max=89.0,
                                description="A point whose triangle normals deviate less than this "
                                            "many degrees is flat (paper §3: about 13°)")
    max_dihedral_deg: FloatProperty(name="Max Dihedral (°)", default=_D.max_dihedral_deg,
                                    min=1.0, max=180.0,
                                    description="Faces meeting at a wider angle than this (180 is flat) "
                                                "are one gently turning surface, not a crease; 150 "
                                                "matches Blender's 30° sharp-edge default")


class DetectionOptions:
    """Mixin: what Detect does besides storing the results."""

    mark_edges: EnumProperty(name="Mark Edges", items=MARK_EDGE_ITEMS, default="NONE",
                             description="Also mark the mesh edges that follow a feature")
    select: BoolProperty(name="Select Features", default=False,
                         description="Select the detected vertices")


#: The core parameters users set, in the panel's order: a field of
#: Parameters each, so a new one takes one edit (a property of the mixin).
PARAMETER_NAMES = tuple(DetectionProperties.__annotations__)
#: Detect's other properties.
OPTION_NAMES = tuple(DetectionOptions.__annotations__)


def _core_value(name: str, value):
    default = getattr(_D, name)
    if isinstance(default, str):
        return value.lower()  # Blender's enum items are upper-case
    return type(default)(value)


def parameters_from(props) -> Parameters:
    """Parameters from an operator's or the scene settings' properties (the
    core's defaults for the fields that are no property)."""
    return Parameters(**{name: _core_value(name, getattr(props, name))
                         for name in PARAMETER_NAMES})


def property_values(params: Parameters) -> dict:
    """{property name: value} that :func:`parameters_from` reads back as params."""
    values = {name: getattr(params, name) for name in PARAMETER_NAMES}
    return {name: v.upper() if isinstance(v, str) else v for name, v in values.items()}
