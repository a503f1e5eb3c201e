"""Reading point clouds and writing detection results.

Every reader returns an ``(N, 3) float64`` array of x y z, in file order, and
nothing else: normals, colours and faces are ignored on purpose, because the
detector works from the coordinates alone (paper §3: "a simple unstructured
point cloud ... without any normal or connectivity information").

Readers raise :class:`InputError` with a one-line message for anything a user
can get wrong (missing file, unknown format, malformed rows, no points,
non-finite coordinates). The command line turns that into exit code 2.
"""

from __future__ import annotations

import os
import re
import warnings

import numpy as np

POINT_SUFFIXES = (".xyz", ".txt", ".pts", ".ply", ".obj", ".off", ".npy")
RESULT_SUFFIXES = (".txt", ".npy", ".ply")


class InputError(ValueError):
    """A problem with the user's input, reported as one line, never a traceback."""


# --------------------------------------------------------------------------- reading


def read_points(path: str) -> np.ndarray:
    """Read the x y z of every point of ``path``; the format follows the suffix.

    Returns an (N, 3) float64 array with N >= 1 and only finite values.
    """
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in POINT_SUFFIXES:
        raise InputError(
            f"{path}: unknown input format '{suffix or '(none)'}'; "
            f"expected one of {', '.join(POINT_SUFFIXES)}"
        )
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if os.path.isdir(path):
        raise InputError(f"{path}: is a directory, not a point file")
    reader = {
        ".xyz": _read_columns,
        ".txt": _read_columns,
        ".pts": _read_columns,
        ".ply": _read_ply,
        ".obj": _read_obj,
        ".off": _read_off,
        ".npy": _read_npy,
    }[suffix]
    try:
        points = reader(path)
    except InputError:
        raise
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: cannot be read ({_short(exc)})") from None
    return _checked(path, points)


def _short(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _checked(path: str, points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"{path}: expected N x 3 coordinates, got shape {points.shape}")
    if len(points) == 0:
        raise InputError(f"{path}: contains no points")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"{path}: {int(bad.sum())} point(s) have non-finite coordinates "
            f"(first at index {first})"
        )
    return np.ascontiguousarray(points)


def _parse_float_rows(path: str, rows: list[tuple[int, list[str]]], what: str) -> np.ndarray:
    """Parse (line number, first three fields) rows; a bad row names its line."""
    out = np.empty((len(rows), 3), dtype=np.float64)
    for n, (lineno, fields) in enumerate(rows):
        if len(fields) < 3:
            raise InputError(f"{path}: line {lineno}: {what} has fewer than 3 numbers")
        try:
            out[n] = [float(f) for f in fields[:3]]
        except ValueError:
            raise InputError(
                f"{path}: line {lineno}: not a number in '{' '.join(fields[:3])}'"
            ) from None
    return out


#: Bytes that send a text file to the line-by-line reader: the separators
#: and comment markers that only it understands.
_LINE_BY_LINE = (b",", b";", b"#", b"/")


def _read_columns(path: str) -> np.ndarray:
    """Whitespace- or comma-separated text, the first three columns are x y z.

    Blank lines and lines starting with '#' or '//' are skipped. A ``.pts`` file
    may start with a single integer line holding the point count.
    """
    table = _read_plain_columns(path)
    if table is not None:
        return table
    return _read_columns_by_line(path)


def _read_plain_columns(path: str) -> np.ndarray | None:
    """The first three columns of a file of nothing but whitespace-separated
    numbers in rows of one width (most ``.xyz`` files), parsed at once by
    numpy's C reader: 0.71 s for a million points, against 5.4 s line by
    line, which both sides of bench/speed.py's rows used to pay. The same
    numbers to the bit (both round each decimal correctly). None for any
    other file, which the line-by-line reader then takes: separators or
    comments, a count header, ragged or short rows, a field that is not a
    number. It reads them as before, and names the line that is wrong.
    """
    with open(path, "rb") as f:
        data = f.read()
    if any(mark in data for mark in _LINE_BY_LINE):
        return None
    del data  # numpy reads the file again, faster than it parses these bytes
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an empty file warns, and goes line by line
            table = np.loadtxt(path, dtype=np.float64, ndmin=2, encoding="utf-8")
    except ValueError:  # UnicodeDecodeError is one: not UTF-8 goes line by line too
        return None
    if table.shape[0] == 0 or table.shape[1] < 3:
        return None
    return table[:, :3]


