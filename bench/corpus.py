"""The development corpus of issue 17: clouds with per-point truth, made
deterministically from ``../shared/data`` and ``core/evaluation/shapes``.

Nothing generated is committed: the clouds are written once under
``.cache/corpus/`` (git-ignored) and rebuilt when this file's
``CORPUS_VERSION`` changes or a file is missing.

Sets (``Entry.set``):

- ``abc``: the 11 clean PCEDNet ABC clouds; noisy copies at σ = 0.2, 0.4
  and 0.8 % of the bounding-box diagonal, two seeds each, each point moved
  along its true normal by Gaussian noise (PCEDNet's own noise model: its
  ``abc_noise_0.04`` clouds are the clean ones moved that way at 0.4 %);
  and the clean and the 0.4 % (seed 0) clouds thinned at random to 50 % and
  25 % of their points. The PLY normals make the noise only; the detector
  never sees them.
- ``abc_noise``: PCEDNet's 4 noisy ABC clouds as they are.
- ``shrec``: PCEDNet's 9 SHREC'19 clouds as they are (engraved curves on
  smooth scanned surfaces).
- ``shapes``: random boxes (irregular samples, truth within half a spacing
  of an edge) and the paper's grid cube and cube with a hole (§5), noisy at
  the same levels along their exact normals.
- ``scan``: simulated scans of the two labelled meshes (ABC-NEF 00000006,
  NH-Rep 00007974_5): rays from 6 stations around the mesh, one point per
  first hit (mathutils' BVHTree), so occlusion and a density that varies
  with distance and angle come with it; range noise along the ray at the
  same levels. Truth: the true hit within half the scan's median spacing of
  a sharp curve (the ``.yml`` sharp curves; the ``.fea`` edges sharper than
  20° for NH-Rep, whose ``.yml`` indices do not match its mesh).

Every variant of a model stays in that model's fold (``Entry.fold``, "A" or
"B"): folds are split by model, never by variant.

    .venv/bin/python bench/corpus.py        # build (if needed) and list the corpus
"""

from __future__ import annotations

import glob
import json
import os
import sys
import zlib
from dataclasses import asdict, dataclass

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if REPO not in sys.path:
    sys.path.insert(0, REPO)

from core.evaluation import curve_truth, shapes  # noqa: E402
from core.evaluation.benchmark import sharp_labels  # noqa: E402
from core.formats.points import read_ply_table, read_points  # noqa: E402

DATA = os.path.join(os.path.dirname(REPO), "shared", "data")
CACHE = os.path.join(REPO, ".cache", "corpus")
#: Bump when a generator changes: the cached clouds are then made again.
CORPUS_VERSION = 1

#: Noise levels, σ in % of the bounding-box diagonal (0 = clean).
NOISE_LEVELS = (0.0, 0.2, 0.4, 0.8)
NOISE_SEEDS = (0, 1)
#: Shares of the points kept by random thinning, of the clean and the 0.4 % clouds.
THINNING = (0.5, 0.25)

ABC_MODELS = ("0133", "0134", "7009", "7010", "7022", "7023", "7030", "7031", "7033", "7034",
              "7041")
SHREC_MODELS = ("01", "04", "05", "07", "08", "09", "11", "14", "15")
BOX_SEEDS = (0, 1, 2, 3)
#: The fold of each model. Chosen once by alternating over each set's models
#: in the order of ``np.random.default_rng(17).permutation`` (one call per
#: set, in this order: abc, shrec, shapes, scan), so that every set has models in both
#: folds; written out so that it never changes with the code around it.
FOLDS = {
    "abc": {"A": ("0133", "7009", "7010", "7022", "7030", "7034"),
            "B": ("0134", "7023", "7031", "7033", "7041")},
    "shrec": {"A": ("04", "05", "08", "09", "14"), "B": ("01", "07", "11", "15")},
    "shapes": {"A": ("box1", "box2", "cube_with_hole"), "B": ("box0", "box3", "cube")},
    "scan": {"A": ("00000006",), "B": ("00007974_5",)},
}
SCAN_MESHES = {
    "00000006": ("abc_nef/00000006_d4fe04f0f5f84b52bd4f10e4_trimesh_001.obj",
                 "abc_nef/00000006_d4fe04f0f5f84b52bd4f10e4_features_001.yml"),
    "00007974_5": ("nhrep/00007974_5.obj", "nhrep/00007974_5.fea"),
}


