"""``make extension``: the extension zips, one per platform and Blender range,
with scipy (and numba) bundled.

Blender ships numpy but not scipy, and nothing may be pip-installed at run
time, so each zip carries the scipy wheels of its platform for the one
Python that the Blenders of its range embed (and numba with llvmlite for
the compiled kernels, where the platform has them; see PYTHONS and RANGES):

- Blender 4.2 LTS to 5.0, Python 3.11: scipy 1.15.3, the newest scipy that
  still imports against Blender 4.2's numpy 1.24.3 (scipy 1.16 needs numpy
  >= 1.25); the manifest says ``blender_version_max = "5.1.0"``;
- Blender 5.1 and later, Python 3.13: a current scipy built for numpy 2;
  the manifest says ``blender_version_min = "5.1.0"``.

One zip holding both Pythons' wheels would be twice the download for every
user (191 MiB on linux_x64), so each range gets its own, and Blender's own
version check refuses the zip of the other range. The zips are named
``<id>-<version>-<range>-<platform>.zip``
(``sharp_features-0.1.0-blender4.2-5.0-linux_x64.zip``,
``sharp_features-0.1.0-blender5.1-linux_x64.zip``); id and version are the
same in all: the extensions platform keeps several files of one version
that differ by platform and Blender range.

numpy itself is never bundled: Blender's own must be the one imported. The
wheels are downloaded once into ``.cache/wheels`` (git-ignored); a second
build downloads nothing. The wheel, platform and version lists go into a
generated copy of ``blender_manifest.toml`` in a staging folder, so that no
hand-kept list can drift from the wheels really shipped. Blender's own
extension CLI (inside the bpy wheel; tools/blender_harness.py runs it)
builds each range with ``--split-platforms`` and validates every zip; then
each zip is checked to hold exactly the wheels its platform and Python need,
its range in the manifest, nothing of core/evaluation/, and to be at most
MAX_MIB.

Usage: python tools/build_extension.py [--out dist] [--platform linux_x64 ...]
"""

from __future__ import annotations

import argparse
import glob
import os
import re
import shutil
import subprocess
import sys
import zipfile
from typing import NamedTuple

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from tools.blender_harness import HarnessError, build_zip, manifest, validate_zip, zip_manifest  # noqa: E402

CACHE = os.path.join(REPO, ".cache", "wheels")
STAGE = os.path.join(REPO, "build", "extension")

#: The wheels per embedded Python: (package, version, required). scipy is
#: required. numba and its llvmlite run the compiled kernels
#: (core/detect/numba_kernels.py): numba 0.67 imports against numpy 1.22 to 2.5,
#: which covers Blender 4.2's 1.24.3 as well as 5.x's numpy 2. They are
#: optional: where a platform has no wheel (numba ships none for Intel
#: Macs), that zip leaves both out and the detector runs its numpy path,
#: which gives the same results, slower.
PYTHONS = {
    "3.11": (("scipy", "1.15.3", True), ("numba", "0.67.0", False), ("llvmlite", "0.49.0", False)),
    "3.13": (("scipy", "1.17.1", True), ("numba", "0.67.0", False), ("llvmlite", "0.49.0", False)),
}
#: Packages that ship together or not at all.
TOGETHER = ("numba", "llvmlite")
#: Blender platform -> the pip --platform tags to accept. Linux: glibc 2.28
#: at most, Blender's own floor. macOS: pip takes macosx_12_0 as "12.0 or
#: older"; arm64 scipy starts at 12.0 (its 14.0 builds use Accelerate and
#: need macOS 14), so 12.0 is the tag that runs on every Blender-capable Mac
#: that scipy supports at all.
PLATFORMS = {
    "linux_x64": ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64",
                  "manylinux2014_x86_64"),
    "windows_x64": ("win_amd64",),
    "macos_arm64": ("macosx_12_0_arm64",),
    "macos_x64": ("macosx_12_0_x86_64",),
}
PACKAGE_PARTS = ("__init__.py", "core", "operators", "ui")


class Range(NamedTuple):
    """The Blenders that one set of zips is for, and the Python they embed."""

    #: In the zips' names: ``<id>-<version>-<label>-<platform>.zip``.
    label: str
    #: A key of PYTHONS: the only wheels that the zips carry.
    python: str
    #: The manifest's blender_version_min.
    version_min: str
    #: The manifest's blender_version_max, or None. Exclusive: Blender
    #: refuses this version and later ones, so one range ends where the next
    #: begins.
    version_max: str | None


