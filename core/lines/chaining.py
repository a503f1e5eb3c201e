"""Feature lines: the detected sharp points chained into clean polylines.

The paper stops at feature points and names feature-line approximation as
the next step (as in Gumhold et al. 2001, which it cites). The steps here, all in units
of the cloud's sample spacing h (so every default is scale-free):

1. **Midline.** The detected points form a band a few samples wide. Each
   feature point is projected onto the principal line of the feature points
   within ``band_radius`` h (where they form a line), which collapses the
   band onto its midline.
2. **Nodes.** The projected points are pooled in cubic cells of ``cell`` h;
   each cell gives one node at the mean of its points. All the detected
   corner points (kind 2) that lie within ``corner_radius`` h of each other
   become one corner node.
3. **Graph.** Nodes closer than ``link_radius`` h are joined, and the
   minimum spanning forest of that graph keeps one chain along each feature.
4. **Spurs.** Branches that end freely and are shorter than ``spur_length``
   h (side twigs of a wide band) are cut off, repeatedly.
5. **Gaps.** A free end is joined to the node within ``gap`` h that lies
   within ``gap_angle_deg`` of its tangent, when the graph does not already
   join them closely; this also closes the loops that the spanning tree cut.
6. **Junctions.** Chains shorter than ``junction_length`` h between two
   junctions (one corner smeared over several nodes) are contracted into one
   node, so a corner is the shared end of the lines meeting there.
7. **Lines.** The graph is cut at every node of degree other than 2 (of
   two short chains between the same two nodes, a loop two bridges made,
   only the shorter is kept first) and where a chain turns by more than
   ``split_angle_deg``; each piece is a polyline, closed when it is a
   cycle. Pieces whose free ends lie within ``gap`` h and face each other
   (the segment between them within ``gap_angle_deg`` of both ends'
   directions over ``turn_span`` h) are joined end to end: step 5 looks
   from a node over a 2 h tangent, which on sparse detections leaves a line
   in pieces; a free end left facing a junction within ``junction_gap`` h
   ends there. Pieces shorter than ``min_length`` h that touch nothing are
   dropped. A corner node that two branches pass through straight is not
   cut: on irregular samples the detector marks stray corner points along
   edges, and cutting there broke one edge into several lines (what each of
   these gains: docs/results.md, Line steps; docs/method.md, Feature lines).
8. **Smoothing.** ``smooth_iterations`` steps of Laplacian smoothing with
   fixed ends; no vertex moves further than ``smooth_tolerance`` h from its
   node, so the lines stay on the feature (the node is the mean of feature
   points on the midline).

Steps 1–4 and 6 are in ``graph.py``, step 5 and the joining of step 7 in
``bridging.py``, the cuts of step 7 in ``cutting.py``, step 8 in
``smoothing.py``; this module runs them in order.

Arrays in, arrays out; no bpy. Python loops run per line, junction or
free end, never per point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from ..detect.analysis import KIND_CORNER
from ..progress import Progress
from .bridging import bridge_gaps, join_collinear
from .cutting import drop_parallel, drop_short, split_turns
from .graph import (
    compact_lines,
    contract_junctions,
    edges_of,
    graph_chains,
    line_corners,
    midline,
    pool_nodes,
    prune_spurs,
    spanning_forest,
)
from .parameters import LineParameters
from .smoothing import smooth_lines

__all__ = ["feature_lines", "lines_from_result", "FeatureLines", "LineParameters"]


@dataclass
class FeatureLines:
    """Polylines over shared vertices.

    vertices: (V, 3) float64, in the unit and frame of the input points;
    lines: list of (n_i,) int64 vertex indices, in order; a line that ends
    where it starts (first == last) is closed; corners: (C,) int64 indices
    of the vertices where two or more lines meet; spacing: the h used.
    """
    vertices: np.ndarray
    lines: list
    corners: np.ndarray
    spacing: float
    seconds: float = 0.0
    params: LineParameters = field(default_factory=LineParameters)

    @property
    def closed(self) -> np.ndarray:
        """(L,) bool: the lines that are closed loops."""
        return np.array([len(l) > 2 and l[0] == l[-1] for l in self.lines], dtype=bool)

    def lengths(self) -> np.ndarray:
        """(L,) float64 length of each line, in the unit of the points."""
        return np.array([np.linalg.norm(np.diff(self.vertices[l], axis=0), axis=1).sum()
                         for l in self.lines], dtype=np.float64)

    def polylines(self) -> list:
        """The lines as a list of (n_i, 3) float64 position arrays."""
        return [self.vertices[l] for l in self.lines]

    def summary(self) -> str:
        return (f"lines {len(self.lines)} ({int(self.closed.sum())} closed), total length "
                f"{self.lengths().sum():.4g}, corners {len(self.corners)}, "
                f"seconds {self.seconds:.2f}")


def feature_lines(points, is_feature, kind, params: LineParameters = LineParameters(),
                  spacing: Optional[float] = None,
                  progress: Optional[Callable[[float], None]] = None,
                  cancel: Optional[Callable[[], bool]] = None) -> FeatureLines:
    """Chain the feature points of a cloud into polylines (see the module doc).

    points: (N, 3) positions, any unit; is_feature: (N,) bool and kind: (N,)
    int (2 = corner), as in ``core.detect``'s result. spacing: the sample
    spacing h in the unit of the points (default: the cloud's median spacing,
    ``neighbourhoods.typical_spacing``). progress / cancel as for detect:
    cancel makes the run raise ``core.progress.Cancelled``.
    Raises ValueError (one line) for mismatched arrays or bad parameters.
    """
    t0 = time.perf_counter()
    params = params.validated()
    p = np.asarray(points, dtype=np.float64)
    feat = np.asarray(is_feature, dtype=bool)
    kinds = np.asarray(kind)
    if p.ndim != 2 or p.shape[1] != 3 or feat.shape != (len(p),) or kinds.shape != (len(p),):
        raise ValueError(f"points (N x 3), is_feature and kind (N) must match; got "
                         f"{p.shape}, {feat.shape}, {kinds.shape}")
    if spacing is None:
        from ..detect.neighbourhoods import typical_spacing
        spacing = typical_spacing(p)
    h = float(spacing)
    prog = Progress(progress, cancel)
    empty = FeatureLines(np.zeros((0, 3)), [], np.zeros(0, dtype=np.int64), h,
                         time.perf_counter() - t0, params)
    fp = p[feat]
    if len(fp) < 2 or not h > 0:
        return empty
    corner_pt = kinds[feat] == KIND_CORNER

    prog.stage(0.0, 0.3)
    mid = midline(fp, params.band_radius * h)
    prog.tick(0.5)
    nodes, node_corner = pool_nodes(mid, fp, corner_pt, params.cell * h, params.corner_radius * h)
    prog.stage(0.3, 0.6)
    edges = spanning_forest(nodes, params.link_radius * h)
    prog.tick(0.5)
    edges = prune_spurs(len(nodes), edges, nodes, node_corner, params.spur_length * h)
    prog.stage(0.6, 0.8)
    edges = bridge_gaps(nodes, edges, params.gap * h, np.radians(params.gap_angle_deg),
                         2.0 * h, prog)
    edges = prune_spurs(len(nodes), edges, nodes, node_corner, params.spur_length * h)
    nodes, node_corner, edges = contract_junctions(nodes, node_corner, edges,
                                                    params.junction_length * h)
    prog.stage(0.8, 1.0)
    chains = graph_chains(len(nodes), edges)
    chains = graph_chains(len(nodes), edges_of(drop_parallel(chains, nodes, params.gap * h)))
    chains = split_turns(chains, nodes, np.radians(params.split_angle_deg),
                          params.turn_span * h)
    chains = join_collinear(chains, nodes, params.gap * h, np.radians(params.gap_angle_deg),
                             params.turn_span * h, params.junction_gap * h)
    chains = drop_short(chains, nodes, params.min_length * h)
    prog.tick(0.5)
    vertices, lines = compact_lines(nodes, chains)
    vertices = smooth_lines(vertices, lines, params.smooth_iterations, params.smooth_tolerance * h)
    corners = line_corners(lines)
    prog.finish()
    return FeatureLines(vertices, lines, corners, h, time.perf_counter() - t0, params)


def lines_from_result(points, result, params: LineParameters = LineParameters(), **kwargs):
    """:func:`feature_lines` from a ``core.detect`` result."""
    return feature_lines(points, result.is_feature, result.kind, params, **kwargs)
