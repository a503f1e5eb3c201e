"""Sharp feature detection in point clouds: pure numpy + scipy, no Blender.

Weber, Hahmann & Hagen, "Sharp Feature Detection in Point Clouds", SMI 2010:
the discrete Gauss map of every neighbourhood (§3.3), a flatness test, Gauss
map clustering with average linkage (§3), and the local-adaptive choice of
the sensitivity σ and neighbourhood size k (§4.3).

    from core import detect, Parameters
    result = detect(points)            # points: (N, 3) array
    result.is_feature, result.kind, result.angle

This package never imports bpy, so it runs and is tested without Blender.
Importing it needs no scipy either: the detector (and with it scipy) loads on
first use, so the Blender add-on registers and can explain a broken scipy.
"""

from .parameters import Parameters

__all__ = ["detect", "DetectionResult", "Parameters", "Cancelled"]


def __getattr__(name):
    if name in ("detect", "DetectionResult", "Cancelled"):
        from . import detector
        return getattr(detector, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
