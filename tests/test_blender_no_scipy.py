"""Without a working scipy the add-on still registers, and says what is wrong.

That happens when a platform wheel is missing, or another extension put a
scipy built for another numpy into the shared wheel folder. Simulated here
with a scipy package that fails to import, first on the path, in a separate
bpy process with its own temporary user folder (tools/blender_harness.py).
"""

import subprocess
import sys
import textwrap

from tools.blender_harness import child_environment

SCRIPT = textwrap.dedent('''
    import sys
    from tools.blender_harness import install, use_temporary_resources
    use_temporary_resources("sharp-features-noscipy-")
    import bpy
    import numpy as np
    module = install(sys.argv[1])
    assert module in bpy.context.preferences.addons, "registered without scipy"
    assert hasattr(bpy.types, "VIEW3D_PT_sharp_features")
    problem = sys.modules[module].operators.runtime.core_problem()
    print("PROBLEM", problem)
    bpy.ops.wm.read_homefile(use_empty=True)
    mesh = bpy.data.meshes.new("Cloud")
    mesh.vertices.add(100)
    mesh.vertices.foreach_set("co", np.random.default_rng(0).random(300).astype(np.float32))
    obj = bpy.data.objects.new("Cloud", mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    try:
        bpy.ops.object.detect_sharp_features()
    except RuntimeError as exc:
        print("REFUSED", str(exc).splitlines()[0])
    print("WRITTEN", "sharp_feature" in mesh.attributes)
''')


def test_addon_registers_and_explains_when_scipy_fails_to_import(extension_zip, tmp_path):
    broken = tmp_path / "broken" / "scipy"
    broken.mkdir(parents=True)
    (broken / "__init__.py").write_text(
        'raise ImportError("numpy.core.multiarray failed to import")\n')
    proc = subprocess.run([sys.executable, "-c", SCRIPT, extension_zip], capture_output=True,
                          text=True, env=child_environment(str(tmp_path / "broken")), timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    lines = {line.split(" ", 1)[0]: line.split(" ", 1)[1] for line in proc.stdout.splitlines()
             if line.split(" ", 1)[0] in {"PROBLEM", "REFUSED", "WRITTEN"}}
    assert "can't load scipy" in lines["PROBLEM"]
    assert "numpy.core.multiarray failed to import" in lines["PROBLEM"]
    assert "Install the extension zip made for this platform" in lines["PROBLEM"]
    assert "can't load scipy" in lines["REFUSED"]
    assert lines["WRITTEN"] == "False"
    assert "Traceback" not in proc.stdout + proc.stderr
