"""``make extension``: the per-platform extension zips, with scipy (and numba) bundled.

Blender ships numpy but not scipy, and nothing may be pip-installed at run
time, so each zip carries the scipy wheels for its platform and for both
Python versions that the supported Blenders embed (and numba with llvmlite
for the compiled kernels, where the platform has them; see PYTHONS):

- cp311 (Blender 4.2 LTS to 5.0): scipy 1.15.3, the newest scipy that still
  imports against Blender 4.2's numpy 1.24.3 (scipy 1.16 needs numpy >= 1.25);
- cp313 (Blender 5.1 and later): a current scipy built for numpy 2.

numpy itself is never bundled: Blender's own must be the one imported. The
wheels are downloaded once into ``.cache/wheels`` (git-ignored); a second
build downloads nothing. The wheel and platform lists go into a generated
copy of ``blender_manifest.toml`` in a staging folder, so that no hand-kept
list can drift from the wheels really shipped. Blender's own extension CLI
(inside the bpy wheel; tools/blender_harness.py runs it) builds with
``--split-platforms`` and validates every zip; then each zip is checked to
hold exactly the wheels its platform needs and nothing of core/evaluation/.

Usage: python tools/build_extension.py [--out dist] [--platform linux_x64 ...]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import zipfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from tools.blender_harness import HarnessError, build_zip, validate_zip  # noqa: E402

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


def download_wheels(platforms: list[str]) -> dict[str, list[str]]:
    """{platform: [wheel file names]} in CACHE, downloading what is missing."""
    os.makedirs(CACHE, exist_ok=True)
    out: dict[str, list[str]] = {}
    for platform in platforms:
        names = out.setdefault(platform, [])
        for python, pins in PYTHONS.items():
            found = {package: _wheel(package, version, python, platform, required)
                     for package, version, required in pins}
            if any(found[p] is None for p in TOGETHER):
                for p in TOGETHER:
                    found[p] = None
            names.extend(name for name in found.values() if name is not None)
    return out


def _manifest_with(wheels: list[str], platforms: list[str]) -> str:
    text = open(os.path.join(REPO, "blender_manifest.toml"), encoding="utf-8").read()
    if re.search(r"^\s*(wheels|platforms)\s*=", text, re.M):
        raise SystemExit("error: blender_manifest.toml must not list wheels or platforms by hand")
    listing = ("\n# Generated by tools/build_extension.py: the bundled wheels.\n"
               "platforms = [" + ", ".join(f'"{p.replace("_", "-")}"' for p in platforms) + "]\n"
               "wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in wheels) + "]\n")
    # The lists are top-level keys: they go before the first [table].
    head, sep, tail = text.partition("\n[")
    return head.rstrip("\n") + "\n" + listing + (sep + tail if sep else "")


def stage(wheels_by_platform: dict[str, list[str]]) -> str:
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
        f.write(_manifest_with(wheels, list(wheels_by_platform)))
    return STAGE


def build(out: str, platforms: list[str]) -> list[str]:
    wheels = download_wheels(platforms)
    staged = stage(wheels)
    try:
        # One zip per platform of the staged manifest, which lists them in platforms' order.
        zips = build_zip(out, source_dir=staged, split_platforms=True)
        for path in zips:
            validate_zip(path)
    except (FileNotFoundError, HarnessError) as exc:
        raise SystemExit(f"error: {exc}") from None
    finally:
        # The staged copy holds every platform's wheels (0.5 GB): the zips are what is kept.
        shutil.rmtree(staged, ignore_errors=True)
    for platform, path in zip(platforms, zips, strict=True):
        shipped = sorted(os.path.basename(n) for n in zipfile.ZipFile(path).namelist()
                         if n.startswith("wheels/") and n.endswith(".whl"))
        if shipped != sorted(wheels[platform]):
            raise SystemExit(f"error: {os.path.basename(path)} holds {shipped}, "
                             f"not {sorted(wheels[platform])}")
        names = zipfile.ZipFile(path).namelist()
        if any(os.path.basename(n).startswith("numpy") for n in names):
            raise SystemExit(f"error: {os.path.basename(path)} bundles numpy")
        if any(n.startswith("core/evaluation/") for n in names):
            raise SystemExit(f"error: {os.path.basename(path)} ships core/evaluation/")
        size = os.path.getsize(path) / 2 ** 20
        print(f"{path}  {size:.1f} MiB  " + ", ".join(shipped))
    return zips


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Build the per-platform extension zips.")
    parser.add_argument("--out", default=os.path.join(REPO, "dist"))
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORMS),
                        help="only these platforms (default: all four)")
    args = parser.parse_args(argv)
    build(args.out, args.platform or list(PLATFORMS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
