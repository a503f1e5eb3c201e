"""The README's main job (``make demo``) end to end, into a temporary folder."""

import os
import subprocess
import sys

from testdata import REPO
from tools.blender_harness import child_environment


def test_demo_builds_detects_makes_lines_saves_and_renders(tmp_path, blank):
    bpy = blank
    proc = subprocess.run([sys.executable, os.path.join(REPO, "tools", "demo.py"),
                           "--out", str(tmp_path)], capture_output=True, text=True,
                          env=child_environment(), timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = [line for line in proc.stdout.splitlines() if line.startswith("part: ")]
    assert summary, proc.stdout[-2000:]
    print(summary[0])
    words = summary[0].split()
    points, features = int(words[1]), int(words[3])
    assert 15000 < points < 30000 and 0.02 * points < features < 0.12 * points
    png = tmp_path / "demo_part.png"
    assert png.exists() and png.stat().st_size > 50_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    blend = tmp_path / "demo_part.blend"
    lines = [line for line in proc.stdout.splitlines() if line.startswith("lines: ")]
    assert lines, proc.stdout[-2000:]
    print(lines[0])
    count = int(lines[0].split()[1])
    assert 12 <= count <= 80
    lines_png = tmp_path / "demo_lines.png"
    assert lines_png.exists() and lines_png.stat().st_size > 50_000
    assert lines_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert lines_png.read_bytes() != png.read_bytes()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    obj = bpy.data.objects["Part Scan"]
    assert len(obj.data.vertices) == points and len(obj.data.polygons) == 0
    assert obj.data["sharp_features_summary"]["features"] == features
    assert "sharp_feature" in obj.data.attributes and "SharpFeatures" in obj.vertex_groups
    assert [m.name for m in obj.modifiers] == ["SharpFeatures Display"]
    assert bpy.context.scene.render.engine == "CYCLES"
    curve = bpy.data.objects["Part Scan_feature_lines"]
    assert curve.type == "CURVE" and len(curve.data.splines) == count
    assert curve.data.bevel_depth > 0 and curve.data.materials[0].name == "SharpFeatures Ink"
