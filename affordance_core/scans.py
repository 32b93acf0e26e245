"""Scan-like copies of a tool: what a depth camera looking at it on a table delivers.

The tool lies on a table (its thinnest frame axis up, unless told); one to
four depth cameras look at it from a hemisphere above. Each view renders the
source points as small oriented disks (surfels, Pfister et al., SIGGRAPH 2000)
into a z-buffer, which removes the hidden points, and then applies the
camera's faults:

- grazing dropout: surfaces seen beyond the scanner's incidence limit return
  nothing;
- holes: a few blobs of the surface (dark or shiny material) return nothing,
  but still hide what lies behind them;
- thin parts: with a structured-light camera, structures narrower in the
  image than its matching window lose their pixels, piece by piece;
- depth noise along the viewing ray, sigma(z, theta) from published fits,
  disparity quantisation (structured light) and lateral noise;
- flying pixels (time of flight): depth edges mixed with the background.

The pixels are back-projected into the tool's frame, the views merged, and
the result resampled to the asked density. Each pixel keeps the part label of
the source point that won it; normals are not kept (a scan's are estimated
later). ``scan_mesh`` triangulates the same views on their pixel grids, as a
scanner's own software writes a range image's mesh. Everything is seeded
(``ScanSpec.seed``): the same spec gives the same scan, bit for bit. The
cameras and the spec are :mod:`affordance_core.scanners`'.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.io import save_mesh
from affordance_core.scanners import ScanSpec

SURFEL_NEIGHBOURS = 8
"""A surfel's radius is its distance to this nearest neighbour: wide enough that a surface's disks close
up, so no back-side point shows through a gap in the front."""
SURFEL_RADIUS_CAP = 3.0  # ... at most this many median radii (a stray point must not paint a wall)
CANDIDATES_PER_CHUNK = 2_000_000  # (point, pixel) pairs tested at once: bounds memory, not a loop over points
MAX_SUPERSAMPLING = 12.0  # finest image asked for a density: 12x the camera's own resolution
FLYING_JUMP_M = 0.005  # a depth edge whose far side is this much deeper mixes the two (time of flight)
MESH_JUMP_PX = 4.0  # mesh: neighbours farther apart in depth than this many pixel footprints ...
MESH_JUMP_SIGMAS = 6.0  # ... plus this many noise sigmas and one quantisation step are a discontinuity


# ---------------------------------------------------------------- public API
def scan(cloud: ToolCloud, spec: ScanSpec) -> ToolCloud:
    """A scan-like copy of the cloud: the points the spec's cameras see, with their faults, in metres in
    the cloud's frame. Labels carried from the source (the point that won each pixel), no normals;
    named ``<name>@scan``, source unchanged. Raises ``ToolInputError`` if the cameras see nothing."""
    views, _ = _views_for_density(cloud, spec)
    points = np.vstack([v.points_m for v in views])
    labels = None if cloud.labels is None else np.concatenate([v.labels for v in views])
    if spec.n_points is not None and len(points) > spec.n_points:
        keep = np.sort(np.random.default_rng([spec.seed, 3]).choice(len(points), spec.n_points, replace=False))
        points = points[keep]
        labels = None if labels is None else labels[keep]
    return ToolCloud(points=points, labels=labels, name=f"{cloud.name}@scan", source=cloud.source)


def scan_mesh(cloud: ToolCloud, spec: ScanSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The same views triangulated on their pixel grids, as a scanner's software writes range images.

    Returns vertices (V, 3) m, faces (F, 3) int64 facing the camera, and per-vertex labels (V,) or None.
    Each 2x2 block of returned pixels gives two triangles, minus those that span a depth discontinuity
    (:data:`MESH_JUMP_PX` pixel footprints plus :data:`MESH_JUMP_SIGMAS` noise sigmas). The grid is as
    fine as ``n_points`` asks (no resampling: a mesh keeps its grid); unused pixels are dropped.
    """
    views, _ = _views_for_density(cloud, spec)
    scanner = spec.scanner
    vertices, faces, labels, offset = [], [], [], 0
    for view in views:
        grid = np.full(view.shape, -1, dtype=np.int64)
        grid[view.rows, view.cols] = np.arange(len(view.rows))
        depth = np.full(view.shape, np.nan)
        depth[view.rows, view.cols] = view.depth_m
        a, b, c, d = grid[:-1, :-1], grid[:-1, 1:], grid[1:, :-1], grid[1:, 1:]
        za, zb, zc, zd = depth[:-1, :-1], depth[:-1, 1:], depth[1:, :-1], depth[1:, 1:]
        z = np.fmax(np.fmax(za, zb), np.fmax(zc, zd))
        jump_m = (MESH_JUMP_PX * z / scanner.focal_px + MESH_JUMP_SIGMAS * scanner.depth_sigma_m(z)
                  + scanner.quantisation_step_m(z))
        tris = []
        # (a, d, b) and (a, c, d) wind anticlockwise as the camera sees them (image y points down).
        for corners, zs in (((a, d, b), (za, zd, zb)), ((a, c, d), (za, zc, zd))):
            ok = (corners[0] >= 0) & (corners[1] >= 0) & (corners[2] >= 0)
            spread = np.fmax(np.fmax(zs[0], zs[1]), zs[2]) - np.fmin(np.fmin(zs[0], zs[1]), zs[2])
            ok &= spread <= jump_m
            tris.append(np.column_stack([corner[ok] for corner in corners]))
        view_faces = np.vstack(tris)
        used = np.unique(view_faces)
        remap = np.full(len(view.rows), -1, dtype=np.int64)
        remap[used] = offset + np.arange(len(used))
        vertices.append(view.points_m[used])
        labels.append(None if view.labels is None else view.labels[used])
        faces.append(remap[view_faces])
        offset += len(used)
    faces_all = np.vstack(faces) if faces else np.zeros((0, 3), dtype=np.int64)
    if len(faces_all) == 0:
        raise ToolInputError(cloud.source or cloud.name, "the scan's pixels form no triangle")
    vertex_labels = None if cloud.labels is None else np.concatenate(labels)
    return np.vstack(vertices), faces_all, vertex_labels


