"""The extension zips, built and validated with Blender's own extension CLI
(it ships inside the bpy wheel), through tools/blender_harness.py: the
source zip that the Blender tests install, and ``make extension``'s zips,
one per platform and Blender range, each with the wheels of the one Python
that its Blenders embed."""

import io
import json
import os
import re
import tempfile
import zipfile

import pytest

from core.detect import kernels
from tools.blender_harness import build_zip, manifest, repository_listing, validate_zip, zip_manifest

#: What the users of each range rely on, by the label in the zips' names:
#: the Python of its Blenders, blender_version_min, blender_version_max
#: (exclusive: 5.1 refuses the first range's zips).
RANGES = {
    "blender4.2-5.0": ("3.11", "4.2.0", "5.1.0"),
    "blender5.1": ("3.13", "5.1.0", None),
}
#: Blender platform -> what its wheels' platform tags look like.
PLATFORM_TAGS = {
    "linux_x64": r"manylinux\w*_x86_64",
    "windows_x64": r"win_amd64",
    "macos_arm64": r"macosx_\d+_\d+_arm64",
    "macos_x64": r"macosx_\d+_\d+_x86_64",
}
#: The bundled packages: numba publishes no Intel-Mac wheels, so that zip has scipy alone;
#: the kernels compiled ahead of time are built here, for this machine's platform only.
PACKAGES = {
    "linux_x64": {"scipy", "numba", "llvmlite", "sharp_features_kernels"},
    "windows_x64": {"scipy", "numba", "llvmlite"},
    "macos_arm64": {"scipy", "numba", "llvmlite"},
    "macos_x64": {"scipy"},
}
#: Issue 19's bound: about half the 191 MiB that one zip for both Pythons weighed.
MAX_MIB = 110
ZIPS = [(label, platform) for label in RANGES for platform in PLATFORM_TAGS]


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
    # The dev venv's kernels built ahead of time (make kernels) are for its
    # Python and numpy, not Blender's.
    assert not any(os.path.basename(n).startswith("_sharp_kernels_") for n in names)


@pytest.fixture(scope="module")
def dist(blender_cli):
    """The folder that ``make extension`` fills, built once here into a
    temporary one (0.6 GB, removed after this module's tests)."""
    from tools.build_extension import PLATFORMS, build
    with tempfile.TemporaryDirectory(prefix="sharp-features-dist-") as out:
        build(out, list(PLATFORMS))
        yield out


def _zip_name(label: str, platform: str) -> str:
    info = manifest()
    return f"{info['id']}-{info['version']}-{label}-{platform}.zip"


def test_make_extension_writes_one_zip_per_platform_and_blender_range(dist):
    built = [name for name in os.listdir(dist) if name.endswith(".zip")]
    assert sorted(built) == sorted(_zip_name(label, platform) for label, platform in ZIPS)


@pytest.mark.parametrize("label,platform", ZIPS, ids=[f"{label}-{platform}" for label, platform in ZIPS])
def test_each_zip_holds_the_wheels_of_its_one_python_and_says_its_blenders(dist, label, platform):
    path = os.path.join(dist, _zip_name(label, platform))
    validate_zip(path)
    python, version_min, version_max = RANGES[label]
    abi = "cp" + python.replace(".", "")
    inside = zip_manifest(path)
    assert (inside["id"], inside["version"]) == ("sharp_features", manifest()["version"])
    assert inside["blender_version_min"] == version_min
    assert inside.get("blender_version_max") == version_max
    assert inside["build"]["generated"]["platforms"] == [platform.replace("_", "-")]

    names = zipfile.ZipFile(path).namelist()
    wheels = sorted(n for n in names if n.startswith("wheels/"))
    # What Blender installs is the manifest's list: it must be what the zip holds.
    assert sorted(w.removeprefix("./") for w in inside["build"]["generated"]["wheels"]) == wheels
    tags = [os.path.basename(w).removesuffix(".whl").split("-") for w in wheels]
    assert {t[0] for t in tags} == PACKAGES[platform]  # numpy never: Blender's own is imported
    assert all(len(t) == 5 and t[2] == abi and t[3] == abi for t in tags), wheels
    assert all(re.fullmatch(PLATFORM_TAGS[platform], tag) for t in tags for tag in t[4].split(".")), wheels

    assert "__init__.py" in names and "core/detect/detector.py" in names
    assert not any(n.startswith("core/evaluation/") for n in names)
    assert os.path.getsize(path) <= MAX_MIB * 2 ** 20, f"{os.path.getsize(path) / 2 ** 20:.1f} MiB"
    if "sharp_features_kernels" in PACKAGES[platform]:
        # The kernels compiled ahead of time for this range's Python and the
        # sources as they are, at the wheel's top level with their table.
        (inner,) = [w for w in wheels if "/sharp_features_kernels-" in w]
        with zipfile.ZipFile(path) as outer, outer.open(inner) as wheel_file:
            wheel = zipfile.ZipFile(io.BytesIO(wheel_file.read()))
        name = kernels.ahead_of_time_name()
        top = sorted(n for n in wheel.namelist() if "/" not in n)
        assert top == [f"{name}.cpython-{abi[2:]}-x86_64-linux-gnu.so", f"{name}.json"], top
        table = json.loads(wheel.read(f"{name}.json"))
        assert table["cpu"] == "x86-64-v3" and "avx2" in table["flags"]
        assert sorted(table["kernels"]) == sorted(kernels.KERNELS)


def test_the_zips_make_one_repository_listing_without_overlaps(dist):
    """Blender's own listing of a folder of zips (a static extensions
    repository) takes all of one version, as the extensions platform does,
    since no two share a platform, a Python and a Blender version."""
    entries = repository_listing(dist)
    found = sorted((e["archive_url"].removeprefix("./"), e["platforms"], e.get("python_versions"),
                    e["blender_version_min"], e.get("blender_version_max")) for e in entries)
    assert found == sorted((_zip_name(label, platform), [platform.replace("_", "-")],
                            [python], version_min, version_max)
                           for label, platform in ZIPS
                           for python, version_min, version_max in [RANGES[label]])
