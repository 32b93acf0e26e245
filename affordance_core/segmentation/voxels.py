"""The voxel grid: centroids, adjacency and normals per voxel, oriented outward by a flood fill of the outside."""

from __future__ import annotations

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.csgraph import connected_components

from affordance_core.errors import ToolInputError
from affordance_core.preprocess import ORIENT_MAX_CELLS

# Memory: the normal orientation's flood fill is the one dense grid, over the cloud's bounding box at
# voxel_m plus margins. At the default voxels a hand tool needs at most ~5 million cells (160 along its
# longest side); a grid over preprocess.ORIENT_MAX_CELLS (~300 MB) is refused rather than allowed to
# exhaust memory.
PROBE_CHUNK = 20_000  # voxels marched outward at a time (60 steps x 3 coordinates each)


def _voxelise(points: np.ndarray, voxel_m: float):
    """Each point's voxel (N,) and the occupied voxels' integer keys (V, 3), sorted."""
    key = np.floor((points - points.min(axis=0)) / voxel_m).astype(np.int64)
    voxel_key, point_voxel = np.unique(key, axis=0, return_inverse=True)
    return point_voxel.ravel(), voxel_key


def _linear(keys: np.ndarray, dims: np.ndarray) -> np.ndarray:
    return (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]


def _voxel_adjacency(voxel_key: np.ndarray, where: str | None = None) -> np.ndarray:
    """(E, 2) pairs of 26-connected voxels, each pair once."""
    shifted = voxel_key + 1  # a one-voxel margin keeps neighbour keys in range
    dims = shifted.max(axis=0) + 2
    if float(np.prod(dims.astype(float))) >= 2.0 ** 62:  # linear keys would overflow int64
        raise ToolInputError(where, f"the cloud spans {' x '.join(map(str, dims))} voxels; "
                                    "use a coarser voxel_m")
    lin = _linear(shifted, dims)  # sorted, as np.unique sorts keys lexicographically
    offsets = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                        if (i, j, k) > (0, 0, 0)])
    pairs = []
    for offset in offsets:  # 13 half-neighbourhood offsets, not points
        target = lin + _linear(offset[None, :], dims)[0]
        pos = np.clip(np.searchsorted(lin, target), 0, len(lin) - 1)
        hit = lin[pos] == target
        pairs.append(np.column_stack([np.flatnonzero(hit), pos[hit]]))
    return np.vstack(pairs)