def camera_positions_m(cloud: ToolCloud, spec: ScanSpec) -> np.ndarray:
    """The cameras' centres (n_views, 3), m, in the cloud's frame."""
    return np.array([rig.position_m for rig in _cameras(cloud, spec)])


# ---------------------------------------------------------------- views
@dataclass(frozen=True)
class _Camera:
    position_m: np.ndarray  # (3,)
    rotation: np.ndarray  # (3, 3): rows are the camera's x (right), y (down), z (forward) in the tool frame


@dataclass(frozen=True)
class _View:
    points_m: np.ndarray  # (M, 3) returned pixels in the tool frame
    labels: np.ndarray | None  # (M,)
    depth_m: np.ndarray  # (M,) measured depth
    rows: np.ndarray  # (M,) pixel row and column within the view's window
    cols: np.ndarray
    shape: tuple[int, int]  # the window's size, px


def _table_frame(cloud: ToolCloud, spec: ScanSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(up, long, across): the table's normal and the tool's long horizontal axis and its perpendicular."""
    if spec.up is None:
        up = np.eye(3)[int(np.argmin(cloud.extent_m))]
    else:
        up = np.asarray(spec.up)
    flat = cloud.points - cloud.points.mean(axis=0)
    flat = flat - np.outer(flat @ up, up)
    vectors = np.linalg.eigh(flat.T @ flat)[1]
    long = vectors[:, -1] - (vectors[:, -1] @ up) * up
    long /= np.linalg.norm(long)
    if long[np.argmax(np.abs(long))] < 0:  # a fixed sign, so azimuth 0 is reproducible
        long = -long
    return up, long, np.cross(up, long)


def _cameras(cloud: ToolCloud, spec: ScanSpec) -> list[_Camera]:
    up, long, across = _table_frame(cloud, spec)
    centre = 0.5 * (cloud.points.min(axis=0) + cloud.points.max(axis=0))
    first = spec.azimuth_deg if spec.azimuth_deg is not None else \
        float(np.random.default_rng([spec.seed, 0]).uniform(0.0, 360.0))
    elevation = np.radians(spec.elevation_deg)
    cameras = []
    for i in range(spec.n_views):
        azimuth = np.radians(first + 360.0 * i / spec.n_views)
        outward = np.cos(elevation) * (np.cos(azimuth) * long + np.sin(azimuth) * across) + np.sin(elevation) * up
        forward = -outward
        # Frame the tool's long axis across the image's width, as a person holding the camera would.
        right = long - (long @ forward) * forward
        if np.linalg.norm(right) < 1e-6:
            right = np.cross(up, forward)
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        cameras.append(_Camera(position_m=centre + spec.distance_m * outward,
                               rotation=np.vstack([right, down, forward])))
    return cameras


def _surfels(cloud: ToolCloud) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (N, 3), unoriented where estimated, and disk radii (N,), m."""
    tree = cKDTree(cloud.points)
    k = min(SURFEL_NEIGHBOURS + 1, len(cloud))
    distances, neighbours = tree.query(cloud.points, k=max(k, 2))
    radius = distances[:, -1]
    radius = np.minimum(radius, SURFEL_RADIUS_CAP * np.median(radius))
    if cloud.normals is not None:
        return cloud.normals, radius
    # The smallest principal axis of the 24 nearest points; a camera sees either side, so no orientation.
    _, neighbours = tree.query(cloud.points, k=min(24, len(cloud)))
    patch = cloud.points[neighbours] - cloud.points[neighbours].mean(axis=1, keepdims=True)
    return np.linalg.eigh(np.einsum("nki,nkj->nij", patch, patch))[1][:, :, 0], radius


def _hole_mask(points: np.ndarray, spec: ScanSpec) -> np.ndarray:
    """(N,) bool: source points inside the spec's holes, blobs of varied size about random centres."""
    if spec.hole_share <= 0 or spec.n_holes == 0:
        return np.zeros(len(points), dtype=bool)
    rng = np.random.default_rng([spec.seed, 1])
    centres = points[rng.choice(len(points), size=min(spec.n_holes, len(points)), replace=False)]
    sizes = rng.lognormal(0.0, 0.5, size=len(centres))
    reach = (np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2) / sizes).min(axis=1)
    return reach <= np.quantile(reach, spec.hole_share)