def _read_columns_by_line(path: str) -> np.ndarray:
    """_read_columns for any file it reads, one line at a time."""
    rows: list[tuple[int, list[str]]] = []
    with open(path, "r", encoding="utf-8") as f:
        for lineno, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#") or line.startswith("//"):
                continue
            fields = re.split(r"[\s,;]+", line)
            if not rows and len(fields) == 1 and fields[0].isdigit():
                continue  # a point-count header, as in many .pts files
            rows.append((lineno, fields))
    if not rows:
        raise InputError(f"{path}: contains no points")
    widths = {len(fields) for _, fields in rows}
    if len(widths) > 1:
        first_width = len(rows[0][1])
        for lineno, fields in rows:
            if len(fields) != first_width:
                raise InputError(
                    f"{path}: line {lineno}: ragged rows ({len(fields)} columns where "
                    f"line {rows[0][0]} has {first_width})"
                )
    return _parse_float_rows(path, rows, "row")


def _read_obj(path: str) -> np.ndarray:
    """The ``v`` lines of a Wavefront OBJ; faces, normals and the rest are ignored."""
    rows: list[tuple[int, list[str]]] = []
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            if line.startswith("v ") or line.startswith("v\t"):
                rows.append((lineno, line.split()[1:]))
    if not rows:
        raise InputError(f"{path}: has no vertex ('v') lines")
    return _parse_float_rows(path, rows, "vertex")


def _read_off(path: str) -> np.ndarray:
    """Object File Format: 'OFF' (or COFF/NOFF...), counts, then the vertex rows."""
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        lines = [(n, l.split("#", 1)[0].split()) for n, l in enumerate(f, 1)]
    lines = [(n, fields) for n, fields in lines if fields]
    if not lines or not lines[0][1][0].upper().endswith("OFF"):
        raise InputError(f"{path}: not an OFF file (no OFF header)")
    head = lines[0][1][1:]
    body = lines[1:]
    if len(head) < 3:  # counts on their own line
        if not body:
            raise InputError(f"{path}: OFF header has no vertex count")
        head, body = body[0][1], body[1:]
    try:
        n_vertices = int(head[0])
    except (ValueError, IndexError):
        raise InputError(f"{path}: OFF vertex count is not a whole number") from None
    if n_vertices <= 0:
        raise InputError(f"{path}: contains no points")
    if len(body) < n_vertices:
        raise InputError(f"{path}: OFF says {n_vertices} vertices but has {len(body)} rows")
    return _parse_float_rows(path, body[:n_vertices], "vertex")


