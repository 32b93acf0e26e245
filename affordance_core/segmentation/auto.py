"""``segment(auto=True)``'s search: candidate segmentations at several tolerances, merged down to 1..4 parts,
scored by how well one superquadric explains each part, plus a cost per extra part."""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from affordance_core.errors import ToolInputError
from affordance_core.fitting import fit_superquadric_report
from affordance_core.segmentation.cuts import _compact, _join_nearest, _segment_graph
from affordance_core.segmentation.graph import SupervoxelGraph
from affordance_core.segmentation.params import SegmentationParams
from affordance_core.superquadric import Superquadric

AUTO_MAX_SEGMENTS = 4  # more rarely are distinct tool parts
AUTO_TOLERANCES_DEG = (10.0, 20.0, 35.0)  # concavity tolerances tried: ever sharper creases only
AUTO_FIT_POINTS = 400  # points per part fitted when scoring (the fit's cost grows with them)
AUTO_MISFIT_SHARE = 0.02  # misfit is clipped at this share of the tool's longest side, and measured in it
AUTO_NOISE_CLIP = 4.0  # ... or clipped at this many noise sigmas, if more
AUTO_PART_PENALTY = 0.04  # clean clouds: mean clipped misfit an extra part must save
# Noisy clouds (see _part_misfit): the mean squared misfit, in (2% of the length)^2, an extra part must
# save, chosen on the ToolWeb clouds under 1% noise (benchmarks/segmentation.py --noise 0.01), where
# 0.016-0.030 score alike and lower costs split too often.
AUTO_NOISY_PART_PENALTY = 0.020
# Noisy clouds: the denoising rounds creases, so cuts with fewer concave edges are candidates too.
AUTO_NOISY_CUT_SCORES = (0.45, 0.3)
PROFILE_ELONGATION = 2.5  # width-profile cuts only for tools this many times longer than wide
PROFILE_BINS = 40
PROFILE_MIN_BINS = 3  # the shortest end a profile cut leaves, in bins
# Subsets fitted per part of a noisy cloud when re-placing its borders, the closer fit kept: a 400-point
# fit of a long noisy part now and then lands in a worse minimum (a hammer handle at 1% noise: 1.2 mm RMS
# instead of 0.55), which would move the borders. Scoring candidates fits once: with one fit the mean Rand
# of ToolWeb at 1% noise and of its sl_2v scans moved by less than a noise draw's luck (docs/benchmarks.md).
NOISY_FIT_TRIES = 2
# Closest-point distances on noisy clouds are to a fit's surface sampled every half voxel: a point on
# the surface is then < 1/4 voxel (0.4 sigma) off a sample.
SURFACE_SPACING_VOXELS = 0.5
SURFACE_MAX_SAMPLES = 20_000  # per part (a 24 cm pan at half its 6 mm voxels needs ~12,000)


def _auto_labels(graph: SupervoxelGraph, params: SegmentationParams,
                 cache: dict[bytes, float] | None = None) -> tuple[np.ndarray, bool]:
    """The best of the candidate segmentations at several tolerances (and, on a noisy cloud, min cut
    scores), each merged down to 1..4 parts,
    or, when one part scores best, of that and a cut at the width profile's knee; and whether its
    borders lie at creases (not the knee's cut).

    Score (lower is better): the size-weighted misfit of one superquadric per
    part (see :func:`_part_misfit`), plus a fixed cost per extra part. A
    tool's parts (a handle, a head, a blade) are each close to a superquadric
    while their union is not, so the misfit drops sharply when a true part
    boundary is cut and barely when a part is split; the part cost keeps the
    latter from winning. On a noisy cloud the cuts also run at lower min cut
    scores, as the denoising leaves fewer edges of a crease concave.
    """
    cache = {} if cache is None else cache  # part misfits, by the part's sample mask
    candidates = _candidates(graph, params)
    best_index, best_score = _least_score(graph, candidates, cache, params.part_cost)
    best = candidates[best_index]
    if best.max() == 0:
        # No concave cut pays off: try the shoulder of the width profile, where a convex
        # crease (a pencil's sharpened tip, a table knife's blade) may part the tool.
        knee = _profile_cut(graph)
        if knee is not None and _auto_score(graph, knee, cache, params.part_cost) < best_score:
            return knee, False
    return best, True