def _views_for_density(cloud: ToolCloud, spec: ScanSpec) -> tuple[list[_View], float]:
    """Every view, at the camera's resolution or finer when ``n_points`` asks for more pixels."""
    normals, radius = _surfels(cloud)
    holes = _hole_mask(cloud.points, spec)
    cameras = _cameras(cloud, spec)

    def render(supersampling: float) -> list[_View]:
        return [_render_view(cloud, normals, radius, holes, camera, spec, supersampling, index)
                for index, camera in enumerate(cameras)]

    supersampling = 1.0
    views = render(supersampling)
    for _ in range(3):
        count = sum(len(v.rows) for v in views)
        if count == 0:
            raise ToolInputError(cloud.source or cloud.name, "the scan's cameras see no point of the tool")
        if spec.n_points is None or count >= spec.n_points or supersampling >= MAX_SUPERSAMPLING:
            break
        # Pixels grow with the square of the linear resolution; aim 15% over, for the dropouts' luck.
        supersampling = min(MAX_SUPERSAMPLING, supersampling * np.sqrt(1.15 * spec.n_points / count))
        views = render(supersampling)
    count = sum(len(v.rows) for v in views)
    if spec.n_points is not None and count < spec.n_points:
        warnings.warn(f"{cloud.source or cloud.name}: the scan returns {count} points at {supersampling:g}x "
                      f"the camera's resolution, fewer than the {spec.n_points} asked", ToolDataWarning,
                      stacklevel=3)
    return views, supersampling


