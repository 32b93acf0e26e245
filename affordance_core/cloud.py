"""The ``ToolCloud`` value type: one tool as a point cloud with optional normals and part labels."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from affordance_core.errors import ToolInputError


def require_parts(where: str | None, available, *labels: int | None) -> None:
    """Raise ``ToolInputError`` naming ``where`` unless every label given (None skipped) is ``available``."""
    available = sorted(int(label) for label in available)
    for label in labels:
        if label is not None and label not in available:
            raise ToolInputError(where, f"has no part {label} (parts: {', '.join(map(str, available)) or 'none'})")


@dataclass(frozen=True, eq=False)
class ToolCloud:
    """A tool's surface samples.

    points: (N, 3) float64, metres. normals: (N, 3) unit vectors or None.
    labels: (N,) int64 part labels or None (unsegmented). name: a short tool
    name (file stem or built-in name). source: where it came from, for messages.
    normals_from_faces: the normals are a mesh's faces' (``io.load_tool`` of a
    mesh), so each faces the side of the surface the mesh was wound to face: a
    scanner's range image faces its camera, a closed model faces out. Estimated
    normals and a point cloud's own may face either way.
    Arrays are stored read-only; construction validates them and raises
    ``ToolInputError`` naming ``source`` on any problem.
    """

    points: np.ndarray
    normals: np.ndarray | None = None
    labels: np.ndarray | None = None
    name: str = "tool"
    source: str | None = None
    normals_from_faces: bool = False

    def __post_init__(self) -> None:
        where = self.source or self.name
        points = np.array(self.points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ToolInputError(where, f"points must have shape (N, 3), got {points.shape}")
        if len(points) == 0:
            raise ToolInputError(where, "the cloud has no points")
        bad = ~np.isfinite(points).all(axis=1)
        if bad.any():
            raise ToolInputError(where, f"{int(bad.sum())} of {len(points)} points have NaN or infinite coordinates")
        points.setflags(write=False)
        object.__setattr__(self, "points", points)

        if self.normals is not None:
            normals = np.array(self.normals, dtype=np.float64)
            if normals.shape != points.shape:
                raise ToolInputError(where, f"has {normals.shape} normals for {len(points)} points")
            if not np.isfinite(normals).all():
                raise ToolInputError(where, "normals have NaN or infinite values")
            length = np.linalg.norm(normals, axis=1, keepdims=True)
            normals = normals / np.where(length > 0, length, 1.0)
            normals.setflags(write=False)
            object.__setattr__(self, "normals", normals)

        if self.labels is not None:
            raw = np.asarray(self.labels)
            if raw.ndim != 1 or len(raw) != len(points):
                raise ToolInputError(where, f"has {raw.size} labels for {len(points)} points")
            if raw.dtype.kind == "f":
                if not np.isfinite(raw).all() or np.any(raw != np.round(raw)):
                    raise ToolInputError(where, "part labels must be integers")
            elif raw.dtype.kind not in "iub":
                raise ToolInputError(where, f"part labels must be integers, got {raw.dtype}")
            labels = raw.astype(np.int64)
            labels.setflags(write=False)
            object.__setattr__(self, "labels", labels)

    def __len__(self) -> int:
        return len(self.points)

    @property
    def part_labels(self) -> np.ndarray:
        """Sorted distinct part labels (empty when unsegmented)."""
        return np.zeros(0, dtype=np.int64) if self.labels is None else np.unique(self.labels)

    @property
    def extent_m(self) -> np.ndarray:
        """Axis-aligned bounding box size (3,), m."""
        return self.points.max(axis=0) - self.points.min(axis=0)

    def part(self, label: int) -> "ToolCloud":
        """The sub-cloud of one part label."""
        if self.labels is None:
            raise ToolInputError(self.source or self.name, "the cloud has no part labels")
        require_parts(self.source or self.name, self.part_labels, label)
        return self.select(self.labels == label)

    def select(self, mask_or_index: np.ndarray) -> "ToolCloud":
        """The sub-cloud at a boolean mask or an index array."""
        return dataclasses.replace(
            self,
            points=self.points[mask_or_index],
            normals=None if self.normals is None else self.normals[mask_or_index],
            labels=None if self.labels is None else self.labels[mask_or_index],
        )

    def replace(self, **changes) -> "ToolCloud":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
