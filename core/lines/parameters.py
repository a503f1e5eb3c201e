"""The feature-line parameters (core/lines/), in one place.

Every length is in units of the cloud's sample spacing h (the median
spacing, ``neighbourhoods.typical_spacing``), so the defaults suit any scale
and density. No numpy or scipy here: the Blender add-on reads the defaults
before it knows whether scipy loads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class LineParameters:
    """Feature-line parameters; every length is in sample spacings h."""

    #: Feature points within this radius give the local midline (step 1):
    #: wide enough to collapse a band up to about five samples across, so
    #: two features closer than about 2.5 spacings become one line.
    band_radius: float = 3.0
    #: Cell size of the node pooling (step 2): about one node per spacing.
    cell: float = 1.0
    #: Detected corner points closer than this are one corner (step 2).
    corner_radius: float = 2.5
    #: Nodes closer than this are neighbours in the graph (step 3). A cell's
    #: mean lies within a cell diagonal (1.7 cells) of its neighbour's.
    link_radius: float = 2.5
    #: Free branches shorter than this are cut off (step 4).
    spur_length: float = 4.0
    #: Free ends are bridged across gaps up to this long (step 5) ... On
    #: irregular samples the detections along a clean edge leave long gaps,
    #: since few samples lie on the edge itself; 10 h rather than 6 h gives
    #: a uniformly sampled box far fewer lines per edge, and the tangent test
    #: below keeps the bridges on the feature (docs/results.md, Line
    #: parameters: gap).
    gap: float = 10.0
    #: ... when the gap lies within this angle (degrees) of the end's tangent.
    #: The same two bounds join the finished pieces whose free ends face
    #: each other (step 7).
    gap_angle_deg: float = 35.0
    #: A free end left facing a junction (a corner that two other lines
    #: share) within this distance ends there (step 7). Longer leaves fewer
    #: free ends but costs line precision; 5 h keeps it (docs/results.md,
    #: Line parameters: junction_gap).
    junction_gap: float = 5.0
    #: Chains shorter than this between two junctions are contracted (step 6).
    junction_length: float = 3.0
    #: A line turning by more than this (degrees, over ``turn_span``) is split there.
    split_angle_deg: float = 50.0
    #: The arc length (h) on each side of a vertex over which its turn is measured.
    turn_span: float = 4
    #: Lines shorter than this that touch no other line are dropped (step 7).
    min_length: float = 4.0
    #: Laplacian smoothing steps (step 8); 0 for none.
    smooth_iterations: int = 8
    #: The most a vertex may move when smoothed (h): the documented tolerance.
    smooth_tolerance: float = 0.5

    def validated(self) -> "LineParameters":
        """self, or ValueError with a one-line reason."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"line parameter {f.name} must be a finite number >= 0, not {value}")
        for name in ("band_radius", "cell", "link_radius"):
            if getattr(self, name) <= 0:
                raise ValueError(f"line parameter {name} must be > 0")
        if self.link_radius < self.cell:
            raise ValueError(f"link_radius ({self.link_radius}) must be at least cell ({self.cell})")
        if self.gap_angle_deg > 90 or self.split_angle_deg > 180:
            raise ValueError("gap_angle_deg must be at most 90 and split_angle_deg at most 180")
        return self
