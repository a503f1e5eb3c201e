"""Small scenes for the Blender tests, built through bpy, and helpers to
drive the modal runs with plain event objects. bench/blender_ticks.py and
tools/matrix_check.py use them too, so they need only numpy and core's
scipy-free modules besides the bpy passed in."""

import threading
import time
from contextlib import contextmanager
from types import SimpleNamespace

import numpy as np

from tools.blender_harness import ADDON_MODULE  # noqa: F401  (the test modules import it from here)


def link_object(bpy, name: str, data, active: bool = True):
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    if active:
        bpy.context.view_layer.objects.active = obj
        obj.select_set(True)
    return obj


def cloud_object(bpy, name: str, points: np.ndarray, active: bool = True):
    """A vertex-only mesh object: a point cloud as most importers make it."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(points))
    mesh.vertices.foreach_set("co", np.asarray(points, dtype=np.float32).ravel())
    mesh.update()
    return link_object(bpy, name, mesh, active=active)


def busy_points() -> np.ndarray:
    """(N, 3) a cloud whose detection takes seconds, not a fraction of one:
    a cube with a hole, about 105k points, with heavy jitter. For runs that
    must still be going when a test stops them."""
    from core.evaluation import shapes
    points, _ = shapes.cube_with_hole(spacing=0.1)
    return shapes.jitter(points, 0.4, seed=0)


def ridged_sheet(columns: int = 120, rows: int = 120, period: int = 8,
                 turn_deg: tuple = (35.0, 120.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A corrugated sheet sampled on an exact unit grid (arc length across
    the ridges): (points (N, 3), truth (N,) bool, turn (N,) degrees).

    (columns + 1) x (rows + 1) points; a ridge every ``period`` columns,
    the faces turning there by angles spread evenly over ``turn_deg`` (so
    a min_sharpness slider removes them ridge by ridge); ``turn`` is that
    angle on the ridge points, 0 elsewhere. 316 x 316: 100,489 points,
    12,363 of them on 39 ridges.
    """
    ridges = np.arange(period, columns, period)
    turns = np.linspace(*turn_deg, len(ridges))
    # The slope of each strip between ridges, turning up and down in turn
    # so that the sheet stays level overall.
    slopes = np.concatenate([[0.0], np.cumsum(np.radians(turns) * (-1.0) ** np.arange(len(ridges)))])
    slopes -= 0.5 * (slopes.max() + slopes.min())
    strip = np.searchsorted(ridges, np.arange(columns) + 0.5)
    steps = np.stack([np.cos(slopes[strip]), np.sin(slopes[strip])], axis=1)
    xz = np.concatenate([[[0.0, 0.0]], np.cumsum(steps, axis=0)])
    column, row = np.meshgrid(np.arange(columns + 1), np.arange(rows + 1), indexing="ij")
    column, row = column.ravel(), row.ravel()
    points = np.stack([xz[column, 0], row.astype(np.float64), xz[column, 1]], axis=1)
    on_ridge = np.searchsorted(ridges, column)
    truth = np.isin(column, ridges)
    turn = np.where(truth, turns[np.minimum(on_ridge, len(ridges) - 1)], 0.0)
    return points, truth, turn


def grid_mesh(bpy, name: str, points: np.ndarray, columns: int, rows: int, active: bool = True):
    """A quad-grid mesh over :func:`ridged_sheet`'s points (same shape
    arguments): vertices, edges and faces, for edge marks."""
    index = np.arange((columns + 1) * (rows + 1)).reshape(columns + 1, rows + 1)
    quads = np.stack([index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]],
                     axis=-1).reshape(-1, 4)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(points.tolist(), [], quads.tolist())
    mesh.update()
    return link_object(bpy, name, mesh, active=active)


def addon_module(name: str):
    """A module of the installed, enabled add-on, e.g. "operators.detect"."""
    import importlib
    return importlib.import_module(f"{ADDON_MODULE}.{name}")


@contextmanager
def run_in_progress(name: str, fraction: float = 0.0):
    """A stand-in run, registered as in progress on the object ``name``
    until the block ends; yields its job."""
    job = addon_module("operators.job").DetectionJob(None, None, lambda *a, **k: None, Exception)
    job.fraction = fraction
    jobs = addon_module("operators.modal").jobs()
    jobs.add(name, job)
    try:
        yield job
    finally:
        jobs.remove(name)


def detector_props(**overrides):
    """The detect operator's properties at the core's defaults, as a plain
    namespace (for operators.detect.prepare and friends); the installed
    add-on's names, so a new parameter needs no edit here."""
    settings = addon_module("operators.detection_settings")
    values = dict(settings.property_values(settings.Parameters()), select=False,
                  mark_edges="NONE", live_tuning=False)
    values.update(overrides)
    return SimpleNamespace(**values)


