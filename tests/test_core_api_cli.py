"""The public API (detect, progress, cancel) and the command line."""

import os
import subprocess
import sys
from itertools import pairwise

import numpy as np
import pytest

from core import Cancelled, Parameters, detect
from core.evaluation import shapes
from core.formats.points import read_points, write_points
from testdata import REPO


@pytest.fixture(scope="module")
def cube():
    points, truth = shapes.cube(24)
    return points, truth


def test_result_arrays_have_the_documented_shapes_and_types(cube):
    points, truth = cube
    r = detect(points)
    n = len(points)
    assert r.is_feature.shape == (n,) and r.is_feature.dtype == bool
    assert r.kind.shape == (n,) and r.kind.dtype == np.int8
    assert r.angle.shape == (n,) and r.angle.dtype == np.float32
    assert r.k.shape == (n,) and r.sigma.shape == (n,)
    assert set(np.unique(r.kind)) <= {0, 1, 2}
    assert ((r.kind > 0) == r.is_feature).all()
    assert (r.k[r.is_feature] >= Parameters().k_min).all() and (r.k[~r.is_feature] == 0).all()
    assert (r.sigma[r.is_feature] >= Parameters().sigma - 1e-6).all()
    assert ((r.angle >= 0) & (r.angle <= 180)).all()
    assert r.summary().startswith(f"points {n}, features {r.is_feature.sum()}")


def test_progress_rises_to_one_and_cancel_stops_the_run(cube):
    points, _ = cube
    seen = []
    detect(points, progress=seen.append)
    assert seen and seen[-1] == 1.0
    assert all(b >= a for a, b in pairwise(seen))

    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(Cancelled):
        detect(points, cancel=cancel)


def test_the_first_call_of_a_process_polls_cancel_while_the_detector_loads():
    """The first detect() of a process imports the detector (scipy.spatial
    among others, 0.3 to 0.5 s): cancel is polled before that import (and
    then while it runs), so a cancel stops the call before any detection."""
    script = (
        "import sys, numpy as np\n"
        "from core import Cancelled, detect\n"
        "loaded = []\n"
        "def cancel():\n"
        "    loaded.append('core.detect.detector' in sys.modules)\n"
        "    return True\n"
        "try:\n"
        "    detect(np.random.default_rng(0).random((100, 3)), cancel=cancel)\n"
        "except Cancelled:\n"
        "    print('cancelled', loaded)\n")
    proc = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert proc.stdout.strip() == "cancelled [False]", proc.stdout + proc.stderr