@dataclass(frozen=True)
class Entry:
    """One cloud of the corpus. ``noise``: σ in % of the diagonal (0 clean;
    -1 for PCEDNet's own noisy clouds, which are 0.4 % but not ours);
    ``density``: the share of the source's points kept; ``path``: the .npz
    with ``points`` (N, 3) float64 and ``truth`` (N,) bool."""
    name: str
    set: str
    model: str
    fold: str
    noise: float
    seed: int
    density: float
    points: int
    sharp: int
    path: str

    def load(self) -> tuple[np.ndarray, np.ndarray]:
        with np.load(os.path.join(CACHE, self.path)) as z:
            return z["points"], z["truth"]


def fold_of(set_name: str, model: str) -> str:
    key = "abc" if set_name == "abc_noise" else set_name
    for fold, models in FOLDS[key].items():
        if model in models:
            return fold
    raise KeyError(f"{set_name}/{model} has no fold")


def _rng(*key) -> np.random.Generator:
    """A generator seeded by the variant's name, so that each cloud is the
    same whichever others are built."""
    return np.random.default_rng(zlib.crc32(repr(key).encode()))


def diagonal(points: np.ndarray) -> float:
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))


def along_normals(points, normals, percent: float, rng) -> np.ndarray:
    """Points moved along their unit normals by N(0, σ), σ = percent % of the diagonal."""
    if percent == 0:
        return points.copy()
    sigma = percent / 100.0 * diagonal(points)
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    return points + n * rng.normal(0.0, sigma, len(points))[:, None]


def thinned(points, truth, share: float, rng):
    keep = np.sort(rng.choice(len(points), int(round(share * len(points))), replace=False))
    return points[keep], truth[keep]


# --------------------------------------------------------------------------- sources


def _pcednet(folder: str, model: str) -> str:
    return os.path.join(DATA, "pcednet", folder, f"{model}.ply")


def _abc_variants():
    """(set, model, noise, seed, density, points, truth) for every ABC variant."""
    for model in ABC_MODELS:
        path = _pcednet("abc/GT", model)
        t = read_ply_table(path)
        points = read_points(path)
        normals = np.stack([t["nx"], t["ny"], t["nz"]], axis=1).astype(np.float64)
        truth = sharp_labels(path)
        yield "abc", model, 0.0, 0, 1.0, points, truth
        for level in NOISE_LEVELS[1:]:
            for seed in NOISE_SEEDS:
                noisy = along_normals(points, normals, level, _rng("abc", model, level, seed))
                yield "abc", model, level, seed, 1.0, noisy, truth
        for level in (0.0, 0.4):
            base = along_normals(points, normals, level, _rng("abc", model, level, 0))
            for share in THINNING:
                p, tr = thinned(base, truth, share, _rng("thin", model, level, share))
                yield "abc", model, level, 0, share, p, tr
    for path in sorted(glob.glob(os.path.join(DATA, "pcednet", "abc_noise_0.04", "gt", "*.ply"))):
        model = os.path.splitext(os.path.basename(path))[0]
        yield "abc_noise", model, -1.0, 0, 1.0, read_points(path), sharp_labels(path)


def _shrec_variants():
    for model in SHREC_MODELS:
        path = _pcednet("shrec/GT", model)
        yield "shrec", model, 0.0, 0, 1.0, read_points(path), sharp_labels(path)


