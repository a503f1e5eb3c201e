"""Blender test set-up: the extension as a user gets it.

BLENDER_USER_RESOURCES must point at a temporary folder before bpy is first
imported, so that installing the zip never touches the machine's own
Blender configuration. The ``addon`` fixture builds the zip with Blender's
own extension CLI (inside the bpy wheel), installs it with
``extensions.package_install_files`` and enables it; every Blender test then
runs the installed copy, not this source tree.
"""

import atexit
import os
import shutil
import subprocess
import sys
import tempfile

import pytest

from blender_scenes import ADDON_MODULE
from testdata import REPO

if "SHARP_FEATURES_TEST_RESOURCES" not in os.environ:
    os.environ["SHARP_FEATURES_TEST_RESOURCES"] = tempfile.mkdtemp(prefix="sharp-features-blender-")
    atexit.register(shutil.rmtree, os.environ["SHARP_FEATURES_TEST_RESOURCES"], True)
_RESOURCES = os.environ["SHARP_FEATURES_TEST_RESOURCES"]
os.environ["BLENDER_USER_RESOURCES"] = _RESOURCES


def extension_cli(bpy) -> str:
    cli = os.path.join(bpy.utils.resource_path("LOCAL"), "scripts", "addons_core", "bl_pkg",
                       "cli", "blender_ext.py")
    if not os.path.exists(cli):
        pytest.skip(f"{cli} not found in this bpy")
    return cli


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory):
    bpy = pytest.importorskip("bpy")
    out = tmp_path_factory.mktemp("zip")
    proc = subprocess.run([sys.executable, extension_cli(bpy), "build", "--source-dir", REPO,
                           "--output-dir", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (path,) = out.glob("sharp_features-*.zip")
    return str(path)


@pytest.fixture(scope="session")
def installed(extension_zip):
    """Installs and enables the zip once per session."""
    import bpy
    result = bpy.ops.extensions.package_install_files(filepath=extension_zip,
                                                      repo="user_default",
                                                      enable_on_install=True)
    assert result == {"FINISHED"}
    assert ADDON_MODULE in bpy.context.preferences.addons
    bpy.ops.wm.save_userpref()
    return ADDON_MODULE


@pytest.fixture
def addon(installed):
    """The enabled add-on's package (its Python modules), as loaded now."""
    package = sys.modules[installed]
    assert package.__file__.startswith(_RESOURCES), "the installed copy, not the source tree"
    return package


@pytest.fixture
def blank(addon):
    """An empty scene with the add-on enabled; yields bpy."""
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True)
    assert ADDON_MODULE in bpy.context.preferences.addons
    yield bpy
