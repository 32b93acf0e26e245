"""Fit one superquadric to a point cloud, robust to noise, outliers and partial views.

Residual: the radial distance of each point to the surface (Whaite & Ferrie
1991), ``d = |r| (1 - F^(-e1/2))`` in the canonical (untapered) part frame, as
:meth:`Superquadric.radial_distance`, divided by ``1/cos`` of the angle between
the ray and the level-set normal through the point, which makes it a
first-order Euclidean distance (the plain radial one rewards wrong shapes on
partial views). Points are a mixture of a Gaussian about the surface and a
uniform outlier density over the cloud's bounding box (after EMS, Liu et al.,
CVPR 2022). Each iteration is one E-step (inlier posteriors, noise scale,
outlier share) and one Levenberg-Marquardt step on the weighted squares, with
an analytic Jacobian of the factored distance (the factor's derivative
included: without it LM stalls short of the minimum, with e, a thin axis or a
one-sided view's depth still off). All hypotheses run as one vectorised batch:

1. search: the robust (trimmed) PCA frame with each of its three axes as the
   part z axis, from e = 1 and e = 0.4 (plus the same from the normals' centre
   when normals are given), untapered, on 256 points; the obliquity factor is
   frozen within each step (IRLS), which converges from far away;
2. the best start per z axis survives (3), now with tapering and the exact
   cost; a survivor left untapered by step 1 rarely finds a strong taper from
   zero, so each first restarts from (kx, ky) = (0, 0) and (+-0.5, +-0.5)
   for 5 iterations on 128 of the points and keeps its best start, then all
   three run on the 256 points;
3. the best survivor is challenged by its neighbours across the ridges of
   one-sided views (each semi-axis shrunk with the centre moved to either
   side, the taper flipped), 4 iterations each on the 256 points, judged on
   the refinement points;
4. the winner is refined on up to 1,500 points (a few hundred leave a
   one-sided view's depth and noisy shapes' e off) with the closest-point (Euclidean)
   distance instead of the first-order one, and returned clamped to the
   valid ranges (a > 0, e in [0.1, 2], |K| <= 1). The first-order distance
   is a good guide from far away but understates the distance of points
   near edges and corners, by up to a fifth on thin noisy parts, and fits
   exploit that: they come out rounder and larger (e towards 2). The
   closest point is tracked from iteration to iteration (see
   :func:`_euclidean`), which costs about twice a first-order iteration.

Every step is projected into the data's support: the centre stays inside the
box holding the points between their 1% and 99% quantiles along the cloud's
PCA axes, and each semi-axis at most that box's full width along the part
axis (the full width, not the half-width, since a one-sided view shows only
half of the part). One-sided views barely constrain the depth: moving the
centre back while growing the depth semi-axis keeps the visible surface in
place, and without the box such fits grow and slide away behind it.

Lengths are in metres; the optimisation runs on a normalised copy of the
cloud (centred on the median, unit RMS radius).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affordance_core.errors import ToolInputError
from affordance_core.superquadric import E_MAX, E_MIN, K_MAX, Superquadric

MIN_POINTS = 20
"""Fewest points accepted by :func:`fit_superquadric`."""

_SEARCH_POINTS = 256  # points per start in the search stage
_REFINE_POINTS = 1500  # points in the final refinement
_SEARCH_ITERS = 10  # iterations before pruning
_SURVIVOR_ITERS = 10  # iterations of the survivors on the search subset
_REFINE_ITERS = 4  # iterations of the winner on the refinement subset (closest-point distances)
_N_SURVIVORS = 3  # at most one per z axis
_K_STARTS = ((0.0, 0.0), (0.5, 0.5), (-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5))  # (kx, ky) each survivor restarts from
_TAPER_POINTS = 128  # points (the first of the search subset) for choosing each survivor's taper start
_TAPER_ITERS = 5  # iterations from each taper start before choosing
_ESCAPE_SHRINK = 0.7  # factor on a semi-axis in the winner's escape candidates
_ESCAPE_ITERS = 4  # iterations of the escape candidates before choosing
_E_STARTS = (1.0, 0.4)  # e1 = e2 of the starts: ellipsoid, rounded box
_OBLIQUITY = (0.2, 10.0)  # bounds on the radial-to-Euclidean distance factor
_K_FIT = 0.95  # tapering is kept just inside |K| <= 1 while fitting
_SUPPORT_MARGIN = 1.02  # semi-axes may exceed the inliers' farthest reach by this factor
_BOX_QUANTILE = 0.01  # the data box spans these quantiles of the points along their PCA axes
_TINY = 1e-9  # floor for coordinates and radii in normalised units
_SIGMA_MIN = 1e-3  # floor for the noise scale in normalised units
_OUTLIER_SHARE = (0.01, 0.5)  # bounds on the estimated outlier share
_LOG_A = (np.log(2e-3), np.log(5.0))  # bounds on log semi-axes in normalised units
_CLOSEST_STEP_SIZES = (1.0, 0.5)  # fractions of the tangent-plane step tried
_AXIS_PASSES = 2  # Newton passes for the surface point straight along a tapered part's z axis
_CLOSEST_STEPS = 1  # tangent-plane steps per closest-point call (each LM iteration goes on from the last)

# Parameter vector: log a1..a3, e1, e2, kx, ky, rotation increment w (3), translation t (3).
_N_PARAMS = 13
_TAPER = (5, 6)


@dataclass(frozen=True)
class SuperquadricFit:
    """A fitted superquadric and how well it explains the points.

    residual_m: median |radial distance| of the inlier points to the surface, m.
    inlier_fraction: share of points whose posterior inlier probability is > 0.5.
    n_points: number of input points.
    """

    superquadric: Superquadric
    residual_m: float
    inlier_fraction: float
    n_points: int


def fit_superquadric(points, normals=None, *, taper: bool = True, seed: int = 0) -> Superquadric:
    """The superquadric best explaining world points (N, 3), m; see :func:`fit_superquadric_report`."""
    return fit_superquadric_report(points, normals, taper=taper, seed=seed).superquadric


def fit_superquadric_report(points, normals=None, *, taper: bool = True, seed: int = 0) -> SuperquadricFit:
    """Fit one superquadric to world points (N, 3), m, with its fit quality.

    normals: optional outward unit normals (N, 3); they only seed one more
    start (centre where the normal lines meet). taper: also fit linear
    tapering kx, ky along the part z axis. seed: seeds the point subsets.
    Raises ToolInputError on too few, non-finite or degenerate (coincident or
    collinear) points.
    """
    pts, nrm = _validate(points, normals)
    rng = np.random.default_rng(seed)
    centre0 = np.median(pts, axis=0)
    unit = float(np.sqrt(np.mean(np.sum((pts - centre0) ** 2, axis=1))))
    x = (pts - centre0) / unit
    free = np.array([i for i in range(_N_PARAMS) if taper or i not in _TAPER])

    lo, hi = x.min(axis=0), x.max(axis=0)
    box_volume = float(np.prod(np.maximum(hi - lo, 1e-3 * (hi - lo).max())))
    search = x[_subset(len(x), _SEARCH_POINTS, rng)]

    frame = _robust_frame(search)
    theta, rot = _starts(frame, None if nrm is None else (x, nrm))
    model = _Model(theta, rot, box_volume, _data_box(x, frame[1]))
    model.run(search, free[~np.isin(free, _TAPER)], _SEARCH_ITERS)  # tapering would soak up early misfit
    # Tapering (fitted from here on) tells the z axis apart, so keep the best start per z axis.
    nll = model.nll(search)
    groups = nll.reshape(-1, len(_E_STARTS))  # starts come in groups of e values per (centre, z axis)
    keep = np.arange(len(groups)) * len(_E_STARTS) + np.argmin(groups, axis=1)
    keep = keep[np.argsort(nll[keep])][:_N_SURVIVORS]
    model = model.take(keep)
    if taper:
        model = _taper_starts(model, search[:_TAPER_POINTS], free)
    model.run(search, free, _SURVIVOR_ITERS, frozen=False)
    best = int(np.argmin(model.nll(search)))
    refine = x[_subset(len(x), _REFINE_POINTS, rng)]
    model = _escape(model.take(np.array([best])), search, refine, free, taper)
    model.run(refine, free, _REFINE_ITERS, frozen=False, euclidean=True)

    sq = _to_superquadric(model.theta[0], model.rot[0], centre0, unit)
    distance = sq.radial_distance(pts)
    inlier = model.posterior(x)[0] > 0.5
    residual = float(np.median(np.abs(distance[inlier]))) if inlier.any() else float(np.median(np.abs(distance)))
    return SuperquadricFit(sq, residual, float(inlier.mean()), len(pts))


# ---------------------------------------------------------------- input
def _validate(points, normals) -> tuple[np.ndarray, np.ndarray | None]:
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as err:
        raise ToolInputError(None, f"points must be an (N, 3) array of numbers: {err}") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ToolInputError(None, f"points must have shape (N, 3), got {pts.shape}")
    if len(pts) < MIN_POINTS:
        raise ToolInputError(None, f"need at least {MIN_POINTS} points to fit a superquadric, got {len(pts)}")
    if not np.all(np.isfinite(pts)):
        raise ToolInputError(None, f"points contain {int(np.sum(~np.isfinite(pts).all(axis=1)))} non-finite (NaN or inf) rows")
    spread = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    if spread[0] <= 1e-12 * max(1.0, float(np.abs(pts).max())) * np.sqrt(len(pts)):
        raise ToolInputError(None, "points are degenerate: all points coincide")
    if spread[1] <= 1e-6 * spread[0]:
        raise ToolInputError(None, "points are degenerate: all points lie on one line")
    nrm = None
    if normals is not None:
        try:
            nrm = np.asarray(normals, dtype=float)
        except (TypeError, ValueError) as err:
            raise ToolInputError(None, f"normals must be an (N, 3) array of numbers: {err}") from None
        if nrm.shape != pts.shape:
            raise ToolInputError(None, f"normals must have the points' shape {pts.shape}, got {nrm.shape}")
        if not np.all(np.isfinite(nrm)):
            raise ToolInputError(None, "normals contain non-finite (NaN or inf) values")
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        if np.any(length < 1e-9):
            raise ToolInputError(None, "normals contain zero-length vectors")
        nrm = nrm / length
    return pts, nrm


def _subset(n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    return np.arange(n) if n <= k else rng.choice(n, size=k, replace=False)


# --------------------------------------------------------------- starts
def _robust_frame(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, axes (columns, by descending spread) and half-extents of the bulk of the points."""
    keep = np.ones(len(x), dtype=bool)
    for _ in range(2):  # trim the farthest points (outliers) by Mahalanobis distance
        centre = np.median(x[keep], axis=0)
        cov = np.cov((x[keep] - centre).T) + 1e-9 * np.eye(3)
        m = np.einsum("ni,ij,nj->n", x - centre, np.linalg.inv(cov), x - centre)
        keep = m <= np.quantile(m, 0.8)
    bulk = x[keep]
    centre = 0.5 * np.quantile(bulk, [0.02, 0.98], axis=0).sum(axis=0)
    _, vecs = np.linalg.eigh(np.cov((bulk - centre).T))
    axes = vecs[:, ::-1]
    proj = (bulk - centre) @ axes
    lo, hi = np.quantile(proj, [0.01, 0.99], axis=0)
    centre = centre + axes @ (0.5 * (lo + hi))
    half = np.maximum(0.5 * (hi - lo), 0.02 * (hi - lo).max())
    return centre, axes, half


