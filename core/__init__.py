"""Sharp feature detection in point clouds: pure numpy + scipy, no Blender.

Weber, Hahmann & Hagen, "Sharp Feature Detection in Point Clouds", SMI 2010:
the discrete Gauss map of every neighbourhood (§3.3), a flatness test, Gauss
map clustering with average linkage (§3), and the local-adaptive choice of
the sensitivity σ and neighbourhood size k (§4.3); then the feature points
chained into polylines.

    from core import detect, feature_lines, Parameters
    result = detect(points)            # points: (N, 3) array
    result.is_feature, result.kind, result.angle
    lines = feature_lines(points, result.is_feature, result.kind)

The rooms: ``detect/`` the paper's pipeline, ``lines/`` the chaining,
``formats/`` the point and line files, ``evaluation/`` what only the
benchmarks and tests use. This package never imports bpy, so it runs and is
tested without Blender. Importing it needs no scipy either: the detector
(and with it scipy) loads on first use, so the Blender add-on registers and
can explain a broken scipy.
"""

import importlib
import sys

from .detect.parameters import Parameters
from .progress import Cancelled

__all__ = ["detect", "feature_lines", "DetectionResult", "Parameters", "Cancelled"]


# A function, not a lazy attribute: importing the subpackage core.detect binds
# the name ``detect`` here to that subpackage, and this definition, made after
# it, keeps ``from core import detect`` the function.
def detect(points, params: Parameters = Parameters(), progress=None, cancel=None, workers=None,
           tuning=False):
    """Find the sharp feature points of a cloud: :func:`core.detect.detector.detect`."""
    run = _detector(cancel)
    return run(points, params, progress=progress, cancel=cancel, workers=workers, tuning=tuning)


def _detector(cancel):
    """core.detect.detector.detect. Its first import (0.07 s on a 2-core
    machine since scipy waits for the first kd-tree; 0.3 to 0.5 s before)
    runs on a helper thread while ``cancel`` is polled, so that the 0.2 s
    cancel promise holds from the first call of a process on
    (docs/results.md, Speed)."""
    name = __name__ + ".detect.detector"
    if cancel is not None and name not in sys.modules:
        from .progress import Progress
        prog = Progress(None, cancel)
        prog.tick(force=True)
        prog.call(importlib.import_module, name)
    from .detect.detector import detect as run
    return run


_LAZY = {"DetectionResult": ".detect.detector", "feature_lines": ".lines.chaining",
         "lines_from_result": ".lines.chaining", "FeatureLines": ".lines.chaining",
         "LineParameters": ".lines.parameters"}


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
