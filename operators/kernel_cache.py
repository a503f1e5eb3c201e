"""Where the compiled kernels are kept, and their loading at start-up.

Where the zip carries the kernels compiled ahead of time (linux_x64, on a
processor with AVX2: tools/build_extension.py), the load imports them in a
millisecond and none of what follows happens. Elsewhere numba compiles
core/detect/numba_kernels.py on a machine's first run (some seconds:
docs/results.md, Speed) and caches the machine code. Its default
place, beside the module, is the extension's own folder, which Blender
replaces at every upgrade of the extension and which may not be writable at
all (a system repository, ``BLENDER_SYSTEM_EXTENSIONS``); then every session
would compile again. The extension's user folder
(``bpy.utils.extension_path_user``) is writable and kept for data like this,
so the cache goes there (core/detect/kernels.py, ``SHARP_FEATURES_KERNEL_CACHE``).

With an interface, the kernels are loaded on a thread at register, so that
the compile of a first session (or the cache read of a later one) is done
before the first click rather than in it. A first compile runs in a child
Python (core/detect/kernels.py), since numba's compiler would hold
Blender's GIL, and with it the interface, for seconds at a time; the
thread only waits for it, then reads the cache. Not a daemon thread:
quitting Blender during a first compile waits for it (some seconds, once),
since an interpreter torn down under a running cache read can crash. Under
``--background`` nothing is started: a batch job loads them at its first
detection, and a script that never detects does not wait for a compile.
"""

from __future__ import annotations

import os
import threading

import bpy

from ..core.detect import kernels

#: The extension's own package: this module's parent's parent.
PACKAGE = __package__.rpartition(".")[0]


def kernel_cache_folder() -> str | None:
    """The kernels' folder in the extension's user folder, made if missing;
    None where Blender gives none (the add-on run from outside an extension
    repository) or it cannot be made."""
    try:
        return bpy.utils.extension_path_user(PACKAGE, path="kernels", create=True) or None
    except (ValueError, OSError, AttributeError):
        return None


def register():
    folder = kernel_cache_folder()
    if folder:
        # Read when the kernels load, once per session, before numba decides
        # where its cache goes.
        os.environ[kernels.CACHE_ENV] = folder
    if not bpy.app.background:
        threading.Thread(target=kernels.load, name="sharp-features-kernels").start()


def unregister():
    os.environ.pop(kernels.CACHE_ENV, None)  # our own variable: no other code sets it
