"""The local-adaptive refinement (paper §4.3).

The first pass (flatness test and Gauss map clustering at σ low and k high)
gives many candidates. Then, for each candidate whose neighbourhood holds at
least ``candidate_share`` candidates, σ is raised by 10 % and k lowered by one,
and the candidate and its candidate neighbours are tested again at those
values; whoever fails, and fails again at every later level, is removed
for good ("the final set of detected features is a subset of the feature
candidates", §5). This
repeats until no candidate's neighbourhood is that dense, or a bound is
reached (σ_max, k_min, iterations).
Isolated candidates, with at most one candidate neighbour, are removed last.

The paper's pseudocode walks the candidates one by one, so its outcome depends
on the order of the points. Here every round refines all dense candidates at
once (a Jacobi-style sweep): the result is the same whatever the order of the
input, and each point's test at a given (k, σ) is computed once and cached.
"""

from __future__ import annotations

import numpy as np

from ..progress import Progress
from .classify import classify_points
from .parameters import Parameters


class LevelCache:
    """Each point's test result at each level of the (k, σ) schedule, computed on demand.

    ``levels`` are the (k, σ) actually used, σ raised to the noise floor;
    ``workers`` the threads of the tests (core/threads.worker_count);
    ``line_budget`` the most lines a test clusters (classify.clustered_lines).
    """

    def __init__(self, points, neighbours, spacing, levels, params: Parameters, progress: Progress,
                 workers: int | None = None, line_budget: int | None = None):
        self.points, self.neighbours, self.spacing = points, neighbours, spacing
        self.params, self.progress, self.workers = params, progress, workers
        self.line_budget = line_budget
        self.levels = levels
        n, L = len(points), len(self.levels)
        self.known = np.zeros((L, n), dtype=bool)
        self.feature = np.zeros((L, n), dtype=bool)
        self.kind = np.zeros((L, n), dtype=np.int8)
        self.angle = np.full((L, n), 180.0, dtype=np.float32)

    def store(self, level: int, which: np.ndarray, result) -> None:
        self.known[level, which] = True
        self.feature[level, which] = result.is_feature
        self.kind[level, which] = result.kind
        self.angle[level, which] = result.angle

    def ensure(self, level: int, which: np.ndarray) -> None:
        todo = which[~self.known[level, which]]
        if todo.size:
            k, sigma = self.levels[level]
            self.store(level, todo, classify_points(self.points, self.neighbours, self.spacing, todo,
                                                k, sigma, self.params, self.progress,
                                                workers=self.workers,
                                                line_budget=self.line_budget))


def refine(cache: LevelCache, candidates: np.ndarray, accepted: np.ndarray,
           progress: Progress) -> tuple[np.ndarray, np.ndarray]:
    """Run §4.3 on the first-pass candidates (N,) bool, each accepted at the
    level ``accepted`` (N,) int.

    Returns the surviving features (N,) bool and, per point, the highest level
    at which it was tested and accepted (N,) int.
    """
    params = cache.params
    ks = np.array([k for k, _ in cache.levels])
    top_level = len(cache.levels) - 1
    cand = candidates.copy()
    level = accepted.copy()                            # the neighbourhood's current (k, σ)
    accepted = accepted.copy()                         # the highest level a point passed
    nbr = cache.neighbours
    # Each step gets an equal share of this stage: the steps are as many as
    # the levels at most, and each one's tests report within its share.
    lo, hi = progress.span
    steps = max(1, min(params.max_iterations, top_level))
    for step in range(params.max_iterations):
        part = min(step, steps - 1)
        progress.stage(lo + (hi - lo) * part / steps, lo + (hi - lo) * (part + 1) / steps)
        c = np.flatnonzero(cand & (level < top_level))
        if not c.size:
            break
        k_c = ks[level[c]]
        share = _candidate_neighbours(cand, nbr, c, k_c) / k_c
        # A feature line through a disc of k samples holds about 2·sqrt(k/π)
        # of them, a share that grows as 1/sqrt(k): the paper's 30 % holds at
        # its start k and is scaled with it, or refinement would never stop
        # on a true line once k is small (at k = 8 a line alone is 40 %).
        threshold = params.candidate_share * np.sqrt(ks[0] / k_c)
        is_dense = share >= threshold
        dense = c[is_dense]
        if not dense.size:
            break
        level[dense] += 1
        # Tests requested this round: each dense candidate, and its candidate
        # neighbours, at the candidate's new level.
        lv = level[dense]
        nb = nbr[dense]
        nb_ok = _within(nbr, ks[lv]) & cand[nb]
        who = np.concatenate([dense, nb[nb_ok]])
        at = np.concatenate([lv, np.broadcast_to(lv[:, None], nb.shape)[nb_ok]])
        failed = np.zeros(len(cand), dtype=bool)
        for L in np.unique(at):
            pts = np.unique(who[at == L])
            cache.ensure(L, pts)
            ok, at_level = _confirmed(cache, L, pts)
            failed[pts[~ok]] = True
            passed = pts[ok]
            accepted[passed] = np.maximum(accepted[passed], at_level[ok])
        cand &= ~failed
    # "The existence of only one or no other feature candidate in the
    # neighborhood indicates that the candidate is ... an outlier."
    c = np.flatnonzero(cand)
    if c.size:
        support = _candidate_neighbours(cand, nbr, c, ks[accepted[c]])
        cand[c[support < params.min_candidate_neighbours]] = False
    return cand, accepted


def _confirmed(cache: LevelCache, level: int, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M,) whether each point pts passes at ``level`` or at any later level,
    and (M,) the first level where it passes (``level`` where it fails).

    Our addition to §4.3: a failure counts only if every later level
    confirms it. On uneven samples the test flips between neighbouring
    levels (k one smaller, σ 10 % larger) on true features too; the planes
    split into two clusters that this lets through are no edge by
    ``edge_min_angle_factor`` (docs/results.md, refine_confirm_levels)."""
    ok = cache.feature[level, pts].copy()
    at_level = np.full(len(pts), level)
    for later in range(level + 1, len(cache.levels)):
        if ok.all():
            break
        again = np.flatnonzero(~ok)
        cache.ensure(later, pts[again])
        rescued = again[cache.feature[later, pts[again]]]
        ok[rescued] = True
        at_level[rescued] = later
    return ok, at_level


def _within(nbr: np.ndarray, k_c: np.ndarray) -> np.ndarray:
    """(M, K) True for the first k_c[m] columns of each row."""
    return np.arange(nbr.shape[1])[None, :] < k_c[:, None]


def _candidate_neighbours(cand: np.ndarray, nbr: np.ndarray, c: np.ndarray,
                          k_c: np.ndarray) -> np.ndarray:
    """(M,) how many of each point c's k_c nearest neighbours are candidates."""
    return (cand[nbr[c]] & _within(nbr, k_c)).sum(axis=1)