def _candidates(graph: SupervoxelGraph, params: SegmentationParams) -> list[np.ndarray]:
    """The distinct supervoxel labellings :func:`_auto_labels` chooses from, in the order found."""
    weaker = [score for score in AUTO_NOISY_CUT_SCORES if score < params.min_cut_score] if graph.noisy else []
    cut_scores = {params.min_cut_score, *weaker}
    candidates: dict[bytes, np.ndarray] = {}
    sweeps: dict = {}  # shared by the runs at one tolerance: the cut score only thresholds their cuts
    for tolerance in sorted({params.concavity_tolerance_deg, *AUTO_TOLERANCES_DEG}):
        for cut_score in sorted(cut_scores):
            tuned = replace(params, concavity_tolerance_deg=tolerance, min_cut_score=cut_score)
            labels = _segment_graph(graph, tuned, sweeps)
            for state in _merge_down(graph, labels, tuned):
                candidates.setdefault(_canonical(state).tobytes(), state)
    return list(candidates.values())


def _profile_cut(graph: SupervoxelGraph) -> np.ndarray | None:
    """Two parts split across the long axis where the tool's width profile bends most, or None.

    The profile is the 90th-percentile half-width along the 2nd and 3rd
    principal axes in bins along the 1st; the cut is the breakpoint of the
    best two-line fit to it. Only for elongated tools (length > 2.5 widths).
    """
    points = graph.sample_m
    centred = points - points.mean(axis=0)
    axes = np.linalg.eigh(centred.T @ centred)[1][:, ::-1]
    local = centred @ axes
    span = np.percentile(local, 99, axis=0) - np.percentile(local, 1, axis=0)
    if span[0] < PROFILE_ELONGATION * span[1]:
        return None
    edges = np.linspace(local[:, 0].min(), local[:, 0].max(), PROFILE_BINS + 1)
    bin_of = np.clip(np.searchsorted(edges, local[:, 0]) - 1, 0, PROFILE_BINS - 1)
    profile = np.zeros((PROFILE_BINS, 2))
    for b in range(PROFILE_BINS):  # a loop over bins
        inside = np.abs(local[bin_of == b, 1:])
        profile[b] = np.percentile(inside, 90, axis=0) if len(inside) >= 3 else np.nan
    valid = ~np.isnan(profile).any(axis=1)
    x = np.arange(PROFILE_BINS)[valid]
    y = profile[valid] / max(span[1], 1e-9)
    if len(x) < 12:
        return None
    best, best_error = None, np.inf
    for k in range(PROFILE_MIN_BINS, len(x) - PROFILE_MIN_BINS):  # a loop over breakpoints
        error = sum(np.polyfit(x[side], y[side], 1, full=True)[1].sum() for side in (slice(0, k), slice(k, None)))
        if error < best_error:
            best, best_error = k, error
    if best is None:
        return None
    cut = edges[x[best]]
    along = (graph.centroid_m - points.mean(axis=0)) @ axes[:, 0]
    return (along >= cut).astype(np.int64)


