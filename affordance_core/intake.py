"""The intake of scans as they come (:func:`prepare_scan`): coordinates in metres, far stray points and a
table left under the tool cut, each with a warning, and a size no hand tool has refused, naming the likely
unit, before any grid over the cloud's bounding box is built.

A scan arrives with what the scanner saw: stray points far off the tool (reflections, a neighbouring
object), the table it lay on, and coordinates in whatever unit the software wrote."""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial import cKDTree

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.preprocess import longest_dimension_m, point_spacing_m

UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Metres per file unit of each ``--units`` choice."""
UNIT_NAMES = {"m": "metres", "cm": "centimetres", "mm": "millimetres"}
TOOL_MIN_LONGEST_M = 0.01
"""Shorter is no hand tool (a 1 cm pin or key is about the smallest thing held and used as one)."""
TOOL_MAX_LONGEST_M = 3.0
"""Longer is no hand tool (the longest, a broom or a pole saw, reach ~2 m; 3 m leaves room)."""
TYPICAL_LONGEST_M = 0.3
"""A hammer's length: of the units that make a scan plausible, the guess is the one nearest it."""
FAR_MIN_POINTS = 20
"""Fewer distinct points are too few to tell a tool's body from stray points: none are cut."""
FAR_SPACING_NEIGHBOUR = 6
"""The sampling spacing is the median distance to the 6th nearest neighbour (robust to duplicated
and clumped samples, as a surface point has ~6 neighbours around it)."""
FAR_LINK_SPACINGS = 5.0
"""Points closer than this many spacings are one piece of surface (bridges thin scan holes)."""
FAR_GAP_SHARE = 0.5
"""A piece of the scan farther from the tool's body than half the body's longest side is not part
of it: a hand tool is one connected object, and a scan that misses parts of it (an occluded neck, a
shiny face) leaves gaps much shorter than the tool. Relative, so it holds in any unit."""
FAR_MAX_SHARE = 0.2
"""Pieces that far holding more than this share of the points are a second object, not strays."""
PLANE_RANSAC_M = 0.005
"""RANSAC inlier distance, m: a depth scanner's table is flat to ~1-2 mm of noise at arm's length."""
PLANE_RANSAC_TRIES = 4000
"""Sampled triples; a plane of 10% of the points is missed with odds (1 - 0.1^3)^4000 < 2%."""
PLANE_RANSAC_SAMPLE = 2000
"""Points the RANSAC scores each plane on (the refit uses all of them)."""
PLANE_MIN_SHARE = 0.10
"""The table beside the tool holds at least this share of the points (a table cropped close to it)."""
PLANE_ONE_SIDE = 0.95
"""A tool lies on one side of its table: at least this share of the off-plane points."""
PLANE_COVER = 0.8
"""The tool's footprint on the plane lies inside the table's outline (a handle may overhang the edge)."""
PLANE_AREA_RATIO = 2.0
"""... and the table's outline is at least twice the footprint's area: it extends beyond the tool.
A tool's own flat faces fail these: a plate's or a pan's bottom lies inside its rim, a knife's or a
spatula's blade beside its handle."""
PLANE_RING_M = 0.01
"""... and surrounds it: the table is found 1 cm outside the footprint's outline ..."""
PLANE_RING_COVER = 0.7
"""... along at least 70% of it (a handle may overhang the table's edge). A tool's own flat blade or
handle runs on from the rest of the tool one or two ways only."""
PLANE_NOISE_SIGMAS = 5.0
"""Table points lie within 5 noise sigmas of the plane (1 in 10^6 beyond)."""
PLANE_MIN_BAND_M = 0.0005
"""The band removed is at least this thick, m (a noiseless synthetic table)."""
PLANE_FOOTPRINT_SPACINGS = 2.5
"""The tool's footprint: within this many of its point spacings of its projection on the plane."""


def scale_to_metres(cloud: ToolCloud, units: str = "m", scale: float | None = None) -> ToolCloud:
    """The cloud with coordinates in metres: ``units`` (m, cm, mm) or ``scale`` (metres per file unit)."""
    where = cloud.source or cloud.name
    if units not in UNITS_M:
        raise ToolInputError(where, f"unknown units '{units}' (expected one of {', '.join(UNITS_M)})")
    if scale is not None:
        if units != "m":
            raise ToolInputError(where, "give the units or a scale factor, not both")
        if not (np.isfinite(scale) and scale > 0):
            raise ToolInputError(where, f"the scale factor must be a positive number, got {scale}")
        factor = float(scale)
    else:
        factor = UNITS_M[units]
    return cloud if factor == 1.0 else cloud.replace(points=cloud.points * factor)


