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
    return cloud.replace(labels=np.where(along < middle, 1, 2))


def pairable(cloud: ToolCloud) -> ToolCloud:
    """The cloud with at least two parts: as labelled, or split when it has one."""
    if cloud.labels is None:
        raise ToolInputError(cloud.source or cloud.name, "the cloud has no part labels; segment it first")
    return split_single_part(cloud) if len(cloud.part_labels) < 2 else cloud


def candidate_pairs(part_sizes: Mapping[int, int], max_parts: int = MAX_PAIRED_PARTS) -> list[tuple[int, int]]:
    """Every ordered (grasp, action) pair of the ``max_parts`` largest parts (by point count)."""
    largest = sorted(part_sizes, key=lambda label: (-part_sizes[label], label))[:max_parts]
    return list(itertools.permutations(sorted(largest), 2))
