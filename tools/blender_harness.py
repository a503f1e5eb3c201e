"""The one Blender harness of tests, tools and bench: build the extension zip
with Blender's own CLI, install it into a temporary user folder, and remove
that folder at exit.

Headless Blender is the bpy wheel. Its extension CLI (``blender_ext.py``,
inside the wheel) builds and validates zips with plain Python. A zip is
installed into the folder that ``BLENDER_USER_RESOURCES`` names, which bpy
reads once, on its first import; so a process that installs calls
``use_temporary_resources`` first, then imports bpy, then ``install``. The
folder holds the installed wheels (0.4 GB with scipy and numba): it is
removed at exit, after Blender's own exit handlers, which may still write
there.

Import it as ``tools.blender_harness`` with the repo root on sys.path
(pytest has it; scripts put it there). It never imports bpy at module level.
"""

import atexit
import contextlib
import importlib.util
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The extension repository that ``install`` installs into: Blender's own
#: local one, which every user's Blender has.
REPOSITORY = "user_default"


class HarnessError(RuntimeError):
    """A build, install or set-up step that failed; the message says which."""


def manifest(source_dir: str = REPO) -> dict:
    """The parsed ``blender_manifest.toml`` of source_dir."""
    with open(os.path.join(source_dir, "blender_manifest.toml"), "rb") as f:
        return tomllib.load(f)


def zip_manifest(path: str) -> dict:
    """The parsed ``blender_manifest.toml`` inside a built zip: what Blender
    reads when it installs it (the CLI puts it at the zip's top level)."""
    with zipfile.ZipFile(path) as archive:
        return tomllib.loads(archive.read("blender_manifest.toml").decode("utf-8"))


#: The installed add-on's module: extensions load as bl_ext.<repository>.<id>.
ADDON_MODULE = f"bl_ext.{REPOSITORY}.{manifest()['id']}"


def extension_cli() -> str:
    """The path of Blender's extension CLI in this Python's bpy wheel, found
    without importing bpy (which would fix the user folder too early).
    FileNotFoundError when there is no bpy, or no CLI in it (bpy < 4.2)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(f"no bpy in {sys.executable}: pip install bpy")
    root = spec.submodule_search_locations[0]
    # bpy/<major.minor>/scripts/...: one version folder per wheel.
    found = [os.path.join(root, version, "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")
             for version in sorted(os.listdir(root))]
    found = [path for path in found if os.path.isfile(path)]
    if len(found) != 1:
        raise FileNotFoundError(f"no single blender_ext.py under {root}/*/scripts/addons_core/bl_pkg/cli")
    return found[0]


def _run_cli(*args: str) -> str:
    proc = subprocess.run([sys.executable, extension_cli(), *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise HarnessError(f"blender_ext.py {args[0]} failed:\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    return proc.stdout


def build_zip(out_dir: str, source_dir: str = REPO, split_platforms: bool = False,
              stem: str | None = None) -> list[str]:
    """Builds source_dir's extension with the CLI into out_dir; the zip paths:
    ``<stem>.zip``, or with split_platforms one per platform of the manifest,
    in its order, ``<stem>-<platform>.zip`` (linux_x64). The stem is
    ``<id>-<version>`` unless given: the CLI's own name, or a longer one
    that says more (which Blenders a zip is for). Zips of those names
    already in out_dir are replaced, never mistaken for new ones. What the
    zips hold is the manifest's [build] business."""
    info = manifest(source_dir)
    named = stem is not None
    stem = stem if named else f"{info['id']}-{info['version']}"
    names = ([f"{stem}-{p.replace('-', '_')}.zip" for p in info.get("platforms", ())]
             if split_platforms else [f"{stem}.zip"])
    paths = [os.path.join(out_dir, name) for name in names]
    os.makedirs(out_dir, exist_ok=True)
    for path in paths:
        if os.path.exists(path):
            os.remove(path)
    # With --output-filepath the CLI appends -<platform> to that name when it splits.
    where = (["--output-filepath", os.path.join(out_dir, f"{stem}.zip")] if named
             else ["--output-dir", out_dir])
    _run_cli("build", "--source-dir", source_dir, *where,
             *(["--split-platforms"] if split_platforms else []))
    missing = [os.path.basename(path) for path in paths if not os.path.exists(path)]
    if missing:
        raise HarnessError(f"blender_ext.py build wrote no {', '.join(missing)} in {out_dir}")
    return paths


