import os

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED_DATA = os.path.join(os.path.dirname(REPO), "shared", "data")


def shared_path(*parts: str) -> str:
    """A path under ../shared/data; the test is skipped, with the reason, when absent."""
    path = os.path.join(SHARED_DATA, *parts)
    if not os.path.exists(path):
        pytest.skip(f"{path} is absent (../shared/data ships beside the repo in CI only)")
    return path


def random_line_sets(seed: int, B: int = 40, n: int = 120):
    """(lines (B, n, 3), valid (B, n), sigma (B,)): B neighbourhoods' worth of
    lines around four directions each, with a block of exact duplicates (as
    on CAD faces), a few invalid lines and σ from 0.05 to 0.8."""
    import numpy as np
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(B, 4, 3))
    lines = centres[:, rng.integers(0, 4, n)] + rng.normal(scale=0.15, size=(B, n, 3))
    lines[:, :20] = lines[:, :1]
    lines /= np.linalg.norm(lines, axis=2, keepdims=True)
    valid = rng.random((B, n)) > 0.05
    return lines, valid, rng.uniform(0.05, 0.8, size=B)


def scipy_clusters(lines, valid, sigma):
    """(M,) scipy's flat clusters of one point's valid lines: fcluster of
    linkage(..., 'average') cut at σ under the line-angle distance."""
    import numpy as np
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    from core.detect.gauss_map import line_distances
    d = line_distances(lines[None], valid[None])[0][np.ix_(valid, valid)]
    np.fill_diagonal(d, 0.0)
    return fcluster(linkage(squareform(d, checks=False), "average"), sigma, "distance")


def rounded_slab(n: int, radius: float, width: float = 2.0, height: float = 1.0,
                 length: float = 3.0, seed: int = 1):
    """(n, 3) samples, uniform at random, of a rectangular tube (width ×
    height, open along z over ``length``) whose four long edges are rounded
    with ``radius``: fillets that meet their faces tangentially."""
    import numpy as np
    rng = np.random.default_rng(seed)
    straight = [width - 2 * radius, height - 2 * radius] * 2
    arc = np.pi / 2 * radius
    starts = [(-width / 2 + radius, -height / 2), (width / 2, -height / 2 + radius),
              (width / 2 - radius, height / 2), (-width / 2, height / 2 - radius)]
    directions = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    centres = [(width / 2 - radius, -height / 2 + radius), (width / 2 - radius, height / 2 - radius),
               (-width / 2 + radius, height / 2 - radius), (-width / 2 + radius, -height / 2 + radius)]
    s = rng.random(n) * (sum(straight) + 4 * arc)     # arc length round the section
    xy = np.zeros((n, 2))
    start = 0.0
    for side in range(4):
        on = (s >= start) & (s < start + straight[side])
        xy[on] = np.array(starts[side]) + (s[on] - start)[:, None] * np.array(directions[side])
        start += straight[side]
        on = (s >= start) & (s < start + arc)
        a = -np.pi / 2 + side * np.pi / 2 + (s[on] - start) / radius
        xy[on] = np.array(centres[side]) + radius * np.c_[np.cos(a), np.sin(a)]
        start += arc
    return np.c_[xy, (rng.random(n) - 0.5) * length]


def noisy_sheets(noise_spacings: float, seed: int = 1):
    """A plate two spacings thick (shapes.random_box, 20,000 samples), an
    open flat sheet and an open cylinder sheet of the same size and density,
    each moved by noise uniform in a ball of ``noise_spacings`` spacings;
    and that spacing."""
    import numpy as np

    from core.evaluation import shapes
    n, a, b = 20000, 6.0, 4.0
    h = np.sqrt(2 * a * b / n)                 # the plate's two big faces hold most samples
    plate, _ = shapes.random_box(n, (a, b, 2 * h), seed=seed)
    rng = np.random.default_rng(seed)
    u = rng.random((n, 2)) * [a, b]
    flat = np.c_[u, np.zeros(n)]
    radius = 3.0
    cylinder = np.c_[radius * np.sin(u[:, 0] / radius), u[:, 1], radius * np.cos(u[:, 0] / radius)]
    h_sheet = np.sqrt(a * b / n)
    noisy = [shapes.jitter(s, 100 * noise_spacings, seed=seed, radius=r)
             for s, r in ((plate, h), (flat, h_sheet), (cylinder, h_sheet))]
    return noisy, (a, b, 2 * h), h


def bench_corpus():
    """The development corpus's module, bench/corpus.py (its noise model and
    the boxes' true normals)."""
    import sys
    bench = os.path.join(REPO, "bench")
    if bench not in sys.path:
        sys.path.insert(0, bench)
    import corpus
    return corpus


def box_with_normal_noise(seed: int, percent: float, size=(4.0, 3.0, 1.2), n: int = 20000):
    """A random box of the development corpus's kind (shapes.random_box) and
    its truth, each sample moved along its face's normal by Gaussian noise
    of σ = ``percent`` % of the diagonal: the benchmark's noise model, by the
    corpus's own functions (bench/corpus.py), a generator of its own per
    (seed, percent)."""
    import numpy as np

    from core.evaluation import shapes
    corpus = bench_corpus()
    points, truth = shapes.random_box(n, size, seed=seed)
    rng = np.random.default_rng([seed, int(round(percent * 1000))])
    return corpus.along_normals(points, corpus._box_normals(points, size), percent, rng), truth
