"""Agreement over neighbourhood sizes: the detector at k, k·√2 and 2k, and
a point is a feature where more than half of the runs find it.

The paper fixes one start k (§5: "σ = 0.1 and k = 20 are good initial
values") and the refinement only shrinks it (§4.3). Under noise a single
neighbourhood size errs both ways: a small one sees the noise's tilt in
its triangles, a large one spans two nearby features. Their errors fall on
different points, so the points most sizes agree on are the better answer
(docs/results.md, Agreement over neighbourhood sizes in the code: on the
development corpus fold A 0.480 → 0.515 and fold B 0.466 → 0.484, each
held out).

Each run is the whole detector at its k (``Parameters.scale_ks``), its noise
floor, projection and refinement included, its smallest k and k step
scaled with it (:func:`run_parameters`). The larger runs cluster only as
many lines as the smallest k has (classify.clustered_lines): the distance
matrices of the clustering grow with the square of the lines, and the vote
scores the same with the smaller sets. They take the first run's answer to
whether the cloud is exact (a property of the samples, not of k), and they
do not test the points that the first run finds flat and no feature, which
the vote leaves out.

Arrays in, arrays out: the functions below combine finished runs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .parameters import Parameters
from .tuning import Tuning, gather

#: Each run's share of the progress bar, smallest k first: their measured
#: shares of the vote's time on bench/speed.py's 100k scanner cloud (1.97,
#: 2.95 and 3.67 s on one thread). Fewer scales take the first shares,
#: rescaled.
RUN_SHARES = (0.23, 0.34, 0.43)


def run_parameters(params: Parameters) -> list[Parameters]:
    """The parameters of each run, smallest k first: the detector at
    ``params.scale_ks()``, each run's neighbourhoods f = k_i / k times the
    first's, and so its smallest k and its k step too (rounded; σ's
    schedule stays the paper's), so that a larger run refines over as many
    levels as the first does (docs/results.md, Agreement over
    neighbourhood sizes in the code)."""
    runs = []
    for k in params.scale_ks():
        f = k / params.k
        runs.append(replace(params, k=k, scales=1, k_min=int(round(params.k_min * f)),
                            k_step=int(round(params.k_step * f))))
    return runs


def line_budget(params: Parameters) -> int:
    """The most lines a larger run's test clusters: as many as k has."""
    return params.k * (params.k - 1) // 2


def majority(count: int) -> int:
    """The runs that must find a point: more than half of ``count``."""
    return count // 2 + 1


def run_spans(count: int) -> list[tuple[float, float]]:
    """[start, end) of each of ``count`` runs on the progress bar."""
    shares = np.asarray(RUN_SHARES[:count], dtype=np.float64)
    edges = np.concatenate([[0.0], np.cumsum(shares / shares.sum())])
    edges[-1] = 1.0
    return [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def combine(runs: list, left_out: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The vote of finished runs (core/detect/detector.DetectionResult each,
    smallest k first, the same N points in the same order); left_out (N,)
    bool: points that are no feature whatever the runs say.

    Returns (is_feature, kind, angle, k, sigma), (N,) each: features where
    more than half of the runs find the point; each one's kind, dihedral
    angle, k and σ are those of the first run, smallest k first, that found
    it (0, 180, 0 and 0 elsewhere, as a single run reports them).
    """
    found = np.stack([r.is_feature for r in runs])                   # (R, N)
    feature = found.sum(axis=0) >= majority(len(runs))
    if left_out is not None:
        feature &= ~left_out
    first = np.argmax(found, axis=0)                                  # first finder (0 if none)
    cols = np.arange(found.shape[1])

    def pick(name, empty, dtype):
        values = np.stack([getattr(r, name) for r in runs])[first, cols]
        return np.where(feature, values, empty).astype(dtype)

    return (feature, pick("kind", 0, np.int8), pick("angle", 180.0, np.float32),
            pick("k", 0, np.int16), pick("sigma", 0.0, np.float32))


def combined_tuning(tuning: Tuning, runs: list, feature: np.ndarray, kind: np.ndarray,
                    angle: np.ndarray, left_out: np.ndarray | None = None) -> Tuning:
    """The vote's answer over the σ range of the smallest run's ``tuning``
    (core/detect/tuning.py): the slider moves that run's σ only, the larger
    runs' answers stay as they are. So a point whose larger runs alone decide
    the vote keeps its answer, and one where the smallest run casts the
    deciding vote follows that run's flips. feature, kind, angle (N,): the
    vote's (:func:`combine`), whose kind and angle a point takes where it is
    a feature of the vote; elsewhere the smallest run's tuning gives them.
    left_out: as for :func:`combine`."""
    others = np.stack([r.is_feature for r in runs[1:]]).sum(axis=0)
    need = majority(len(runs))
    follows = others == need - 1
    base = np.where(follows, tuning.base, others >= need)
    if left_out is not None:
        follows &= ~left_out
        base &= ~left_out
    count = np.diff(tuning.offsets).astype(np.int64)
    keep = follows[tuning.points]
    owner, flip = gather(tuning.offsets[:-1][keep], count[keep])
    point = tuning.points[keep][owner]
    return Tuning.from_flips(base, np.where(feature, kind, tuning.kind),
                             np.where(feature, angle, tuning.angle), point,
                             tuning.flips[flip], tuning.sigma, tuning.method, tuning.floor)