def _starts(frame: tuple, with_normals: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
    """Start parameters (S, 13) and rotations (S, 3, 3) from a :func:`_robust_frame`."""
    centre, axes, half = frame
    centres = [centre]
    if with_normals is not None:
        centres.append(_normal_centre(*with_normals, centre))
    thetas, rots = [], []
    for c in centres:
        for z_axis in range(3):
            order = [(z_axis + 1) % 3, (z_axis + 2) % 3, z_axis]
            rot = axes[:, order].copy()
            if np.linalg.det(rot) < 0:
                rot[:, 0] = -rot[:, 0]
            for e in _E_STARTS:
                theta = np.zeros(_N_PARAMS)
                theta[0:3] = np.log(half[order])
                theta[3:5] = e
                theta[10:13] = c
                thetas.append(theta)
                rots.append(rot)
    return np.array(thetas), np.array(rots)


def _normal_centre(x: np.ndarray, n: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Least-squares meeting point of the lines ``x_i + s n_i``."""
    proj = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    lhs, rhs = proj.sum(axis=0), np.einsum("nij,nj->i", proj, x)
    if np.linalg.cond(lhs) > 1e8:
        return fallback
    return np.linalg.solve(lhs, rhs)


def _data_box(x: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, axes (columns) and half-widths of the box holding the points between quantiles."""
    proj = x @ axes
    lo, hi = np.quantile(proj, [_BOX_QUANTILE, 1.0 - _BOX_QUANTILE], axis=0)
    return axes @ (0.5 * (lo + hi)), axes, np.maximum(0.5 * (hi - lo), 1e-3 * (hi - lo).max())


def _taper_starts(model: "_Model", x: np.ndarray, free: np.ndarray) -> "_Model":
    """Each hypothesis restarted from the tapers in _K_STARTS, briefly fitted on x; the best start of each."""
    n, k = len(model.theta), len(_K_STARTS)
    model = model.take(np.repeat(np.arange(n), k))
    model.theta[:, 5:7] = np.tile(np.array(_K_STARTS), (n, 1))
    # Without the factors' derivative: the starts stay apart (with it, strong
    # opposite tapers, kx = -ky, fall back to a wrong start within these iterations).
    model.run(x, free, _TAPER_ITERS, frozen=False, exact=False)
    nll = model.nll(x).reshape(n, k)
    return model.take(np.arange(n) * k + np.argmin(nll, axis=1))


def _escape(model: "_Model", x: np.ndarray, judge: np.ndarray, free: np.ndarray, taper: bool) -> "_Model":
    """One hypothesis, or the best of its neighbours across known ridges, briefly
    fitted on x, if that explains the larger subset judge better (256 points
    often prefer a wrong taper traded against e1).

    One-sided views leave minima apart: the visible surface fits a thin part or
    a thicker one slid back from it, and a tapered part or the same tapered the
    other way round (which end is wide). So each semi-axis is tried shrunk with
    the centre moved towards either side, and the taper flipped. The incumbent
    is not fitted further here (extra iterations on this subset let open-ended
    parts of real scans run past their points).
    """
    theta, rot = model.theta[0], model.rot[0]
    a = np.exp(theta[0:3])
    cands = []
    if taper:
        cands.append(np.concatenate([theta[:5], -theta[5:7], theta[7:]]))
    for i in range(3):
        for side in (-1.0, 1.0):
            c = theta.copy()
            c[i] += np.log(_ESCAPE_SHRINK)
            c[10:13] += side * (1.0 - _ESCAPE_SHRINK) * a[i] * rot[:, i]
            cands.append(c)
    out = _Model(np.array(cands), np.repeat(rot[None], len(cands), axis=0), model.box_volume, model.box)
    out.run(x, free, _ESCAPE_ITERS, frozen=False)
    nll = out.nll(x)
    best = out.take(np.array([int(np.argmin(nll))]))
    return best if best.nll(judge)[0] < model.nll(judge)[0] else model


# ---------------------------------------------------------------- model
class _Model:
    """A batch of S superquadric hypotheses with their mixture parameters, in normalised units."""

    def __init__(self, theta: np.ndarray, rot: np.ndarray, box_volume: float, box: tuple):
        s = len(theta)
        self.theta, self.rot = theta.copy(), rot.copy()
        self.box_volume, self.box = box_volume, box  # box: centre, axes, half-widths of the data box
        self.sigma2 = np.full(s, np.nan)
        self.outlier = np.full(s, 0.1)
        self.damping = np.full(s, 1e-2)

    def take(self, idx: np.ndarray) -> "_Model":
        out = _Model(self.theta[idx], self.rot[idx], self.box_volume, self.box)
        out.sigma2, out.outlier, out.damping = self.sigma2[idx], self.outlier[idx], self.damping[idx]
        return out

    def _log_densities(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # The inlier density is N(d; 0, sigma) per unit area of a surface of fixed area
        # (the normalised cloud's, ~4 pi): a model-dependent area would reward shrinking.
        sigma2 = self.sigma2[:, None]
        log_in = (np.log1p(-self.outlier) - np.log(4.0 * np.pi))[:, None] - 0.5 * np.log(2 * np.pi * sigma2) - r**2 / (2 * sigma2)
        log_out = np.log(self.outlier / self.box_volume)[:, None]
        return log_in, np.broadcast_to(log_out, r.shape)

    def _estep(self, r: np.ndarray) -> np.ndarray:
        if np.isnan(self.sigma2).any():
            self.sigma2 = np.maximum(np.mean(r**2, axis=1), _SIGMA_MIN**2)
        log_in, log_out = self._log_densities(r)
        z = 1.0 / (1.0 + np.exp(np.clip(log_out - log_in, -50, 50)))
        self.sigma2 = np.maximum(np.sum(z * r**2, axis=1) / np.maximum(z.sum(axis=1), 1e-12), _SIGMA_MIN**2)
        self.outlier = np.clip(1.0 - z.mean(axis=1), *_OUTLIER_SHARE)
        return z

    def posterior(self, x: np.ndarray) -> np.ndarray:
        r = _distances(self.theta, self.rot, x)
        log_in, log_out = self._log_densities(r)
        return 1.0 / (1.0 + np.exp(np.clip(log_out - log_in, -50, 50)))

    def nll(self, x: np.ndarray) -> np.ndarray:
        """Mean negative log-likelihood of the points under each hypothesis."""
        r = _distances(self.theta, self.rot, x)
        log_in, log_out = self._log_densities(r)
        return -np.mean(np.logaddexp(log_in, log_out), axis=1)

    def run(self, x: np.ndarray, free: np.ndarray, iters: int, frozen: bool = True, exact: bool = True,
            euclidean: bool = False) -> None:
        """``iters`` EM iterations, each an E-step and one Levenberg-Marquardt step.

        frozen: the distance factors are held within a step (like IRLS weights),
        which converges from far away but to a point that is not the cost's
        minimum. Otherwise steps are kept only if they lower the exact cost, and
        with exact the Jacobian is that of the factored distance itself. Without
        the factors' derivative the Gauss-Newton step is no descent direction of
        the exact cost near its minimum, and LM stalls there (damping at its cap)
        with e, a thin axis or the depth of a one-sided view still far off.
        euclidean: the residual is the closest-point distance (:func:`_euclidean`)
        instead of the first-order one, with its own Jacobian (``exact`` does not
        apply); about twice the cost per iteration. A trial step's closest points
        have had one more search step than the current ones, which favours the
        step slightly.
        """
        exact = exact and not frozen

        def evaluate(theta, rot, start):
            if euclidean:
                dist, jac, reach, start = _euclidean(theta, rot, x, start)
                return dist, np.ones_like(dist), jac, reach, start
            return (*_residuals(theta, rot, x, exact=exact), None)

        d, factor, jac, reach, start = evaluate(self.theta, self.rot, None)
        eye = np.eye(len(free))
        for _ in range(iters):
            z = self._estep(d * factor)
            support = _support(reach, z)
            # Residual r = factor * d with Jacobian jac (exact), or d weighted by factor^2 (frozen).
            weight, r = (z, d * factor) if exact else (z * factor**2, d)
            jf = jac if len(free) == _N_PARAMS else jac[:, :, free]
            jw = jf * weight[:, :, None]
            jtj = np.swapaxes(jw, 1, 2) @ jf
            grad = (np.swapaxes(jw, 1, 2) @ r[:, :, None])[..., 0]
            cost = np.sum(weight * r**2, axis=1)
            diag = np.einsum("spp->sp", jtj)
            lhs = jtj + self.damping[:, None, None] * (diag[:, :, None] * eye + 1e-9 * eye)
            step = np.zeros_like(self.theta)
            step[:, free] = -np.linalg.solve(lhs, grad[:, :, None])[:, :, 0]
            theta_new, rot_new = _apply_step(self.theta, self.rot, step, self.box, support)
            d_new, factor_new, jac_new, reach_new, start_new = evaluate(theta_new, rot_new, start)
            new_factor = factor if frozen else factor_new
            better = np.sum(z * (new_factor * d_new) ** 2, axis=1) < cost
            if better.all():
                self.theta, self.rot, d, factor, jac, reach, start = theta_new, rot_new, d_new, factor_new, jac_new, reach_new, start_new
            elif better.any():
                self.theta = np.where(better[:, None], theta_new, self.theta)
                self.rot = np.where(better[:, None, None], rot_new, self.rot)
                d = np.where(better[:, None], d_new, d)
                factor = np.where(better[:, None], factor_new, factor)
                jac = np.where(better[:, None, None], jac_new, jac)
                reach = np.where(better[:, None, None], reach_new, reach)
                if start is not None:
                    start = np.where(better[:, None, None], start_new, start)
            self.damping = np.clip(np.where(better, self.damping / 3.0, self.damping * 4.0), 1e-7, 1e7)


def _distances(theta: np.ndarray, rot: np.ndarray, x: np.ndarray) -> np.ndarray:
    """First-order Euclidean distances (S, N) of points x (N, 3) to S superquadrics."""
    d, factor, _, _ = _residuals(theta, rot, x, jac=False)
    return d * factor


def _apply_step(theta: np.ndarray, rot: np.ndarray, step: np.ndarray, box: tuple,
                support: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """theta + step projected into the valid ranges, the data box (centre inside it, each
    semi-axis at most the box's full width along that part axis) and the inliers' support
    (log semi-axis caps, (S, 3), see :func:`_support`)."""
    new = theta + step
    new_rot = rot @ _rotvec_to_matrix(step[:, 7:10])
    box_centre, box_axes, box_half = box
    width = 2.0 * np.abs(np.swapaxes(new_rot, 1, 2) @ box_axes) @ box_half  # (S, 3) per part axis
    new[:, 0:3] = np.minimum(np.clip(new[:, 0:3], *_LOG_A), np.minimum(np.log(width), support))
    inside = np.clip((new[:, 10:13] - box_centre) @ box_axes, -box_half, box_half)
    new[:, 10:13] = box_centre + inside @ box_axes.T
    new[:, 3:5] = np.clip(new[:, 3:5], E_MIN, E_MAX)
    new[:, 5:7] = np.clip(new[:, 5:7], -_K_FIT, _K_FIT)
    new[:, 7:10] = 0.0
    return new, new_rot


def _rotvec_to_matrix(w: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vectors (S, 3) to matrices (S, 3, 3)."""
    angle = np.linalg.norm(w, axis=1)
    k = w / np.where(angle > 0, angle, 1.0)[:, None]
    cross = np.zeros((len(w), 3, 3))
    cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    cross = cross - cross.transpose(0, 2, 1)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3)[None] + s * cross + (1.0 - c) * (cross @ cross)


def _canonical(theta: np.ndarray, rot: np.ndarray, x: np.ndarray):
    """Part-frame points q (S, N, 3) of points x (N, 3) or (S, N, 3), z/a3, the raw taper
    factors and the untapered coordinates."""
    q = ((x[None] if x.ndim == 2 else x) - theta[:, None, 10:13]) @ rot
    tz = q[..., 2] / np.exp(theta[:, 2:3])
    fx_raw, fy_raw = theta[:, 5:6] * tz + 1.0, theta[:, 6:7] * tz + 1.0
    canonical = (q[..., 0] / np.maximum(fx_raw, 1e-6), q[..., 1] / np.maximum(fy_raw, 1e-6), q[..., 2])
    return q, tz, fx_raw, fy_raw, canonical


def _log_terms(theta: np.ndarray, cx: np.ndarray, cy: np.ndarray, cz: np.ndarray):
    """At canonical coordinates (S, N) each: |c| + tiny per axis, the exponent-scaled logs
    lx, ly, lz of |c|/a, log u = log(e^lx + e^ly), A = (e2/e1) log u and log F = log(e^A + e^lz)."""
    e1, e2 = theta[:, 3:4], theta[:, 4:5]
    ax, ay, az = np.abs(cx) + _TINY, np.abs(cy) + _TINY, np.abs(cz) + _TINY
    lx = (2.0 / e2) * (np.log(ax) - theta[:, 0:1])
    ly = (2.0 / e2) * (np.log(ay) - theta[:, 1:2])
    lz = (2.0 / e1) * (np.log(az) - theta[:, 2:3])
    log_u = np.logaddexp(lx, ly)
    big_a = (e2 / e1) * log_u
    return (ax, ay, az), (lx, ly, lz), log_u, big_a, np.logaddexp(big_a, lz)


def _log_f(theta: np.ndarray, c: np.ndarray) -> np.ndarray:
    """log F (S, N) at canonical points c (S, N, 3)."""
    return _log_terms(theta, c[..., 0], c[..., 1], c[..., 2])[4]


def _onto_surface(theta: np.ndarray, c: np.ndarray, log_f: np.ndarray | None = None) -> np.ndarray:
    """Canonical points c (S, N, 3) scaled onto the surface along their canonical rays from the
    centre (a point at the centre goes to the end of the z axis)."""
    at_centre = np.sum(c * c, axis=-1) < _TINY
    c = np.where(at_centre[..., None], np.array([0.0, 0.0, 1.0]), c)
    if log_f is None or at_centre.any():
        log_f = _log_f(theta, c)
    return c * np.exp(-0.5 * theta[:, 3:4] * log_f)[..., None]


def _along_axes(theta: np.ndarray, q: np.ndarray, c: np.ndarray) -> list[np.ndarray]:
    """The surface points (S, N, 3, canonical) reached from part-frame points q (S, N, 3), of
    canonical coordinates c, along each part axis (NaN where that line misses the surface).

    A point inside a thin part near its mid-plane sees the rim along its ray, where the
    tangent-plane steps cannot move; the nearest face is straight along the thin axis.
    Along x or y the taper factor stays put; along z it changes with z, so z is found by
    Newton's method on log F from the untapered answer, and put back on the surface along
    its ray.
    """
    e1, e2 = theta[:, 3:4], theta[:, 4:5]
    a = np.exp(theta[:, None, 0:3])
    exponent = np.stack([2.0 / e2, 2.0 / e2, 2.0 / e1], axis=-1)
    feet = []
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        power = (np.abs(c) / a) ** exponent
        room = np.maximum(1.0 - power[..., 2], 0.0) ** (e1 / e2)  # the xy term's share left by z
        for axis in (0, 1):
            end = a[..., axis] * (room - power[..., 1 - axis]) ** (0.5 * e2)
            foot = c.copy()
            foot[..., axis] = np.where(c[..., axis] < 0.0, -end, end)
            feet.append(foot)

        def on_z_line(z: np.ndarray) -> np.ndarray:  # the canonical point of q's z line at part-frame z
            t = z / a[..., 2]
            return np.stack([q[..., 0] / np.maximum(theta[:, 5:6] * t + 1.0, 1e-6),
                             q[..., 1] / np.maximum(theta[:, 6:7] * t + 1.0, 1e-6), z], axis=-1)

        u = power[..., 0] + power[..., 1]
        z = np.where(c[..., 2] < 0.0, -1.0, 1.0) * a[..., 2] * (1.0 - u ** (e2 / e1)) ** (0.5 * e1)
        missed = np.isnan(z)
        z = np.nan_to_num(z)
        for _ in range(_AXIS_PASSES):  # Newton on log F along the part's z line through q
            foot = on_z_line(z)
            slope = (2.0 / e1) * _log_f_gradient(theta, foot)[..., 2]
            step = _log_f(theta, foot) / np.where(np.abs(slope) > _TINY, slope, np.inf)
            z = np.clip(z - step, -a[..., 2], a[..., 2])
    feet.append(np.where(missed[..., None], np.nan, _onto_surface(theta, on_z_line(z))))
    return feet


def _deformed(theta: np.ndarray, rot: np.ndarray, c: np.ndarray) -> np.ndarray:
    """World points (S, N, 3) of canonical points c (S, N, 3): tapered, rotated and placed."""
    t = c[..., 2] / np.exp(theta[:, 2:3])
    part = np.stack([c[..., 0] * (theta[:, 5:6] * t + 1.0), c[..., 1] * (theta[:, 6:7] * t + 1.0), c[..., 2]], axis=-1)
    return part @ np.swapaxes(rot, 1, 2) + theta[:, None, 10:13]


def _log_f_gradient(theta: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Gradient (S, N, 3) of (e1/2) log F in the (tapered) part frame at canonical points c (S, N, 3);
    the chain through the taper is that of :func:`_residuals`."""
    kx, ky = theta[:, 5:6], theta[:, 6:7]
    a3 = np.exp(theta[:, 2:3])
    (ax, ay, az), (lx, _, _), log_u, big_a, log_f = _log_terms(theta, c[..., 0], c[..., 1], c[..., 2])
    w_a = np.exp(big_a - log_f)
    w_x = np.exp(lx - log_u)
    sign = np.sign(c)
    gfx, gfy, gfz = w_a * w_x * sign[..., 0] / ax, w_a * (1.0 - w_x) * sign[..., 1] / ay, (1.0 - w_a) * sign[..., 2] / az
    fx, fy = np.maximum(kx * c[..., 2] / a3 + 1.0, 1e-6), np.maximum(ky * c[..., 2] / a3 + 1.0, 1e-6)
    taper_z = gfx * (c[..., 0] / fx) * kx + gfy * (c[..., 1] / fy) * ky
    return np.stack([gfx / fx, gfy / fy, gfz - taper_z / a3], axis=-1)


def _surface_normals(theta: np.ndarray, rot: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Unit outward world normals (S, N, 3) at the surface points of canonical coordinates c (S, N, 3)."""
    g = _log_f_gradient(theta, c) @ np.swapaxes(rot, 1, 2)
    return g / np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), _TINY)


def _euclidean(theta: np.ndarray, rot: np.ndarray, x: np.ndarray, start: np.ndarray | None = None):
    """Signed Euclidean distances (S, N) of points x (N, 3) to S superquadrics (> 0 outside),
    in the units of x, their Jacobian (S, N, 13), the reach (as :func:`_residuals`) and the
    canonical closest points (S, N, 3), the start of the next call.

    The closest point starts as the nearest of: the surface point on the canonical ray
    from the centre through x, ``start`` (the last call's closest points, canonical, so
    they move with the part) put back on the surface along its ray, and, on a cold call,
    the surface points straight along each canonical axis from x. Then each step moves it
    towards the foot of x on its tangent plane, puts it back on the surface along its
    ray, and keeps it only if it is nearer (_CLOSEST_STEPS a call). So the distance is
    that to a surface point: it never understates the exact one, which the first-order
    distance does near edges (and fits then exploit it). At the closest point p the
    distance's derivative is that of the radial distance d at p, held fixed in the world,
    over |grad d| (envelope theorem), here unclipped.
    """
    q, _, _, _, canonical = _canonical(theta, rot, x)
    canonical = np.stack(canonical, axis=-1)
    log_f = _log_f(theta, canonical)
    candidates = [_onto_surface(theta, canonical, log_f)]
    candidates += _along_axes(theta, q, canonical) if start is None else [_onto_surface(theta, start)]
    c, p, dist = _nearest_of(theta, rot, x, candidates)
    for _ in range(_CLOSEST_STEPS):
        normal = _surface_normals(theta, rot, c)
        step = (x[None] - p) - np.sum((x[None] - p) * normal, axis=-1, keepdims=True) * normal
        steps = [_onto_surface(theta, np.stack(_canonical(theta, rot, p + size * step)[4], axis=-1))
                 for size in _CLOSEST_STEP_SIZES]
        c, p, dist = _nearest_of(theta, rot, x, steps, (c, p, dist))
    _, inv_norm, jac, _ = _residuals(theta, rot, p, clip_factor=False)
    return np.where(log_f < 0.0, -dist, dist), jac * inv_norm[..., None], np.abs(canonical) + _TINY, c


def _nearest_of(theta, rot, x, candidates, best=None):
    """Of canonical surface points (each (S, N, 3), NaN where missing), and of ``best`` (c, p, dist)
    if given, the nearest to x per point: canonical points, world points and distances."""
    for cand in candidates:
        p_new = _deformed(theta, rot, cand)
        dist_new = _norm(x[None] - p_new)
        if best is None:
            best = cand, p_new, dist_new
            continue
        closer = dist_new < best[2]  # False where the candidate is NaN
        best = (np.where(closer[..., None], cand, best[0]), np.where(closer[..., None], p_new, best[1]),
                np.where(closer, dist_new, best[2]))
    return best


def _support(reach: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Log of the largest semi-axes (S, 3) the inlier points support, per hypothesis,
    from the points' absolute canonical coordinates reach (S, N, 3) and posteriors z (S, N).

    A superquadric reaches exactly a_i along its axis i, and its extreme points
    (or faces) there are seen from any view with a component along that axis,
    so the inliers' farthest canonical coordinate bounds a_i. This stops a part
    whose end is open (cut from a neighbour, or buried in one) from running on
    past its points, which the distance cost alone allows for free.
    """
    reach = np.where((z > 0.5)[..., None], reach, 0.0).max(axis=1)
    return np.where(reach > 0, np.log(np.maximum(reach, _TINY) * _SUPPORT_MARGIN), np.inf)


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norms along the last axis (S, N, 3) -> (S, N)."""
    return np.sqrt(np.einsum("snk,snk->sn", v, v))


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross products along the last axis (np.cross is several times slower on small batches)."""
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                     u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def _residuals(theta: np.ndarray, rot: np.ndarray, x: np.ndarray, jac: bool = True, exact: bool = False,
               clip_factor: bool = True):
    """Radial distances d (S, N) of points x (N, 3) to S superquadrics, the factors (S, N)
    turning them into first-order Euclidean distances, and the Jacobian (S, N, 13) of d,
    or with exact of factor * d. clip_factor: the factor is bounded as _OBLIQUITY says
    (otherwise only kept finite: on the surface it is exactly 1/|grad d|).

    The Jacobian's rotation columns are for a small rotation ``rot @ exp([w]x)``.
    """
    a = np.exp(theta[:, 0:3])[:, None, :]
    e1 = theta[:, 3:4]
    kx, ky = theta[:, 5:6], theta[:, 6:7]
    a3 = a[..., 2]
    q, tz, fx_raw, fy_raw, (cx, cy, cz) = _canonical(theta, rot, x)
    fx, fy = np.maximum(fx_raw, 1e-6), np.maximum(fy_raw, 1e-6)
    (ax, ay, az), (lx, ly, lz), log_u, big_a, log_f = _log_terms(theta, cx, cy, cz)
    rho = np.sqrt(cx**2 + cy**2 + cz**2 + _TINY**2)
    h = rho * np.exp(-0.5 * e1 * log_f)  # distance from the centre to the surface along the ray
    d = rho - h
    w_a = np.exp(big_a - log_f)
    w_b = 1.0 - w_a
    w_x = np.exp(lx - log_u)
    w_y = 1.0 - w_x
    radial = (1.0 - h / rho) / rho
    sx, sy, sz = np.sign(cx), np.sign(cy), np.sign(cz)
    # (e1/2) grad log F in the canonical frame; times rho it is 1/cos of the ray-normal angle.
    gfx, gfy, gfz = w_a * w_x * sx / ax, w_a * w_y * sy / ay, w_b * sz / az
    live_x, live_y = fx_raw > 1e-6, fy_raw > 1e-6
    dfx, dfy = np.where(live_x, cx / fx, 0.0), np.where(live_y, cy / fy, 0.0)  # -dX/dfx, -dY/dfy
    d_cx, d_cy, d_cz = radial * cx + h * gfx, radial * cy + h * gfy, radial * cz + h * gfz
    taper_z = d_cx * dfx * kx + d_cy * dfy * ky
    g = np.stack([d_cx / fx, d_cy / fy, d_cz - taper_z / a3], axis=-1)  # gradient of d in the part frame
    # The radial distance overstates the Euclidean one by 1/cos of the ray-normal
    # angle, which lets partial views pull the centre off. Divide by that factor,
    # |grad d| on the surface, computed from the level set through the point (so
    # it is constant along each ray); see _factor_jacobian for its derivative.
    tz_f = gfx * dfx * kx + gfy * dfy * ky
    obliquity = rho * np.sqrt((gfx / fx) ** 2 + (gfy / fy) ** 2 + (gfz - tz_f / a3) ** 2)
    inv_norm = 1.0 / (np.clip(obliquity, *_OBLIQUITY) if clip_factor else np.maximum(obliquity, _TINY))
    reach = np.stack([ax, ay, az], axis=-1)
    if not jac:
        return d, inv_norm, None, reach

    out = np.empty(d.shape + (_N_PARAMS,))
    out[..., 0] = -h * w_a * w_x
    out[..., 1] = -h * w_a * w_y
    out[..., 2] = -h * w_b + taper_z * tz
    ent_ab = -(w_a * (big_a - log_f) + w_b * (lz - log_f))
    ent_xy = -(w_x * (lx - log_u) + w_y * (ly - log_u))
    out[..., 3] = 0.5 * h * ent_ab
    out[..., 4] = 0.5 * h * w_a * ent_xy
    out[..., 5] = -d_cx * dfx * tz
    out[..., 6] = -d_cy * dfy * tz
    out[..., 7:10] = _cross(g, q)
    out[..., 10:13] = -g @ np.swapaxes(rot, 1, 2)
    if exact:
        out = out * inv_norm[..., None] + d[..., None] * _factor_jacobian(
            theta, rot, q, tz, (cx, cy, cz), (fx, fy), (live_x, live_y), (ax, ay, az), (lx, ly, lz, log_u),
            (w_a, w_b, w_x, w_y), (gfx, gfy, gfz), (dfx, dfy), rho, obliquity, inv_norm)
    return d, inv_norm, out, reach


def _factor_jacobian(theta, rot, q, tz, c, f, live, abs_c, logs, w, gf, df, rho, obliquity, inv_norm) -> np.ndarray:
    """Jacobian (S, N, 13) of the distance factor 1/obliquity, by reverse differentiation
    of :func:`_residuals`' obliquity from the intermediates it passes in."""
    (cx, cy, cz), (fx, fy), (live_x, live_y), (ax, ay, az) = c, f, live, abs_c
    (lx, ly, lz, log_u), (w_a, w_b, w_x, w_y), (gfx, gfy, gfz), (dfx, dfy) = logs, w, gf, df
    e1, e2, kx, ky = theta[:, 3:4], theta[:, 4:5], theta[:, 5:6], theta[:, 6:7]
    a3 = np.exp(theta[:, 2:3])
    ux, uy, uz = np.sign(cx) / ax, np.sign(cy) / ay, np.sign(cz) / az
    t_f = gfx * dfx * kx + gfy * dfy * ky
    gqx, gqy, gqz = gfx / fx, gfy / fy, gfz - t_f / a3  # gradient of (e1/2) log F in the part frame
    norm = np.maximum(np.sqrt(gqx**2 + gqy**2 + gqz**2), 1e-300)
    # Adjoints (b_*) of obliquity = rho * norm, back through the level-set gradient ...
    b_gqx, b_gqy, b_gqz = (rho / norm) * gqx, (rho / norm) * gqy, (rho / norm) * gqz
    b_t = -b_gqz / a3
    b_la3 = b_gqz * t_f / a3
    b_gfx, b_gfy, b_gfz = b_gqx / fx + b_t * dfx * kx, b_gqy / fy + b_t * dfy * ky, b_gqz
    b_dfx, b_dfy = b_t * gfx * kx, b_t * gfy * ky
    b_kx, b_ky = b_t * gfx * dfx, b_t * gfy * dfy
    b_cx, b_cy = np.where(live_x, b_dfx / fx, 0.0), np.where(live_y, b_dfy / fy, 0.0)
    b_fx = -b_gqx * gfx / fx**2 - np.where(live_x, b_dfx * cx / fx**2, 0.0)
    b_fy = -b_gqy * gfy / fy**2 - np.where(live_y, b_dfy * cy / fy**2, 0.0)
    # ... the logistic weights and the log terms ...
    s_a = (b_gfx * w_x * ux + b_gfy * w_y * uy - b_gfz * uz) * w_a * w_b
    s_x = (b_gfx * ux - b_gfy * uy) * w_a * w_x * w_y
    b_logu = s_a * e2 / e1
    b_lx, b_ly, b_lz = s_x + b_logu * w_x, -s_x + b_logu * w_y, -s_a
    b_la1, b_la2 = -b_lx * 2.0 / e2, -b_ly * 2.0 / e2
    b_la3 = b_la3 - b_lz * 2.0 / e1
    b_e1 = -s_a * e2 * log_u / e1**2 - b_lz * lz / e1
    b_e2 = s_a * log_u / e1 - (b_lx * lx + b_ly * ly) / e2
    # ... to the canonical coordinates (through the logs, 1/|c| and rho) ...
    b_cx = b_cx + b_lx * (2.0 / e2) * ux - b_gfx * w_a * w_x / ax**2 + norm * cx / rho
    b_cy = b_cy + b_ly * (2.0 / e2) * uy - b_gfy * w_a * w_y / ay**2 + norm * cy / rho
    b_cz = b_lz * (2.0 / e1) * uz - b_gfz * w_b / az**2 + norm * cz / rho
    # ... and through the taper, cx = qx / fx with fx = 1 + kx qz / a3 while live.
    b_fx = np.where(live_x, b_fx - b_cx * cx / fx, 0.0)
    b_fy = np.where(live_y, b_fy - b_cy * cy / fy, 0.0)
    b_q = np.stack([b_cx / fx, b_cy / fy, b_cz + (b_fx * kx + b_fy * ky) / a3], axis=-1)
    b_la3 = b_la3 - (b_fx * kx + b_fy * ky) * tz
    b_kx, b_ky = b_kx + b_fx * tz, b_ky + b_fy * tz
    scale = np.where((obliquity > _OBLIQUITY[0]) & (obliquity < _OBLIQUITY[1]), -inv_norm**2, 0.0)
    out = np.empty(q.shape[:2] + (_N_PARAMS,))
    out[..., 0:7] = np.stack([b_la1, b_la2, b_la3, b_e1, b_e2, b_kx, b_ky], axis=-1) * scale[..., None]
    b_q = b_q * scale[..., None]
    out[..., 7:10] = _cross(b_q, q)
    out[..., 10:13] = -b_q @ np.swapaxes(rot, 1, 2)
    return out


# --------------------------------------------------------------- output
def _to_superquadric(theta: np.ndarray, rot: np.ndarray, centre0: np.ndarray, unit: float) -> Superquadric:
    u, _, vt = np.linalg.svd(rot)
    rot = u @ vt  # re-orthonormalise after many small rotations
    a = np.exp(theta[0:3]) * unit
    return Superquadric(
        a1=float(a[0]), a2=float(a[1]), a3=float(a[2]),
        e1=float(np.clip(theta[3], E_MIN, E_MAX)), e2=float(np.clip(theta[4], E_MIN, E_MAX)),
        kx=float(np.clip(theta[5], -K_MAX, K_MAX)), ky=float(np.clip(theta[6], -K_MAX, K_MAX)),
        rotation=rot, translation=theta[10:13] * unit + centre0,
    )
