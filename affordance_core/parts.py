"""Which parts to hold and which to strike with: the ordered (grasp, action) pairs worth trying."""

from __future__ import annotations

import itertools
from collections.abc import Mapping

import numpy as np

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolInputError

MAX_PAIRED_PARTS = 4
"""Parts considered for pairing, largest first: more rarely change the best pair and cost n(n-1) pairs."""


def split_single_part(cloud: ToolCloud) -> ToolCloud:
    """A one-part tool cut across its longest principal axis at mid-length into parts 1 and 2.

    A chopstick or a bowl has no handle of its own; a person holds one end and
    strikes with the other, so its two halves are the pair to try.
    """
    centred = cloud.points - cloud.points.mean(axis=0)
    axis = np.linalg.eigh(centred.T @ centred)[1][:, -1]
    along = centred @ axis
    middle = 0.5 * (along.min() + along.max())
    labels = np.where(along < middle, 1, 2)
    if labels.min() == labels.max():  # one point, or all of them at one spot: no halves
        raise ToolInputError(cloud.source or cloud.name,
                             "the cloud is a single point; it can't be held and struck with" if len(cloud) == 1
                             else f"all {len(cloud)} points coincide; the tool can't be cut in two to hold and "
                                  "strike with")
    return cloud.replace(labels=labels)


def pairable(cloud: ToolCloud) -> ToolCloud:
    """The cloud with at least two parts: as labelled, or split when it has one."""
    if cloud.labels is None:
        raise ToolInputError(cloud.source or cloud.name, "the cloud has no part labels; segment it first")
    return split_single_part(cloud) if len(cloud.part_labels) < 2 else cloud


def candidate_pairs(part_sizes: Mapping[int, int], max_parts: int = MAX_PAIRED_PARTS) -> list[tuple[int, int]]:
    """Every ordered (grasp, action) pair of the ``max_parts`` largest parts (by point count)."""
    largest = sorted(part_sizes, key=lambda label: (-part_sizes[label], label))[:max_parts]
    return list(itertools.permutations(sorted(largest), 2))


# Scoring weights of propose_pairs (log-ratios, so each term is unitless).
_ELONGATION_CAP = 12.0  # past this a part is a stick either way
_BULK_RATIO = 4.0  # a grip's box may be this many times the striking part's before it counts against
_GRIP_MAX_WIDTH_M = 0.06  # a hand closes around thinner parts only


def part_shapes(cloud: ToolCloud, labels=None) -> dict[int, dict[str, float | np.ndarray]]:
    """Per part: point share, centroid (m), principal extents (m, longest first) and long axis.

    Extents span the 2nd to 98th percentile along each principal axis, so a
    few stray points do not stretch them.
    """
    if cloud.labels is None:
        raise ToolInputError(cloud.source or cloud.name, "the cloud has no part labels; segment it first")
    shapes = {}
    for label in (cloud.part_labels if labels is None else labels):
        points = cloud.points[cloud.labels == label]
        centre = points.mean(axis=0)
        centred = points - centre
        axes = np.linalg.eigh(centred.T @ centred)[1][:, ::-1]
        along = centred @ axes
        extent = np.percentile(along, 98, axis=0) - np.percentile(along, 2, axis=0)
        shapes[int(label)] = {"share": len(points) / len(cloud), "centre_m": centre,
                              "extent_m": np.maximum(extent, 1e-4), "axis": axes[:, 0]}
    return shapes


def blade_beside_handle(grasp: dict, action: dict) -> bool:
    """Whether ``grasp`` is a blade and ``action`` the handle beside it (``part_shapes`` entries): a flat part at
    least nine tenths as wide as the other and at most a third as thick. A kitchen knife's blade (2-3 mm) beside
    its handle (10-19 mm); a fork's flat tines beside a round handle. A spatula's handle is thicker than its
    blade, a spoon's handle narrower than its bowl."""
    _, g_wide, g_thin = grasp["extent_m"]
    _, a_wide, a_thin = action["extent_m"]
    return bool(3.0 * g_thin <= a_thin and g_wide >= 0.9 * a_wide)


def pair_score(grasp: dict, action: dict, longest_m: float, tool_axis: np.ndarray) -> float:
    """How plausible holding ``grasp`` and striking with ``action`` is (higher is better; unitless).

    A person holds a tool by an elongated part thin enough to grip, running
    along the tool (``tool_axis``, its longest principal axis), at the end away
    from the striking part (a long lever), and strikes with a part not much
    smaller than the grip, often set across it: a hammer by its handle, not its
    head. Both should be large parts of the tool.
    """
    g_len, g_wide, g_thin = grasp["extent_m"]
    a_len, a_wide, a_thin = action["extent_m"]
    score = np.log(min(g_len / g_wide, _ELONGATION_CAP))
    score += 1.5 * np.linalg.norm(grasp["centre_m"] - action["centre_m"]) / longest_m
    score += 0.5 * np.log(grasp["share"] * action["share"])
    bulkier = np.log((g_len * g_wide * g_thin) / (a_len * a_wide * a_thin))
    score -= 0.5 * min(max(0.0, bulkier - np.log(_BULK_RATIO)), 2.0)
    score += abs(float(grasp["axis"] @ tool_axis))
    score += 0.5 * np.sqrt(max(0.0, 1.0 - float(grasp["axis"] @ action["axis"]) ** 2))  # across
    score -= 2.0 * max(0.0, g_wide - _GRIP_MAX_WIDTH_M) / 0.01
    return float(score)


def propose_pairs(cloud: ToolCloud, max_pairs: int | None = None, max_parts: int = MAX_PAIRED_PARTS, *,
                  holds_blades: bool = True) -> list[tuple[int, int]]:
    """Ordered (grasp, action) pairs of the cloud's largest parts, most plausible first.

    Every ordered pair of the ``max_parts`` largest parts (by points), ranked
    by :func:`pair_score`; at most ``max_pairs`` (all when None). Unless
    ``holds_blades`` (a task's ``TaskSpec.holds_blades``), a pair that holds a
    blade beside its handle (:func:`blade_beside_handle`) ranks after every
    other, so it is tried only when more pairs are asked for. A cloud with
    one part has no pair: call :func:`pairable` first to halve it.
    """
    if cloud.labels is None:
        raise ToolInputError(cloud.source or cloud.name, "the cloud has no part labels; segment it first")
    labels, counts = np.unique(cloud.labels, return_counts=True)
    largest = labels[np.lexsort((labels, -counts))][:max_parts]
    shapes = part_shapes(cloud, largest)
    longest = max(float(cloud.extent_m.max()), 1e-9)
    centred = cloud.points - cloud.points.mean(axis=0)
    tool_axis = np.linalg.eigh(centred.T @ centred)[1][:, -1]
    scored = [(not holds_blades and blade_beside_handle(shapes[grasp], shapes[action]),
               -pair_score(shapes[grasp], shapes[action], longest, tool_axis), grasp, action)
              for grasp, action in itertools.permutations(sorted(shapes), 2)]
    ranked = [(int(g), int(a)) for _, _, g, a in sorted(scored)]
    return ranked if max_pairs is None else ranked[:max_pairs]