def _group_sum(group: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    return np.column_stack([np.bincount(group, weights=values[:, i], minlength=n) for i in range(values.shape[1])])


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return v / np.maximum(length, 1e-12)


def _voxel_normals(point_voxel: np.ndarray, normals: np.ndarray, n_vox: int) -> np.ndarray:
    summed = _group_sum(point_voxel, normals, n_vox)
    first = normals[np.unique(point_voxel, return_index=True)[1]]
    # Both faces of a wall thinner than a voxel cancel; keep one of them.
    return np.where(np.linalg.norm(summed, axis=1, keepdims=True) > 1e-3, _unit(summed), first)


def _estimated_normals(point_voxel, points, vedges, n_vox, centroid) -> np.ndarray:
    """Voxel normals from the covariance of the raw points in each voxel's 3x3x3 block, oriented outward."""
    local = points - centroid[point_voxel]  # centred per voxel keeps the sums well conditioned
    outer = (local[:, :, None] * local[:, None, :]).reshape(-1, 9)
    stats = np.column_stack([np.ones(len(points)), local, outer])
    per_voxel = _group_sum(point_voxel, stats, n_vox)
    # Re-centre each neighbour's sums on this voxel's centroid before adding them up.
    a, b = np.concatenate([vedges[:, 0], vedges[:, 1]]), np.concatenate([vedges[:, 1], vedges[:, 0]])
    shift = centroid[b] - centroid[a]  # neighbour centroid relative to this voxel's
    n_b, s_b, q_b = per_voxel[b, 0], per_voxel[b, 1:4], per_voxel[b, 4:].reshape(-1, 3, 3)
    s_shift = s_b + n_b[:, None] * shift
    q_shift = q_b + shift[:, :, None] * s_b[:, None, :] + s_b[:, :, None] * shift[:, None, :] + \
        n_b[:, None, None] * shift[:, :, None] * shift[:, None, :]
    total = per_voxel.copy()
    total[:, 0] += np.bincount(a, weights=n_b, minlength=n_vox)
    total[:, 1:4] += _group_sum(a, s_shift, n_vox)
    total[:, 4:] += _group_sum(a, q_shift.reshape(-1, 9), n_vox)
    count = total[:, 0]
    mean = total[:, 1:4] / count[:, None]
    cov = total[:, 4:].reshape(-1, 3, 3) / count[:, None, None] - mean[:, :, None] * mean[:, None, :]
    return np.linalg.eigh(cov)[1][:, :, 0]


def _check_grid(shape: np.ndarray, voxel_m: float, where: str | None) -> None:
    """Refuse a dense grid of more than ``ORIENT_MAX_CELLS`` cells (``shape``, of side ``voxel_m``)."""
    cells = float(np.prod(np.asarray(shape, dtype=float)))
    if cells > ORIENT_MAX_CELLS:
        size = " x ".join(f"{n * voxel_m:.3g}" for n in shape)
        raise ToolInputError(where, f"orienting normals over {size} m at voxel_m {voxel_m:.3g} m needs "
                                    f"{cells:.3g} grid cells (at most {ORIENT_MAX_CELLS:.3g}): use a coarser "
                                    "voxel_m, or cut the cloud to the tool")


def _orient(voxel_key: np.ndarray, centroid: np.ndarray, normal: np.ndarray, vedges: np.ndarray,
            voxel_m: float, where: str | None = None) -> np.ndarray:
    """Flip voxel normals (V, 3) outward, and consistently across walls thinner than a few voxels.

    As in :func:`~affordance_core.preprocess.orient_normals_outward`, the empty
    space connected to the grid border is flood-filled and each voxel marches
    along +n and -n: the side reaching outside sooner is outward. Where the two
    tie (a knife blade, a spoon: both faces in one voxel) a flip there would
    read as a crease, so those voxels take the orientation of their oriented
    neighbours instead, propagated through the voxel graph.
    """
    margin = 4
    grid_key = voxel_key + margin
    shape = voxel_key.max(axis=0) + 2 * margin + 1
    _check_grid(shape, voxel_m, where)
    occupied = np.zeros(shape, dtype=bool)
    occupied[tuple(grid_key.T)] = True
    # Two dilations close the holes of a sparse random sampling (up to ~4 voxels wide):
    # through a hole the outside floods the inside, and every voxel then looks outward both ways.
    occupied = ndimage.binary_dilation(occupied, iterations=2)
    regions, _ = ndimage.label(~occupied)
    outside = regions == regions[0, 0, 0]
    steps = np.arange(1, 61) * 0.5  # in voxels: half-voxel steps out to 30 voxels
    local = (centroid - centroid.min(axis=0)) / voxel_m + margin

    def first_outside(direction):
        found = np.empty(len(local), dtype=np.int64)
        for start in range(0, len(local), PROBE_CHUNK):  # chunks bound the probes' memory
            part = slice(start, start + PROBE_CHUNK)
            probe = local[part, None, :] + steps[None, :, None] * direction[part, None, :]
            cell = np.clip(np.floor(probe).astype(np.int64), 0, shape - 1)
            hit = outside[cell[..., 0], cell[..., 1], cell[..., 2]]
            found[part] = np.where(hit.any(axis=1), hit.argmax(axis=1), len(steps))
        return found

    forward, backward = first_outside(normal), first_outside(-normal)
    sign = np.where(np.abs(backward - forward) >= 3, np.sign(backward - forward), 0).astype(np.float64)
    n = len(normal)
    a, b = vedges[:, 0], vedges[:, 1]
    dot = np.einsum("ij,ij->i", normal[a], normal[b])
    agree = sparse.csr_matrix((np.r_[dot, dot], (np.r_[a, b], np.r_[b, a])), shape=(n, n))
    # A piece of the cloud with no decided voxel (all thin wall) starts from its first voxel.
    _, piece = connected_components(agree, directed=False)
    decided = np.bincount(piece, weights=np.abs(sign), minlength=piece.max() + 1) > 0
    first = np.unique(piece, return_index=True)[1]
    sign[first[~decided]] = 1.0
    # Grow the oriented set one voxel ring per pass.
    while not sign.all():
        vote = agree @ sign
        grow = (sign == 0) & (np.abs(vote) > 1e-3)
        if not grow.any():  # left only with voxels at right angles to all their neighbours
            sign[sign == 0] = 1.0
            break
        sign[grow] = np.sign(vote[grow])
    return normal * sign[:, None]
