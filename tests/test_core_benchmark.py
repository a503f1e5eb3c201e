"""The PCEDNet benchmark clouds in ../shared/data/pcednet (skipped where absent).

The detector sees the coordinates only; labels come from the colours.
"""

import os
import shutil
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from core import Parameters, detect
from core.evaluation.benchmark import benchmark_files, evaluate_file, sharp_labels
from core.formats.points import read_points
from testdata import REPO, shared_path


def _mean_mcc(name):
    folder = shared_path("pcednet")
    files = benchmark_files(folder, name)
    if not files:
        pytest.skip(f"no {name} files under {folder}")
    with ProcessPoolExecutor(max_workers=2) as pool:
        rows = list(pool.map(evaluate_file, files, [Parameters()] * len(files)))
    return float(np.mean([r["mcc"] for r in rows])), rows


def test_abc_mean_mcc_beats_every_published_method():
    # Published means on this set: covariance 0.44, EC-Net 0.47, PCEDNet
    # 0.69-0.76, PCPNet trained on ABC 0.82; the target is 0.75, and
    # this guards what is reached (0.873 since the mean angle's flatness
    # test, 0.860 after issue 17's parameter ablations, 0.871 before them;
    # above PCPNet's either way).
    mean, rows = _mean_mcc("abc")
    print({r["model"]: round(r["mcc"], 3) for r in rows}, "mean", round(mean, 3))
    assert mean >= 0.85


def test_shrec_mean_mcc_reaches_the_target():
    # Target 0.50 (published best 0.52); reached: 0.527.
    mean, rows = _mean_mcc("shrec")
    print({r["model"]: round(r["mcc"], 3) for r in rows}, "mean", round(mean, 3))
    assert mean >= 0.50


def test_noisy_abc_mean_mcc_reaches_the_target():
    # Target 0.40 (published best 0.42); reached: 0.510.
    mean, rows = _mean_mcc("abc_noise")
    print({r["model"]: round(r["mcc"], 3) for r in rows}, "mean", round(mean, 3))
    assert mean >= 0.50


def test_an_unevenly_sampled_rim_is_found_whole():
    """ABC model 7041 (clean, not exact): a 120° flange rim whose samples
    have all their 20 nearest neighbours on the denser face. Their lines'
    median lies in that face, so the median's flatness test passed them and
    a quarter of the model's sharp points were lost (recall 0.746); by the
    mean of their lines they are not flat, and at the smallest k they are
    found (core/detect/flatness.py)."""
    src = shared_path("pcednet", "abc", "GT", "7041.ply")
    if not os.path.exists(src):
        pytest.skip(f"{src} is absent")
    points, truth = read_points(src), sharp_labels(src)
    found = detect(points).is_feature
    assert found[truth].mean() >= 0.99
    assert truth[found].mean() >= 0.99


def test_gap_fill_takes_nothing_between_parallel_edges():
    """Parameters.gap_reach: ABC model 7022 is an inexact (curved) part whose
    sharp edges come out whole, one row each. Seen from midway, the ends of
    two parallel edges 6 spacings apart form "a line" across them; without
    the reach the filling took 130 points there (precision 1.00 to 0.72)."""
    src = shared_path("pcednet", "abc", "GT", "7022.ply")
    if not os.path.exists(src):
        pytest.skip(f"{src} is absent")
    points, truth = read_points(src), sharp_labels(src)
    on = detect(points).is_feature
    assert np.array_equal(on, detect(points, Parameters(gap_distance=0.0)).is_feature)
    assert truth[on].mean() >= 0.99
    loose = detect(points, Parameters(gap_reach=1e9)).is_feature
    assert (loose & ~on).sum() >= 50                                # what the reach prevents


def test_the_detector_sees_neither_normals_nor_colours(tmp_path):
    src = shared_path("pcednet", "abc", "GT", "7033.ply")
    data = bytearray(open(src, "rb").read())
    start = data.index(b"end_header\n") + len(b"end_header\n")
    n = len(read_points(src))
    rec = np.dtype([("xyz", "<f4", 3), ("nrm", "<f4", 3), ("rgba", "u1", 4)])
    table = np.frombuffer(bytes(data[start:start + n * rec.itemsize]), dtype=rec).copy()
    rng = np.random.default_rng(0)
    table["nrm"] = rng.normal(size=table["nrm"].shape)
    table["rgba"] = rng.integers(0, 256, size=table["rgba"].shape)
    scrambled = tmp_path / "scrambled.ply"
    scrambled.write_bytes(bytes(data[:start]) + table.tobytes())
    a = detect(read_points(src)).is_feature
    b = detect(read_points(str(scrambled))).is_feature
    assert (a == b).all()
    assert sharp_labels(src).sum() == 508


def test_evaluate_command_prints_models_and_means(tmp_path):
    folder = shared_path("pcednet")
    mini = tmp_path / "pcednet"
    (mini / "abc" / "GT").mkdir(parents=True)
    shutil.copy(os.path.join(folder, "abc", "GT", "7033.ply"), mini / "abc" / "GT")
    proc = subprocess.run([sys.executable, "-m", "core", "evaluate", str(mini), "--sets", "abc"],
                          cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "7033.ply" in proc.stdout and "mean abc" in proc.stdout and "MCC" in proc.stdout