def _read_npy(path: str) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise InputError(f"{path}: not a plain numeric .npy array ({_short(exc)})") from None
    if arr.dtype.kind not in "iuf":
        raise InputError(f"{path}: .npy must hold numbers, not {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise InputError(f"{path}: .npy must be an N x 3 array, got shape {arr.shape}")
    return arr[:, :3]


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def _read_ply(path: str) -> np.ndarray:
    """The vertex x y z of an ascii or binary PLY; other properties and elements ignored."""
    with open(path, "rb") as f:
        data = f.read()
    if not data.startswith(b"ply"):
        raise InputError(f"{path}: not a PLY file (no 'ply' magic)")
    end = data.find(b"end_header")
    if end < 0:
        raise InputError(f"{path}: PLY header has no end_header")
    newline = data.find(b"\n", end)
    body_start = len(data) if newline < 0 else newline + 1
    try:
        header = data[:end].decode("ascii").splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{path}: PLY header is not ascii text") from None

    fmt = None
    elements: list[dict] = []
    for line in header[1:]:
        fields = line.split()
        if not fields or fields[0] in ("comment", "obj_info"):
            continue
        if fields[0] == "format" and len(fields) >= 2:
            fmt = fields[1]
        elif fields[0] == "element" and len(fields) >= 3:
            try:
                count = int(fields[2])
            except ValueError:
                raise InputError(f"{path}: PLY element count '{fields[2]}' is not a number") from None
            elements.append({"name": fields[1], "count": count, "props": []})
        elif fields[0] == "property" and elements:
            if len(fields) >= 5 and fields[1] == "list":
                if fields[2] not in _PLY_TYPES or fields[3] not in _PLY_TYPES:
                    raise InputError(f"{path}: PLY list property has an unknown type")
                elements[-1]["props"].append((fields[4], ("list", fields[2], fields[3])))
            elif len(fields) >= 3:
                if fields[1] not in _PLY_TYPES:
                    raise InputError(f"{path}: PLY property type '{fields[1]}' is unknown")
                elements[-1]["props"].append((fields[2], _PLY_TYPES[fields[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{path}: PLY format '{fmt}' is not supported")
    names = [e["name"] for e in elements]
    if "vertex" not in names:
        raise InputError(f"{path}: PLY has no vertex element")
    vertex = elements[names.index("vertex")]
    props = [p for p, _ in vertex["props"]]
    if not all(c in props for c in ("x", "y", "z")):
        raise InputError(f"{path}: PLY vertex element lacks x, y or z")
    if vertex["count"] <= 0:
        raise InputError(f"{path}: contains no points")
    if any(isinstance(t, tuple) for _, t in vertex["props"]):
        raise InputError(f"{path}: PLY vertex element with list properties is not supported")

    if fmt == "ascii":
        return _read_ply_ascii(path, data[body_start:], elements, vertex)
    order = "<" if fmt == "binary_little_endian" else ">"
    # Elements before the vertex element would need parsing to find its offset;
    # in practice the vertex element comes first, and we require it.
    if names.index("vertex") != 0:
        raise InputError(f"{path}: binary PLY whose first element is not 'vertex' is not supported")
    dtype = np.dtype([(p, order + t) for p, t in vertex["props"]])
    need = dtype.itemsize * vertex["count"]
    if len(data) - body_start < need:
        raise InputError(
            f"{path}: truncated binary PLY: {vertex['count']} vertices need {need} bytes, "
            f"the file has {len(data) - body_start}"
        )
    table = np.frombuffer(data, dtype=dtype, count=vertex["count"], offset=body_start)
    return np.column_stack([table["x"], table["y"], table["z"]]).astype(np.float64)


def _read_ply_ascii(path: str, body: bytes, elements: list[dict], vertex: dict) -> np.ndarray:
    lines = body.decode("ascii", errors="replace").splitlines()
    lines = [l for l in lines if l.strip()]
    skip = 0
    for e in elements:
        if e is vertex:
            break
        skip += e["count"]
    rows = lines[skip: skip + vertex["count"]]
    if len(rows) < vertex["count"]:
        raise InputError(
            f"{path}: truncated ascii PLY: {vertex['count']} vertices declared, {len(rows)} rows"
        )
    props = [p for p, _ in vertex["props"]]
    ix, iy, iz = props.index("x"), props.index("y"), props.index("z")
    out = np.empty((len(rows), 3))
    for n, line in enumerate(rows):
        fields = line.split()
        if len(fields) < len(props):
            raise InputError(f"{path}: ascii PLY vertex {n} has {len(fields)} of {len(props)} values")
        try:
            out[n] = (float(fields[ix]), float(fields[iy]), float(fields[iz]))
        except ValueError:
            raise InputError(f"{path}: ascii PLY vertex {n}: not a number") from None
    return out


def read_ply_table(path: str) -> dict[str, np.ndarray]:
    """All scalar vertex properties of a binary PLY, by name (for evaluation only:
    the benchmark's labels are its colours, which the detector never sees)."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.find(b"end_header")
    header = data[:end].decode("ascii").splitlines()
    fmt = next(l.split()[1] for l in header if l.startswith("format"))
    order = "<" if fmt == "binary_little_endian" else ">"
    props, count, in_vertex = [], 0, False
    for line in header:
        f_ = line.split()
        if f_[:1] == ["element"]:
            in_vertex = f_[1] == "vertex"
            if in_vertex:
                count = int(f_[2])
        elif f_[:1] == ["property"] and in_vertex:
            props.append((f_[2], order + _PLY_TYPES[f_[1]]))
    start = data.find(b"\n", end) + 1
    table = np.frombuffer(data, dtype=np.dtype(props), count=count, offset=start)
    return {name: np.array(table[name]) for name, _ in props}


# --------------------------------------------------------------------------- writing


def write_result(path: str, points: np.ndarray, is_feature: np.ndarray,
                 kind: np.ndarray, angle: np.ndarray) -> None:
    """Write a detection result; the format follows the suffix.

    ``.txt``: one 0 or 1 per input point, in input order. ``.npy``: the bool
    array. ``.ply``: binary little-endian points with uchar ``sharp``, uchar
    ``kind`` and float ``angle`` (degrees). The file is written to a temporary
    name and renamed, so that a failed write leaves no partial file.
    """
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in RESULT_SUFFIXES:
        raise InputError(
            f"{path}: unknown output format '{suffix or '(none)'}'; "
            f"expected one of {', '.join(RESULT_SUFFIXES)}"
        )
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise InputError(f"{path}: the folder {directory} does not exist")
    tmp = path + ".partial"
    try:
        if suffix == ".txt":
            with open(tmp, "w", encoding="ascii") as f:
                f.write("\n".join(np.where(is_feature, "1", "0")))
                f.write("\n")
        elif suffix == ".npy":
            with open(tmp, "wb") as f:
                np.save(f, np.asarray(is_feature, dtype=bool))
        else:
            _write_result_ply(tmp, points, is_feature, kind, angle)
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise InputError(f"{path}: cannot be written ({_short(exc)})") from None


def _write_result_ply(path: str, points: np.ndarray, is_feature: np.ndarray,
                      kind: np.ndarray, angle: np.ndarray) -> None:
    n = len(points)
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                      ("sharp", "u1"), ("kind", "u1"), ("angle", "<f4")])
    table = np.empty(n, dtype=dtype)
    table["x"], table["y"], table["z"] = points[:, 0], points[:, 1], points[:, 2]
    table["sharp"] = is_feature
    table["kind"] = kind
    table["angle"] = angle
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment sharp features (Weber, Hahmann & Hagen 2010); kind 0 none 1 edge 2 corner; "
        "angle = dihedral degrees\n"
        f"element vertex {n}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar sharp\nproperty uchar kind\nproperty float angle\n"
        "end_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(table.tobytes())


def write_points(path: str, points: np.ndarray) -> None:
    """Write bare points (.xyz text, .npy, or .ply); used for the built-in examples."""
    suffix = os.path.splitext(path)[1].lower()
    if suffix in (".xyz", ".txt", ".pts"):
        np.savetxt(path, points, fmt="%.9g")
    elif suffix == ".npy":
        np.save(path, points)
    elif suffix == ".ply":
        n = len(points)
        header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n"
                  "property float x\nproperty float y\nproperty float z\nend_header\n")
        with open(path, "wb") as f:
            f.write(header.encode("ascii"))
            f.write(np.asarray(points, dtype="<f4").tobytes())
    else:
        raise InputError(f"{path}: cannot write points as '{suffix}'")

