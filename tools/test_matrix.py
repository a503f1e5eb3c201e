"""``make test-matrix``: the linux_x64 zips in three Blenders, as users get them.

For each Blender it keeps a venv under ``.cache/matrix/`` (git-ignored) with
that bpy and no scipy of its own, so the zip's bundled wheel is the only
scipy there, and runs tools/matrix_check.py in it: first the zip of the
other Blender range must be refused by Blender's own version check, with a
message naming the version, and leave nothing installed; then the zip made
for this Blender (the one the README tells its users to take) is installed
into a temporary BLENDER_USER_RESOURCES, enabled and run on a cube cloud
and a mesh, and the results are checked. Prints a table and exits 1 if any
Blender failed, 2 if the zips are not built.

Usage: python tools/test_matrix.py [DIST]   (default: dist/, which make extension fills)
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from tools.build_extension import RANGES, zip_stem  # noqa: E402
from tools.venvs import make_venv  # noqa: E402

MATRIX = os.path.join(REPO, ".cache", "matrix")

#: (name, Python, pip requirements, the label of the zips for it: see
#: RANGES). 4.2 is the LTS floor with the numpy it ships (1.24.3); 5.0 is
#: the newest on Python 3.11; 5.3 the newest of all. The label is what a
#: user of that Blender goes by, so it is written out, not worked out.
BLENDERS = (
    ("blender-4.2", "3.11", ("bpy==4.2.23", "numpy==1.24.3"), "blender4.2-5.0"),
    ("blender-5.0", "3.11", ("bpy==5.0.1",), "blender4.2-5.0"),
    ("blender-5.3", "3.13", ("bpy==5.3.0",), "blender5.1"),
)


def ensure_venv(name: str, python: str, requirements: tuple[str, ...]) -> str:
    def drop_scipy(py: str, env: dict) -> None:
        # The bundled wheel must be the only scipy: drop any that came along.
        subprocess.run([py, "-m", "pip", "uninstall", "--quiet", "--yes", "scipy"], env=env,
                       capture_output=True)
        probe = subprocess.run([py, "-c", "import scipy"], capture_output=True)
        if probe.returncode == 0:
            raise SystemExit(f"error: {name} venv has a scipy of its own")

    return make_venv(os.path.join(MATRIX, name), python, requirements, drop_scipy)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    dist = argv[0] if argv else os.path.join(REPO, "dist")
    zips = {r.label: os.path.join(dist, f"{zip_stem(r)}-linux_x64.zip") for r in RANGES}
    missing = [os.path.basename(path) for path in zips.values() if not os.path.exists(path)]
    if missing:
        print(f"error: no {', '.join(missing)} in {dist}: run make extension", file=sys.stderr)
        return 2
    rows = []
    for name, python, requirements, label in BLENDERS:
        t0 = time.perf_counter()
        py = ensure_venv(name, python, requirements)
        setup = time.perf_counter() - t0
        others = [a for other, path in zips.items() if other != label for a in ("--refuses", path)]
        proc = subprocess.run([py, os.path.join(REPO, "tools", "matrix_check.py"), zips[label], *others],
                              capture_output=True, text=True, timeout=1800)
        line = next((l for l in proc.stdout.splitlines() if l.startswith("MATRIX ")), None)
        info = json.loads(line[len("MATRIX "):]) if line else {
            "blender": name, "python": python, "failures": [f"exit {proc.returncode}"],
            "seconds": 0.0, "trace": (proc.stdout + proc.stderr)[-1500:]}
        info["setup"] = round(setup, 1)
        info["label"] = label
        # Each run installs the zip and its wheels into a temporary folder (0.4 GB):
        # one left behind per run fills a CI disk within days.
        if info.get("resources") and os.path.exists(info["resources"]):
            info["failures"].append(f"left its temporary folder {info['resources']}")
            shutil.rmtree(info["resources"], ignore_errors=True)
        rows.append(info)
        if info["failures"]:
            print(f"--- {name} failed:\n{info.get('trace', '')}\n{proc.stderr[-1500:]}", file=sys.stderr)
    header = (f"{'Blender':<10} {'Python':<8} {'zip':<15} {'numpy':<8} {'scipy':<8} {'kernels':<29} "
              f"{'result':<6} {'seconds':>8}  scipy imported from")
    print(header)
    print("-" * len(header))
    for r in rows:
        result = "pass" if not r["failures"] else "FAIL"
        where = os.path.relpath(r.get("scipy_path", "?"), r.get("scipy_path", "?").split("/extensions/")[0]) \
            if "/extensions/" in r.get("scipy_path", "") else r.get("scipy_path", "-")
        print(f"{r['blender']:<10} {r['python']:<8} {r['label']:<15} {r.get('numpy', '-'):<8} "
              f"{r.get('scipy', '-'):<8} {r.get('kernels', '-'):<29} {result:<6} {r['seconds']:>8.1f}  {where}")
        for refused in r.get("refused", ()):
            print(f"    refused {refused['zip']}: {refused['message'] or '(no message)'}")
        for failure in r["failures"]:
            print(f"    failed: {failure}")
    failed = sum(bool(r["failures"]) for r in rows)
    print(f"{len(rows) - failed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
