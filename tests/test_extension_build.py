"""The extension zip, built and validated with Blender's own extension CLI
(it ships inside the bpy wheel)."""

import os
import subprocess
import sys
import zipfile

import pytest

from testdata import REPO


def _extension_cli():
    bpy = pytest.importorskip("bpy")
    cli = os.path.join(bpy.utils.resource_path("LOCAL"), "scripts", "addons_core", "bl_pkg",
                       "cli", "blender_ext.py")
    if not os.path.exists(cli):
        pytest.skip(f"{cli} not found in this bpy")
    return cli


def test_manifest_builds_validates_and_ships_only_what_blender_needs(tmp_path):
    cli = _extension_cli()
    proc = subprocess.run([sys.executable, cli, "build", "--source-dir", REPO,
                           "--output-dir", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    zips = list(tmp_path.glob("sharp_features-*.zip"))
    assert len(zips) == 1
    proc = subprocess.run([sys.executable, cli, "validate", str(zips[0])],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    names = zipfile.ZipFile(zips[0]).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "core/detect/detector.py" in names and "operators/__init__.py" in names
    for banned in ("tests/", ".venv/", ".ci/", ".cache/", "bench/", "tools/", "docs/", "Makefile",
                   ".git", ".ruff_cache/", "README.md", "core/evaluation/"):
        assert not any(n.startswith(banned) for n in names), banned
    assert not any("__pycache__" in n for n in names)