#: One zip per platform for each; the first starts where blender_manifest.toml does.
RANGES = (
    Range("blender4.2-5.0", "3.11", "4.2.0", "5.1.0"),
    Range("blender5.1", "3.13", "5.1.0", None),
)
#: The most a zip may weigh, in MiB: both Pythons in one zip weighed up to 191.
MAX_MIB = 110


def _cached_wheel(package: str, version: str, python: str, platform: str) -> str | None:
    abi = "cp" + python.replace(".", "")
    arch = "_arm64" if platform.endswith("arm64") else "_x86_64"
    prefix = f"{package}-{version}-{abi}-{abi}-"
    for name in sorted(os.listdir(CACHE)) if os.path.isdir(CACHE) else ():
        if not name.startswith(prefix) or not name.endswith(".whl"):
            continue
        plat = name[len(prefix):-len(".whl")]
        if platform == "linux_x64" and "manylinux" in plat and plat.endswith("x86_64"):
            return name
        if platform == "windows_x64" and plat == "win_amd64":
            return name
        if platform.startswith("macos") and plat.startswith("macosx_") and plat.endswith(arch):
            major = int(plat.split("_")[1])
            if major <= 12:
                return name
    return None


def _missing_marker(package: str, version: str, python: str, platform: str) -> str:
    return os.path.join(CACHE, f".none-{package}-{version}-cp{python.replace('.', '')}-{platform}")


def _wheel(package: str, version: str, python: str, platform: str, required: bool) -> str | None:
    """The cached wheel's file name, downloading it when missing; None for an
    optional package with no wheel for this platform (remembered, so that a
    second build asks the index nothing)."""
    name = _cached_wheel(package, version, python, platform)
    if name is not None or os.path.exists(_missing_marker(package, version, python, platform)):
        return name
    abi = "cp" + python.replace(".", "")
    print(f"downloading {package} {version} for {platform}, Python {python}", flush=True)
    tags = [a for tag in PLATFORMS[platform] for a in ("--platform", tag)]
    proc = subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:",
                           "--no-deps", *tags, "--python-version", python, "--implementation", "cp",
                           "--abi", abi, "--dest", CACHE, f"{package}=={version}"],
                          capture_output=True, text=True)
    name = _cached_wheel(package, version, python, platform)
    if name is None and required:
        raise SystemExit(f"error: no {package} {version} wheel for {platform}, Python {python}:\n"
                         f"{proc.stdout[-1000:]}{proc.stderr[-1000:]}")
    if name is None and "No matching distribution" in proc.stderr:
        open(_missing_marker(package, version, python, platform), "w").close()
        print(f"  none published: the {platform} zip runs the numpy path on Python {python}")
    elif name is None:
        raise SystemExit(f"error: pip download of {package} failed:\n{proc.stderr[-1000:]}")
    return name


def download_wheels(platforms: list[str], python: str) -> dict[str, list[str]]:
    """{platform: [wheel file names]} in CACHE for one Python of PYTHONS,
    downloading what is missing."""
    os.makedirs(CACHE, exist_ok=True)
    out: dict[str, list[str]] = {}
    for platform in platforms:
        found = {package: _wheel(package, version, python, platform, required)
                 for package, version, required in PYTHONS[python]}
        if any(found[p] is None for p in TOGETHER):
            for p in TOGETHER:
                found[p] = None
        out[platform] = [name for name in found.values() if name is not None]
    return out


def _manifest_with(wheels: list[str], platforms: list[str], blenders: Range) -> str:
    text = open(os.path.join(REPO, "blender_manifest.toml"), encoding="utf-8").read()
    if re.search(r"^\s*(wheels|platforms|blender_version_max)\s*=", text, re.M):
        raise SystemExit("error: blender_manifest.toml must not list wheels, platforms or "
                         "blender_version_max by hand: RANGES in tools/build_extension.py has them")
    versions = f'blender_version_min = "{blenders.version_min}"\n' + (
        f'blender_version_max = "{blenders.version_max}"\n' if blenders.version_max else "")
    text, count = re.subn(r"^blender_version_min\s*=.*\n", lambda _: versions, text, count=1, flags=re.M)
    if count != 1:
        raise SystemExit("error: blender_manifest.toml has no blender_version_min line")
    listing = ("\n# Generated by tools/build_extension.py: the bundled wheels.\n"
               "platforms = [" + ", ".join(f'"{p.replace("_", "-")}"' for p in platforms) + "]\n"
               "wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in wheels) + "]\n")
    # The lists are top-level keys: they go before the first [table].
    head, sep, tail = text.partition("\n[")
    return head.rstrip("\n") + "\n" + listing + (sep + tail if sep else "")


