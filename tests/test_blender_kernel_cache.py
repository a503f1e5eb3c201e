"""The compiled kernels are cached in the extension's user folder, so that a
read-only extension folder (a system repository) compiles once, not every
session (operators/kernel_cache.py); and the thread preference
(operators/preferences.py).

Two fresh bpy processes share one temporary user folder: the first installs
the zip, makes the installed extension read-only and detects, which
compiles the kernels (in a child Python, core/detect/kernels.py, so that
this process compiles none); the second detects again and must find them
cached.
Run as root, the read-only mode stops no write; the test then still shows
that nothing is written into the extension's folder.
"""

import json
import os
import stat
import subprocess
import sys
import textwrap

from tools.blender_harness import child_environment

COMMON = textwrap.dedent('''
    import json, os, sys, time
    import bpy
    import numpy as np

    def snapshot(folder):
        out = {}
        for root, _, files in os.walk(folder):
            for name in files:
                path = os.path.join(root, name)
                st = os.stat(path)
                out[os.path.relpath(path, folder)] = [st.st_size, st.st_mtime_ns]
        return out

    def detect_on_a_cube(package):
        bpy.ops.wm.read_homefile(use_empty=True)
        g = np.linspace(0.0, 1.0, 12)
        x, y, z = np.meshgrid(g, g, g, indexing="ij")
        p = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
        p = p[(np.abs(p - 0.5).max(axis=1) > 0.45)]
        mesh = bpy.data.meshes.new("Cube")
        mesh.vertices.add(len(p))
        mesh.vertices.foreach_set("co", p.astype(np.float32).ravel())
        obj = bpy.data.objects.new("Cube", mesh)
        bpy.context.scene.collection.objects.link(obj)
        bpy.context.view_layer.objects.active = obj
        t0 = time.perf_counter()
        status = bpy.ops.object.detect_sharp_features()
        seconds = time.perf_counter() - t0
        kernels = sys.modules[package + ".core.detect.kernels"]
        compiled = kernels.load()
        # Kernels compiled in this process (numba's own count): the first
        # session's compile is to run in a child Python instead.
        misses = 0 if compiled is None else sum(
            sum(getattr(compiled, name).stats.cache_misses.values()) for name in dir(compiled)
            if hasattr(getattr(compiled, name), "stats"))
        return {"status": sorted(status), "seconds": seconds, "backend": kernels.backend(),
                "compiled_here": misses,
                "features": sum(d.value for d in obj.data.attributes["sharp_feature"].data)}
''')

FIRST = COMMON + textwrap.dedent('''
    from tools.blender_harness import install
    module = install(sys.argv[1])
    bpy.ops.wm.save_userpref()
    package = sys.modules[module]
    extension = os.path.dirname(package.__file__)
    for root, dirs, files in os.walk(extension):
        for name in dirs + files:
            path = os.path.join(root, name)
            os.chmod(path, os.stat(path).st_mode & ~0o222)
    os.chmod(extension, os.stat(extension).st_mode & ~0o222)
    before = snapshot(extension)
    cache = os.environ.get(sys.modules[module + ".core.detect.kernels"].CACHE_ENV)
    run = detect_on_a_cube(module)
    print("RESULT", json.dumps({"run": run, "cache": cache, "extension": extension,
                                "user": bpy.utils.extension_path_user(module),
                                "unchanged": snapshot(extension) == before,
                                "cached": snapshot(cache) if cache else {}}))
''')

SECOND = COMMON + textwrap.dedent('''
    before = snapshot(sys.argv[1])  # before the add-on registers and loads its kernels
    bpy.ops.wm.read_userpref()
    module = [m for m in bpy.context.preferences.addons.keys() if m.endswith("sharp_features")][0]
    cache = os.environ.get(sys.modules[module + ".core.detect.kernels"].CACHE_ENV)
    run = detect_on_a_cube(module)
    print("RESULT", json.dumps({"run": run, "cache": cache,
                                "unchanged": snapshot(sys.argv[1]) == before}))
''')


def _child(script: str, resources: str, *args: str) -> dict:
    env = child_environment()
    env["BLENDER_USER_RESOURCES"] = resources
    proc = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    (line,) = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    return json.loads(line[len("RESULT "):])


def _writable_again(folder: str) -> None:
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = os.path.join(root, name)
            os.chmod(path, os.stat(path).st_mode | stat.S_IWUSR)


def test_kernels_compile_once_into_the_user_folder_with_a_read_only_extension(extension_zip,
                                                                               tmp_path):
    resources = str(tmp_path / "resources")
    os.makedirs(resources)
    try:
        first = _child(FIRST, resources, extension_zip)
        if first["run"]["backend"] == "numpy":
            return  # no numba in this Blender: nothing is compiled, nothing to cache
        assert first["run"]["status"] == ["FINISHED"] and first["run"]["features"] > 0
        assert first["cache"] and first["cache"].startswith(first["user"] + os.sep)
        assert first["unchanged"], "nothing is written into the extension's own folder"
        assert any(name.endswith(".nbi") for name in first["cached"]), first["cached"]
        assert any(name.endswith(".warm") for name in first["cached"]), first["cached"]
        assert first["run"]["compiled_here"] == 0, "the first compile runs in a child Python"
        second = _child(SECOND, resources, first["cache"])
        assert second["run"]["status"] == ["FINISHED"]
        assert second["run"]["backend"] == first["run"]["backend"]
        assert second["cache"] == first["cache"]
        assert second["unchanged"], "the second session loads the kernels, it does not compile"
        assert second["run"]["compiled_here"] == 0
        print(f"\nfirst detect (compiles) {first['run']['seconds']:.2f} s, "
              f"second session {second['run']['seconds']:.2f} s")
    finally:
        _writable_again(str(tmp_path))


def test_thread_preference_sets_the_runs_threads(blank, addon):
    bpy = blank
    prefs = bpy.context.preferences.addons[addon.__name__].preferences
    preferences = addon.operators.preferences
    cores = addon.core.threads.available_cores()
    assert prefs.threads == 0
    assert preferences.run_threads() == cores  # --background: no interface to keep live
    try:
        prefs.threads = 2
        assert preferences.run_threads() == 2
    finally:
        prefs.threads = 0