def _canonical(labels: np.ndarray) -> np.ndarray:
    """Labels renumbered by first appearance, so equal partitions compare equal."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))
    return rank[inverse.ravel()].astype(np.int64)


def _merge_down(graph: SupervoxelGraph, labels: np.ndarray, params: SegmentationParams) -> list[np.ndarray]:
    """Merge the adjacent pair with the least concave border until one segment; states of <= 4 segments."""
    convex = graph.convex_with(params.concavity_tolerance_deg)
    labels = _compact(labels)
    states = []
    while True:
        k = int(labels.max()) + 1
        if k <= AUTO_MAX_SEGMENTS:
            states.append(labels.copy())
        if k == 1:
            return states
        a, b = labels[graph.edges[:, 0]], labels[graph.edges[:, 1]]
        cross = a != b
        if not cross.any():  # disconnected islands: join the smallest to the nearest segment
            size = np.bincount(labels, weights=graph.n_points)
            labels = _join_nearest(graph, labels, int(np.argmin(size)))
            continue
        pair = np.minimum(a, b)[cross] * k + np.maximum(a, b)[cross]
        keys, inverse = np.unique(pair, return_inverse=True)
        contact = np.bincount(inverse, weights=graph.contact[cross])
        concave = np.bincount(inverse, weights=graph.contact[cross] * ~convex[cross])
        best = keys[np.lexsort((-contact, concave / contact))[0]]
        labels[labels == best % k] = best // k
        labels = _compact(labels)


def _least_score(graph: SupervoxelGraph, candidates: list[np.ndarray], cache: dict[bytes, float],
                 part_cost: float | None = None) -> tuple[int, float]:
    """The index of the candidate of least :func:`_auto_score` (the first of equal ones) and that score,
    fitting only parts of candidates that could still win.

    Best first: every part adds a misfit >= 0, so a candidate's part cost plus
    the misfits of its parts already fitted (in ``cache``) bounds its score
    from below. The candidate of least bound has its largest unfitted part
    fitted, until the least bound is a complete candidate's score; candidates
    within rounding of it are then scored in full, and the least score wins,
    as it would if every candidate were scored.
    """
    parts = [_sample_parts(graph, labels) for labels in candidates]
    cost = _part_cost(graph, part_cost)

    def bound(i: int) -> float:
        keys, sizes, _ = parts[i]
        total = len(graph.sample_sv)
        return cost * candidates[i].max() + sum(cache[key] * size / total for key, size in zip(keys, sizes)
                                                if key in cache)

    queue = [(bound(i), i) for i in range(len(candidates))]
    heapq.heapify(queue)
    while True:
        stored, i = heapq.heappop(queue)
        now = bound(i)
        if now > stored:  # parts it shares were fitted for another candidate since: queue it afresh
            heapq.heappush(queue, (now, i))
            continue
        keys, sizes, masks = parts[i]
        unfitted = [j for j, key in enumerate(keys) if key not in cache]
        if not unfitted:
            break
        j = max(unfitted, key=lambda j: sizes[j])
        cache[keys[j]] = _part_misfit(graph.sample_m[masks[j]], graph)
        heapq.heappush(queue, (bound(i), i))
    # The margin keeps every candidate whose score only rounds above this one's.
    rivals = [i] + [k for stored, k in queue if stored <= now + 1e-9 * max(1.0, abs(now))]
    scores = {k: _auto_score(graph, candidates[k], cache, part_cost) for k in rivals}
    best = min(sorted(scores), key=scores.get)
    return best, scores[best]


def _part_cost(graph: SupervoxelGraph, part_cost: float | None) -> float:
    if part_cost is None:
        return AUTO_NOISY_PART_PENALTY if graph.noisy else AUTO_PART_PENALTY
    return part_cost


def _sample_parts(graph: SupervoxelGraph, labels: np.ndarray) -> tuple[list[bytes], list[int], list[np.ndarray]]:
    """A candidate's parts among the sample points, in label order: cache keys, sizes and masks."""
    sample_labels = labels[graph.sample_sv]
    masks = [sample_labels == label for label in np.unique(sample_labels)]
    return [np.packbits(mask).tobytes() for mask in masks], [int(mask.sum()) for mask in masks], masks


def _auto_score(graph: SupervoxelGraph, labels: np.ndarray, cache: dict[bytes, float],
                part_cost: float | None = None) -> float:
    """A candidate's score (see :func:`_auto_labels`), its parts' misfits looked up in or added to ``cache``."""
    keys, sizes, masks = _sample_parts(graph, labels)
    total = len(graph.sample_sv)
    score = _part_cost(graph, part_cost) * labels.max()
    for key, size, mask in zip(keys, sizes, masks):
        if key not in cache:
            cache[key] = _part_misfit(graph.sample_m[mask], graph)
        score += cache[key] * size / total
    return score


def _misfit_clip_m(graph: SupervoxelGraph) -> float:
    """Misfit saturates here, m: 2% of the tool's length, or 4 noise sigmas, so noise does not swamp it."""
    return max(AUTO_MISFIT_SHARE * graph.longest_m, AUTO_NOISE_CLIP * graph.noise_m)


