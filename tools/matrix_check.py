"""One Blender of the test matrix: install the zip, run the operator, check.

Run by tools/test_matrix.py with the python of a venv that holds one bpy and
no scipy of its own, so that the zip's bundled wheel is the only scipy there:

    python tools/matrix_check.py ZIP [--refuses OTHER_ZIP ...]

First each OTHER_ZIP, one made for other Blender versions, must be refused
by Blender's own version check, with a message that names the bound of the
zip's manifest that leaves this Blender out, and leave nothing installed.
Then ZIP is installed and run.

Prints one JSON line: blender, python, numpy, scipy (as imported inside
Blender), the scipy path, the detector's kernels (numba or numpy), the zip,
the refused zips with Blender's messages, the checks that failed, and
seconds. Exit code 0 when every check passed. Of the repo it imports only
the Blender harness (tools/blender_harness.py), the test scenes
(tests/blender_scenes.py) and core.evaluation.shapes, none of which needs
scipy.
"""

import argparse
import importlib
import json
import os
import sys
import time
import traceback
import zipfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [REPO, os.path.join(REPO, "tests")]

from tools.blender_harness import ADDON_MODULE as ADDON  # noqa: E402
from tools.blender_harness import REPOSITORY, HarnessError, install, use_temporary_resources, zip_manifest  # noqa: E402

# The installed extension and its wheels (0.4 GB), removed at exit.
RESOURCES = use_temporary_resources("sharp-features-matrix-")

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from blender_scenes import attribute, cloud_object, subdivided_cube  # noqa: E402
from core.evaluation import shapes  # noqa: E402


def check(failures: list, ok: bool, what: str) -> None:
    if not ok:
        failures.append(what)


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in text.split("."))


def refusal(failures: list, zip_path: str) -> dict:
    """Installs a zip that this Blender must refuse; {zip, message}, the
    message being the installer's error lines ('' when it was not refused)."""
    name = os.path.basename(zip_path)
    inside = zip_manifest(zip_path)
    low, high = inside["blender_version_min"], inside.get("blender_version_max")
    # The bound that leaves this Blender out: the message must name it.
    if bpy.app.version < _version(low):
        bound = low
    elif high is not None and bpy.app.version >= _version(high):  # the maximum is exclusive
        bound = high
    else:
        failures.append(f"{name} is for Blender {low} to {high or '...'}, so for this one too")
        return {"zip": name, "message": ""}
    try:
        install(zip_path)
        message = ""
    except HarnessError as exc:
        message = "\n".join(str(exc).splitlines()[1:])
    check(failures, message != "", f"{name} refused, with a message")
    check(failures, not message or f"({bound})" in message, f"{name}: the refusal names {bound}")
    repository = next(r.directory for r in bpy.context.preferences.extensions.repos if r.module == REPOSITORY)
    # The extension's folder, or the one it is unpacked into first (<id>@).
    left = [n for n in os.listdir(repository) if n.startswith(inside["id"])] if os.path.isdir(repository) else []
    check(failures, ADDON not in bpy.context.preferences.addons and not left,
          f"{name}: nothing installed" + (f" (found {', '.join(left)})" if left else ""))
    return {"zip": name, "message": message}