def stage(wheels_by_platform: dict[str, list[str]], blenders: Range) -> str:
    """The staging folder: the add-on's parts, the wheels of every platform
    of wheels_by_platform, and the manifest for this range that lists them."""
    shutil.rmtree(STAGE, ignore_errors=True)
    os.makedirs(os.path.join(STAGE, "wheels"))
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for part in PACKAGE_PARTS:
        src = os.path.join(REPO, part)
        if os.path.isdir(src):
            shutil.copytree(src, os.path.join(STAGE, part), ignore=ignore)
        else:
            shutil.copy2(src, STAGE)
    wheels = sorted({w for names in wheels_by_platform.values() for w in names})
    for name in wheels:
        shutil.copy2(os.path.join(CACHE, name), os.path.join(STAGE, "wheels", name))
    with open(os.path.join(STAGE, "blender_manifest.toml"), "w", encoding="utf-8") as f:
        f.write(_manifest_with(wheels, list(wheels_by_platform), blenders))
    return STAGE


def zip_stem(blenders: Range) -> str:
    """``<id>-<version>-<label>``: the zips of this range add ``-<platform>.zip``."""
    info = manifest()
    return f"{info['id']}-{info['version']}-{blenders.label}"


def _problems(path: str, wheels: list[str], blenders: Range) -> list[str]:
    """What is wrong with one built zip, given the wheels it must hold."""
    names = zipfile.ZipFile(path).namelist()
    inside = zip_manifest(path)
    shipped = sorted(os.path.basename(n) for n in names if n.startswith("wheels/") and n.endswith(".whl"))
    source = manifest()
    problems = []
    if shipped != sorted(wheels):
        problems.append(f"holds {shipped}, not {sorted(wheels)}")
    if any(os.path.basename(n).startswith("numpy") for n in names):
        problems.append("bundles numpy")
    if any(n.startswith("core/evaluation/") for n in names):
        problems.append("ships core/evaluation/")
    if any(os.path.basename(n).startswith("_sharp_kernels_") for n in names):
        problems.append("ships the dev venv's kernels built ahead of time")
    if (inside["id"], inside["version"]) != (source["id"], source["version"]):
        problems.append(f"is {inside['id']} {inside['version']}, not {source['id']} {source['version']}")
    said = (inside.get("blender_version_min"), inside.get("blender_version_max"))
    if said != (blenders.version_min, blenders.version_max):
        problems.append(f"is for Blender {said[0]} to {said[1]}, "
                        f"not {blenders.version_min} to {blenders.version_max}")
    if os.path.getsize(path) > MAX_MIB * 2 ** 20:
        problems.append(f"weighs {os.path.getsize(path) / 2 ** 20:.1f} MiB, more than {MAX_MIB}")
    return problems


def build(out: str, platforms: list[str]) -> list[str]:
    """Builds, validates and checks every range's zips into out; their paths,
    range by range, each in platforms' order. Zips of this id already in out
    are removed first: one left from an older build (say, one zip for both
    Pythons) would be mistaken for a current one."""
    source_min = manifest().get("blender_version_min")
    if source_min != RANGES[0].version_min:
        raise SystemExit(f"error: blender_manifest.toml says blender_version_min = {source_min!r}, "
                         f"but the first of RANGES starts at {RANGES[0].version_min!r}")
    for old in glob.glob(os.path.join(out, f"{manifest()['id']}-*.zip")):
        os.remove(old)
    built = []
    for blenders in RANGES:
        wheels = download_wheels(platforms, blenders.python)
        staged = stage(wheels, blenders)
        try:
            # One zip per platform of the staged manifest, which lists them in platforms' order.
            zips = build_zip(out, source_dir=staged, split_platforms=True, stem=zip_stem(blenders))
            for path in zips:
                validate_zip(path)
        except (FileNotFoundError, HarnessError) as exc:
            raise SystemExit(f"error: {exc}") from None
        finally:
            # The staged copy holds every platform's wheels (0.3 GB): the zips are what is kept.
            shutil.rmtree(staged, ignore_errors=True)
        for platform, path in zip(platforms, zips, strict=True):
            problems = _problems(path, wheels[platform], blenders)
            if problems:
                raise SystemExit(f"error: {os.path.basename(path)} " + "; ".join(problems))
            size = os.path.getsize(path) / 2 ** 20
            print(f"{path}  {size:.1f} MiB  " + ", ".join(sorted(wheels[platform])))
        built.extend(zips)
    return built


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Build the extension zips, per platform and Blender range.")
    parser.add_argument("--out", default=os.path.join(REPO, "dist"))
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORMS),
                        help="only these platforms (default: all four)")
    args = parser.parse_args(argv)
    build(args.out, args.platform or list(PLATFORMS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
