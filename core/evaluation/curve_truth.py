"""Ground-truth sharp curves of ABC meshes, for measuring feature lines.

Two label formats (see ../shared/data/SOURCES.md):

- an ABC features ``.yml``: ``curves[*].sharp`` and ``curves[*].vert_indices``,
  0-based indices into the OBJ's ``v`` lines, in order along the curve;
- an NH-Rep ``.fea``: n, then n mesh edges ``i j`` (0-based), on every ABC
  feature curve, sharp or smooth; the sharp ones are told apart by the
  dihedral angle of the two faces at the edge.

Only the few fields needed are read, with regular expressions, so no YAML
library is needed. Positions are in the mesh's unit.
"""

from __future__ import annotations

import re

import numpy as np

_SHARP = re.compile(r"\bsharp:\s*(true|false)")
_INDICES = re.compile(r"\bvert_indices:\s*\[([^\]]*)\]")


def _curves_text(text: str) -> str:
    cut = text.find("surfaces:")
    return text if cut < 0 else text[:cut]


def abc_curves(yml_path: str) -> list[tuple[bool, np.ndarray]]:
    """[(sharp, (m,) int64 vertex indices in curve order)] per curve of an ABC yml."""
    with open(yml_path, encoding="utf-8") as f:
        text = _curves_text(f.read())
    sharp = [m.group(1) == "true" for m in _SHARP.finditer(text)]
    indices = [np.array([int(v) for v in m.group(1).replace(",", " ").split()], dtype=np.int64)
               for m in _INDICES.finditer(text)]
    if len(sharp) != len(indices):
        raise ValueError(f"{yml_path}: {len(sharp)} sharp flags but {len(indices)} vert_indices lists")
    return list(zip(sharp, indices, strict=True))


_VECTOR = r"\[([^\]]*)\]"


def abc_circles(yml_path: str) -> list[dict]:
    """The Circle curves of an ABC yml (block or flow style): per curve a dict with
    ``location`` (3,), ``axis`` (3,) unit (the yml's z_axis), ``radius`` and
    ``sharp``, in the mesh's unit. Their geometry is valid even where the
    NH-Rep yml's vert_indices are not (../shared/data/SOURCES.md)."""
    with open(yml_path, encoding="utf-8") as f:
        text = _curves_text(f.read())
    out = []
    # Block style (ABC's own files) puts each curve on a top-level "- "
    # item; flow style (NH-Rep's) in braces.
    block = re.split(r"^- ", text, flags=re.M)
    for chunk in (block[1:] if len(block) > 1 else text.split("{")[1:]):
        if not re.search(r"\btype:\s*Circle\b", chunk):
            continue
        location = re.search(r"\blocation:\s*" + _VECTOR, chunk)
        axis = re.search(r"\bz_axis:\s*" + _VECTOR, chunk)
        radius = re.search(r"\bradius:\s*([-+0-9.eE]+)", chunk)
        sharp = _SHARP.search(chunk)
        if not (location and axis and radius and sharp):
            raise ValueError(f"{yml_path}: a Circle curve without location, z_axis, radius or sharp")
        a = np.array([float(v) for v in axis.group(1).split(",")])
        out.append({"location": np.array([float(v) for v in location.group(1).split(",")]),
                    "axis": a / np.linalg.norm(a), "radius": float(radius.group(1)),
                    "sharp": sharp.group(1) == "true"})
    return out


def distance_to_axes(points: np.ndarray, circles: list[dict]) -> np.ndarray:
    """(N,) each point's distance to the nearest of the circles' axes (the
    lines through their centres along their normals); +inf for none."""
    p = np.asarray(points, dtype=np.float64)
    best = np.full(len(p), np.inf)
    for c in circles:
        r = p - c["location"]
        along = r @ c["axis"]
        best = np.minimum(best, np.linalg.norm(r - along[:, None] * c["axis"], axis=1))
    return best


def sharp_curve_count(yml_path: str) -> int:
    """The number of curves with ``sharp: true`` in an ABC (or NH-Rep) yml."""
    with open(yml_path, encoding="utf-8") as f:
        text = _curves_text(f.read())
    return sum(m.group(1) == "true" for m in _SHARP.finditer(text))


def abc_sharp_segments(yml_path: str) -> np.ndarray:
    """(S, 2) vertex-index pairs: consecutive vertices of the sharp curves."""
    segs = [np.stack([idx[:-1], idx[1:]], axis=1) for sharp, idx in abc_curves(yml_path)
            if sharp and len(idx) > 1]
    return np.concatenate(segs) if segs else np.zeros((0, 2), dtype=np.int64)


def read_obj_faces(path: str) -> np.ndarray:
    """(F, 3) int64 0-based vertex indices of the triangles of an OBJ (a
    polygon is fanned); ``v/vt/vn`` references keep their vertex part."""
    tris = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("f "):
                ids = [int(tok.split("/")[0]) - 1 for tok in line.split()[1:]]
                tris.extend((ids[0], ids[i], ids[i + 1]) for i in range(1, len(ids) - 1))
    return np.array(tris, dtype=np.int64).reshape(-1, 3)


def read_fea(path: str) -> np.ndarray:
    """(n, 2) int64 vertex-index pairs of an NH-Rep ``.fea`` file."""
    data = np.loadtxt(path, dtype=np.int64, skiprows=1, ndmin=2)
    return data.reshape(-1, 2)


def dihedral_deg(vertices: np.ndarray, faces: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(E,) the angle in degrees between the normals of the two faces at each
    edge (0 flat, 90 a right-angled edge); NaN for an edge not shared by two faces."""
    v = np.asarray(vertices, dtype=np.float64)
    n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    fe = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    owner = np.tile(np.arange(len(faces)), 3)
    key_f = np.sort(fe, axis=1)
    nv = len(v)
    code_f = key_f[:, 0] * nv + key_f[:, 1]
    order = np.argsort(code_f, kind="stable")
    code_sorted = code_f[order]
    key_e = np.sort(np.asarray(edges, dtype=np.int64), axis=1)
    code_e = key_e[:, 0] * nv + key_e[:, 1]
    first = np.searchsorted(code_sorted, code_e, side="left")
    last = np.searchsorted(code_sorted, code_e, side="right")
    out = np.full(len(code_e), np.nan)
    two = (last - first) == 2
    fa = owner[order[first[two]]]
    fb = owner[order[first[two] + 1]]
    cos = np.clip((n[fa] * n[fb]).sum(axis=1), -1, 1)
    out[two] = np.degrees(np.arccos(cos))
    return out


def fea_sharp_segments(vertices: np.ndarray, faces: np.ndarray, fea_edges: np.ndarray,
                       min_dihedral_deg: float = 20.0) -> np.ndarray:
    """(S, 2) the ``.fea`` edges whose faces meet at more than ``min_dihedral_deg``."""
    angle = dihedral_deg(vertices, faces, fea_edges)
    return fea_edges[np.nan_to_num(angle, nan=0.0) > min_dihedral_deg]


def segment_samples(vertices: np.ndarray, segments: np.ndarray, step: float) -> np.ndarray:
    """(S', 3) points every ``step`` or less along the segments, both ends included."""
    v = np.asarray(vertices, dtype=np.float64)
    a, b = v[segments[:, 0]], v[segments[:, 1]]
    count = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / step).astype(np.int64))
    seg_of = np.repeat(np.arange(len(segments)), count + 1)
    first = np.repeat(np.cumsum(count + 1) - (count + 1), count + 1)
    t = (np.arange(len(seg_of)) - first) / count[seg_of]
    return a[seg_of] + t[:, None] * (b - a)[seg_of]
