"""What the operators need from core/ at run time, loaded on first use.

core's detector needs scipy, which Blender does not ship: the extension
bundles it as a wheel. Importing it lazily keeps the add-on registered when
that import fails (a missing platform wheel, or another extension's scipy
built for another numpy in the shared wheel folder); the operator and the
panel then say what is wrong instead of the add-on failing to load.
"""

from __future__ import annotations

import sys


class CoreUnavailable(RuntimeError):
    """scipy (or numpy) could not be imported; the message says how to fix it."""


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[-1] if text else type(exc).__name__


def load_detector():
    """(detect, Cancelled, typical_spacing) from core, or CoreUnavailable."""
    try:
        # The detector imports scipy at its first kd-tree only (most clouds
        # need none): imported here, a broken scipy is found before a run.
        import scipy.sparse.csgraph  # noqa: F401
        import scipy.spatial  # noqa: F401

        from ..core.detect.detector import Cancelled, detect
        from ..core.detect.neighbourhoods import typical_spacing
    except ImportError as exc:
        py = f"{sys.version_info.major}.{sys.version_info.minor}"
        raise CoreUnavailable(
            f"Sharp Features can't load scipy ({_reason(exc)}). Install the extension zip made "
            f"for this platform and Blender (Python {py}), and remove other add-ons' copies of "
            f"scipy from the extensions' .local/lib folder") from None
    return detect, Cancelled, typical_spacing


def load_lines():
    """(feature_lines, Cancelled) from core, or CoreUnavailable."""
    load_detector()  # the same scipy, and the same message when it is missing
    from ..core.lines.chaining import feature_lines
    from ..core.progress import Cancelled
    return feature_lines, Cancelled


def core_problem():
    """None when the detector can be loaded, else the message to show."""
    try:
        load_detector()
    except CoreUnavailable as exc:
        return str(exc)
    return None
