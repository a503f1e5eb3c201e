"""The command line: ``python -m core detect|lines|evaluate|example ...``.

Errors a user can cause (bad files, bad parameters) print one line on stderr
and exit with code 2; nothing is written then.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time

from .detect.parameters import Parameters

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, as for every user error
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _add_parameter_flags(p: argparse.ArgumentParser) -> None:
    d = Parameters()
    p.add_argument("--method", choices=("adaptive", "global"), default=d.method,
                   help="adaptive (§4.3, default) or global (§3)")
    p.add_argument("-k", type=int, default=d.k, help=f"neighbourhood size (start value for adaptive; {d.k})")
    p.add_argument("--sigma", type=float, default=d.sigma,
                   help=f"sensitivity σ in radians (start value for adaptive; {d.sigma})")
    p.add_argument("--sigma-max", type=float, default=d.sigma_max, help=f"adaptive bound on σ ({d.sigma_max})")
    p.add_argument("--k-min", type=int, default=d.k_min, help=f"adaptive bound on k ({d.k_min})")
    p.add_argument("--max-iterations", type=int, default=d.max_iterations,
                   help=f"adaptive bound on refinement steps ({d.max_iterations})")
    p.add_argument("--candidate-share", type=float, default=d.candidate_share,
                   help=f"refine where this share of neighbours are candidates ({d.candidate_share})")
    p.add_argument("--max-clusters", type=int, default=d.max_clusters,
                   help=f"most faces that meet at a feature ({d.max_clusters})")
    p.add_argument("--flatness-deg", type=float, default=d.flatness_deg,
                   help=f"flatness threshold in degrees ({d.flatness_deg})")
    p.add_argument("--max-dihedral-deg", type=float, default=d.max_dihedral_deg,
                   help="faces meeting at a wider angle are no crease, in degrees "
                        f"(180 flat; {d.max_dihedral_deg})")
    # Every other field of Parameters, by its own name: what the Blender
    # panel's Advanced sub-panel sets, so that any run there can be repeated here.
    shown = {a.dest for a in p._actions}
    advanced = p.add_argument_group("advanced parameters (see core/detect/parameters.py)")
    for field in dataclasses.fields(Parameters):
        if field.name not in shown:
            default = getattr(d, field.name)
            advanced.add_argument("--" + field.name.replace("_", "-"), type=type(default),
                                  default=default, metavar=type(default).__name__.upper(),
                                  help=f"({default})")


def _add_run_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--threads", type=_thread_count, default=None, metavar="N",
                   help="threads to use (default: every core); the result is the same for any N")


def _thread_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, not '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, not {value}")
    return value


def _parameters(args) -> Parameters:
    return Parameters(**{field.name: getattr(args, field.name)
                         for field in dataclasses.fields(Parameters)})


#: The line parameters on the command line: (flag, help); lengths in spacings.
_LINE_FLAGS = {
    "band_radius": "radius of the midline fit, in spacings",
    "cell": "node spacing, in spacings",
    "corner_radius": "corner points this close are one corner, in spacings",
    "link_radius": "nodes this close are neighbours, in spacings",
    "spur_length": "cut off free branches shorter than this, in spacings",
    "gap": "bridge gaps up to this long, in spacings",
    "gap_angle_deg": "bridge only within this angle of the tangent, degrees",
    "junction_length": "merge junctions this close, in spacings",
    "junction_gap": "a free end facing a junction this close ends there, in spacings",
    "split_angle_deg": "split a line where it turns more than this, degrees",
    "turn_span": "arc length over which a turn is measured, in spacings",
    "min_length": "drop lone lines shorter than this, in spacings",
    "smooth_iterations": "smoothing steps (0 for none)",
    "smooth_tolerance": "the most smoothing moves a vertex, in spacings",
}


def _add_line_flags(p: argparse.ArgumentParser) -> None:
    from .lines.parameters import LineParameters
    d = LineParameters()
    for name, text in _LINE_FLAGS.items():
        default = getattr(d, name)
        p.add_argument("--" + name.replace("_", "-"), dest="line_" + name, type=type(default),
                       default=default, help=f"{text} ({default})")


def _line_parameters(args):
    from .lines.parameters import LineParameters
    return LineParameters(**{name: getattr(args, "line_" + name) for name in _LINE_FLAGS})


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m core",
                     description="Sharp feature detection in point clouds "
                                 "(Weber, Hahmann & Hagen, SMI 2010).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    det = sub.add_parser("detect", help="detect the sharp features of a point file")
    det.add_argument("input", help="points: .xyz .txt .pts .ply .obj .off .npy")
    det.add_argument("--out", required=True, help="result: .txt (0/1 per point), .npy (bool) or .ply")
    _add_run_flags(det)
    _add_parameter_flags(det)

    ln = sub.add_parser("lines", help="detect the sharp features and chain them into polylines")
    ln.add_argument("input", help="points: .xyz .txt .pts .ply .obj .off .npy")
    ln.add_argument("--out", required=True, help="polylines: .obj of v and l elements")
    _add_run_flags(ln)
    _add_parameter_flags(ln)
    _add_line_flags(ln)

    ex = sub.add_parser("example", help="write a built-in example cloud")
    ex.add_argument("shape", choices=("cube", "planes", "cube-with-hole"))
    ex.add_argument("--out", required=True, help="points file (.xyz, .ply or .npy)")
    ex.add_argument("--noise", type=float, default=0.0,
                    help="jitter, percent of the bounding radius (Table 2)")
    ex.add_argument("--seed", type=int, default=0)

    ev = sub.add_parser("evaluate", help="precision, recall and MCC on the PCEDNet benchmark clouds")
    ev.add_argument("folder", help="the pcednet folder (holds abc/GT, shrec/GT, abc_noise_0.04/gt)")
    ev.add_argument("--sets", default="abc,shrec,abc_noise", help="comma-separated: abc, shrec, abc_noise, default")
    _add_parameter_flags(ev)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "detect":
            return _detect(args)
        if args.command == "lines":
            return _lines(args)
        if args.command == "example":
            return _example(args)
        if args.command == "evaluate":
            from .evaluation.benchmark import run_benchmark
            return run_benchmark(args.folder, _parameters(args), args.sets.split(","))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return EXIT_USAGE


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return EXIT_USAGE


def _progress_printer(quiet: bool):
    """A progress callback that redraws one line on a terminal's stderr, or None."""
    if quiet or not sys.stderr.isatty():
        return None
    t0 = time.monotonic()

    def progress(fraction: float) -> None:
        print(f"\r{100 * fraction:5.1f} %  {time.monotonic() - t0:6.1f} s", end="", file=sys.stderr)
    return progress