def _box_normals(points, size) -> np.ndarray:
    s = np.asarray(size, dtype=np.float64)
    to_face = np.stack([np.abs(points), np.abs(points - s)], axis=2)  # (N, 3, 2)
    flat = to_face.reshape(len(points), 6).argmin(axis=1)
    normals = np.zeros_like(points)
    normals[np.arange(len(points)), flat // 2] = np.where(flat % 2 == 0, -1.0, 1.0)
    return normals


def _cube_with_hole_normals(points, size: float = 12.0, radius: float = 3.5) -> np.ndarray:
    """The face normal of each sample; on the hole's wall, radial."""
    h = size / 2
    normals = np.zeros_like(points)
    rho = np.hypot(points[:, 0], points[:, 1])
    wall = (np.abs(rho - radius) < 1e-6) & (np.abs(points[:, 2]) < h - 1e-9)
    on = np.abs(np.abs(points) - h) < 1e-9
    axis = np.argmax(on, axis=1)
    normals[np.arange(len(points)), axis] = np.sign(points[np.arange(len(points)), axis])
    normals[wall] = np.c_[-points[wall, 0] / rho[wall], -points[wall, 1] / rho[wall],
                          np.zeros(wall.sum())]
    return normals


def _shape_variants():
    sources = []
    for seed in BOX_SEEDS:
        size = (4.0, 3.0, 1.2)
        points, truth = shapes.random_box(n=20000, size=size, seed=seed)
        sources.append((f"box{seed}", points, truth, _box_normals(points, size)))
    points, truth = shapes.cube()
    sources.append(("cube", points, truth, _box_normals(points + 0.5, (1.0, 1.0, 1.0))))
    points, truth = shapes.cube_with_hole()
    sources.append(("cube_with_hole", points, truth, _cube_with_hole_normals(points)))
    for model, points, truth, normals in sources:
        yield "shapes", model, 0.0, 0, 1.0, points, truth
        for level in NOISE_LEVELS[1:]:
            for seed in NOISE_SEEDS:
                noisy = along_normals(points, normals, level, _rng("shapes", model, level, seed))
                yield "shapes", model, level, seed, 1.0, noisy, truth


# --------------------------------------------------------------------------- scans


def scanner_stations(centre, radius: float) -> np.ndarray:
    """(6, 3) scanner positions: around the part at 2.2 to 3.4 bounding radii,
    alternately above (35°) and below (−20°) its centre, so that the stations'
    densities differ and some faces are seen by one station only."""
    out = []
    for i in range(6):
        azimuth = np.radians(60.0 * i + 15.0)
        elevation = np.radians(35.0 if i % 2 == 0 else -20.0)
        distance = radius * (2.2 + 0.24 * i)
        out.append(centre + distance * np.array([np.cos(elevation) * np.cos(azimuth),
                                                 np.cos(elevation) * np.sin(azimuth),
                                                 np.sin(elevation)]))
    return np.array(out)


def ray_scan(vertices: np.ndarray, faces: np.ndarray, rays_across: int = 130):
    """Simulated scan of a triangle mesh: from each station, a square grid of
    ``rays_across``² rays whose fan just covers the bounding sphere; each
    ray's first hit is one sample. Returns (hits (M, 3), directions (M, 3)
    unit rays)."""
    import bpy  # noqa: F401  (the bpy module brings mathutils: Blender's own BVH tree)
    from mathutils import Vector
    from mathutils.bvhtree import BVHTree

    tree = BVHTree.FromPolygons([tuple(v) for v in vertices], [tuple(f) for f in faces])
    centre = (vertices.max(axis=0) + vertices.min(axis=0)) / 2
    radius = float(np.linalg.norm(vertices - centre, axis=1).max())
    hits, dirs = [], []
    for station in scanner_stations(centre, radius):
        forward = centre - station
        distance = float(np.linalg.norm(forward))
        forward /= distance
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        half = np.tan(np.arcsin(radius / distance))
        u = np.linspace(-half, half, rays_across)
        uu, vv = np.meshgrid(u, u)
        d = forward + uu.reshape(-1, 1) * right + vv.reshape(-1, 1) * up
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        origin = Vector(station)
        for ray in d:
            loc, _normal, _index, _dist = tree.ray_cast(origin, Vector(ray))
            if loc is not None:
                hits.append(tuple(loc))
                dirs.append(ray)
    return np.array(hits, dtype=np.float64), np.array(dirs, dtype=np.float64)


def _curve_points(model: str, vertices: np.ndarray, faces: np.ndarray, step: float) -> np.ndarray:
    mesh_path, label_path = SCAN_MESHES[model]
    if label_path.endswith(".yml"):
        segments = curve_truth.abc_sharp_segments(os.path.join(DATA, label_path))
    else:
        segments = curve_truth.fea_sharp_segments(vertices, faces,
                                                  curve_truth.read_fea(os.path.join(DATA, label_path)))
    return curve_truth.segment_samples(vertices, segments, step)


def _scan_variants():
    from scipy.spatial import cKDTree

    for model, (mesh_path, _) in SCAN_MESHES.items():
        path = os.path.join(DATA, mesh_path)
        vertices = read_points(path)
        faces = curve_truth.read_obj_faces(path)
        hits, dirs = ray_scan(vertices, faces)
        hits, unique = np.unique(hits, axis=0, return_index=True)
        dirs = dirs[unique]
        spacing = shapes.nearest_spacing(hits)
        curve = _curve_points(model, vertices, faces, 0.1 * spacing)
        truth = cKDTree(curve).query(hits)[0] < 0.5 * spacing
        for level in NOISE_LEVELS:
            seeds = (0,) if level == 0 else NOISE_SEEDS
            for seed in seeds:
                noisy = along_normals(hits, dirs, level, _rng("scan", model, level, seed))
                yield "scan", model, level, seed, 1.0, noisy, truth


# --------------------------------------------------------------------------- building


def _name(set_name, model, noise, seed, density) -> str:
    noise_part = "pcednet" if noise < 0 else f"n{noise:.1f}s{seed}"
    return f"{set_name}/{model}_{noise_part}_d{int(round(100 * density))}"


def build(verbose: bool = True) -> list[Entry]:
    """Every entry, building what is missing; needs ``../shared/data``."""
    if not os.path.isdir(DATA):
        raise FileNotFoundError(f"{DATA}: no such folder (the corpus is made from it)")
    index_path = os.path.join(CACHE, "index.json")
    if os.path.exists(index_path):
        with open(index_path) as f:
            index = json.load(f)
        entries = [Entry(**e) for e in index["entries"]]
        if index.get("version") == CORPUS_VERSION and all(
                os.path.exists(os.path.join(CACHE, e.path)) for e in entries):
            return entries
    entries = []
    generators = (_abc_variants, _shrec_variants, _shape_variants, _scan_variants)
    for generate in generators:
        for set_name, model, noise, seed, density, points, truth in generate():
            name = _name(set_name, model, noise, seed, density)
            rel = name + ".npz"
            os.makedirs(os.path.dirname(os.path.join(CACHE, rel)), exist_ok=True)
            np.savez_compressed(os.path.join(CACHE, rel), points=np.asarray(points, np.float64),
                                truth=np.asarray(truth, bool))
            entry = Entry(name, set_name, model, fold_of(set_name, model), float(noise), int(seed),
                          float(density), int(len(points)), int(np.sum(truth)), rel)
            entries.append(entry)
            if verbose:
                print(f"built {name}: {entry.points} points, {entry.sharp} sharp", flush=True)
    with open(index_path, "w") as f:
        json.dump({"version": CORPUS_VERSION, "entries": [asdict(e) for e in entries]}, f, indent=0)
    return entries


def main() -> int:
    try:
        entries = build()
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    groups: dict = {}
    for e in entries:
        groups.setdefault((e.set, e.fold), []).append(e)
    print(f"{'set':10} {'fold':4} {'models':>6} {'clouds':>6} {'points':>10} {'sharp %':>8}")
    for (set_name, fold), es in sorted(groups.items()):
        points = sum(e.points for e in es)
        sharp = 100.0 * sum(e.sharp for e in es) / max(points, 1)
        print(f"{set_name:10} {fold:4} {len({e.model for e in es}):6d} {len(es):6d} {points:10,d} "
              f"{sharp:8.2f}")
    print(f"{len(entries)} clouds in {CACHE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
