"""LCCP segments of the supervoxel graph, spectral (Fiedler) bisections where a cut's edges are mostly concave,
and tiny segments merged into their neighbours."""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import eigsh
from scipy.spatial import cKDTree

from affordance_core.segmentation.graph import SupervoxelGraph
from affordance_core.segmentation.params import SegmentationParams

# A segment merged into its nearest neighbour is looked up in one tree of all supervoxels while it
# has fewer members than this; a larger one in a tree of the others (k nearest grows with it).
ISLAND_QUERY_MAX = 64


def _segment_graph(graph: SupervoxelGraph, params: SegmentationParams, sweeps: dict | None = None) -> np.ndarray:
    """Supervoxel -> segment (S,): LCCP components, concave cuts, then merge of tiny segments.

    sweeps: a cache of the merged components and of each segment's best cut, kept between calls on the
    same graph (``auto`` runs each tolerance at several min cut scores, which only threshold the cuts).
    """
    min_points = _min_points(graph, params)
    convex = graph.convex_with(params.concavity_tolerance_deg)
    cache = ({} if sweeps is None else sweeps).setdefault((params.concavity_tolerance_deg, min_points), {})
    if "components" not in cache:
        cache["components"] = _merge_small(graph, _components(graph.n_supervoxels, graph.edges[convex]), min_points)
    labels = _cut(graph, cache["components"], convex, params, min_points, cache)
    return _merge_small(graph, labels, min_points)


def _min_points(graph: SupervoxelGraph, params: SegmentationParams) -> float:
    if params.min_segment_points > 0:
        return float(params.min_segment_points)
    return 0.02 * float(graph.n_points.sum())


def _components(n: int, edges: np.ndarray) -> np.ndarray:
    adjacency = sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(adjacency, directed=False)[1]


def _compact(labels: np.ndarray) -> np.ndarray:
    return np.unique(labels, return_inverse=True)[1].ravel().astype(np.int64)


def _merge_small(graph: SupervoxelGraph, labels: np.ndarray, min_points: float) -> np.ndarray:
    """Merge each segment under ``min_points`` points into the neighbour it shares most contact with."""
    labels = _compact(labels)
    while True:
        size = np.bincount(labels, weights=graph.n_points)
        small = np.flatnonzero((size < min_points) & (size > 0))
        if len(small) == 0 or np.count_nonzero(size) < 2:
            return _compact(labels)
        victim = small[np.argmin(size[small])]
        a, b = labels[graph.edges[:, 0]], labels[graph.edges[:, 1]]
        touching = (a == victim) ^ (b == victim)
        if not touching.any():  # an island (a stray cluster)
            labels = _join_nearest(graph, labels, victim)
            continue
        other = np.where(a[touching] == victim, b[touching], a[touching])
        labels[labels == victim] = np.bincount(other, weights=graph.contact[touching]).argmax()


def _join_nearest(graph: SupervoxelGraph, labels: np.ndarray, victim: int) -> np.ndarray:
    """Labels with segment ``victim`` merged into the segment of the nearest other supervoxel."""
    members = np.flatnonzero(labels == victim)
    if len(members) < ISLAND_QUERY_MAX:
        # The k nearest supervoxels of each member, k one more than the members, include another.
        gap, near = graph.centroid_tree.query(graph.centroid_m[members], k=len(members) + 1)
        first = np.argmax(labels[near] != victim, axis=1)
        gap, near = gap[np.arange(len(members)), first], near[np.arange(len(members)), first]
    else:
        others = np.flatnonzero(labels != victim)
        gap, nearest = cKDTree(graph.centroid_m[others]).query(graph.centroid_m[members])
        near = others[nearest]
    labels = labels.copy()
    labels[members] = labels[near[np.argmin(gap)]]
    return _compact(labels)


def _cut(graph: SupervoxelGraph, labels: np.ndarray, convex: np.ndarray,
         params: SegmentationParams, min_points: float, sweeps: dict) -> np.ndarray:
    """Bisect segments along their Fiedler ordering where the cut is mostly concave (CPC's role);
    ``sweeps``: each segment's best cut by its members, at this tolerance and min_points."""
    labels = labels.copy()
    queue = list(np.unique(labels))
    cuts = 0
    while queue and cuts < params.max_cuts:
        label = queue.pop(0)
        members = np.flatnonzero(labels == label)
        if graph.n_points[members].sum() < 2 * min_points or len(members) < 4:
            continue
        side = _best_cut(graph, members, convex, params, min_points, sweeps)
        if side is None:
            continue
        new = labels.max() + 1
        labels[members[side]] = new
        cuts += 1
        before = labels.max()
        labels = _connected_pieces(graph, labels)
        queue += [label, new] + list(range(before + 1, labels.max() + 1))
    return labels


