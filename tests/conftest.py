"""Blender test set-up: the extension as a user gets it, through
tools/blender_harness.py.

The temporary user folder is made (and its removal at exit registered) on
import, before any test imports bpy, so that installing the zip never
touches the machine's own Blender configuration. The ``installed`` fixture
builds the zip with Blender's own extension CLI (inside the bpy wheel),
installs and enables it once; every Blender test then runs the installed
copy, not this source tree.
"""

import sys

import pytest

from tools.blender_harness import ADDON_MODULE, build_zip, extension_cli, install, use_temporary_resources

RESOURCES = use_temporary_resources("sharp-features-blender-")


@pytest.fixture(scope="session")
def blender_cli() -> str:
    """Blender's extension CLI; the test is skipped where this Python has none."""
    try:
        return extension_cli()
    except FileNotFoundError as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="session")
def extension_zip(blender_cli, tmp_path_factory) -> str:
    """The zip of this repo, built once per session."""
    (path,) = build_zip(str(tmp_path_factory.mktemp("zip")))
    return path


@pytest.fixture(scope="session")
def installed(extension_zip) -> str:
    """Installs and enables the zip once per session; the add-on's module name."""
    module = install(extension_zip)
    import bpy
    bpy.ops.wm.save_userpref()
    return module


@pytest.fixture
def addon(installed):
    """The enabled add-on's package (its Python modules), as loaded now."""
    package = sys.modules[installed]
    assert package.__file__.startswith(RESOURCES), "the installed copy, not the source tree"
    return package


@pytest.fixture
def blank(addon):
    """An empty scene with the add-on enabled; yields bpy."""
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True)
    assert ADDON_MODULE in bpy.context.preferences.addons
    yield bpy
