"""The detector's parameters as Blender properties, and back.

One mixin holds the properties, so the Detect operator and the per-scene
settings (``scene.sharp_features``, the panel's values) share names, ranges
and defaults; its annotations are the list of names everything else reads.
The defaults are read from ``core.detect.parameters.Parameters``, which
cites the paper for each.
"""

from __future__ import annotations

import numpy as np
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


#: The range of σ in radians (the Sensitivity sliders of the scene and of
#: live tuning alike): up to a right angle.
SIGMA_MIN, SIGMA_MAX = 1e-3, 1.5707963


class DetectionProperties:
    """Mixin: the core parameters that users set, with the core's defaults:
    in its body the ones the panel shows, and from _ADVANCED the rest."""

    method: EnumProperty(name="Method", items=METHOD_ITEMS, default=_D.method.upper(),
                         description="How k and σ are chosen")
    k: IntProperty(name="Neighbours k", default=_D.k, min=3, max=64,
                   description="Neighbourhood size (the start value for Adaptive; paper §5: 20)")
    sigma: FloatProperty(name="Sensitivity σ", default=_D.sigma, min=SIGMA_MIN, max=SIGMA_MAX,
                         subtype="ANGLE", precision=3,
                         description="Clusters of triangle normals further apart than this are "
                                     "separate faces (the start value for Adaptive; paper §5: 0.1 rad)")
    flatness_deg: FloatProperty(name="Flatness (°)", default=_D.flatness_deg, min=0.5, max=89.0,
                                description="A point whose triangle normals deviate less than this "
                                            "many degrees is flat (paper §3: about 13°)")
    max_dihedral_deg: FloatProperty(name="Max Dihedral (°)", default=_D.max_dihedral_deg,
                                    min=1.0, max=180.0,
                                    description="Faces meeting at a wider angle than this (180 is flat) "
                                                "are one gently turning surface, not a crease; 150 "
                                                "matches Blender's 30° sharp-edge default")


#: The parameters of the panel's Advanced sub-panel: (name, label, Blender
#: keywords, tooltip). Each is a field of Parameters, which says where its
#: default comes from; what each one changes is in docs/method.md.
_ADVANCED = (
    ("sigma_max", "σ Max", dict(min=1e-3, max=1.5707963, subtype="ANGLE", precision=3),
     "Adaptive: σ grows no further (paper §4.3: 1.2 rad)"),
    ("k_min", "k Min", dict(min=3, max=64),
     "Adaptive: k shrinks no further (paper §4.3: 8)"),
    ("max_iterations", "Max Iterations", dict(min=0, max=200),
     "Adaptive: most refinement steps per point"),
    ("candidate_share", "Candidate Share", dict(min=0.01, max=1.0, subtype="FACTOR"),
     "Adaptive: refine a candidate while this share of its neighbours are candidates too "
     "(paper §4.3: 30 %)"),
    ("max_clusters", "Max Faces", dict(min=2, max=8),
     "Most faces that meet at a feature point (paper §3: 4)"),
    ("sigma_growth", "σ Growth", dict(min=1.0, max=2.0),
     "Adaptive: each refinement step multiplies σ by this (paper §4.3: 1.1)"),
    ("k_step", "k Step", dict(min=0, max=8),
     "Adaptive: each refinement step lowers k by this (paper §4.3: 1)"),
    ("min_candidate_neighbours", "Min Candidate Neighbours", dict(min=0, max=16),
     "Adaptive: a candidate with fewer candidate neighbours is an outlier (paper §4.3: 2)"),
    ("min_cluster_share", "Min Face Share", dict(min=0.0, max=0.49, subtype="FACTOR"),
     "A cluster of triangle normals is a face when it holds this share of the lines"),
    ("min_cluster_relative", "Min Face Relative", dict(min=0.0, max=1.0, subtype="FACTOR"),
     "... and this share of the largest face's lines"),
    ("max_face_mix", "Max Face Mix", dict(min=0.0, max=0.5, subtype="FACTOR"),
     "A face's plane must have the other faces on one side, up to this share (0.5: off)"),
    ("max_edge_distance", "Max Edge Distance", dict(min=0.0, max=10.0),
     "A feature point lies within this many sample spacings of the line where its faces meet"),
    ("corner_min_angle_factor", "Corner Angle Factor", dict(min=0.0, max=10.0),
     "A corner's three faces differ pairwise by more than this many times σ"),
    ("edge_min_angle_factor", "Edge Angle Factor", dict(min=0.0, max=10.0),
     "An edge's two faces differ by more than this many times σ"),
    ("noise_quantile", "Noise Quantile", dict(min=0.01, max=0.99, subtype="FACTOR"),
     "The noise floor is this quantile, over the points, of their lines' spread"),
    ("noise_factor", "Noise Factor", dict(min=0.0, max=10.0),
     "σ and the flatness threshold are at least this many times the noise floor, and a "
     "one-face split's second face stands this many times out of the first's noise"),
    ("noise_target_deg", "Noise Target (°)", dict(min=0.5, max=60.0),
     "Clouds noisier than this are projected onto their local planes first"),
    ("denoise_k", "Denoise k", dict(min=4, max=128),
     "Neighbours of the local planes that noisy clouds are projected onto"),
    ("gap_distance", "Gap Distance", dict(min=0.0, max=5.0),
     "Noisy clouds: fill a line's gaps with points this close to the line of their detected "
     "neighbours, in spacings (0: off)"),
    ("gap_reach", "Gap Reach", dict(min=0.0, max=10.0),
     "... and within this many spacings of one of them"),
    ("fold_k", "Fold k", dict(min=0, max=256),
     "Noisy clouds: neighbours of the tests for thin plates (their rims, and rows that keep "
     "each point's own sheet) (0: off)"),
    ("exact_line_share", "Exact Line Share", dict(min=0.01, max=1.0, subtype="FACTOR"),
     "A cloud is exact when its median point has this share of its lines repeated"),
    ("min_triangle_sine", "Min Triangle Sine", dict(min=0.0, max=0.99),
     "Drop triangles whose angle at the point has a sine below this (near-collinear)"),
    ("scales", "Scales", dict(min=1, max=3),
     "Run at this many neighbourhood sizes (k, k·√2, 2k) and keep the points most of them "
     "find: better on noisy scans, several times slower (1: the paper's one k)"),
)


