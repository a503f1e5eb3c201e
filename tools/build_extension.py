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

The linux_x64 zips also carry the kernels compiled ahead of time
(tools/build_kernels.py) as a wheel of their own, ``sharp_features_kernels``
(:func:`kernel_wheel`): with it a Blender imports them in a millisecond
instead of importing numba and compiling them once (30 s on a first
session, then cached in the user folder). It is built here for each
range's Python, in a venv under ``.cache/kernel-build`` with numpy 2's
headers, whose modules import under numpy 1.19 and later too (Blender 4.2
has 1.24.3), and for x86-64-v3 (AVX2 and FMA): a processor without them
runs numba's kernels, as the other platforms' zips do, since this machine
can build for its own platform only.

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
import base64
import glob
import hashlib
import os
import platform as host
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from typing import NamedTuple

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from core.detect import kernels  # noqa: E402
from tools.blender_harness import HarnessError, build_zip, manifest, validate_zip, zip_manifest  # noqa: E402
from tools.venvs import make_venv  # noqa: E402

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
#: The wheel of the kernels compiled ahead of time (:func:`kernel_wheel`).
KERNEL_WHEEL = "sharp_features_kernels"
KERNEL_BUILD = os.path.join(REPO, ".cache", "kernel-build")
#: Besides the bundled numba, what the kernels' build venv holds: numpy 2
#: (see the module's docstring) and a setuptools with the distutils that
#: numba.pycc imports.
KERNEL_BUILD_REQUIREMENTS = ("numpy==2.2.6", "setuptools==69.5.1")
#: The processors the zips' kernels are compiled for (tools/build_kernels.py).
KERNEL_CPU = "x86-64-v3"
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


def _host_platform() -> str | None:
    """The platform of PLATFORMS that this machine builds kernels for."""
    return "linux_x64" if sys.platform == "linux" and host.machine() == "x86_64" else None


def _kernel_venv(python: str, numba_version: str) -> str:
    """The Python of the kernels' build venv for ``python``, made once."""
    return make_venv(os.path.join(KERNEL_BUILD, f"venv-{python}"), python,
                     (f"numba=={numba_version}", *KERNEL_BUILD_REQUIREMENTS))


def _glibc_floor(module: bytes) -> int:
    """The newest glibc 2.x symbol version that a Linux module needs (at
    least 17, manylinux2014's)."""
    return max([17, *(int(v) for v in re.findall(rb"GLIBC_2\.(\d+)", module))])


def _wheel_file(files: dict[str, bytes], name: str, version: str, tag: str) -> tuple[str, bytes]:
    """(file name, bytes) of a wheel of ``files`` (top-level names: bytes)."""
    info = f"{name}-{version}.dist-info"
    files = dict(files)
    files[f"{info}/METADATA"] = (f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n"
                                 "Summary: the kernels of sharp_features, compiled ahead of time\n"
                                 ).encode()
    files[f"{info}/WHEEL"] = (f"Wheel-Version: 1.0\nGenerator: tools/build_extension.py\n"
                              f"Root-Is-Purelib: false\nTag: {tag}\n").encode()
    record = []
    for path, data in files.items():
        digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
        record.append(f"{path},sha256={digest},{len(data)}")
    record.append(f"{info}/RECORD,,")
    files[f"{info}/RECORD"] = ("\n".join(record) + "\n").encode()
    buffer = tempfile.SpooledTemporaryFile()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as wheel:
        for path, data in files.items():
            entry = zipfile.ZipInfo(path, date_time=(2020, 1, 1, 0, 0, 0))
            entry.external_attr = 0o755 << 16 if path.endswith(".so") else 0o644 << 16
            entry.compress_type = zipfile.ZIP_DEFLATED
            wheel.writestr(entry, data)
    buffer.seek(0)
    return f"{name}-{version}-{tag}.whl", buffer.read()


def kernel_wheel(python: str) -> str:
    """The file name in CACHE of the wheel of the kernels compiled ahead of
    time for ``python`` on this machine's platform, built when missing: the
    module ``_sharp_kernels_<digest>`` and its table at the top level (the
    extension finds them there: core/detect/kernels.py), tagged for the
    glibc its machine code needs. Built copies are kept in KERNEL_BUILD per
    digest of the kernels' sources and of how they are built (numba, the
    venv's pins, the processor), so a second build compiles nothing."""
    name = kernels.ahead_of_time_name()
    numba_version = dict((p, v) for p, v, _ in PYTHONS[python])["numba"]
    recipe = hashlib.sha256(repr((numba_version, KERNEL_BUILD_REQUIREMENTS, KERNEL_CPU)).encode())
    kept = os.path.join(KERNEL_BUILD, f"{name}-cp{python.replace('.', '')}-{recipe.hexdigest()[:8]}")
    found = glob.glob(os.path.join(kept, f"{KERNEL_WHEEL}-*.whl"))
    if not found:
        py = _kernel_venv(python, numba_version)
        with tempfile.TemporaryDirectory(prefix="sharp-kernels-") as out:
            print(f"compiling the kernels ahead of time for Python {python}", flush=True)
            proc = subprocess.run([py, os.path.join(REPO, "tools", "build_kernels.py"),
                                   "--cpu", KERNEL_CPU, "--out", out, "--force"],
                                  capture_output=True, text=True,
                                  env={k: v for k, v in os.environ.items() if k != kernels.ENV})
            if proc.returncode != 0:
                raise SystemExit(f"error: the kernels' build for Python {python}:\n"
                                 f"{proc.stdout[-1000:]}{proc.stderr[-1000:]}")
            files = {}
            for path in sorted(glob.glob(os.path.join(out, name + "*"))):
                with open(path, "rb") as built:
                    files[os.path.basename(path)] = built.read()
        module = [data for path, data in files.items() if path.endswith(".so")]
        if len(module) != 1 or len(files) != 2:
            raise SystemExit(f"error: the kernels' build for Python {python} made {sorted(files)}")
        abi = "cp" + python.replace(".", "")
        tag = f"{abi}-{abi}-manylinux_2_{_glibc_floor(module[0])}_x86_64"
        wheel_name, data = _wheel_file(files, KERNEL_WHEEL, manifest()["version"], tag)
        os.makedirs(kept, exist_ok=True)
        with open(os.path.join(kept, wheel_name + ".partial"), "wb") as partial:
            partial.write(data)
        os.replace(os.path.join(kept, wheel_name + ".partial"), os.path.join(kept, wheel_name))
        found = [os.path.join(kept, wheel_name)]
    os.makedirs(CACHE, exist_ok=True)
    shutil.copy2(found[0], os.path.join(CACHE, os.path.basename(found[0])))
    return os.path.basename(found[0])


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
        native = _host_platform()
        if native in wheels and any(w.startswith("numba-") for w in wheels[native]):
            wheels[native].append(kernel_wheel(blenders.python))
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
