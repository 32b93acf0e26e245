"""The segmentation pipeline: far outliers left out, the principal frame, noise, the graph, then LCCP's cuts or
``auto``'s search, and a noisy cloud's borders refined."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolDataWarning
from affordance_core.intake import far_outliers
from affordance_core.preprocess import in_principal_frame
from affordance_core.segmentation.auto import _auto_labels
from affordance_core.segmentation.cuts import _compact, _segment_graph
from affordance_core.segmentation.graph import build_graph
from affordance_core.segmentation.noise import FLATTEN_NOISE_VOXELS, denoised
from affordance_core.segmentation.params import DEFAULT_PARAMS, SegmentationParams, _check
from affordance_core.segmentation.refine import _refined

MIN_POINTS = 50
"""Clouds with fewer points are returned as one segment."""
GRID_TURN = Rotation.from_rotvec(np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)).as_matrix()
"""A fixed turn, 1 rad about (1, 2, 3), from the cloud's principal axes to the voxel grid's. The cloud
is segmented in its own frame, so a turned scan gets the same segments; a grid along those axes lies
along a tool's flat faces, and one off by a hair aliases them (the built-in hammer: Rand 0.95,
against 0.98-0.99 in random poses)."""


def segment(cloud: ToolCloud, *, auto: bool = False, params: SegmentationParams | None = None,
            **overrides) -> np.ndarray:
    """Part labels 0..k-1 (N,) for the cloud's points, from its geometry alone (any labels ignored).

    Keyword overrides (``voxel_m``, ``seed_m``, ``concavity_tolerance_deg``,
    ``min_cut_score``, ``max_cuts``, ``min_segment_points``, ``smoothness``,
    ...) replace fields of ``params`` (default :data:`DEFAULT_PARAMS`).
    The cloud's normals are used when it has them, else estimated. auto:
    search the concavity tolerance (on a noisy cloud also the min cut score)
    and the number of parts (1-4) and keep the candidate superquadrics explain
    best (see :func:`_auto_labels`). On a
    cloud flattened for its noise (step 0 above) the borders found at creases
    are then re-placed by the parts' superquadric fits (:func:`_refined`). A cloud
    too small to segment, or with no concave crease closing around a part,
    comes back as one segment with a ``ToolDataWarning``. Far outliers
    (:func:`~affordance_core.intake.far_outliers`) are left out, with a
    ``ToolDataWarning``, and take the label of their nearest point, so that no
    grid spans their bounding box. Bad parameters, or a grid too fine for
    memory (``ORIENT_MAX_CELLS``), raise ``ToolInputError``.
    """
    return _segmented(cloud, auto, replace(params or DEFAULT_PARAMS, **overrides), (None,))[None]


def segment_by_part_cost(cloud: ToolCloud, part_costs, params: SegmentationParams | None = None,
                         **overrides) -> dict[float, np.ndarray]:
    """``segment(cloud, auto=True)`` at each of several part costs (see ``SegmentationParams.part_cost``),
    the graph, the candidates and their fits shared: what cross-validating the cost needs."""
    return _segmented(cloud, True, replace(params or DEFAULT_PARAMS, **overrides), tuple(part_costs))


def _segmented(cloud: ToolCloud, auto: bool, params: SegmentationParams, part_costs: tuple) -> dict:
    where = cloud.source or cloud.name
    if len(cloud) < MIN_POINTS:
        warnings.warn(f"{where}: {len(cloud)} points are too few to segment; one segment",
                      ToolDataWarning, stacklevel=3)
        return {cost: np.zeros(len(cloud), dtype=np.int64) for cost in part_costs}
    # Far stray points would stretch the grids (and the default voxel) over their bounding box,
    # and tilt the principal frame: segment the tool's body alone; each stray point takes the
    # label of the body's nearest point.
    far = far_outliers(cloud.points)[0]
    if far.any():
        warnings.warn(f"{where}: {int(far.sum())} far outlier points left out of the segmentation "
                      "(labelled as their nearest point)", ToolDataWarning, stacklevel=3)
        body = np.flatnonzero(~far)
        body_labels = _segmented(cloud.select(body), auto, params, part_costs)  # the body has no far points
        nearest = cKDTree(cloud.points[body]).query(cloud.points[far])[1]
        labelled = {}
        for cost, labels_of_body in body_labels.items():
            labels = np.empty(len(cloud), dtype=np.int64)
            labels[body], labels[far] = labels_of_body, labels_of_body[nearest]
            labelled[cost] = labels
        return labelled
    own, _, _ = in_principal_frame(cloud.replace(labels=None))
    cloud = own.replace(points=own.points @ GRID_TURN, normals=None if own.normals is None else own.normals @ GRID_TURN)
    points, noise_m = denoised(cloud.points)
    flat = cloud.replace(points=points)
    resolved = params.resolved(flat)
    if params.voxel_m is None and noise_m >= FLATTEN_NOISE_VOXELS * resolved.voxel_m:
        # Segment the flattened points on a grid wider than the noise, and judge parts for noise.
        cloud, params = flat, params.resolved(flat, noise_m)
    else:
        # A clean cloud's points come back from denoised as they were, and so are resolved already.
        params, noise_m = (resolved if points is cloud.points else params.resolved(cloud)), 0.0
    _check(params, cloud)
    graph = build_graph(cloud, params, noise_m)
    if graph.n_supervoxels < 3:
        warnings.warn(f"{where}: the cloud spans fewer than 3 supervoxels at seed {params.seed_m} m; "
                      "one segment", ToolDataWarning, stacklevel=3)
        return {cost: np.zeros(len(cloud), dtype=np.int64) for cost in part_costs}
    cache: dict[bytes, float] = {}
    out = {}
    for cost in part_costs:
        if auto:
            tuned = params if cost is None else replace(params, part_cost=cost)
            sv_labels, at_creases = _auto_labels(graph, tuned, cache)
        else:
            sv_labels, at_creases = _segment_graph(graph, params), True
        labels = _compact(sv_labels[graph.point_sv])
        refine = graph.noisy and at_creases and labels.max() > 0
        if refine:
            labels = _refined(cloud.points, labels, params.voxel_m)
        if labels.max() == 0 and len(part_costs) == 1:
            reason = "the parts' superquadric fits took all points into one" if refine else \
                "no concave crease separates parts" if not graph.concave.any() else \
                "no concave crease closes around a part"
            warnings.warn(f"{where}: {reason}; one segment", ToolDataWarning, stacklevel=3)
        out[cost] = labels
    return out


def segment_cloud(cloud: ToolCloud, *, auto: bool = False, **kwargs) -> ToolCloud:
    """The cloud with its labels replaced by :func:`segment`'s (numbered from 1, like ToolWeb)."""
    return cloud.replace(labels=segment(cloud, auto=auto, **kwargs) + 1)
