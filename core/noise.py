"""The cloud's noise floor on the Gauss sphere, and the thresholds it sets.

Why a straightforward reading fails on noisy clouds: the Gauss map is made of
the normals of triangles (p, p_i, p_j) over nearest neighbours, whose edges
are one to three sample spacings long. A position error ε tilts such a normal
by about ε / (edge · sin angle): on the paper's cube-with-hole at 0.4 % noise
the lines of a flat point spread by a median of 6°, at 0.8 % by 12°. The
paper's fixed thresholds (flatness about 13°, σ from 0.1 rad = 5.7°) are
below that spread, so the flatness test passes almost nothing and the
clustering splits one noisy plane into several "faces".

The fix: measure the spread and let it set the floor. For a deterministic
sample of the cloud, the median angle of each point's lines to their
principal axis is taken at each neighbourhood size k; a low quantile of it
over the sample (the first quartile) is the noise floor ν(k). The flattest
quarter of a cloud is smooth surface in any part or scan, so ν is the
spread that noise alone gives, not the spread of thin walls, fillets or
features; a clean CAD part gives 0, and then the paper's values hold
unchanged. The clustering never uses a σ below
``noise_sigma_factor · ν(k)``, and the flatness threshold is never below
``noise_flatness_factor · ν(k)``.
"""

from __future__ import annotations

import numpy as np

from .flatness import line_deviation
from .gauss_map import triangle_lines

#: Points sampled for the estimate; enough for a stable median, cheap at any N.
SAMPLE_POINTS = 4000


def noise_floor(points: np.ndarray, neighbours: np.ndarray, ks: list[int],
                min_sine: float, quantile: float) -> dict[int, float]:
    """ν(k) in radians for each k in ``ks``: the ``quantile`` over a sample of
    points of the median angle of their lines to the principal axis."""
    n = len(points)
    sample = np.arange(0, n, max(1, n // SAMPLE_POINTS))
    out = {}
    for k in sorted(set(ks)):
        lines, valid = triangle_lines(points, sample, neighbours[sample], k, min_sine)
        dev = line_deviation(lines, valid)
        dev = dev[np.isfinite(dev)]
        out[k] = float(np.quantile(dev, quantile)) if dev.size else 0.0
    return out
