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
   ``residuals._euclidean``), which costs about twice a first-order iteration.

With ``quick`` the fit stops after step 2 and returns its best survivor.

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
from affordance_core.residuals import _N_PARAMS, _TINY, _distances, _euclidean, _residuals, _rotvec_to_matrix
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
_K_FIT = 0.95  # tapering is kept just inside |K| <= 1 while fitting
_SUPPORT_MARGIN = 1.02  # semi-axes may exceed the inliers' farthest reach by this factor
_BOX_QUANTILE = 0.01  # the data box spans these quantiles of the points along their PCA axes
_SIGMA_MIN = 1e-3  # floor for the noise scale in normalised units
_OUTLIER_SHARE = (0.01, 0.5)  # bounds on the estimated outlier share
_LOG_A = (np.log(2e-3), np.log(5.0))  # bounds on log semi-axes in normalised units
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


def fit_superquadric_report(points, normals=None, *, taper: bool = True, seed: int = 0,
                            quick: bool = False) -> SuperquadricFit:
    """Fit one superquadric to world points (N, 3), m, with its fit quality.

    normals: optional outward unit normals (N, 3); they only seed one more
    start (centre where the normal lines meet). taper: also fit linear
    tapering kx, ky along the part z axis. seed: seeds the point subsets.
    quick: stages 1 and 2 alone (no escape, no closest-point refinement),
    about two thirds of the cost: for telling how well a superquadric can
    explain the points (ranking candidate parts), not for the part's
    parameters (a one-sided view's depth and a noisy part's e stay off).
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
    model = model.take(np.array([int(np.argmin(model.nll(search)))]))
    if not quick:
        refine = x[_subset(len(x), _REFINE_POINTS, rng)]
        model = _escape(model, search, refine, free, taper)
        model.run(refine, free, _REFINE_ITERS, frozen=False, euclidean=True)

    sq = _to_superquadric(model.theta[0], model.rot[0], centre0, unit)
    distance = sq.radial_distance(pts)
    inlier = model.posterior(x)[0] > 0.5
    residual = float(np.median(np.abs(distance[inlier]))) if inlier.any() else float(np.median(np.abs(distance)))
    return SuperquadricFit(sq, residual, float(inlier.mean()), len(pts))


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
