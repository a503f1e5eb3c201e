"""Quality per fold, per set and per noise level on the development corpus
(bench/corpus.py), and the two-fold protocol of issue 17: a parameter value
is chosen on one fold and scored on the other, both ways round.

    .venv/bin/python bench/generalization.py                      # the defaults
    .venv/bin/python bench/generalization.py --set sigma=0.12     # other values
    .venv/bin/python bench/generalization.py --choose k=16,20,24  # the protocol

Every cloud is scored by precision, recall and MCC of the detected points
against its truth (the detector sees the coordinates only). A group is one
set at one noise level (and density); its figure is the mean over its
clouds. A fold's score is the mean over its groups, so that every noise
level counts the same, whatever its number of clouds.

Results are cached under ``.cache/generalization/`` by the cloud, the
parameters and a fingerprint of the detector's code (its docstrings and
comments left out), so a rerun after an unrelated change costs nothing, and
a change of the detector reruns all.
A benchmark that prints figures, not a test.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import glob
import hashlib
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [REPO, os.path.join(REPO, "bench")]

import corpus  # noqa: E402

from core import Parameters  # noqa: E402
from core.evaluation.metrics import precision_recall_mcc  # noqa: E402

RESULTS = os.path.join(REPO, ".cache", "generalization", "results.jsonl")
SET_ORDER = ("abc", "abc_noise", "shrec", "shapes", "scan")


def _code_only(source: str) -> str:
    """The module's syntax tree without its docstrings: comments and
    docstrings change no result, so editing them keeps the cache."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(body, list) and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str)):
            body[0] = ast.Pass()
    return ast.dump(tree)


def detector_fingerprint() -> str:
    """A hash of the code of every source file that the detector runs."""
    h = hashlib.sha1()
    for path in sorted(glob.glob(os.path.join(REPO, "core", "detect", "*.py"))
                       + glob.glob(os.path.join(REPO, "core", "*.py"))):
        with open(path, encoding="utf-8") as f:
            h.update(_code_only(f.read()).encode())
    return h.hexdigest()[:12]


def _key(entry: corpus.Entry, params: Parameters, fingerprint: str) -> str:
    text = f"{fingerprint}|{corpus.CORPUS_VERSION}|{entry.name}|{params!r}"
    return hashlib.sha1(text.encode()).hexdigest()


def _score(args) -> dict:
    entry, params = args
    from core import detect
    points, truth = entry.load()
    t0 = time.perf_counter()
    result = detect(points, params)
    precision, recall, mcc = precision_recall_mcc(result.is_feature, truth)
    return {"name": entry.name, "precision": precision, "recall": recall, "mcc": mcc,
            "seconds": time.perf_counter() - t0}


def evaluate(entries: list, params: Parameters, workers: int, verbose: bool = False) -> dict:
    """{entry name: score dict}, from the cache where it has them."""
    fingerprint = detector_fingerprint()
    cached = {}
    if os.path.exists(RESULTS):
        with open(RESULTS) as f:
            for line in f:
                row = json.loads(line)
                cached[row["key"]] = row
    keys = {e.name: _key(e, params, fingerprint) for e in entries}
    todo = [e for e in entries if keys[e.name] not in cached]
    if todo:
        os.makedirs(os.path.dirname(RESULTS), exist_ok=True)
        # Largest first, so that the last cloud to finish is a small one.
        todo.sort(key=lambda e: -e.points)
        with ProcessPoolExecutor(max_workers=workers) as pool, open(RESULTS, "a") as out:
            for row in pool.map(_score, [(e, params) for e in todo]):
                row["key"] = keys[row["name"]]
                cached[row["key"]] = row
                out.write(json.dumps(row) + "\n")
                out.flush()
                if verbose:
                    print(f"  {row['name']:45} MCC {row['mcc']:.3f} ({row['seconds']:.1f} s)",
                          file=sys.stderr, flush=True)
    return {e.name: cached[keys[e.name]] for e in entries}


def condition(entry: corpus.Entry) -> str:
    """The group label within a set: the noise level, and the density if thinned."""
    noise = "PCEDNet 0.4 %" if entry.noise < 0 else ("clean" if entry.noise == 0
                                                     else f"{entry.noise:.1f} %")
    return noise if entry.density == 1 else f"{noise}, {entry.density:.0%} of points"


def groups(entries: list, scores: dict, fold: str | None = None) -> dict:
    """{(set, condition): (clouds, mean precision, mean recall, mean MCC)}."""
    members: dict = {}
    for e in entries:
        if fold is None or e.fold == fold:
            members.setdefault((e.set, condition(e)), []).append(scores[e.name])
    return {key: (len(rows), *(float(np.mean([r[m] for r in rows]))
                               for m in ("precision", "recall", "mcc")))
            for key, rows in members.items()}


def fold_score(entries: list, scores: dict, fold: str) -> float:
    """The mean over the fold's groups of their mean MCC."""
    g = groups(entries, scores, fold)
    return float(np.mean([v[3] for v in g.values()])) if g else float("nan")


