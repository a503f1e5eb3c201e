"""Writing and reading feature lines as Wavefront OBJ polylines.

An OBJ of ``v`` and ``l`` elements: the shared vertices, then one ``l`` per
polyline (1-based indices; a closed loop repeats its first index at the
end). Blender, MeshLab and most DCC tools import it as loose edges.
"""

from __future__ import annotations

import os

import numpy as np

from .points import InputError


def write_lines_obj(path: str, vertices: np.ndarray, lines: list, comment: str = "") -> None:
    """Write (V, 3) vertices and the lines (lists of 0-based vertex indices).

    The file is written to ``path + '.partial'`` and renamed, so a failed
    write leaves no partial file. Raises InputError (one line).
    """
    if os.path.splitext(path)[1].lower() != ".obj":
        raise InputError(f"{path}: lines are written as .obj, not "
                         f"'{os.path.splitext(path)[1] or '(none)'}'")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise InputError(f"{path}: the folder {directory} does not exist")
    tmp = path + ".partial"
    try:
        with open(tmp, "w", encoding="ascii") as f:
            for text in comment.splitlines():
                f.write(f"# {text}\n")
            np.savetxt(f, np.asarray(vertices, dtype=np.float64), fmt="v %.9g %.9g %.9g")
            for line in lines:
                f.write("l " + " ".join(str(int(i) + 1) for i in line) + "\n")
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise InputError(f"{path}: cannot be written ({str(exc).splitlines()[0]})") from None


def read_lines_obj(path: str) -> tuple[np.ndarray, list]:
    """(vertices (V, 3) float64, lines: list of (n_i,) 0-based int64) of an OBJ's
    ``v`` and ``l`` elements (``l`` references may be ``v/vt``)."""
    vertices, lines = [], []
    with open(path, encoding="utf-8", errors="replace") as f:
        for row in f:
            if row.startswith("v "):
                vertices.append([float(x) for x in row.split()[1:4]])
            elif row.startswith("l "):
                lines.append(np.array([int(t.split("/")[0]) - 1 for t in row.split()[1:]],
                                      dtype=np.int64))
    return np.array(vertices, dtype=np.float64).reshape(-1, 3), lines