def _fit_part(points: np.ndarray, subset_seed: int = 1, quick: bool = False) -> tuple[Superquadric, np.ndarray] | None:
    """A tapered superquadric fitted to at most ``AUTO_FIT_POINTS`` of a part's points (m), and those
    points; None for a part of under 30 points or a degenerate (flat or collinear) one. quick: see
    :func:`~affordance_core.fitting.fit_superquadric_report`."""
    if len(points) < 30:
        return None
    if len(points) > AUTO_FIT_POINTS:
        points = points[np.random.default_rng(subset_seed).choice(len(points), AUTO_FIT_POINTS, replace=False)]
    try:
        return fit_superquadric_report(points, taper=True, seed=0, quick=quick).superquadric, points
    except ToolInputError:
        return None


def _part_misfit(points: np.ndarray, graph: SupervoxelGraph) -> float:
    """How far a part's points (m) lie from a superquadric fitted to them, clipped at
    :func:`_misfit_clip_m`; 0 for a part too small to fit or one the fitter refuses.

    Clean cloud: the mean radial distance over the clip (0..1), of a quick
    fit (``fit_superquadric_report(quick=True)``, about two thirds of a
    full fit's cost). Noisy cloud: the mean squared closest-point distance
    over (2% of the tool's length) squared, of one full fit to at most 400
    of the points, judged on all of them (the clip may exceed 2%, so this
    can exceed 1). The radial distance multiplies noise by the obliquity of the
    ray from the part's centre (on a noisy pencil's rod, many times over), so
    splitting any long noisy part would look like a gain; noise of variance
    s^2 adds s^2 to a squared distance whatever the partition, so savings in
    it are the shape's alone.
    """
    clip = _misfit_clip_m(graph)
    if not graph.noisy:
        fitted = _fit_part(points, quick=True)
        if fitted is None:
            return 0.0
        sq, points = fitted
        distance = np.abs(sq.radial_distance(points))
        return float(np.mean(np.minimum(np.nan_to_num(distance, nan=clip, posinf=clip), clip)) / clip)
    spacing = SURFACE_SPACING_VOXELS * graph.voxel_m
    best = _best_fit(points, lambda sq: float(np.mean(np.minimum(_surface_distance(sq, points, spacing), clip) ** 2)),
                     tries=1)
    return best[0] / (AUTO_MISFIT_SHARE * graph.longest_m) ** 2 if best else 0.0


def _best_fit(points: np.ndarray, misfit, tries: int = NOISY_FIT_TRIES) -> tuple[float, Superquadric] | None:
    """Of ``tries`` fits to different subsets of a noisy part's points (m), the one of
    least ``misfit(sq)``, with that misfit; None where none fits (see :func:`_fit_part`)."""
    fits = []
    for seed in range(tries if len(points) > AUTO_FIT_POINTS else 1):  # else each try fits all points
        fitted = _fit_part(points, subset_seed=seed + 1)
        if fitted is not None:
            fits.append((misfit(fitted[0]), seed, fitted[0]))
    if not fits:
        return None
    least, _, sq = min(fits)
    return least, sq


def _surface_distance(sq: Superquadric, points: np.ndarray, spacing_m: float,
                      buried: Sequence[Superquadric] = ()) -> np.ndarray:
    """Distances (N,), m, of the points to the superquadric's surface sampled every ``spacing_m``
    (at most ``SURFACE_MAX_SAMPLES`` samples), leaving out where it lies inside any of ``buried``
    (unless that is all of it)."""
    n = int(np.clip(sq.surface_area_m2 / spacing_m ** 2, 100, SURFACE_MAX_SAMPLES))
    surface = sq.sample_surface(n, seed=0)
    hidden = np.zeros(len(surface), dtype=bool)
    for other in buried:  # a loop over parts
        hidden |= other.contains(surface)
    if hidden.all():  # a part swallowed by another: all of its surface
        hidden[:] = False
    return cKDTree(surface[~hidden]).query(points)[0]
