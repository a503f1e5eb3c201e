"""Live tuning (issue 19): the detector's answer over a range of σ, kept with
the run, so that a slider re-derives the features without running again.

A run with ``tuning=True`` (core/detect/detector.py) also tests its cloud at
every σ of a grid around the run's σ (the paper's sensitivity, §3
Clustering and §4.2): ``GRID`` values spaced by the factor ``2^(1/STEPS)``
from σ/2 to 2σ, with the run's σ at the centre. Only what σ changes is
tested again: the flatness test does not read σ (§3, Flatness), so the flat
points are flat at every σ, and the clustering and cluster analysis run on
the other points only. At each grid σ the run's later steps follow as in a
run of its own (gap filling, folds).

What is stored, per point (N):

- ``mask`` (int32): bit g set where the point is a feature at ``sigmas[g]``;
- ``kind`` (int8, 1 edge, 2 corner) and ``angle`` (float32, degrees, 0 on
  a fold): the run's where the run found a feature, else those of the grid
  σ nearest the run's at which the point is one; 0 and 180 where it is none
  at any.

A slider value s takes the grid σ nearest to it in ratio (at most a factor
2^(1/(2·STEPS)) = 1.023 away); outside the grid, its end. Method "global"
at a grid σ is exactly a fresh global run at that σ. Method "adaptive"
refines each σ's candidates as a run does (§4.3) at only the run's (k, σ)
schedule: the slider moves the first pass (which points are candidates)
and keeps the refinement's verdicts (docs/method.md, Live tuning).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Grid values on each side of the run's σ, and per doubling of σ.
STEPS = 15
GRID = 2 * STEPS + 1
#: The prefix of the stored point attributes' names.
ATTRIBUTE_PREFIX = "sharp_tuning_"


def grid_sigmas(sigma: float) -> np.ndarray:
    """(GRID,) σ · 2^(j/STEPS) for j = -STEPS … STEPS: σ/2 to 2σ, ascending."""
    return sigma * 2.0 ** (np.arange(-STEPS, STEPS + 1) / STEPS)


@dataclass
class Tuning:
    """The stored answer over the grid (see the module docstring).

    sigmas: (G,) float64 radians, ascending; sigma: the run's σ (the centre);
    method: the run's; mask (N,) int32; kind (N,) int8; angle (N,) float32.
    """
    sigmas: np.ndarray
    sigma: float
    method: str
    mask: np.ndarray
    kind: np.ndarray
    angle: np.ndarray

    def attributes(self) -> dict[str, np.ndarray]:
        """The per-point arrays to store, by attribute name."""
        return {ATTRIBUTE_PREFIX + "mask": self.mask, ATTRIBUTE_PREFIX + "kind": self.kind,
                ATTRIBUTE_PREFIX + "angle": self.angle}

    def meta(self) -> dict:
        """The run-wide values to store beside them (plain floats and strings)."""
        return {"tuning_sigmas": [float(s) for s in self.sigmas],
                "tuning_sigma": float(self.sigma), "tuning_method": self.method}

    @classmethod
    def from_stored(cls, attributes: dict, meta: dict) -> "Tuning":
        """The inverse of :meth:`attributes` and :meth:`meta`; KeyError if any is missing."""
        return cls(sigmas=np.asarray(meta["tuning_sigmas"], dtype=np.float64),
                   sigma=float(meta["tuning_sigma"]), method=str(meta["tuning_method"]),
                   mask=np.asarray(attributes[ATTRIBUTE_PREFIX + "mask"], dtype=np.int32),
                   kind=np.asarray(attributes[ATTRIBUTE_PREFIX + "kind"], dtype=np.int8),
                   angle=np.asarray(attributes[ATTRIBUTE_PREFIX + "angle"], dtype=np.float32))

    def level(self, sensitivity: float) -> int:
        """The grid index whose σ is nearest to ``sensitivity`` in ratio."""
        s = max(float(sensitivity), 1e-12)
        return int(np.argmin(np.abs(np.log(self.sigmas) - np.log(s))))

    def live(self, sensitivity: float, min_sharpness: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(is_feature, kind, angle), (N,) each, at σ = ``sensitivity``
        (radians), keeping only the features whose faces turn by at least
        ``min_sharpness`` degrees (180 − angle, as Blender's Sharpness
        measures it); folds (angle 0) are always kept."""
        bit = np.int32(1) << np.int32(self.level(sensitivity))
        feature = (self.mask & bit) != 0
        if min_sharpness > 0:
            feature &= (self.angle == 0.0) | (180.0 - self.angle >= min_sharpness)
        kind = np.where(feature, self.kind, 0).astype(np.int8)
        angle = np.where(feature, self.angle, 180.0).astype(np.float32)
        return feature, kind, angle


def pack(features: list[np.ndarray], kinds: list[np.ndarray], angles: list[np.ndarray],
         centre: int, sigmas: np.ndarray, sigma: float, method: str) -> Tuning:
    """A Tuning from the per-level answers (G lists of (N,) arrays); each
    point's kind and angle are those of the level nearest ``centre`` at
    which it is a feature."""
    n = len(features[0])
    mask = np.zeros(n, dtype=np.int32)
    for g, f in enumerate(features):
        mask |= np.where(f, np.int32(1) << np.int32(g), np.int32(0)).astype(np.int32)
    kind = np.zeros(n, dtype=np.int8)
    angle = np.full(n, 180.0, dtype=np.float32)
    done = np.zeros(n, dtype=bool)
    # Nearest the centre first, the lower side before the upper on a tie.
    for g in sorted(range(len(features)), key=lambda g: (abs(g - centre), g)):
        take = features[g] & ~done
        kind[take] = kinds[g][take]
        angle[take] = angles[g][take]
        done |= take
    return Tuning(sigmas=np.asarray(sigmas, dtype=np.float64), sigma=float(sigma),
                  method=method, mask=mask, kind=kind, angle=angle)
