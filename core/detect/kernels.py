"""Compiled kernels for the hot loops: the flatness test (§3), the Gauss
map clustering (§3, eq. 3–4), the cluster analysis (§3, Analysis), the
denoising projection (core/detect/noise.py), the fold test's plane
moments (core/detect/folds.py) and the kNN rows from cells
(core/detect/cell_grid.py), per point, with numba.

numba is optional. Where it imports (the bundled wheels in Blender, the dev
venv), :func:`load` returns this module's compiled functions; where it does
not (a numpy numba does not support, an unbundled install), it returns None
and the numpy paths in core/detect/flatness.py, core/detect/clustering.py,
core/detect/classify.py, core/detect/noise.py and core/detect/folds.py
run. Both give the same results; tests compare them on random and real
neighbourhoods.
``SHARP_FEATURES_KERNELS=numpy`` in the environment forces the numpy paths.

numba compiles the kernels on a machine's first run (measured in
docs/results.md, Speed) and caches the machine code, by default beside this
module. ``SHARP_FEATURES_KERNEL_CACHE`` names another folder: Blender's
extension sets it to its user folder (operators/kernel_cache.py), since its
own folder is replaced at every upgrade and may be read-only.

Why compiled: each stage is a few hundred small operations per point on a
neighbourhood's k(k−1)/2 lines. numpy must spread that over dozens of
whole-array passes per block (one per merge round of the clustering), and on
noisy clouds it spends more time in that bookkeeping than in arithmetic
(the profiles before and after: docs/results.md, Speed).

The kernels release the GIL (``nogil``), so the feature test's threads
(core/detect/classify.py) run them on every core; numba's own parallel layer is
not used, since its default thread pool may not be entered from several
threads at once.
"""

from __future__ import annotations

import os
import threading
from functools import lru_cache

from ..progress import call_polling

ENV = "SHARP_FEATURES_KERNELS"
CACHE_ENV = "SHARP_FEATURES_KERNEL_CACHE"


#: One load at a time: the detector's helper thread, its stages and Blender's
#: start-up load may ask at once, and two compiles side by side would only
#: race for the same cache files.
_LOADING = threading.Lock()


@lru_cache(maxsize=1)
def _compiled():
    with _LOADING:
        try:
            numba_kernels = _import_kernels(os.environ.get(CACHE_ENV, "").strip())
            _try_each(numba_kernels)
        except Exception:  # no numba, numba refusing this numpy, or a failed compile
            return None
        return numba_kernels


def _import_kernels(cache_dir: str):
    """core/detect/numba_kernels.py, imported with numba's cache in
    ``cache_dir`` when one is given. numba picks a function's cache folder
    when the function is decorated, from ``numba.config.CACHE_DIR``, so it
    is set for the import alone and then given back: other users of numba
    in the same process (other add-ons) keep theirs."""
    if not cache_dir:
        from . import numba_kernels
        return numba_kernels
    import numba
    before = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = cache_dir
    try:
        from . import numba_kernels
    finally:
        numba.config.CACHE_DIR = before
    return numba_kernels


def _try_each(k) -> None:
    """Run each kernel once on a tiny input: it loads their machine code
    (from numba's cache, or compiles it the first time on a machine), and a
    kernel that cannot run here fails now, so that the numpy path takes over
    instead of the run failing halfway."""
    import numpy as np

    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], dtype=np.float64)
    centres = np.zeros(1, dtype=np.int64)
    nbr = np.array([[1, 2, 3]], dtype=np.int64)
    k.deviation(points, centres, nbr, 3, 0.17, np.empty(1))
    k.flat_flags(points, centres, nbr, 3, 0.17, 0.2, np.empty(1, dtype=bool))
    k.deviation_levels(points, centres, nbr, 3, np.array([3], dtype=np.int64), 0.17,
                       np.empty((1, 1)))
    k.repeated_share(points, centres, nbr, 3, 0.17, 0.99, np.empty(1))
    k.project_to_planes(points, np.array([[0, 1, 2, 3]], dtype=np.int64), np.empty((1, 3)))
    k.plane_moments(points, np.array([[0, 1, 2, 3]], dtype=np.int64), 2, np.empty(1), np.empty(1))
    lines = np.zeros((1, 3, 3))
    lines[0, :, 2] = 1.0
    k.cluster_labels(lines, np.ones((1, 3), dtype=bool), np.full(1, 0.1),
                     np.empty((1, 3), dtype=np.int64))
    k.cluster_merges(lines, np.ones((1, 3), dtype=bool), 0.05, 0.07, 0.1,
                     np.empty((1, 3), dtype=np.int64), np.empty((1, 3), dtype=np.int64),
                     np.empty((1, 3), dtype=np.int64),
                     np.empty((1, 3), dtype=np.int64), np.empty((1, 3)),
                     np.empty(1, dtype=np.int64), np.empty(1, dtype=np.int64))
    one = np.zeros(1, dtype=np.int64)
    everyone = np.arange(4, dtype=np.int64)
    rings = np.zeros((2, 9), dtype=np.int64)
    for dtype in (np.int64, np.int32):  # the kNN rows and the fold test's wider rows
        k.grid_nearest(points, everyone, one, np.array([0, 4], dtype=np.int64),
                       np.array([0, 1], dtype=np.int64), np.zeros(3), 2.0,
                       np.ones(3, dtype=np.int64), rings, rings, points, everyone, everyone, 2, 1, 100,
                       np.empty((4, 1), dtype=dtype), np.empty(4, dtype=bool))
    k.bounds(points, np.empty(3), np.empty(3))
    k.cell_keys(points, np.arange(3), np.zeros(3), 2.0, np.ones(3, dtype=np.int64),
                np.empty((4, 3)), np.empty(4, dtype=np.int64))
    labels = np.zeros((1, 3), dtype=np.int64)
    pairs = np.array([0, 0, 1], dtype=np.int64), np.array([1, 2, 2], dtype=np.int64)
    k.analyse_points(points, np.ones(4), nbr, centres, lines, np.ones((1, 3), dtype=bool), labels,
                     np.full(1, 0.1), *pairs, 0.05, 4, 0.3, 0.05, 2.5, 0.2, 0.6, 2.0, 3.0, 150.0,
                     centres, np.zeros(1, dtype=bool), np.zeros(1, dtype=np.int8),
                     np.full(1, 180.0, dtype=np.float32), np.empty((1, 1)), False)


def load(tick=None):
    """The compiled kernels (the module core/detect/numba_kernels.py, its
    machine code loaded), or None where numba is missing, fails, or is turned off.
    The detector calls this once on a helper thread at its start, so that
    the loading overlaps the kd-tree work, which releases the GIL.

    tick: called about every 0.05 s while the loading is still going on
    (a first compile takes seconds, docs/results.md, In Blender), so that a
    caller's cancel check keeps its 0.2 s promise; it may raise to stop the
    wait (the loading itself goes on and is cached)."""
    if os.environ.get(ENV, "").strip().lower() in ("numpy", "0", "off", "no"):
        return None
    if tick is None or _compiled.cache_info().currsize:
        return _compiled()
    return call_polling(_compiled, tick, 0.05)


def backend() -> str:
    """"numba x.y" or "numpy": which implementation the detector runs."""
    k = load()
    return f"numba {k.numba.__version__}" if k is not None else "numpy"

