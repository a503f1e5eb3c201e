"""The README's live-tuning picture: the demo part at three positions of the
Min Sharpness slider, side by side, from one Detect run.

1. Installs the extension into a temporary user folder (tools/blender_harness.py).
2. Makes tools/demo.py's part (a block with a through hole, a slot and a
   boss) with its front top edge chamfered at 35°, so that its edges turn
   by three angles: 35° (top to chamfer), 55° (chamfer to front) and 90°
   (every other edge). Samples it into a vertex-only cloud as the demo does.
3. Runs Detect Sharp Features once (the defaults, Live Tuning on), turns
   the display on, then sets ``min_sharpness`` to each of
   :data:`POSITIONS` and renders each with Cycles on the CPU (Workbench and
   EEVEE need a display), the slider's value written under the part.
4. Puts the three side by side into ``docs/images/live_tuning.png``.

Run with the repo's venv: ``.venv/bin/python tools/render_live_tuning.py [--out PNG]``.
The Sensitivity slider barely moves this clean part's features (1,202 to
1,257 between σ/2 and 2σ), so the picture shows Min Sharpness, which
removes the edges one angle at a time.
"""

import argparse
import math
import os
import sys
import tempfile
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

# tools/demo.py makes the temporary user folder (removed at exit) and
# imports bpy after it; the install, the part, its sampling and the stage
# are the demo's.
from tools import demo  # noqa: E402

bpy = demo.bpy

#: Min Sharpness values, degrees: every edge; the 55° and 90° ones; the 90° ones.
POSITIONS = (0.0, 45.0, 70.0)
#: The chamfer's angle to the top face, degrees, and its width on the top.
CHAMFER_DEG = 35.0
CHAMFER_WIDTH = 0.8
#: Each panel of the picture, pixels, and Cycles' samples (kept small: a
#: README picture, not a render).
WIDTH, HEIGHT, SAMPLES = 400, 300, 16
#: The camera's focal length, mm: the demo's camera, closer in, so that the
#: part fills a panel.
LENS = 62
OUT = os.path.join(REPO, "docs", "images", "live_tuning.png")


def chamfer(part) -> None:
    """Cut the block's front top edge (y = -1.5, z = 0.6, along x) by a
    plane at CHAMFER_DEG to the top face."""
    theta = math.radians(CHAMFER_DEG)
    normal = np.array([0.0, -math.sin(theta), math.cos(theta)])
    on_plane = np.array([0.0, -1.5 + CHAMFER_WIDTH, 0.6])
    size = 10.0
    bpy.ops.mesh.primitive_cube_add(size=size, location=tuple(on_plane + normal * size / 2),
                                    rotation=(theta, 0.0, 0.0))
    demo._apply_boolean(part, bpy.context.active_object, "DIFFERENCE")


def label(scene, text: str):
    """A dark caption above the part, facing the camera."""
    # The frame's height one unit ahead of the camera (the sensor fits the width).
    camera = scene.camera.data
    frame = camera.sensor_width / camera.lens * scene.render.resolution_y / scene.render.resolution_x
    curve = bpy.data.curves.new("Caption", "FONT")
    curve.body, curve.align_x, curve.size = text, "CENTER", 0.065 * frame
    obj = bpy.data.objects.new("Caption", curve)
    scene.collection.objects.link(obj)
    obj.parent = scene.camera
    obj.location = (0.0, 0.36 * frame, -1.0)  # camera space: one unit ahead, near the top
    ink = bpy.data.materials.new("Caption Ink")
    ink.diffuse_color = (0.05, 0.05, 0.05, 1.0)
    if ink.node_tree is None and hasattr(ink, "use_nodes"):
        ink.use_nodes = True
    bsdf = next(n for n in ink.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (0.02, 0.02, 0.02, 1.0)
    curve.materials.append(ink)
    return obj


def pixels(path: str) -> np.ndarray:
    """(H, W, 4) float RGBA of a PNG, top row first."""
    image = bpy.data.images.load(path)
    w, h = image.size
    flat = np.empty(w * h * 4, dtype=np.float32)
    image.pixels.foreach_get(flat)
    bpy.data.images.remove(image)
    return flat.reshape(h, w, 4)[::-1]


def save_png(rgba: np.ndarray, path: str) -> None:
    """Write (H, W, 4) float RGBA, top row first, as an 8-bit RGB PNG."""
    h, w, _ = rgba.shape
    image = bpy.data.images.new("Live Tuning", w, h, alpha=False)
    image.pixels.foreach_set(np.ascontiguousarray(rgba[::-1]).ravel())
    image.filepath_raw = path
    image.file_format = "PNG"
    image.save()
    bpy.data.images.remove(image)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=OUT, help="the composed PNG")
    out = os.path.abspath(parser.parse_args().out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    if not demo.install():
        return 2
    bpy.ops.wm.read_homefile(use_empty=True)
    part = demo.make_part()
    chamfer(part)
    part = demo.sample_cloud(part)
    bpy.context.view_layer.objects.active = part
    t0 = time.perf_counter()
    if bpy.ops.object.detect_sharp_features(live_tuning=True) != {"FINISHED"}:
        print("error: detection did not finish", file=sys.stderr)
        return 1
    seconds = time.perf_counter() - t0
    bpy.ops.object.sharp_features_display()
    scene = bpy.context.scene
    demo.stage(scene)
    scene.render.resolution_x, scene.render.resolution_y = WIDTH, HEIGHT
    scene.camera.data.lens = LENS
    scene.cycles.samples = SAMPLES
    # Denoised, the few samples make a smooth picture, and a small PNG.
    scene.cycles.use_denoising = True
    panels = []
    with tempfile.TemporaryDirectory(prefix="live-tuning-") as folder:
        for value in POSITIONS:
            t1 = time.perf_counter()
            part.sharp_features.min_sharpness = value
            live_ms = 1000 * (time.perf_counter() - t1)
            features = part.data["sharp_features_summary"]["features"]
            caption = label(scene, f"Min Sharpness {value:.0f}°\n{features:,} features")
            path = os.path.join(folder, f"{value:.0f}.png")
            render_s = demo.render(scene, path)
            bpy.data.objects.remove(caption)
            panels.append(pixels(path))
            print(f"min_sharpness {value:5.1f}: {features} features (written in {live_ms:.1f} ms); "
                  f"render {render_s:.1f} s")
    save_png(np.concatenate(panels, axis=1), out)
    print(f"part: {len(part.data.vertices)} points; Detect with Live Tuning {seconds:.1f} s")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
