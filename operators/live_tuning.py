"""Live tuning (issue 19): two sliders per object that re-derive its results
from what the last Detect run stored, without running the detector again.

``Object.sharp_features`` holds them:

- ``sensitivity`` (radians): the σ of the paper. A Detect run with Live
  Tuning sets it to the run's σ. Method Global: exactly the features of a
  fresh Global run at this σ. Method Adaptive: the run's features less those
  that were candidates of its first pass at the run's σ but are none at
  this one; the refinement's verdicts are the run's (docs/method.md, Live
  tuning). Between σ/2 and 2σ of the run; beyond, the nearest end.
- ``min_sharpness`` (degrees, 0 to 180): keeps a feature only where its
  faces turn by at least this much (180 − ``sharp_angle``, as Blender's
  Select Sharp Edges measures Sharpness); folds (angle 0) are always kept.

Setting either, from the panel or from Python, rewrites the results
(blender_data/live_results.py): at 100k points in about 2 ms, 60-odd ms
when the run marked edges (bench/live_tuning.py). Both are Blender data, so
a slider drag is one undo step and the sliders work again after a save and
reload. Nothing happens on an object without a stored answer (an old file,
a run without Live Tuning, cleared) or in Edit Mode, whose mesh would
overwrite the writes on leaving it (leaving and entering it around each
step would cost two mesh conversions a step): the panel greys the sliders
there and says why (:func:`state`, :func:`note`).
"""

from __future__ import annotations

import math

import bpy
from bpy.props import FloatProperty, PointerProperty

from ..core.detect.parameters import Parameters
from .blender_data import live_results, object_data
from .detection_settings import SIGMA_MAX, SIGMA_MIN
from .failures import Failure

#: What :func:`state` answers: the sliders work; results without a stored
#: answer; no results; in Edit Mode; data from a library.
READY, OLD, NONE, EDIT, LINKED = "READY", "OLD", "NONE", "EDIT", "LINKED"
NOTES = {
    OLD: "Run Detect again to tune live",
    EDIT: "Leave Edit Mode to tune live",
    LINKED: "Make the data local to tune live",
}
#: Shown while the slider is past the stored range's ends, where it holds there.
BEYOND_RANGE = "Beyond the stored range: run Detect at this σ for more"
#: Shown while the slider is below the noise floor's σ (in degrees, as the
#: slider shows σ), where a run raises σ to it, so that nothing changes.
BELOW_FLOOR = "Below the noise floor ({:.2f}°): σ is raised to it, so nothing changes"
#: The range's ends are a float32 slider's rounding away from their values.
_RANGE_SLACK = 1e-5


def state(obj) -> str:
    """READY, OLD, NONE, EDIT or LINKED for obj (None: NONE). Cheap: for draw()."""
    summary = object_data.summary_of(obj)
    if summary is None:
        return NONE
    if obj.mode == "EDIT":
        # Edit Mode hides the attributes' values: the summary must tell.
        return EDIT if live_results.NAMES_KEY in summary else OLD
    if not live_results.is_stored(obj):
        return OLD
    if not object_data.is_editable(obj) or not object_data.is_editable(obj.data):
        return LINKED
    return READY


def note(obj, current: str) -> str | None:
    """The line the panel shows under the sliders in state ``current``, or None."""
    if current != READY:
        return NOTES.get(current)
    summary = object_data.summary_of(obj) or {}
    span = summary.get("tuning_range")
    s = getattr(obj, live_results.CONTROLS).sensitivity
    if span and not span[0] * (1 - _RANGE_SLACK) <= s <= span[1] * (1 + _RANGE_SLACK):
        return BEYOND_RANGE
    floor = float(summary.get("tuning_floor", 0.0))
    if s < floor * (1 - _RANGE_SLACK):
        return BELOW_FLOOR.format(math.degrees(floor))
    return None


def retune(obj) -> bool:
    """Rewrite obj's results at its sliders' values; True if written. In
    Edit Mode the sliders go back to the values the results stand at, so
    that they never show what the data does not hold."""
    current = state(obj)
    if current == EDIT:
        applied = live_results.applied(obj)
        if applied is not None:
            live_results.set_controls(obj, *applied)
        return False
    if current != READY:
        return False
    tuning = live_results.stored(obj)
    if tuning is None:
        return False
    controls = getattr(obj, live_results.CONTROLS)
    live_results.write_live(obj, tuning, controls.sensitivity, controls.min_sharpness)
    return True


def _on_change(controls, _context) -> None:
    """The sliders' update: never raises into Blender's UI. A bug's
    traceback goes to the console, and the results go back to the values
    they stood at (write_live computes before it writes, so this is rare)."""
    obj = controls.id_data
    try:
        retune(obj)
    except Exception as exc:
        Failure(exc).report(lambda _kinds, text: print(text), "Sharp Features live tuning")
        applied = live_results.applied(obj)
        if applied is not None:
            live_results.set_controls(obj, *applied)


class SHARPFEATURES_PG_live_tuning(bpy.types.PropertyGroup):
    """The object's live controls (``Object.sharp_features``)."""

    sensitivity: FloatProperty(
        name="Sensitivity", default=Parameters().sigma, min=SIGMA_MIN, max=SIGMA_MAX,
        subtype="ANGLE", precision=3, options=set(), update=_on_change,
        description="σ of the paper, re-derived from the last run without running again "
                    "(from half to twice its σ). Global: the features of a Global run at "
                    "this σ. Adaptive: the first pass at this σ, the run's refinement")
    min_sharpness: FloatProperty(
        name="Min Sharpness (°)", default=0.0, min=0.0, max=180.0, precision=1, options=set(),
        update=_on_change,
        description="Keep only the features whose faces turn by at least this many degrees "
                    "(180 − dihedral angle, as Blender's Sharpness); folds are always kept")


classes = (SHARPFEATURES_PG_live_tuning,)


def register():
    setattr(bpy.types.Object, live_results.CONTROLS,
            PointerProperty(type=SHARPFEATURES_PG_live_tuning))


def unregister():
    delattr(bpy.types.Object, live_results.CONTROLS)