def _add_advanced(cls) -> None:
    """The _ADVANCED properties, as annotations of cls: Blender registers a
    class's annotations, whether written in its body or added here."""
    for name, label, keywords, tip in _ADVANCED:
        default = getattr(_D, name)
        prop = IntProperty if isinstance(default, int) else FloatProperty
        cls.__annotations__[name] = prop(name=label, default=default, description=tip, **keywords)


#: The parameters the panel and Detect's redo panel show (issue 17: at most
#: 6), those written in the mixin's body; the panel's Advanced sub-panel,
#: closed by default, holds the rest.
BASIC_PARAMETERS = tuple(DetectionProperties.__annotations__)
_add_advanced(DetectionProperties)
ADVANCED_PARAMETERS = tuple(name for name, *_ in _ADVANCED)


class DetectionOptions:
    """Mixin: what Detect does besides storing the results."""

    mark_edges: EnumProperty(name="Mark Edges", items=MARK_EDGE_ITEMS, default="NONE",
                             description="Also mark the mesh edges that follow a feature")
    select: BoolProperty(name="Select Features", default=False,
                         description="Select the detected vertices")
    live_tuning: BoolProperty(name="Live Tuning", default=True,
                              description="Also keep the answer over σ from half to twice the "
                                          "run's, so that the object's Sensitivity slider "
                                          "re-derives the features without a rerun (the run "
                                          "takes longer)")


#: The core parameters users set, in the panel's order: a field of
#: Parameters each, so a new one takes one edit (a property of the mixin).
PARAMETER_NAMES = tuple(DetectionProperties.__annotations__)
#: Detect's other properties.
OPTION_NAMES = tuple(DetectionOptions.__annotations__)
#: The parameters only the Adaptive method reads (greyed out for Global).
ADAPTIVE_ONLY = ("candidate_share", "sigma_growth", "k_step", "sigma_max", "k_min",
                 "max_iterations", "min_candidate_neighbours")


def _core_value(name: str, value):
    default = getattr(_D, name)
    if isinstance(default, str):
        return value.lower()  # Blender's enum items are upper-case
    if isinstance(default, float):
        # Blender keeps a FloatProperty in single precision: 0.1 comes back as
        # 0.10000000149. The shortest decimal that names the same float32
        # (0.1) is the value a user typed, and what the command line parses
        # from the same text; without this the two paths disagreed on 3
        # points of ABC 0133 (issue 19).
        return float(str(np.float32(value)))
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