def run(zip_path: str, refused: list[str]) -> dict:
    info = {"blender": bpy.app.version_string, "python": sys.version.split()[0],
            "resources": RESOURCES, "zip": os.path.basename(zip_path)}
    failures: list[str] = []
    t0 = time.perf_counter()
    # First: once this Blender's own zip is installed, "nothing installed" could not be told.
    info["refused"] = [refusal(failures, path) for path in refused]
    names = zipfile.ZipFile(zip_path).namelist()
    # The add-on must run without what only the tests and benchmarks use.
    check(failures, not any(n.startswith("core/evaluation/") for n in names), "no core/evaluation/ in the zip")
    install(zip_path)  # raises, and so fails the run, unless installed and enabled
    import scipy  # from the extension's bundled wheel, once enabled
    info.update(numpy=np.__version__, scipy=scipy.__version__,
                scipy_path=os.path.dirname(scipy.__file__))
    check(failures, scipy.__file__.startswith(RESOURCES), "scipy is the bundled wheel")
    import scipy.spatial  # noqa: F401  (the compiled part the detector uses)
    # The compiled kernels, from the bundled numba where the zip has it.
    kernels = importlib.import_module(ADDON + ".core.detect.kernels")
    info["kernels"] = kernels.backend()
    if any(n.startswith("wheels/sharp_features_kernels-") for n in names):
        # The kernels compiled ahead of time, from their wheel: numba is then
        # not even imported (where the processor has x86-64-v3's flags).
        ahead = kernels._ahead_of_time()
        info["kernels_ahead_of_time"] = ahead is not None
        check(failures, ahead is not None and info["kernels"].endswith(", ahead of time"),
              "the kernels' wheel loads")
    elif any(n.startswith("wheels/numba-") for n in names):
        import numba
        check(failures, info["kernels"].startswith("numba")
              and numba.__file__.startswith(RESOURCES), "numba is the bundled wheel")

    bpy.ops.wm.read_homefile(use_empty=True)
    points, truth = shapes.cube(23)  # 24 samples along each edge
    cloud = cloud_object(bpy, "Cloud", points)
    mesh = cloud.data
    check(failures, bpy.ops.object.detect_sharp_features() == {"FINISHED"}, "cloud run")
    feature = attribute(mesh, "sharp_feature", bool)
    kind = attribute(mesh, "sharp_kind", np.int32)
    check(failures, (feature == truth).all(), "cloud features are the cube's edges")
    check(failures, (kind == 2).sum() == 8, "8 corners")
    group = cloud.vertex_groups.get("SharpFeatures")
    check(failures, group is not None, "vertex group")
    check(failures, bpy.ops.object.sharp_features_display() == {"FINISHED"}, "cloud display on")
    evaluated = cloud.evaluated_get(bpy.context.evaluated_depsgraph_get())
    if hasattr(evaluated, "evaluated_geometry"):  # Blender 4.3+
        geometry = evaluated.evaluated_geometry()
        drawn = [len(r.pointcloud.points) for r in geometry.instance_references()
                 if r.pointcloud is not None]
        check(failures, sum(drawn) == len(points) and len(drawn) == 3,
              "display draws every point, in three parts by kind")
    else:
        check(failures, len(evaluated.data.vertices) == len(points), "display keeps the mesh")
    check(failures, bpy.ops.object.sharp_features_display() == {"FINISHED"}, "cloud display off")
    check(failures, bpy.ops.object.sharp_features_to_curves() == {"FINISHED"}, "feature lines")
    curves = bpy.data.objects.get("Cloud_feature_lines")
    check(failures, curves is not None and curves.type == "CURVE"
          and 1 <= len(curves.data.splines) <= 12, "the cube's lines: one curve, 12 splines at most")
    bpy.context.view_layer.objects.active = cloud
    check(failures, bpy.ops.object.detect_sharp_features() == {"FINISHED"}, "rerun")
    check(failures, [g.name for g in cloud.vertex_groups] == ["SharpFeatures"], "rerun replaces")

    cube = subdivided_cube(bpy, cuts=11)
    grid = cube.data
    for mode in ("SHARP", "FREESTYLE"):
        check(failures, bpy.ops.object.detect_sharp_features(mark_edges=mode) == {"FINISHED"},
              f"mesh run {mode}")
        check(failures, grid["sharp_features_summary"]["marked_edges"] == 144,
              f"{mode}: the 12 x 12 cube edge segments marked")
    check(failures, attribute(grid, "sharp_edge", bool).sum() == 144, "sharp_edge attribute")
    if "use_freestyle_mark" in bpy.types.MeshEdge.bl_rna.properties:
        marked = sum(e.use_freestyle_mark for e in grid.edges)
    else:
        marked = attribute(grid, "freestyle_edge", bool).sum()
    check(failures, marked == 144, "Freestyle marks where this Blender keeps them")
    check(failures, bpy.ops.object.sharp_features_display() == {"FINISHED"}, "display on")
    check(failures, bpy.ops.object.clear_sharp_features() == {"FINISHED"}, "clear")
    check(failures, "SharpFeatures Display" not in bpy.data.node_groups, "display removed")
    info["failures"] = failures
    info["seconds"] = round(time.perf_counter() - t0, 1)
    return info


def main() -> int:
    parser = argparse.ArgumentParser(description="One Blender of the test matrix.")
    parser.add_argument("zip", help="the zip made for this Blender: installed and run")
    parser.add_argument("--refuses", action="append", default=[], metavar="ZIP",
                        help="a zip for other Blender versions, which this one must refuse")
    args = parser.parse_args()
    try:
        info = run(args.zip, args.refuses)
    except Exception as exc:  # report it in the table, as a failure
        info = {"blender": bpy.app.version_string, "python": sys.version.split()[0],
                "resources": RESOURCES, "failures": [f"{type(exc).__name__}: {exc}"], "seconds": 0.0,
                "trace": traceback.format_exc()[-1500:]}
    print("MATRIX " + json.dumps(info), flush=True)
    return 0 if not info["failures"] else 1


if __name__ == "__main__":
    sys.exit(main())
