"""The reference of bench/speed.py: PCA surface variation (Pauly, Gross &
Kobbelt, "Efficient simplification of point-sampled surfaces", 2002/2003),
the cheapest per-point feature measure that users know.

    .venv/bin/python bench/pca_surface_variation.py cloud.xyz --out variation.npy [-k 16]

Per point, the covariance of its k nearest neighbours (itself included,
scipy cKDTree on every core) and λ0 / (λ0 + λ1 + λ2), its smallest
eigenvalue's share: 0 on a plane, up to 1/3 at an isotropic corner. Run as a
whole process that reads the same file as the detector, with the same
reader, so that the two sides of a row of the speed table pay the same
start-up and input costs.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from core.formats.points import read_points  # noqa: E402

#: Points per block: bounds the (block, k, 3) arrays.
BLOCK = 65536


def surface_variation(points: np.ndarray, k: int = 16) -> np.ndarray:
    """(N,) λ0 / (λ0 + λ1 + λ2) of each point's k-neighbourhood covariance."""
    tree = cKDTree(points)
    out = np.empty(len(points))
    for start in range(0, len(points), BLOCK):
        stop = min(start + BLOCK, len(points))
        _, idx = tree.query(points[start:stop], k=k, workers=-1)
        nb = points[idx]
        d = nb - nb.mean(axis=1, keepdims=True)
        eig = np.linalg.eigvalsh(np.einsum("bki,bkj->bij", d, d))
        out[start:stop] = eig[:, 0] / np.maximum(eig.sum(axis=1), 1e-300)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("input")
    parser.add_argument("--out", required=True, help=".npy of the per-point variation")
    parser.add_argument("-k", type=int, default=16)
    args = parser.parse_args(argv)
    np.save(args.out, surface_variation(read_points(args.input), args.k))
    return 0


if __name__ == "__main__":
    sys.exit(main())
