"""Live tuning (issue 19): the detector's answer at every σ of a range,
kept with the run, so that a slider re-derives the features without running
again.

A run with ``tuning=True`` (core/detect/detector.py) also finds, for every
point, the σ values from σ/2 to 2σ (``RANGE`` times the run's σ on each
side; σ the paper's sensitivity, §3 Clustering and §4.2) at which its
answer flips. Only what σ changes is tested again: the flatness test does
not read σ (§3, Flatness), so flat points stay flat; the others' first-pass
test is followed exactly over the range (core/detect/sigma_sweep.py), and
the run's later steps are followed from it:

- method "global": the gap filling of core/detect/gap_fill.py, whose
  answer for a point changes only where one of its own or its neighbours'
  answers does, and the folds (which σ does not enter). At any σ of the
  range the stored answer is exactly a fresh global run's there.
- method "adaptive": the refinement (§4.3) is not run again. A run's
  feature that was a first-pass candidate stays a feature while it is a
  first-pass candidate at the slider's σ; the run's other features (kept
  at k_min, gap-filled, folds) stay. So the slider thins the run's
  features towards larger σ and gives them back towards smaller, never
  adding a point the refinement did not accept (docs/results.md, Live
  tuning, measures how near that comes to a fresh adaptive run at σ).

What is stored, per point (N): ``base`` the answer at the range's low end;
``kind`` and ``angle``, the run's where the run found a feature, else those
of the tested σ nearest the run's where the point is one (0 and 180 where
it never is). Beside them, variable in length: ``points`` (P,) the points
whose answer flips, ``offsets`` (P + 1,) and ``flips`` (T,) the σ values
(radians, ascending per point) where each flips: the answer at s is
``base`` flipped once per flip at or below s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The range of σ, as a factor of the run's on either side.
RANGE = 2.0
#: The prefix of the stored arrays' names.
PREFIX = "sharp_tuning_"


@dataclass
class Tuning:
    """The stored answer over [low, high] (see the module docstring).

    low, high, sigma: radians (sigma the run's); method: the run's; floor:
    the σ the noise floor raises every lower σ to (radians, 0 on an exact
    cloud: core/detect/noise.py), below which the answer does not change;
    base (N,) bool; kind (N,) int8; angle (N,) float32; points (P,) int32;
    offsets (P + 1,) int32; flips (T,) float64.
    """
    low: float
    high: float
    sigma: float
    method: str
    floor: float
    base: np.ndarray
    kind: np.ndarray
    angle: np.ndarray
    points: np.ndarray
    offsets: np.ndarray
    flips: np.ndarray

    @classmethod
    def from_flips(cls, base, kind, angle, point, at, sigma: float, method: str,
                   floor: float = 0.0) -> "Tuning":
        """From the flips as (T,) pairs ``point`` and ``at`` in any order."""
        order = np.lexsort((at, point))
        point, at = np.asarray(point)[order], np.asarray(at, dtype=np.float64)[order]
        points, counts = np.unique(point, return_counts=True)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        return cls(low=sigma / RANGE, high=sigma * RANGE, sigma=float(sigma), method=method,
                   floor=float(floor), base=np.asarray(base, dtype=bool), kind=np.asarray(kind, dtype=np.int8),
                   angle=np.asarray(angle, dtype=np.float32), points=points.astype(np.int32),
                   offsets=offsets, flips=at)

    def take(self, index: np.ndarray) -> "Tuning":
        """The answer of points ``index`` (M,): copies of points get theirs."""
        index = np.asarray(index)
        count = np.zeros(len(self.base), dtype=np.int64)
        count[self.points] = np.diff(self.offsets)
        start = np.zeros(len(self.base), dtype=np.int64)
        start[self.points] = self.offsets[:-1]
        owner, flip = gather(start[index], count[index])
        return Tuning.from_flips(self.base[index], self.kind[index], self.angle[index], owner,
                                 self.flips[flip], self.sigma, self.method, self.floor)

    def attributes(self) -> dict[str, np.ndarray]:
        """The per-point arrays to store (N each), by name."""
        return {PREFIX + "base": self.base.astype(np.int8), PREFIX + "kind": self.kind,
                PREFIX + "angle": self.angle}

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of other lengths to store, by name."""
        return {PREFIX + "points": self.points, PREFIX + "offsets": self.offsets,
                PREFIX + "flips": self.flips}

    def meta(self) -> dict:
        """The run-wide values to store (plain floats and strings)."""
        return {"tuning_range": [float(self.low), float(self.high)],
                "tuning_sigma": float(self.sigma), "tuning_method": self.method,
                "tuning_floor": float(self.floor)}

    @classmethod
    def from_stored(cls, attributes: dict, arrays: dict, meta: dict) -> "Tuning":
        """The inverse of attributes(), arrays() and meta(); KeyError when
        one is missing, ValueError when their sizes disagree."""
        low, high = (float(v) for v in meta["tuning_range"])
        out = cls(low=low, high=high, sigma=float(meta["tuning_sigma"]),
                  method=str(meta["tuning_method"]), floor=float(meta["tuning_floor"]),
                  base=np.asarray(attributes[PREFIX + "base"]).astype(bool),
                  kind=np.asarray(attributes[PREFIX + "kind"], dtype=np.int8),
                  angle=np.asarray(attributes[PREFIX + "angle"], dtype=np.float32),
                  points=np.asarray(arrays[PREFIX + "points"], dtype=np.int32),
                  offsets=np.asarray(arrays[PREFIX + "offsets"], dtype=np.int32),
                  flips=np.asarray(arrays[PREFIX + "flips"], dtype=np.float64))
        n = len(out.base)
        if (len(out.kind) != n or len(out.angle) != n or len(out.offsets) != len(out.points) + 1
                or out.offsets[-1] != len(out.flips)
                or (len(out.points) and (out.points.min() < 0 or out.points.max() >= n))):
            raise ValueError("the stored live-tuning arrays do not fit together")
        return out

    def clamped(self, sensitivity: float) -> float:
        """The σ the answer is taken at: ``sensitivity`` within [low, high]."""
        return min(max(float(sensitivity), self.low), self.high)

    def features(self, sensitivity: float) -> np.ndarray:
        """(N,) bool: the answer at σ = ``sensitivity`` (radians, clamped)."""
        s = self.clamped(sensitivity)
        passed = np.concatenate([[0], np.cumsum(self.flips <= s)])
        odd = (passed[self.offsets[1:]] - passed[self.offsets[:-1]]) % 2 == 1
        out = self.base.copy()
        out[self.points[odd]] ^= True
        return out

    def live(self, sensitivity: float, min_sharpness: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(is_feature, kind, angle), (N,) each, at σ = ``sensitivity``
        (radians), keeping only the features whose faces turn by at least
        ``min_sharpness`` degrees (180 − angle, as Blender's Sharpness
        measures it); folds (angle 0) are always kept."""
        feature = self.features(sensitivity)
        if min_sharpness > 0:
            feature &= (self.angle == 0.0) | (180.0 - self.angle >= min_sharpness)
        kind = np.where(feature, self.kind, 0).astype(np.int8)
        angle = np.where(feature, self.angle, 180.0).astype(np.float32)
        return feature, kind, angle


def gather(start: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Runs of a flat array, row by row: row i holds ``count[i]`` items from
    ``start[i]`` (M,) each. Returns (owner, index), (T,) each: every item's
    row and its place in the flat array, rows in order."""
    count = np.asarray(count, dtype=np.int64)
    owner = np.repeat(np.arange(len(count)), count)
    within = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
    return owner, np.repeat(np.asarray(start, dtype=np.int64), count) + within
