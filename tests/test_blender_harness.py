"""tools/blender_harness.py: a Blender process's temporary user folder (the
installed add-on and its wheels, 0.4 GB from a linux_x64 zip) is gone
once the process exits, and none is made once bpy is imported, when Blender
would no longer use it."""

import glob
import os
import subprocess
import sys
import tempfile
import textwrap

import pytest

from tools.blender_harness import ADDON_MODULE, HarnessError, child_environment, use_temporary_resources

CHILD = textwrap.dedent('''
    import sys
    from tools.blender_harness import install, use_temporary_resources
    resources = use_temporary_resources("sharp-features-harness-")
    import bpy
    module = install(sys.argv[1])
    bpy.ops.wm.save_userpref()  # Blender's own files in the folder too, as a user's session leaves
    print("RESOURCES", resources)
    print("MODULE", module)
    print("INSTALLED", sys.modules[module].__file__)
''')


def test_a_blender_process_removes_its_temporary_user_folder_at_exit(extension_zip):
    proc = subprocess.run([sys.executable, "-c", CHILD, extension_zip], capture_output=True,
                          text=True, env=child_environment(), timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    out = dict(line.split(" ", 1) for line in proc.stdout.splitlines()
               if line.split(" ", 1)[0] in {"RESOURCES", "MODULE", "INSTALLED"})
    assert out["MODULE"] == ADDON_MODULE == "bl_ext.user_default.sharp_features"
    assert out["INSTALLED"].startswith(os.path.join(out["RESOURCES"], "extensions", "user_default", ""))
    assert not os.path.exists(out["RESOURCES"])


def test_no_temporary_user_folder_once_bpy_is_imported():
    pytest.importorskip("bpy")  # conftest set this process's folder before
    pattern = os.path.join(tempfile.gettempdir(), "sharp-features-refused-*")
    before = os.environ["BLENDER_USER_RESOURCES"]
    with pytest.raises(HarnessError, match="already imported"):
        use_temporary_resources("sharp-features-refused-")
    assert os.environ["BLENDER_USER_RESOURCES"] == before
    assert not glob.glob(pattern)
