"""The paper's pipeline (Weber, Hahmann & Hagen, SMI 2010), one module a step.

- ``detector``: ``detect()``, the whole run, and ``DetectionResult``;
- ``parameters``: every parameter, with the paper's defaults;
- ``neighbourhoods``: kNN and local sample spacing;
- ``noise``: the noise floor and the projection of noisy clouds;
- ``gauss_map``: the triangles' normals as lines (§3.3);
- ``flatness``: the flatness test (§3, Flatness);
- ``clustering``: average-linkage clustering of the Gauss map (§3, eq. 3–4);
- ``analysis``: the clusters as faces, edges and corners (§3, Analysis);
- ``classify``: one feature test of many points at one (k, σ);
- ``adaptive``: the local-adaptive refinement (§4.3);
- ``folds``: the rims of sheets thinner than a neighbourhood;
- ``gap_fill``: feature points between detections on inexact clouds;
- ``feature_edges``: the mesh edges that follow the features;
- ``kernels``, ``numba_kernels`` and ``numba_analysis``: the compiled hot
  loops, with numpy as the fallback.

Nothing is imported here, so that ``core`` stays importable without scipy;
import the modules themselves.
"""