def _sort_key(key):
    set_name, cond = key
    order = {"clean": 0, "0.2 %": 1, "0.4 %": 2, "PCEDNet 0.4 %": 3, "0.8 %": 4}
    base, _, density = cond.partition(", ")
    return (SET_ORDER.index(set_name), order.get(base, 9), density)


def print_table(entries: list, scores: dict, out=sys.stdout) -> None:
    """The README's table: per set and condition, each fold's and both folds' figures."""
    per_fold = {f: groups(entries, scores, f) for f in ("A", "B")}
    both = groups(entries, scores)
    print("| set | noise (σ, % of diagonal) | fold A: clouds, MCC (P / R) | fold B: clouds, MCC (P / R) "
          "| both: MCC |", file=out)
    print("|---|---|---|---|---|", file=out)
    for key in sorted(both, key=_sort_key):
        cells = []
        for f in ("A", "B"):
            v = per_fold[f].get(key)
            cells.append(f"{v[0]}, {v[3]:.3f} ({v[1]:.2f} / {v[2]:.2f})" if v else "–")
        print(f"| {key[0]} | {key[1]} | {cells[0]} | {cells[1]} | {both[key][3]:.3f} |", file=out)
    a, b = fold_score(entries, scores, "A"), fold_score(entries, scores, "B")
    print(f"\nfold scores (mean of the groups' mean MCC): A {a:.4f}, B {b:.4f}", file=out)


def _parse_value(params: Parameters, name: str, text: str):
    fields = {f.name: f for f in dataclasses.fields(Parameters)}
    if name not in fields:
        raise SystemExit(f"error: no parameter {name!r}; choose from {', '.join(fields)}")
    current = getattr(params, name)
    if isinstance(current, bool):
        return text.lower() in ("1", "true", "yes")
    return type(current)(text) if not isinstance(current, str) else text


def parameters_with(assignments: list[str]) -> Parameters:
    params = Parameters()
    for item in assignments:
        name, _, value = item.partition("=")
        params = dataclasses.replace(params, **{name: _parse_value(params, name, value)})
    try:
        return params.validated()
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None


def choose(entries: list, base: Parameters, name: str, values: list, workers: int) -> None:
    """The protocol: every value on both folds; the value chosen on one fold
    is scored on the other."""
    rows = []
    for value in values:
        params = dataclasses.replace(base, **{name: _parse_value(base, name, value)}).validated()
        scores = evaluate(entries, params, workers)
        rows.append((value, fold_score(entries, scores, "A"), fold_score(entries, scores, "B")))
        print(f"{name} = {value}: fold A {rows[-1][1]:.3f}, fold B {rows[-1][2]:.3f}", flush=True)
    for fold, (value, own, held) in protocol(rows).items():
        other = "B" if fold == "A" else "A"
        print(f"chosen on fold {fold}: {name} = {value} (fold {fold} {own:.3f}); "
              f"held out, fold {other}: {held:.3f}")
    for fold, gap in held_out_gaps(rows).items():
        print(f"fold {fold}: tuned on itself {gap[0]:.3f}, held out {gap[1]:.3f}, "
              f"gap {gap[0] - gap[1]:.3f}")


def protocol(rows: list) -> dict:
    """rows: (value, fold A score, fold B score) per value tried. Per fold,
    the value chosen on it (the first of the best), its score there and the
    other fold's score at that value."""
    out = {}
    for fold, own, other in (("A", 1, 2), ("B", 2, 1)):
        best = max(rows, key=lambda r, i=own: r[i])
        out[fold] = (best[0], best[own], best[other])
    return out


def held_out_gaps(rows: list) -> dict:
    """Issue 17's measure of tuning to the test set, per fold: (its score at
    the value chosen on itself, its score at the value chosen on the other
    fold). Their difference is what the fold loses by being held out."""
    chosen = protocol(rows)
    return {"A": (chosen["A"][1], chosen["B"][2]), "B": (chosen["B"][1], chosen["A"][2])}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="a detector parameter (core/detect/parameters.py)")
    parser.add_argument("--choose", metavar="NAME=V1,V2,...",
                        help="the two-fold protocol over these values of one parameter")
    parser.add_argument("--sets", default=",".join(SET_ORDER),
                        help=f"the corpus sets to use ({','.join(SET_ORDER)})")
    parser.add_argument("--quick", action="store_true",
                        help="one noise seed and no thinned clouds (89 of the 190 clouds)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--verbose", action="store_true", help="one line per cloud on stderr")
    args = parser.parse_args(argv)
    try:
        entries = corpus.build(verbose=False)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    wanted = args.sets.split(",")
    unknown = [s for s in wanted if s not in SET_ORDER]
    if unknown:
        print(f"error: unknown set(s) {', '.join(unknown)}", file=sys.stderr)
        return 2
    entries = [e for e in entries if e.set in wanted
               and not (args.quick and (e.seed != 0 or e.density != 1))]
    params = parameters_with(args.set)
    t0 = time.perf_counter()
    if args.choose:
        name, _, values = args.choose.partition("=")
        choose(entries, params, name, values.split(","), args.workers)
    else:
        scores = evaluate(entries, params, args.workers, verbose=args.verbose)
        print_table(entries, scores)
    print(f"{len(entries)} clouds, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