def line_props(**overrides):
    """The Feature Lines operator's properties at the core's defaults, as a
    plain namespace (for operators.lines.prepare_lines)."""
    line_settings = addon_module("operators.line_settings")
    d = line_settings.LineParameters()
    values = {name: getattr(d, name) for name in line_settings.LINE_PARAMETER_NAMES}
    values.update(output="CURVE", bevel=0.0, redetect=False)
    values.update(overrides)
    return SimpleNamespace(**values)


def subdivided_cube(bpy, cuts: int = 11):
    """The default cube (side 2), each face a (cuts+1)² quad grid; active."""
    import bmesh
    mesh = bpy.data.meshes.new("Grid Cube")
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=2.0)
    bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=cuts, use_grid_fill=True)
    bm.to_mesh(mesh)
    bm.free()
    return link_object(bpy, "Grid Cube", mesh)


def attribute(data, name: str, dtype):
    attr = data.attributes[name]
    out = np.zeros(len(attr.data), dtype=dtype)
    attr.data.foreach_get("value", out)
    return out


def group_weights(obj, name: str) -> dict:
    group = obj.vertex_groups[name]
    weights = {}
    for v in obj.data.vertices:
        for g in v.groups:
            if g.group == group.index:
                weights[v.index] = g.weight
    return weights


_VALUE_TYPES = {"BOOLEAN": bool, "INT8": np.int32, "INT": np.int32, "FLOAT": np.float32}


def snapshot(obj) -> dict:
    """Everything a run may write, for before/after comparisons."""
    data = obj.data
    state = {"attributes": {}, "groups": [g.name for g in obj.vertex_groups],
             "modifiers": [m.name for m in obj.modifiers],
             "props": {key: repr(data[key].to_dict() if hasattr(data[key], "to_dict") else data[key])
                       for key in data.keys()}}
    for attr in data.attributes:
        if attr.data_type in {"FLOAT_VECTOR"}:
            values = np.zeros(3 * len(attr.data), dtype=np.float32)
            attr.data.foreach_get("vector", values)
        elif attr.data_type in _VALUE_TYPES:
            values = np.zeros(len(attr.data), dtype=_VALUE_TYPES[attr.data_type])
            attr.data.foreach_get("value", values)
        else:
            continue
        state["attributes"][(attr.name, attr.domain, attr.data_type)] = values.tobytes()
    return state


def event(kind, value="NOTHING"):
    """A stand-in for a bpy event: type and value only."""
    return SimpleNamespace(type=kind, value=value)


class Reports:
    """Stands in for an operator's report(): records (kinds, text)."""

    def __init__(self):
        self.items = []

    def __call__(self, kinds, text):
        self.items.append((set(kinds), text))

    def text(self):
        return " | ".join(t for _, t in self.items)


def hold_at_first_step(addon, monkeypatch) -> threading.Event:
    """Make every worker wait at its first progress value strictly between 0
    and 1 until the returned event is set (``drive(..., seen=)`` sets it once
    a timer poll has read such a value). A small cloud can finish between two
    timer polls; with this, a test that progress moves does not depend on the
    machine's speed."""
    seen = threading.Event()
    report = addon.operators.job.DetectionJob._progress

    def held(job, fraction):
        report(job, fraction)
        if 0.0 < fraction < 1.0 and not seen.is_set():
            seen.wait(60.0)

    monkeypatch.setattr(addon.operators.job.DetectionJob, "_progress", held)
    return seen


def wait_for_progress(job, at: float = 0.2, timeout: float = 30.0) -> None:
    """Wait until a started job has reported ``at`` of its progress (by
    then it is into the neighbourhood stages), whatever the machine's speed;
    a test that stops a run mid-way waits for this, not for a fixed time."""
    deadline = time.monotonic() + timeout
    while job.fraction < at and not job.done and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not job.done, "the run ended before it could be stopped"


def drive(bpy, run, timeout=120.0, seen: threading.Event = None):
    """Feed timer events to a ModalRun as Blender would, until it ends:
    (final status, the job's fraction after each timer event). With ``seen``
    (from :func:`hold_at_first_step`), set it once a poll has read a fraction
    between 0 and 1."""
    fractions = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        status = run.handle(bpy.context, event("TIMER"))
        fraction = run.job.fraction
        fractions.append(fraction)
        if seen is not None and 0.0 < fraction < 1.0:
            seen.set()
        if status != {"PASS_THROUGH"}:
            return status, fractions
        assert run.handle(bpy.context, event("MOUSEMOVE")) == {"PASS_THROUGH"}
        time.sleep(0.05)
    raise AssertionError("the run did not end")