def _connected_pieces(graph: SupervoxelGraph, labels: np.ndarray) -> np.ndarray:
    """Labels split so each segment is connected; the largest piece of a segment keeps its label."""
    same = labels[graph.edges[:, 0]] == labels[graph.edges[:, 1]]
    piece = _components(graph.n_supervoxels, graph.edges[same])
    out = labels.copy()
    next_label = labels.max() + 1
    for label in np.unique(labels):  # a loop over segments
        pieces = piece[labels == label]
        kinds, counts = np.unique(pieces, return_counts=True)
        for extra in kinds[np.argsort(-counts)][1:]:
            out[piece == extra] = next_label
            next_label += 1
    return out


def _fiedler(e: np.ndarray, weight: np.ndarray, n: int) -> np.ndarray | None:
    """The Fiedler vector of the random-walk Laplacian of a weighted graph (None if disconnected)."""
    w = sparse.csr_matrix((np.r_[weight, weight], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                          shape=(n, n))
    degree = np.asarray(w.sum(axis=1)).ravel()
    if np.any(degree <= 0) or connected_components(w, directed=False)[0] > 1:
        return None
    scale = 1.0 / np.sqrt(degree)
    if n <= 400:
        sym = np.eye(n) - scale[:, None] * w.toarray() * scale[None, :]
        return np.linalg.eigh(sym)[1][:, 1] * scale
    sym = sparse.identity(n, format="csc") - sparse.diags(scale) @ w @ sparse.diags(scale)
    # Shift-invert just below 0 finds the smallest eigenpairs in a few sparse solves.
    start = np.random.default_rng(0).random(n)  # ARPACK's own random start would vary run to run
    values, vectors = eigsh(sym.tocsc(), k=2, sigma=-1e-3, which="LM", v0=start)
    return vectors[:, np.argsort(values)[1]] * scale


def _best_cut(graph, members, convex, params: SegmentationParams, min_points: float, sweeps: dict):
    """Boolean mask over ``members`` of one side of the best concave cut if its score reaches the min cut
    score, or None; the sweep itself cached in ``sweeps`` (see :func:`_segment_graph`)."""
    best = _best_sweep(graph, members, convex, min_points, sweeps)
    return None if best is None or best[0] < params.min_cut_score else best[1]


def _best_sweep(graph, members, convex, min_points: float, sweeps: dict):
    """(score, mask over ``members`` of one side) of the cut of ``members`` along their Fiedler ordering
    with the largest concave share of its contact, or None where no cut leaves both sides ``min_points``.
    A segment in pieces is cut as its largest piece is, at that piece's score. Cached in ``sweeps`` by
    the members."""
    key = members.tobytes()
    if key not in sweeps:
        sweeps[key] = _sweep(graph, members, convex, min_points, sweeps)
    return sweeps[key]


def _sweep(graph, members, convex, min_points: float, sweeps: dict):
    local = -np.ones(graph.n_supervoxels, dtype=np.int64)
    local[members] = np.arange(len(members))
    e_local = local[graph.edges]
    inside = (e_local >= 0).all(axis=1)
    e = e_local[inside]
    if len(e) == 0:
        return None
    n = len(members)
    piece = _components(n, e)
    if piece.max() > 0:
        # A segment in pieces (stray supervoxels of noise points off the surface, joined to it
        # as islands) has no Fiedler vector: cut its largest piece. The islands take the side of
        # their nearest supervoxel there for now; _cut splits them off again and the final
        # merge of small segments gives them to a neighbour.
        main = piece == np.bincount(piece, weights=graph.n_points[members]).argmax()
        best = _best_sweep(graph, members[main], convex, min_points, sweeps)
        if best is None:
            return None
        score, main_side = best
        _, nearest = cKDTree(graph.centroid_m[members[main]]).query(graph.centroid_m[members[~main]])
        side = np.empty(n, dtype=bool)
        side[main], side[~main] = main_side, main_side[nearest]
        return score, side
    concave = ~convex[inside]
    # Concave edges weigh little: the Fiedler vector then changes fast across them.
    weight = graph.contact[inside] * np.where(concave, 0.02, 1.0)
    fiedler = _fiedler(e, weight, n)
    if fiedler is None:
        return None
    order = np.argsort(fiedler)
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    # For each sweep position k (first k supervoxels on one side), the edges crossing it.
    lo, hi = np.minimum(rank[e[:, 0]], rank[e[:, 1]]), np.maximum(rank[e[:, 0]], rank[e[:, 1]])
    contact = graph.contact[inside]

    def crossing(values):
        delta = np.zeros(n + 1)
        np.add.at(delta, lo + 1, values)
        np.add.at(delta, hi + 1, -values)
        return np.cumsum(delta)[:n]

    cut_all = crossing(contact)
    cut_concave = crossing(contact * concave)
    size = np.r_[0.0, np.cumsum(graph.n_points[members][order])][:n]  # points in the first k
    total = float(graph.n_points[members].sum())
    score = np.where(cut_all > 0, cut_concave / np.maximum(cut_all, 1e-12), 0.0)
    ok = (size >= min_points) & (total - size >= min_points)
    ok[0] = False
    if not ok.any():
        return None
    k = int(np.flatnonzero(ok)[np.argmax(score[ok])])
    side = np.zeros(n, dtype=bool)
    side[order[:k]] = True
    return float(score[k]), side