def validate_zip(path: str) -> None:
    """Blender's own checks of a built zip (manifest, wheels, layout)."""
    _run_cli("validate", path)


def repository_listing(folder: str) -> list[dict]:
    """The entries (one dict per zip: id, version, platforms, blender_version_min
    and _max, python_versions) of the listing that Blender's CLI makes of
    every zip in folder, as a static extensions repository serves it. It
    refuses zips of one id and version whose platforms, Pythons and Blender
    ranges overlap. Writes folder/index.json."""
    _run_cli("server-generate", "--repo-dir", folder)
    with open(os.path.join(folder, "index.json"), encoding="utf-8") as f:
        return json.load(f)["data"]


def use_temporary_resources(prefix: str) -> str:
    """Makes a temporary folder (under the system's temp dir, named
    prefix + random), points BLENDER_USER_RESOURCES at it and registers its
    removal at exit; returns its path. Refuses (HarnessError) once bpy is
    imported: Blender read the variable then, and would not use the folder."""
    if "bpy" in sys.modules:
        raise HarnessError("bpy is already imported: BLENDER_USER_RESOURCES must be set before its first import")
    path = tempfile.mkdtemp(prefix=prefix)
    # atexit runs last what is registered first: registered before bpy is
    # imported, the removal runs after Blender's own exit handlers.
    atexit.register(shutil.rmtree, path, True)
    os.environ["BLENDER_USER_RESOURCES"] = path
    return path


def install(zip_path: str) -> str:
    """Installs the zip into the user_default repository and enables it, as a
    user's Blender does; returns the add-on's module name (ADDON_MODULE).
    A zip that Blender refuses (say, one for other Blender versions) raises
    HarnessError with the installer's own error lines: in a headless Blender
    the operator still returns FINISHED and only prints them ("ERROR
    sharp_features: This Blender version (4.2.23) doesn't meet the minimum
    supported version (5.1.0)"). Refuses unless bpy's user folder is a
    temporary one that ``use_temporary_resources`` set: never the machine's
    own Blender config."""
    import bpy
    user = os.path.realpath(bpy.utils.resource_path("USER"))
    wanted = os.path.realpath(os.environ.get("BLENDER_USER_RESOURCES", os.sep))
    if user != wanted or not user.startswith(os.path.realpath(tempfile.gettempdir()) + os.sep):
        raise HarnessError(f"bpy's user folder is {user}, not a temporary one: "
                           "call use_temporary_resources() before importing bpy")
    said = io.StringIO()
    with contextlib.redirect_stdout(said):
        result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo=REPOSITORY,
                                                          enable_on_install=True)
    # Passed on: the capture is for the error below, not to silence Blender.
    sys.stdout.write(said.getvalue())
    if result != {"FINISHED"} or ADDON_MODULE not in bpy.context.preferences.addons:
        errors = [line for line in said.getvalue().splitlines() if line.startswith(("ERROR", "FATAL_ERROR"))]
        raise HarnessError(f"{os.path.basename(zip_path)} did not install and enable ({result})"
                           + "".join(f"\n{line}" for line in errors))
    return ADDON_MODULE


def install_from_source(resources: str) -> str:
    """Builds this repo's zip into a folder inside resources (removed with it)
    and installs it; returns the add-on's module name."""
    (path,) = build_zip(tempfile.mkdtemp(prefix="zip-", dir=resources))
    return install(path)


def child_environment(*paths: str) -> dict[str, str]:
    """The environment for a child Python that uses this harness: paths, then
    the repo root, on PYTHONPATH; no BLENDER_USER_RESOURCES, since a child
    Blender that shared this process's folder would install over the add-on
    that this process runs. The child calls ``use_temporary_resources``."""
    env = {k: v for k, v in os.environ.items() if k != "BLENDER_USER_RESOURCES"}
    env["PYTHONPATH"] = os.pathsep.join([*paths, REPO])
    return env