def _end_progress(progress) -> None:
    if progress:
        print("\r" + " " * 24 + "\r", end="", file=sys.stderr)


def _detect_input(args, progress, share: float = 1.0):
    """(points, result) of args.input with the detection flags, or the exit
    code of a user error (already reported). progress gets ``share`` of the run."""
    from .detect.detector import detect
    from .formats.points import InputError, read_points

    try:
        params = _parameters(args).validated()
        points = read_points(args.input)
    except (InputError, ValueError) as exc:
        return _fail(str(exc))
    try:
        result = detect(points, params,
                        progress=(lambda f: progress(share * f)) if progress else None,
                        workers=args.threads)
    except ValueError as exc:
        _end_progress(progress)
        return _fail(f"{args.input}: {exc}")
    _end_progress(progress)
    return points, result


def _detect(args) -> int:
    from .formats.points import RESULT_SUFFIXES, InputError, write_result

    suffix = os.path.splitext(args.out)[1].lower()
    if suffix not in RESULT_SUFFIXES:
        return _fail(f"{args.out}: unknown output format '{suffix or '(none)'}'; "
                     f"expected one of {', '.join(RESULT_SUFFIXES)}")
    done = _detect_input(args, _progress_printer(args.quiet))
    if isinstance(done, int):
        return done
    points, result = done
    try:
        write_result(args.out, points, result.is_feature, result.kind, result.angle)
    except InputError as exc:
        return _fail(str(exc))
    print(result.summary(), file=sys.stderr)
    return 0


def _lines(args) -> int:
    from .formats.lines import write_lines_obj
    from .formats.points import InputError
    from .lines.chaining import lines_from_result

    suffix = os.path.splitext(args.out)[1].lower()
    if suffix != ".obj":
        return _fail(f"{args.out}: lines are written as .obj, not '{suffix or '(none)'}'")
    try:
        line_params = _line_parameters(args).validated()
    except ValueError as exc:
        return _fail(str(exc))
    done = _detect_input(args, _progress_printer(args.quiet))
    if isinstance(done, int):
        return done
    points, result = done
    print(result.summary(), file=sys.stderr)
    lines = lines_from_result(points, result, line_params)
    if not lines.lines:
        # Nothing to chain: say so, and leave no empty file behind.
        return _fail(f"{args.input}: no feature lines ({result.counts['features']} feature "
                     f"points); nothing written")
    try:
        write_lines_obj(args.out, lines.vertices, lines.lines,
                        comment=f"sharp feature lines of {os.path.basename(args.input)}\n"
                                f"{lines.summary()}")
    except InputError as exc:
        return _fail(str(exc))
    print(lines.summary(), file=sys.stderr)
    return 0


def _example(args) -> int:
    from .evaluation import shapes
    from .formats.points import InputError, write_points

    if args.shape == "cube":
        points, _ = shapes.cube()
    elif args.shape == "planes":
        points, _, _ = shapes.planes()
    else:
        points, _ = shapes.cube_with_hole()
    if args.noise:
        if not (0 <= args.noise < 100 and math.isfinite(args.noise)):
            return _fail(f"--noise must be a percentage in [0, 100), not {args.noise}")
        points = shapes.jitter(points, args.noise, seed=args.seed)
    try:
        write_points(args.out, points)
    except (InputError, OSError) as exc:
        return _fail(str(exc))
    print(f"{args.shape}: {len(points)} points written to {args.out}", file=sys.stderr)
    return 0