def check_tool_size(cloud: ToolCloud, units: str = "m", scale: float | None = None,
                    how: str = "rerun with {fix}") -> None:
    """Refuse, naming the likely unit, a cloud (m) whose longest side no hand tool has (1 cm - 3 m).

    ``units``/``scale`` are what the cloud was scaled by (see :func:`scale_to_metres`), so that the
    suggestion is about the file's own numbers. ``how``: the advice, ``{fix}`` standing for the
    option that would fix it (``--units mm``, ``--scale FACTOR``).
    """
    where = cloud.source or cloud.name
    longest_m = longest_dimension_m(cloud)
    if longest_m <= 0:
        raise ToolInputError(where, "the cloud is a single point; it has no size" if len(cloud) == 1 else
                             f"all {len(cloud)} points coincide; the cloud has no size")
    if TOOL_MIN_LONGEST_M <= longest_m <= TOOL_MAX_LONGEST_M:
        return
    factor = float(scale) if scale is not None else UNITS_M[units]
    raw = longest_m / factor  # the longest side in the file's own numbers
    fitting = [u for u, m in UNITS_M.items() if TOOL_MIN_LONGEST_M <= raw * m <= TOOL_MAX_LONGEST_M]
    given = f" with --scale {scale}" if scale is not None else f" read as {UNIT_NAMES[units]}" \
        if units != "m" else ""
    size = f"longest side {longest_m:.4g} m{given} is implausible for a hand tool " \
           f"({TOOL_MIN_LONGEST_M * 100:.0f} cm - {TOOL_MAX_LONGEST_M:.0f} m)"
    if fitting:
        unit = min(fitting, key=lambda u: abs(np.log(raw * UNITS_M[u] / TYPICAL_LONGEST_M)))
        raise ToolInputError(where, f"{size}; it looks like {UNIT_NAMES[unit]}: "
                                    + how.format(fix=f"--units {unit}"))
    raise ToolInputError(where, f"{size}, and no unit of m, cm or mm makes it one: "
                                + how.format(fix="--scale FACTOR") + " (metres per file unit)")


