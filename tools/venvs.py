"""The Pythons and venvs that the tools make for other interpreters: the
Blender matrix's (tools/test_matrix.py) and the kernels' builds for the
zips (tools/build_extension.py). Each venv holds exactly what it was made
with, named in a stamp file, so a second run installs nothing."""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
from typing import Callable

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def find_python(version: str) -> str:
    """An interpreter of this version: pyenv's own build, else one on PATH
    (pyenv's shims are skipped: they fail for versions not selected)."""
    try:
        root = subprocess.run(["pyenv", "root"], capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        root = os.path.expanduser("~/.pyenv")
    found = sorted(glob.glob(os.path.join(root, "versions", f"{version}.*", "bin", "python")))
    if found:
        return found[-1]
    on_path = shutil.which(f"python{version}")
    if on_path and "/shims/" not in on_path:
        return on_path
    raise SystemExit(f"error: Python {version} not found (pyenv install {version})")


def make_venv(venv: str, python: str, requirements: tuple[str, ...],
              finish: Callable[[str, dict], None] | None = None) -> str:
    """The Python of the venv at ``venv``: made with Python ``python`` and
    ``requirements`` pip-installed (pip's cache under .cache/pip), unless
    its stamp says it already was. finish(python, env), where given, runs
    after the install and before the stamp is written (it may raise to
    leave the venv unstamped)."""
    py = os.path.join(venv, "bin", "python")
    stamp = os.path.join(venv, ".installed")
    wanted = "\n".join(requirements)
    if os.path.exists(stamp) and open(stamp).read() == wanted:
        return py
    shutil.rmtree(venv, ignore_errors=True)
    print(f"making {os.path.relpath(venv, REPO)} (Python {python})", flush=True)
    subprocess.run([find_python(python), "-m", "venv", venv], check=True)
    env = dict(os.environ, PIP_CACHE_DIR=os.path.join(REPO, ".cache", "pip"),
               PIP_DISABLE_PIP_VERSION_CHECK="1")
    proc = subprocess.run([py, "-m", "pip", "install", "--quiet", *requirements], env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"error: pip could not install {', '.join(requirements)} into "
                         f"{venv}:\n{proc.stderr[-1000:]}")
    if finish is not None:
        finish(py, env)
    with open(stamp, "w") as f:
        f.write(wanted)
    return py