def test_detect_refuses_bad_input_with_a_reason():
    with pytest.raises(ValueError, match="N x 3"):
        detect(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        detect(np.array([[0, 0, np.nan]] * 30))
    with pytest.raises(ValueError, match="needs at least 21"):
        detect(np.random.default_rng(0).random((20, 3)))


def test_results_do_not_depend_on_units_or_placement(cube):
    points, _ = cube
    base = detect(points).is_feature
    for scale, shift in ((1e-3, 0.0), (1e3, 0.0), (1.0, 1e6)):
        moved = detect(points * scale + shift).is_feature
        assert (moved != base).mean() <= 0.005


def _run(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "core", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def _write_ply_ascii(path, pts):
    with open(path, "w") as f:
        f.write(f"ply\nformat ascii 1.0\nelement vertex {len(pts)}\n"
                "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
                "element face 1\nproperty list uchar int vertex_indices\nend_header\n")
        for p in pts:
            f.write(f"{p[0]} {p[1]} {p[2]} 255\n")
        f.write("3 0 1 2\n")


def test_cli_reads_every_input_format_and_writes_every_output(tmp_path, cube):
    points, truth = cube
    inputs = {
        "c.xyz": lambda p: np.savetxt(p, points),
        "c.txt": lambda p: np.savetxt(p, np.hstack([points, np.ones((len(points), 2))])),
        "c.pts": lambda p: open(p, "w").write(f"{len(points)}\n" + "\n".join(
            " ".join(map(repr, row)) for row in points) + "\n"),
        "c.ply": lambda p: write_points(p, points),
        "ascii.ply": lambda p: _write_ply_ascii(p, points),
        "c.obj": lambda p: open(p, "w").write("".join(f"v {a} {b} {c}\n" for a, b, c in points)
                                              + "f 1 2 3\n"),
        "c.off": lambda p: open(p, "w").write(f"OFF\n{len(points)} 0 0\n" + "".join(
            f"{a} {b} {c}\n" for a, b, c in points)),
        "c.npy": lambda p: np.save(p, points),
    }
    expected = detect(points).is_feature
    for name, write in inputs.items():
        src = tmp_path / name
        write(str(src))
        assert np.allclose(read_points(str(src)), points, atol=1e-6), name
        out = tmp_path / (name + ".out.txt")
        proc = _run("detect", str(src), "--out", str(out))
        assert proc.returncode == 0, (name, proc.stderr)
        flags = np.loadtxt(out, dtype=int)
        assert flags.shape == (len(points),)
        assert (flags.astype(bool) != expected).mean() <= 0.005, name
        assert "points %d, features" % len(points) in proc.stderr

    src = tmp_path / "c.npy"
    proc = _run("detect", str(src), "--out", str(tmp_path / "r.npy"), "--method", "global")
    assert proc.returncode == 0, proc.stderr
    assert np.load(tmp_path / "r.npy").dtype == bool

    proc = _run("detect", str(src), "--out", str(tmp_path / "r.ply"))
    assert proc.returncode == 0, proc.stderr
    data = open(tmp_path / "r.ply", "rb").read()
    head = data[:data.index(b"end_header")].decode()
    for prop in ("property uchar sharp", "property uchar kind", "property float angle"):
        assert prop in head
    table = np.frombuffer(data[data.index(b"end_header\n") + 11:],
                          dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("sharp", "u1"),
                                 ("kind", "u1"), ("angle", "<f4")])
    assert len(table) == len(points)
    assert (table["sharp"].astype(bool) == expected).mean() >= 0.995
    assert set(np.unique(table["kind"])) <= {0, 1, 2}


def test_text_columns_read_at_once_equal_the_line_by_line_reader(tmp_path):
    """A plain .xyz is parsed by numpy at once (7.5 times faster at 1M points);
    it must give the same numbers to the bit as the line-by-line reader, and
    leave it every file it alone understands."""
    from core.formats import points as formats
    rng = np.random.default_rng(3)
    cloud = rng.normal(size=(2000, 3)) * 10.0 ** rng.integers(-3, 4, size=(2000, 1))
    cases = {
        "digits17.xyz": "".join(f"{a!r} {b!r} {c!r}\n" for a, b, c in cloud),
        "digits6.xyz": "".join(f"{a:.6f}\t{b:.6f}  {c:.6f} 1 0.5\n\n" for a, b, c in cloud),
        "exponents.txt": "".join(f"{a:.9e} {b:+.3E} {c:g}\n" for a, b, c in cloud),
    }
    by_line_only = {
        "commas.xyz": "".join(f"{a},{b},{c}\n" for a, b, c in cloud),
        "header.pts": f"{len(cloud)}\n" + "".join(f"{a} {b} {c}\n" for a, b, c in cloud),
        "comments.xyz": "# scan\n" + "".join(f"{a} {b} {c}\n" for a, b, c in cloud),
        "labels.xyz": "".join(f"{a} {b} {c} wall\n" for a, b, c in cloud),
    }
    for name, text in {**cases, **by_line_only}.items():
        path = tmp_path / name
        path.write_text(text)
        fast = formats._read_plain_columns(str(path))
        assert (fast is None) == (name in by_line_only), name
        slow = formats._read_columns_by_line(str(path))
        got = read_points(str(path))
        assert got.shape == (len(cloud), 3) and got.flags["C_CONTIGUOUS"], name
        assert np.array_equal(got, slow), name
    assert np.array_equal(read_points(str(tmp_path / "digits17.xyz")), cloud)


@pytest.mark.parametrize("case, content, message", [
    ("missing.xyz", None, "no such file"),
    ("unknown.abc", "1 2 3\n", "unknown input format"),
    ("empty.xyz", "", "no points"),
    ("words.xyz", "a b c\n" * 30, "not a number"),
    ("ragged.xyz", "1 2 3\n4 5\n" * 20, "ragged"),
    ("one.xyz", "1 2 3\n", "needs at least"),
    ("few.xyz", "1 2 3\n4 5 6\n7 8 9\n", "needs at least"),
    ("nan.xyz", "".join(f"{i} 0 nan\n" for i in range(30)), "non-finite"),
    ("faces.obj", "f 1 2 3\n", "no vertex"),
    ("garbage.ply", "\x00\x01 not a ply", "not a PLY"),
])
def test_cli_bad_input_exits_2_with_one_line(tmp_path, case, content, message):
    src = tmp_path / case
    if content is not None:
        src.write_text(content)
    out = tmp_path / "out.txt"
    proc = _run("detect", str(src), "--out", str(out))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_cli_truncated_binary_ply_and_bad_output_suffix(tmp_path, cube):
    points, _ = cube
    src = tmp_path / "c.ply"
    write_points(str(src), points)
    data = src.read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[: len(data) // 2])
    proc = _run("detect", str(tmp_path / "cut.ply"), "--out", str(tmp_path / "o.txt"))
    assert proc.returncode == 2 and "truncated" in proc.stderr
    proc = _run("detect", str(src), "--out", str(tmp_path / "o.csv"))
    assert proc.returncode == 2 and "unknown output format" in proc.stderr
    proc = _run("detect", str(src), "--out", str(tmp_path / "o.txt"), "-k", "1")
    assert proc.returncode == 2 and "k must" in proc.stderr


def test_cli_example_writes_the_papers_shapes(tmp_path):
    out = tmp_path / "hole.ply"
    proc = _run("example", "cube-with-hole", "--out", str(out), "--noise", "0.4")
    assert proc.returncode == 0, proc.stderr
    assert 16000 < len(read_points(str(out))) < 18000


def test_cli_sets_every_parameter_by_its_own_name(tmp_path, cube):
    """Every field of Parameters is a flag (the Advanced ones as
    --their-name), so a run set up in Blender's Advanced sub-panel can be
    repeated on the command line; a bad value exits 2 with the reason."""
    import dataclasses

    from core.cli import _parameters, build_parser
    d = Parameters()
    changed = {}
    argv = ["detect", "in.xyz", "--out", "o.txt"]
    for field in dataclasses.fields(Parameters):
        value = getattr(d, field.name)
        if isinstance(value, str):
            continue
        changed[field.name] = value + 1 if isinstance(value, int) else value * 0.9
        flag = "-k" if field.name == "k" else "--" + field.name.replace("_", "-")
        argv += [flag, repr(changed[field.name])]
    assert _parameters(build_parser().parse_args(argv)) == dataclasses.replace(d, **changed)
    points, _ = cube
    src = tmp_path / "c.xyz"
    write_points(str(src), points)
    proc = _run("detect", str(src), "--out", str(tmp_path / "o.txt"), "--noise-factor", "-1")
    assert proc.returncode == 2 and "noise_factor" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_threads_flag_gives_the_same_result_and_refuses_a_bad_count(tmp_path, cube):
    points, _ = cube
    src = tmp_path / "c.xyz"
    write_points(str(src), points)
    outs = []
    for threads in ("1", "3"):
        out = tmp_path / f"t{threads}.txt"
        proc = _run("detect", str(src), "--out", str(out), "--threads", threads)
        assert proc.returncode == 0, proc.stderr
        outs.append(out.read_text())
    assert outs[0] == outs[1] and "1" in outs[0]
    for bad in ("0", "two"):
        proc = _run("detect", str(src), "--out", str(tmp_path / "bad.txt"), "--threads", bad)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and "--threads" in lines[0], proc.stderr
        assert not (tmp_path / "bad.txt").exists()


def test_the_command_line_runs_exit_handlers_and_keeps_its_exit_codes(cube, tmp_path):
    """``python -m core`` skips the interpreter's teardown, not its exit
    handlers: bench/child_peak.py's peak memory (bench/speed.py's MiB
    column) still prints, the output is whole, and a user error still
    exits with 2."""
    points, _ = cube
    src, out = tmp_path / "cube.xyz", tmp_path / "flags.npy"
    write_points(str(src), points)
    peak = [sys.executable, f"{REPO}/bench/child_peak.py", "-m", "core", "detect"]
    env = dict(os.environ, PYTHONPATH=REPO)  # as bench/speed.py runs it
    proc = subprocess.run([*peak, str(src), "--out", str(out)], cwd=REPO, capture_output=True,
                          text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    kib = [int(line.split()[1]) for line in proc.stderr.splitlines() if line.startswith("PEAK_KIB ")]
    assert len(kib) == 1 and kib[0] > 20 * 1024  # numpy and the detector alone hold more
    assert "features" in proc.stderr
    assert np.array_equal(np.load(out), detect(points).is_feature)
    proc = subprocess.run([*peak, str(tmp_path / "missing.xyz"), "--out", str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 2 and "PEAK_KIB" in proc.stderr and "no such file" in proc.stderr