def _render_view(cloud: ToolCloud, normals: np.ndarray, radius: np.ndarray, holes: np.ndarray, camera: _Camera,
                 spec: ScanSpec, supersampling: float, index: int) -> _View:
    """One camera's returned pixels: z-buffered surfels, dropouts, noise, back-projection."""
    scanner = spec.scanner
    rng = np.random.default_rng([spec.seed, 2, index])
    focal = scanner.focal_px * supersampling
    width, height = int(round(scanner.width_px * supersampling)), int(round(scanner.height_px * supersampling))
    cx, cy = 0.5 * width, 0.5 * height
    p = (cloud.points - camera.position_m) @ camera.rotation.T
    n = normals @ camera.rotation.T
    front = p[:, 2] > 1e-6
    z = np.where(front, p[:, 2], np.inf)
    u, v = focal * p[:, 0] / z + cx, focal * p[:, 1] / z + cy
    radius_px = np.where(front, focal * radius / z, 0.0)
    inside = front & (u > -radius_px) & (u < width + radius_px) & (v > -radius_px) & (v < height + radius_px)
    if not inside.any():
        return _empty_view(cloud)
    reach = int(np.ceil(radius_px[inside].max())) + 1
    c0, c1 = max(0, int(np.floor(u[inside].min())) - reach), min(width, int(np.ceil(u[inside].max())) + reach + 1)
    r0, r1 = max(0, int(np.floor(v[inside].min())) - reach), min(height, int(np.ceil(v[inside].max())) + reach + 1)
    shape = (r1 - r0, c1 - c0)

    # z-buffer: every surfel against the pixels of its square stencil, nearest hit per pixel wins.
    offsets = np.arange(-reach, reach + 1)
    du, dv = (g.ravel() for g in np.meshgrid(offsets, offsets))
    members = np.flatnonzero(inside)
    chunk = max(1, CANDIDATES_PER_CHUNK // len(du))
    best_pixel, best_depth, best_point = [], [], []
    for start in range(0, len(members), chunk):  # chunks bound memory; each is vectorised
        idx = members[start:start + chunk]
        pu = np.floor(u[idx])[:, None].astype(np.int64) + du[None, :]
        pv = np.floor(v[idx])[:, None].astype(np.int64) + dv[None, :]
        rx, ry = (pu + 0.5 - cx) / focal, (pv + 0.5 - cy) / focal  # ray through the pixel centre: (rx, ry, 1)
        ni, pi = n[idx], p[idx]
        facing = ni[:, :1] * rx + ni[:, 1:2] * ry + ni[:, 2:3]
        plane = np.einsum("ij,ij->i", ni, pi)[:, None]
        # Depth where the ray meets the surfel's plane; edge-on surfels count as sprites at their own depth.
        safe = np.abs(facing) > 1e-3
        t = np.where(safe, plane / np.where(safe, facing, 1.0), pi[:, 2:3])
        miss2 = (t * rx - pi[:, :1]) ** 2 + (t * ry - pi[:, 1:2]) ** 2 + (t - pi[:, 2:3]) ** 2
        hit = (miss2 <= radius[idx, None] ** 2) & (t > 0) & (pu >= c0) & (pu < c1) & (pv >= r0) & (pv < r1)
        pixel = ((pv - r0) * shape[1] + (pu - c0))[hit]
        depth = t[hit]
        point = np.broadcast_to(idx[:, None], hit.shape)[hit]
        first = _nearest_per_pixel(pixel, depth)
        best_pixel.append(pixel[first])
        best_depth.append(depth[first])
        best_point.append(point[first])
    pixel, depth, point = np.concatenate(best_pixel), np.concatenate(best_depth), np.concatenate(best_point)
    first = _nearest_per_pixel(pixel, depth)
    pixel, depth, point = pixel[first], depth[first], point[first]
    rows, cols = pixel // shape[1], pixel % shape[1]

    # Dropouts: grazing incidence, holes (which still hide what is behind them), thin structures.
    ray = np.column_stack([(cols + c0 + 0.5 - cx) / focal, (rows + r0 + 0.5 - cy) / focal, np.ones(len(rows))])
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    incidence = np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", n[point], ray)), 0.0, 1.0))
    keep = (incidence <= np.radians(scanner.max_incidence_deg)) & ~holes[point]
    if scanner.min_width_px > 0 and spec.thin_loss > 0:
        keep &= ~_thin_pixels(rows, cols, keep, shape, scanner.min_width_px * supersampling, spec.thin_loss, rng)
    rows, cols, depth, point, ray, incidence = rows[keep], cols[keep], depth[keep], point[keep], ray[keep], \
        incidence[keep]

    # Noise along the ray, then disparity quantisation (the noise lives in the disparity a camera measures).
    correlation_px = scanner.noise_correlation_px * supersampling  # the camera's pixels, not the finer grid's
    depth = depth + scanner.depth_sigma_m(depth, incidence) * _smooth_normal(shape, correlation_px, rng)[rows, cols]
    if scanner.flying_pixel_share > 0:
        depth = _flying_pixels(rows, cols, depth, shape, (r0, c0), camera, cloud, spec, supersampling, rng,
                               (cx, cy, focal))
    if scanner.disparity_step_per_m > 0:
        step = scanner.disparity_step_per_m
        depth = 1.0 / (np.maximum(np.round(1.0 / (depth * step)), 1.0) * step)
    lateral = scanner.lateral_sigma_px * supersampling
    pu, pv = cols + c0 + 0.5, rows + r0 + 0.5
    if lateral > 0:
        pu = pu + lateral * _smooth_normal(shape, correlation_px, rng)[rows, cols]
        pv = pv + lateral * _smooth_normal(shape, correlation_px, rng)[rows, cols]
    local = np.column_stack([(pu - cx) / focal * depth, (pv - cy) / focal * depth, depth])
    points = camera.position_m + local @ camera.rotation
    labels = None if cloud.labels is None else cloud.labels[point]
    return _View(points_m=points, labels=labels, depth_m=depth, rows=rows, cols=cols, shape=shape)


def _empty_view(cloud: ToolCloud) -> _View:
    nothing = np.zeros(0, dtype=np.int64)
    return _View(points_m=np.zeros((0, 3)), labels=None if cloud.labels is None else nothing,
                 depth_m=np.zeros(0), rows=nothing, cols=nothing, shape=(1, 1))


def _smooth_normal(shape: tuple[int, int], length_px: float, rng: np.random.Generator) -> np.ndarray:
    """A standard normal field over the image (shape), smooth over ``length_px`` (Gaussian sigma, px).

    White noise blurred by a Gaussian, divided by the kernel's norm so every pixel keeps unit variance.
    """
    white = rng.standard_normal(shape)
    if length_px < 0.25:  # a narrower kernel is one pixel wide: white noise
        return white
    delta = np.zeros(2 * int(np.ceil(4.0 * length_px)) + 1)
    delta[len(delta) // 2] = 1.0
    kernel = ndimage.gaussian_filter1d(delta, length_px, mode="constant")
    return ndimage.gaussian_filter(white, length_px, mode="wrap") / float(np.sum(kernel ** 2))


def _nearest_per_pixel(pixel: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Indices of the nearest candidate of each pixel."""
    order = np.lexsort((depth, pixel))
    sorted_pixel = pixel[order]
    return order[np.r_[True, sorted_pixel[1:] != sorted_pixel[:-1]]] if len(order) else order


def _thin_pixels(rows, cols, keep, shape, width_px: float, loss: float, rng: np.random.Generator) -> np.ndarray:
    """(M,) bool: returned pixels of structures narrower than ``width_px`` that vanish.

    A morphological opening with a disk of that diameter keeps what the disk fits into; what it removes
    is too thin for the camera, and each connected piece of it vanishes with probability ``loss``, so a
    fork may lose some tines and keep others.
    """
    mask = np.zeros(shape, dtype=bool)
    mask[rows[keep], cols[keep]] = True
    r = 0.5 * width_px
    if r < 0.75:  # a disk under ~1.5 px is a single pixel: nothing is thinner
        return np.zeros(len(rows), dtype=bool)
    span = np.arange(-int(np.ceil(r)), int(np.ceil(r)) + 1)
    disk = span[:, None] ** 2 + span[None, :] ** 2 <= r * r
    thin = mask & ~ndimage.binary_opening(mask, structure=disk)
    pieces, count = ndimage.label(thin, structure=np.ones((3, 3)))
    lost = np.r_[False, rng.random(count) < loss]
    return lost[pieces[rows, cols]] & keep


def _flying_pixels(rows, cols, depth, shape, origin, camera: _Camera, cloud: ToolCloud, spec: ScanSpec,
                   supersampling: float, rng: np.random.Generator, intrinsics) -> np.ndarray:
    """Depths (M,) with ToF's mixed pixels: at a depth edge, a share of the near side's pixels take a depth
    between theirs and what lies behind (a deeper part of the tool, or the table)."""
    cx, cy, focal = intrinsics
    r0, c0 = origin
    up, _, _ = _table_frame(cloud, spec)
    table_height_m = float((cloud.points @ up).min())
    # Depth of the table along every pixel's ray (rays that never reach it see nothing behind).
    grid_r, grid_c = np.mgrid[0:shape[0], 0:shape[1]]
    ray = np.stack([(grid_c + c0 + 0.5 - cx) / focal, (grid_r + r0 + 0.5 - cy) / focal,
                    np.ones(shape)], axis=-1)
    down = ray @ (camera.rotation @ up)
    table = np.where(down < -1e-9, (table_height_m - camera.position_m @ up) / np.where(down < -1e-9, down, -1.0),
                     np.nan)
    behind = table.copy()
    behind[rows, cols] = depth
    # A native pixel straddles the edge: at finer resolutions, the band is that wide.
    size = 2 * int(np.ceil(supersampling)) + 1
    far = ndimage.maximum_filter(np.nan_to_num(behind, nan=-np.inf), size=size, mode="nearest")[rows, cols]
    edge = (far - depth > FLYING_JUMP_M) & np.isfinite(far)
    mixed = edge & (rng.random(len(depth)) < spec.scanner.flying_pixel_share)
    share = rng.random(len(depth))
    return np.where(mixed, depth + share * (np.where(np.isfinite(far), far, depth) - depth), depth)


def save_scan_mesh(cloud: ToolCloud, spec: ScanSpec, path) -> Path:
    """Scan the cloud as a mesh (:func:`scan_mesh`) and write it (``.ply`` with labels, or ``.obj``)."""
    vertices, faces, labels = scan_mesh(cloud, spec)
    return save_mesh(path, vertices, faces, labels, name=f"{cloud.name}@scan")