def _pieces(points: np.ndarray, link: float) -> np.ndarray:
    """Connected pieces (N,) of points linked within ``link``: points in the same or touching cells of
    side ``link`` (so within link always, within 2*sqrt(3)*link at most). O(N) memory: the 26
    neighbours of each occupied cell, never a grid over the bounding box."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    key = np.floor((points - points.min(axis=0)) / link)
    cells, cell_of = np.unique(key, axis=0, return_inverse=True)
    pairs = cKDTree(cells).query_pairs(1.75, output_type="ndarray")  # sqrt(3) < 1.75 < 2
    n = len(cells)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1][cell_of.ravel()]


def far_outliers(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A mask (N,) of the points far from the tool's body, and the gap (in the points' unit) beyond which
    a piece counts as far.

    The body is the largest piece of surface (points linked within ``FAR_LINK_SPACINGS`` sampling
    spacings); pieces within ``FAR_GAP_SHARE`` of the body's longest side of it join it, round by
    round. The rest is far. Scale-free (spacings and shares), so a scan in millimetres is judged the
    same, and O(N) in memory. Too few points, or all coincident: nothing is far.
    """
    points = np.asarray(points, dtype=float)
    distinct, inverse = np.unique(points, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    none = np.zeros(len(points), dtype=bool)
    if len(distinct) < FAR_MIN_POINTS:
        return none, np.inf
    tree = cKDTree(distinct)
    spacing = point_spacing_m(distinct, FAR_SPACING_NEIGHBOUR, tree)
    span = float(np.ptp(distinct, axis=0).max())
    if not spacing > 0 or span / spacing > 1e12:  # beyond float precision of the cell keys
        return none, np.inf
    piece = _pieces(distinct, FAR_LINK_SPACINGS * spacing)
    sizes = np.bincount(piece)
    if len(sizes) == 1:
        return none, np.inf
    body = piece == np.argmax(sizes)
    while True:
        gap = FAR_GAP_SHARE * float(np.ptp(distinct[body], axis=0).max())
        if body.all():
            return none, gap
        outside = np.flatnonzero(~body)
        distance = cKDTree(distinct[body]).query(distinct[outside], distance_upper_bound=max(gap, 1e-300))[0]
        near = np.unique(piece[outside[distance <= gap]])
        if len(near) == 0:
            return ~body[inverse], gap
        body |= np.isin(piece, near)


def cut_far_outliers(cloud: ToolCloud) -> tuple[ToolCloud, int]:
    """The cloud without its far outliers (see :func:`far_outliers`), and how many were cut.

    Far points holding more than ``FAR_MAX_SHARE`` of the cloud are a second object, not strays: that
    raises ``ToolInputError`` (crop the scan) rather than guessing which object is the tool.
    """
    far, gap = far_outliers(cloud.points)
    n_far = int(far.sum())
    if n_far == 0:
        return cloud, 0
    if n_far > FAR_MAX_SHARE * len(cloud):
        raise ToolInputError(cloud.source or cloud.name,
                             f"{n_far} of {len(cloud)} points lie apart from the rest, over {gap:.3g} m away: "
                             "the scan holds more than one object; crop it to the tool")
    return cloud.select(~far), n_far


def _plane_ransac(points: np.ndarray, threshold: float) -> tuple[np.ndarray, float] | None:
    """The plane (unit normal n, offset d: n.x = d) with the most points within ``threshold``, refitted
    by least squares to those; None for a cloud with no plane (coincident or collinear points)."""
    rng = np.random.default_rng(0)
    sample = points[rng.choice(len(points), size=min(PLANE_RANSAC_SAMPLE, len(points)), replace=False)]
    triples = sample[rng.integers(0, len(sample), size=(PLANE_RANSAC_TRIES, 3))]
    normal = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    length = np.linalg.norm(normal, axis=1)
    ok = length > 1e-12 * max(1.0, float(np.abs(points).max())) ** 2
    if not ok.any():
        return None
    normal, base = normal[ok] / length[ok, None], triples[ok, 0]
    offset = np.einsum("ij,ij->i", normal, base)
    counts = np.concatenate([  # chunks keep the (tries, sample) table small
        (np.abs(sample @ normal[i:i + 250].T - offset[i:i + 250]) <= threshold).sum(axis=0)
        for i in range(0, len(normal), 250)])
    best = int(np.argmax(counts))
    n, d = normal[best], offset[best]
    for _ in range(2):  # refit to all the points near it
        near = points[np.abs(points @ n - d) <= threshold]
        if len(near) < 3:
            break
        centre = near.mean(axis=0)
        n = np.linalg.svd(near - centre, full_matrices=False)[2][-1]
        d = float(n @ centre)
    return n, d


def _hull_area_and_inside(outline: np.ndarray, query: np.ndarray) -> tuple[float, np.ndarray] | None:
    """Area of the 2D convex hull of ``outline`` and which ``query`` points lie inside it (None: flat)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(outline)
    except (QhullError, ValueError):
        return None
    # Inside every edge's half-plane (Delaunay.find_simplex is ~100 times slower on thin hulls).
    normal, offset = hull.equations[:, :2], hull.equations[:, 2]
    tolerance = 1e-12 * max(1.0, float(np.abs(outline).max()))
    inside = np.ones(len(query), dtype=bool)
    for start in range(0, len(query), 20_000):  # chunks keep the (points, edges) table small
        part = slice(start, start + 20_000)
        inside[part] = np.all(query[part] @ normal.T + offset <= tolerance, axis=1)
    return float(hull.volume), inside  # a 2D hull's "volume" is its area


def _ring(outline: np.ndarray, offset: float, samples: int = 200) -> np.ndarray | None:
    """Points (samples, 2) every so far along the convex hull of the 2D ``outline``, moved ``offset``
    out of it (along each edge's outward normal); None for a flat outline."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(outline)
    except (QhullError, ValueError):
        return None
    corner = outline[hull.vertices]  # counter-clockwise in 2D
    edge = np.roll(corner, -1, axis=0) - corner
    length = np.linalg.norm(edge, axis=1)
    at = np.linspace(0.0, length.sum(), samples, endpoint=False)
    which = np.minimum(np.searchsorted(np.cumsum(length), at, side="right"), len(corner) - 1)
    start = np.r_[0.0, np.cumsum(length)[:-1]]
    direction = edge[which] / np.maximum(length[which, None], 1e-300)
    outward = np.column_stack([direction[:, 1], -direction[:, 0]])  # right of a counter-clockwise edge
    return corner[which] + direction * (at - start[which])[:, None] + offset * outward


def support_plane(cloud: ToolCloud) -> np.ndarray | None:
    """A mask of the points of a table the tool lies on (a dominant plane under it), or None.

    RANSAC finds the plane holding most points within ``PLANE_RANSAC_M``. It is a support, not a
    face or the mid-plane of the tool, when the points off it lie on one side of it and its points
    outside their footprint (the table beside the tool) hold at least ``PLANE_MIN_SHARE`` of the
    cloud, surround the footprint and outline at least twice its area. The table's points are then
    those within ``PLANE_NOISE_SIGMAS`` of its noise (measured away from the tool), outside the
    tool's footprint: the table under a tool is hidden from the scanner, so the points there are
    the tool's own underside.
    """
    points = cloud.points
    if len(points) < 100:
        return None
    plane = _plane_ransac(points, PLANE_RANSAC_M)
    if plane is None:
        return None
    n, d = plane
    height = points @ n - d
    on = np.abs(height) <= PLANE_RANSAC_M
    off = ~on
    if on.mean() < PLANE_MIN_SHARE or off.sum() < 0.05 * len(points):
        return None  # no large plane, or (nearly) all of the cloud is flat: a flat tool
    side = 1.0 if np.count_nonzero(height[off] > 0) >= np.count_nonzero(height[off] < 0) else -1.0
    height = side * height  # the tool above the plane
    if np.mean(height[off] > 0) < PLANE_ONE_SIDE:
        return None
    u = np.linalg.svd(np.eye(3) - np.outer(n, n))[0][:, :2]  # two axes in the plane
    flat, rest = points @ u, off & (height > 0)

    def footprint(above: np.ndarray) -> np.ndarray:
        reach = PLANE_FOOTPRINT_SPACINGS * point_spacing_m(points[above])
        return cKDTree(flat[above]).query(flat, distance_upper_bound=max(reach, 1e-300))[0] <= reach

    # The plane beside the tool: a table surrounds the tool's footprint; a tool's own flat face or
    # mid-plane (a blade, a pan's bottom) lies under the rest of it or beside it.
    table = on & ~footprint(rest)
    if table.sum() < PLANE_MIN_SHARE * len(points):
        return None
    hull = _hull_area_and_inside(flat[table], flat[rest])
    footprint_hull = _hull_area_and_inside(flat[rest], flat[rest][:1])
    if hull is None or footprint_hull is None:
        return None
    area, covered = hull
    if covered.mean() < PLANE_COVER or area < PLANE_AREA_RATIO * footprint_hull[0]:
        return None
    # All around the footprint, a ring PLANE_RING_M outside it: a tool's own flat blade or handle in
    # the plane runs on from the rest of the tool one or two ways, a table on every side.
    ring = _ring(flat[rest], PLANE_RING_M)
    table_reach = PLANE_FOOTPRINT_SPACINGS * point_spacing_m(flat[table])
    if ring is None or np.mean(cKDTree(flat[table]).query(ring, distance_upper_bound=table_reach)[0]
                               <= table_reach) < PLANE_RING_COVER:
        return None
    # The table's noise from its points beside the tool (MAD: robust to the tool's underside).
    sigma = 1.4826 * float(np.median(np.abs(height[table] - np.median(height[table]))))
    band = max(PLANE_NOISE_SIGMAS * sigma, PLANE_MIN_BAND_M)
    # Redraw the footprint from all points clear of the table's noise; the band beside it is table.
    clear = height > band
    if clear.sum() < 4:
        return None
    return ~footprint(clear) & (height <= band)


def remove_support_plane(cloud: ToolCloud) -> tuple[ToolCloud, int]:
    """The cloud without the table it lies on (see :func:`support_plane`), and how many points that was."""
    table = support_plane(cloud)
    if table is None or not table.any():
        return cloud, 0
    return cloud.select(~table), int(table.sum())


def prepare_scan(cloud: ToolCloud, *, units: str = "m", scale: float | None = None,
                 how: str = "rerun with {fix}") -> ToolCloud:
    """A tool file's cloud as the pipeline needs it: in metres, far outliers cut, a table under the
    tool removed, and of a hand tool's size (else ``ToolInputError`` naming the likely unit).

    Each cut is reported in a ``ToolDataWarning`` naming the file and the points removed. Clean
    clouds come back as they are. ``how``: see :func:`check_tool_size`.
    """
    where = cloud.source or cloud.name
    cloud = scale_to_metres(cloud, units, scale)
    cloud, n_far = cut_far_outliers(cloud)
    if n_far:
        warnings.warn(f"{where}: cut {n_far} far outlier points (apart from the tool's body by over half "
                      "its length)", ToolDataWarning, stacklevel=2)
    check_tool_size(cloud, units, scale, how)
    cloud, n_table = remove_support_plane(cloud)
    if n_table:
        warnings.warn(f"{where}: removed {n_table} points of a plane under the tool (a table left in "
                      "the scan)", ToolDataWarning, stacklevel=2)
        check_tool_size(cloud, units, scale, how)
    return cloud
