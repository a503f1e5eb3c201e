"""The detector's parameters, in one place, with the paper's defaults.

Every field names where its default comes from: a section of Weber, Hahmann &
Hagen, "Sharp Feature Detection in Point Clouds" (SMI 2010), or, where the
paper leaves a value open, the reason for ours. Angles are radians unless the
name ends in ``_deg``; lengths are in local sample spacings. The measurements
that chose our values are in docs/results.md, "Parameter ablations and
measured alternatives", under each parameter's name.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

METHODS = ("adaptive", "global")
#: The largest neighbourhood any test takes, and the most scales that vote.
MAX_K = 64
MAX_SCALES = 3


@dataclass(frozen=True)
class Parameters:
    #: "adaptive" (§4.3, the paper's method of choice) or "global" (§3 alone).
    method: str = "adaptive"
    #: Neighbourhood size k. For "adaptive" the start value: "σ = 0.1 and k = 20
    #: are good initial values" (§5, local-adaptive method). For "global" the
    #: fixed value.
    k: int = 20
    #: Sensitivity σ (radians, in [0, π/2]): clustering stops when the closest
    #: clusters are further apart (§3, Clustering; §4.2). Start value for
    #: "adaptive" (§5), fixed value for "global".
    sigma: float = 0.1

    # ---- §4.3, the local-adaptive refinement
    #: A candidate whose neighbourhood holds at least this share of candidates
    #: is refined ("a value of 30 % of neighborhood size worked well"). It
    #: holds at the start k and is scaled by sqrt(k_start / k) as k shrinks,
    #: since a feature line's own share of a neighbourhood grows that way
    #: (core/detect/adaptive.py).
    candidate_share: float = 0.30
    #: Each refinement step raises σ by this factor ("raise σ by 10 %").
    sigma_growth: float = 1.10
    #: ... and lowers k by this many neighbours ("reduce the neighborhood size k by one").
    k_step: int = 1
    #: Break conditions: "maximum value for the sensitivity (σ = 1.2), a minimal
    #: size for the neighborhood (k = 8) and a maximum number of iteration steps".
    sigma_max: float = 1.2
    k_min: int = 8
    #: The paper gives no number; 30 steps is more than the k bound allows
    #: with the defaults (20 → 8 is 12 steps), so the bound only guards odd settings.
    max_iterations: int = 30
    #: "The existence of only one or no other feature candidate in the
    #: neighborhood indicates that the candidate is ... an outlier" (§4.3): a
    #: candidate needs at least this many candidate neighbours to stay.
    min_candidate_neighbours: int = 2

    # ---- §3, flatness test and cluster analysis
    #: Flatness threshold on the lines' angles to their principal axis: their
    #: median, and where no noise remedy acts their mean too (the paper: their
    #: "standard deviation"; core/detect/flatness.py says why).
    #: "15 %, which corresponds to an angle of about 13°" (15 % of 90° = 13.5°).
    flatness_deg: float = 13.5
    #: "If two, three or four clusters remain, ... a sharp feature" (§3, Analysis).
    max_clusters: int = 4
    #: "All clusters containing only a few points are discarded" (§3, Analysis).
    #: Our rule, which the paper leaves open: a cluster counts when it holds at
    #: least this share of the point's valid lines. A plane holding m of the k
    #: neighbours gives m(m-1)/2 of the k(k-1)/2 lines; 0.05 keeps a face with
    #: about a quarter of the neighbours (m = 5 of 20) and drops the scattered
    #: lines of triangles that straddle two faces.
    min_cluster_share: float = 0.05
    #: ... and at least this share of the largest cluster: the paper's faces
    #: give "clusters of O(k²/4) identical points" against sparse noise (§3,
    #: Fig. 3), so a cluster far smaller than the largest face is noise, such
    #: as the smeared lines of a face seen from one sample off it.
    min_cluster_relative: float = 0.3
    #: A face's plane must have the other faces' points on one side: at most
    #: this share of their signed distance on the minority side. Our addition:
    #: a plane that cuts through the wedge is no face of it (see
    #: analysis.face_one_sided).
    max_face_mix: float = 0.2
    #: A feature point lies on the feature: within this many local sample
    #: spacings of the line where two of its faces meet (planes fitted to the
    #: faces' neighbours). Our addition: it keeps the "sparse set of points
    #: lying on the sharp feature" that §4.2 asks for (requirement 2) when
    #: noise blurs the Gauss map.
    max_edge_distance: float = 0.6
    #: A feature's faces must meet at a dihedral angle below this (degrees;
    #: 180 turns it off): 150° is a turn of 30°, Blender's default for sharp
    #: edges. Our addition: faces that meet at nearly 180° are one surface
    #: turning gently, such as the rim of a large fillet, where many false
    #: positives of the clean CAD parts lie; it must stay above Table 1's
    #: 140° end of the planes (docs/results.md, max_dihedral_deg).
    max_dihedral_deg: float = 150.0

    #: A corner needs three faces whose normals differ pairwise by more than
    #: this multiple of σ; closer faces are one curved surface split by the
    #: clustering (see analysis.distinct_faces). Our addition; the paper
    #: counts clusters only. MCC does not see it (it decides edge or
    #: corner), but the feature lines do: at 2, the edges' factor, the
    #: NH-Rep part's lines cover 0.944 of its found feature points with
    #: precision 0.883, against 0.957 and 0.891 at 3 (docs/results.md, The
    #: rules of ours left out again).
    corner_min_angle_factor: float = 3.0
    #: ... and an edge needs two faces further apart than this multiple of
    #: σ. Our addition: a sample beside an edge sees one face's lines smeared
    #: over about σ and the clustering may split them into two "faces"; such
    #: a point passed as an edge with a dihedral angle near 180° or near 0°.
    #: 2 keeps Table 1's 140° end of the planes (normals 40° apart), which 3
    #: partly loses (docs/results.md, edge_min_angle_factor).
    edge_min_angle_factor: float = 2.0

    # ---- noise floor (core/detect/noise.py; our addition, see there for why)
    #: ν(k) is this quantile, over the points, of their lines' median spread.
    noise_quantile: float = 0.25
    #: σ and the flatness threshold are never below this multiple of the
    #: lines' noise spread ν(k), and the one-face test's second face stands
    #: this many times out of the first face's scatter. One factor for all
    #: three: they were three until issue 17 (docs/results.md, noise_factor).
    noise_factor: float = 2.5
    #: Where ν(k) exceeds this (degrees), the points are projected onto the
    #: least-squares planes of their ``denoise_k`` nearest neighbours, again
    #: while it still does (core/detect/noise.py); where it still does then,
    #: the k neighbours are taken as every s-th of the k·s nearest, with the
    #: smallest stride s that brings ν(k) down to it: a wider disc whose
    #: triangles noise tilts less. Clean clouds measure far less and are
    #: untouched (docs/results.md, noise_target_deg).
    noise_target_deg: float = 10.0
    denoise_k: int = 16
    #: On every cloud that is not exact (see ``exact_line_share``) the
    #: detections' gaps along a line are filled (core/detect/gap_fill.py): a
    #: point within ``gap_distance`` local spacings of the line of its
    #: detected neighbours (two at least), between their ends, and within
    #: ``gap_reach`` spacings of one of them, is taken too (a distance of 0
    #: turns it off). Our addition: on a noisy cloud each point's test is
    #: decided by the noise as much as by the surface, and a line's
    #: detections come out dotted. The reach keeps points midway between two
    #: parallel lines out; the distance is the best of those tried
    #: (docs/results.md, gap_distance).
    #: Exact clouds keep their holes: there no sample lies close enough to
    #: the feature (the ABC labels have the same holes).
    gap_distance: float = 0.35
    gap_reach: float = 1.5
    #: On noisy clouds (those projected, see ``noise_target_deg``)
    #: the rims of sheets thinner than the neighbourhood are found as well
    #: (core/detect/folds.py): the Gauss map holds lines, so a plate's two
    #: sides are one cluster, and its rim, whose side wall the noise scatters,
    #: looks flat. Over its ``fold_k`` nearest neighbours a point is on such
    #: a rim when their centroid lies off it in their plane, and they lie
    #: more densely in that plane than on one sheet, each test halfway
    #: between its two cases (folds.MIN_OFFSET, folds.MIN_DENSITY_RATIO). Our
    #: addition; the value is the best on the noisy benchmark plate
    #: (docs/results.md, fold_k). The same rows serve the sheets' test on
    #: every cloud that is not exact (core/detect/sheets.py): where they hold
    #: two parallel sheets, a point's neighbours are its own sheet's.
    #: ``fold_k`` 0 turns both tests off; otherwise at least 6.
    fold_k: int = 60
    #: A cloud is exact (samples lying exactly on their surfaces, as the
    #: vertices of a CAD mesh are) when the median point of the noise sample
    #: has ``exact_line_share`` of its lines repeated: another of its lines
    #: within noise.EXACT_LINE_DEG (two triangles in one plane). The share
    #: matters little from 0.1 to 0.3; with any one repeated line (a share
    #: near 0) the fold scores fall by 0.08 and 0.05 (docs/results.md,
    #: Parameter ablations of issue 17). An exact cloud gets no noise floor,
    #: projection or stride: there is no noise, and what raises its ν is
    #: structure, such as a plate two samples thick whose neighbourhoods hold
    #: both sides, or a mesh's uneven vertices. Our addition.
    exact_line_share: float = 0.2
    #: Triangles (p, p_i, p_j) whose angle at p has a sine below this are
    #: near-collinear and their normal is noise; dropped. Scale-free (§3.3 does
    #: not treat degenerate triangles). Left out (0), the fold scores move
    #: by +0.003 and +0.002 only, but the NH-Rep part's lines lose coverage
    #: (0.781 to 0.749, of its found feature points 0.957 to 0.925;
    #: docs/results.md, The rules of ours left out again).
    min_triangle_sine: float = 0.17  # sin 10°

    # ---- agreement over neighbourhood sizes (core/detect/scale_vote.py; ours)
    #: The detector runs at this many neighbourhood sizes, k, k·√2 and 2k, and a
    #: point is a feature where more than half of them find it (1: the paper's
    #: single k). At 3 both folds of the development corpus gain held out
    #: (quick corpus fold A 0.480 → 0.515, B 0.466 → 0.484), at every noise
    #: level, but clean ABC loses (0.873 → 0.863), and a whole process takes
    #: 2.2 to 3.6 times as long (docs/results.md, Agreement over
    #: neighbourhood sizes in the code). So it is off by default.
    scales: int = 1

    def validated(self) -> "Parameters":
        """Return self, or raise ValueError with a one-line reason."""
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, not '{self.method}'")
        if not (isinstance(self.k, int) and 3 <= self.k <= MAX_K):
            raise ValueError(f"k must be a whole number from 3 to {MAX_K}, not {self.k}")
        if not (0.0 < self.sigma <= math.pi / 2):
            raise ValueError(f"sigma must be in (0, π/2] radians, not {self.sigma}")
        if self.method == "adaptive" and (not (0.0 < self.sigma_max <= math.pi / 2)
                                          or self.sigma_max < self.sigma):
            raise ValueError(f"sigma_max must be in [sigma, π/2], not {self.sigma_max}")
        if self.method == "adaptive" and not (isinstance(self.k_min, int) and 3 <= self.k_min <= self.k):
            raise ValueError(f"k_min must be a whole number from 3 to k ({self.k}), not {self.k_min}")
        if not (0.0 < self.candidate_share <= 1.0):
            raise ValueError(f"candidate_share must be in (0, 1], not {self.candidate_share}")
        if not (self.sigma_growth >= 1.0):
            raise ValueError(f"sigma_growth must be at least 1, not {self.sigma_growth}")
        if not (isinstance(self.k_step, int) and self.k_step >= 0):
            raise ValueError(f"k_step must be a whole number >= 0, not {self.k_step}")
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 0):
            raise ValueError(f"max_iterations must be a whole number >= 0, not {self.max_iterations}")
        if not (isinstance(self.max_clusters, int) and self.max_clusters >= 2):
            raise ValueError(f"max_clusters must be a whole number >= 2, not {self.max_clusters}")
        if not (0.0 < self.flatness_deg < 90.0):
            raise ValueError(f"flatness_deg must be in (0, 90), not {self.flatness_deg}")
        if not (0.0 <= self.min_cluster_relative <= 1.0):
            raise ValueError(f"min_cluster_relative must be in [0, 1], not {self.min_cluster_relative}")
        if not (0.0 <= self.min_triangle_sine < 1.0):
            raise ValueError(f"min_triangle_sine must be in [0, 1), not {self.min_triangle_sine}")
        if not (0.0 <= self.min_cluster_share < 0.5):
            raise ValueError(f"min_cluster_share must be in [0, 0.5), not {self.min_cluster_share}")
        if not (isinstance(self.denoise_k, int) and self.denoise_k >= 4):
            raise ValueError(f"denoise_k must be a whole number >= 4, not {self.denoise_k}")
        if not (0.0 < self.exact_line_share <= 1.0):
            raise ValueError(f"exact_line_share must be in (0, 1], not {self.exact_line_share}")
        if not (0.0 < self.max_dihedral_deg <= 180.0):
            raise ValueError(f"max_dihedral_deg must be in (0, 180], not {self.max_dihedral_deg}")
        if not (0.0 <= self.noise_factor < math.inf):
            raise ValueError(f"noise_factor must be a finite number >= 0, not {self.noise_factor}")
        if not (self.edge_min_angle_factor >= 0.0 and self.corner_min_angle_factor >= 0.0):
            raise ValueError("edge_min_angle_factor and corner_min_angle_factor must be >= 0")
        if not (self.gap_distance >= 0.0 and self.gap_reach >= 0.0):
            raise ValueError("gap_distance and gap_reach must be >= 0")
        if not (isinstance(self.fold_k, int) and (self.fold_k == 0 or 6 <= self.fold_k <= 256)):
            raise ValueError(f"fold_k must be 0 (off) or a whole number from 6 to 256, not {self.fold_k}")
        if not (isinstance(self.min_candidate_neighbours, int) and self.min_candidate_neighbours >= 0):
            raise ValueError("min_candidate_neighbours must be a whole number >= 0")
        if not (0.0 < self.noise_quantile < 1.0):
            raise ValueError(f"noise_quantile must be in (0, 1), not {self.noise_quantile}")
        if not (isinstance(self.scales, int) and 1 <= self.scales <= MAX_SCALES):
            raise ValueError(f"scales must be a whole number from 1 to {MAX_SCALES}, not {self.scales}")
        if self.largest_k() > MAX_K:
            raise ValueError(f"scales = {self.scales} runs up to k = {self.largest_k()}, above "
                             f"{MAX_K}: lower k to at most {self.k * MAX_K // self.largest_k()}")
        for field in dataclasses.fields(self):
            # The rest: counts, shares, factors and lengths, none negative.
            value = getattr(self, field.name)
            if isinstance(value, (int, float)) and not value >= 0:
                raise ValueError(f"{field.name} must be a number >= 0, not {value}")
        return self

    def scale_ks(self) -> list[int]:
        """The neighbourhood sizes that vote (``scales``): k·2^(i/2), rounded,
        for i below ``scales``, so each is √2 times the last."""
        return [int(round(self.k * 2.0 ** (i / 2))) for i in range(self.scales)]

    def largest_k(self) -> int:
        return self.scale_ks()[-1]

    def levels(self) -> list[tuple[int, float]]:
        """The (k, σ) schedule of the refinement (§4.3): level 0 is (k, σ), each
        further level lowers k by ``k_step`` and raises σ by ``sigma_growth``,
        up to ``k_min``, ``sigma_max`` and ``max_iterations``."""
        out = [(self.k, self.sigma)]
        if self.method != "adaptive":
            return out
        k, s = self.k, self.sigma
        for _ in range(self.max_iterations):
            k2, s2 = k - self.k_step, s * self.sigma_growth
            if k2 < self.k_min or s2 > self.sigma_max + 1e-12 or (k2, s2) == (k, s):
                break
            k, s = k2, s2
            out.append((k, s))
        return out

