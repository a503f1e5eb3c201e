"""The extension zip, built and validated with Blender's own extension CLI
(it ships inside the bpy wheel), through tools/blender_harness.py."""

import zipfile

from tools.blender_harness import build_zip, validate_zip


def test_manifest_builds_validates_and_ships_only_what_blender_needs(blender_cli, tmp_path):
    build_zip(str(tmp_path))  # raises with the CLI's output when the build fails
    zips = list(tmp_path.glob("sharp_features-*.zip"))
    assert len(zips) == 1
    validate_zip(str(zips[0]))  # likewise for the validation
    names = zipfile.ZipFile(zips[0]).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "core/detect/detector.py" in names and "operators/__init__.py" in names
    for banned in ("tests/", ".venv/", ".ci/", ".cache/", "bench/", "tools/", "docs/", "Makefile",
                   ".git", ".ruff_cache/", "README.md", "core/evaluation/"):
        assert not any(n.startswith(banned) for n in names), banned
    assert not any("__pycache__" in n for n in names)
