"""Superquadric fitting: recovery of fixed shapes, robustness, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affordance_core.errors import ToolInputError
from affordance_core.fitting import MIN_POINTS, SuperquadricFit, fit_superquadric, fit_superquadric_report
from affordance_core.superquadric import Superquadric

POSE = dict(rotation=Rotation.from_euler("xyz", [0.4, -0.7, 1.1]).as_matrix(), translation=np.array([0.1, -0.2, 0.3]))
BOX = Superquadric(0.03, 0.02, 0.05, e1=0.2, e2=0.2, **POSE)
ELLIPSOID = Superquadric(0.04, 0.025, 0.015, e1=1.0, e2=1.0, **POSE)
TAPERED_CYLINDER = Superquadric(0.02, 0.02, 0.08, e1=0.2, e2=1.0, kx=0.4, ky=0.4, **POSE)
ROUNDED = Superquadric(0.03, 0.025, 0.02, e1=0.8, e2=0.8, **POSE)


def iou(a: Superquadric, b: Superquadric, n: int = 60_000, seed: int = 0) -> float:
    """Monte Carlo IoU of two solids in the union of their bounding boxes."""
    verts = np.vstack([a.mesh(24, 48)[0], b.mesh(24, 48)[0]])
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    samples = np.random.default_rng(seed).uniform(lo, hi, size=(n, 3))
    in_a, in_b = a.contains(samples), b.contains(samples)
    return np.count_nonzero(in_a & in_b) / np.count_nonzero(in_a | in_b)


def axes_by_length(sq: Superquadric) -> tuple[np.ndarray, np.ndarray]:
    """Semi-axes sorted ascending and the matching world axis directions (columns)."""
    order = np.argsort(sq.scale)
    return sq.scale[order], sq.rotation[:, order]


@pytest.fixture(scope="module")
def box_fit() -> SuperquadricFit:
    return fit_superquadric_report(BOX.sample_surface(2000, seed=1), seed=0)


def test_box_like_shape_is_recovered(box_fit):
    fit = box_fit.superquadric
    assert iou(BOX, fit) >= 0.97
    true_a, true_axes = axes_by_length(BOX)
    fit_a, fit_axes = axes_by_length(fit)
    np.testing.assert_allclose(fit_a, true_a, rtol=0.03)
    assert np.all(np.abs(np.sum(true_axes * fit_axes, axis=0)) > 0.99)  # same axes up to sign
    assert max(fit.e1, fit.e2) < 0.3  # e1 = e2 = 0.2: any axis may be z
    np.testing.assert_allclose(fit.translation, BOX.translation, atol=1e-3)
    assert box_fit.n_points == 2000
    assert box_fit.inlier_fraction > 0.97
    assert box_fit.residual_m < 1e-3


def test_ellipsoid_is_recovered():
    fit = fit_superquadric(ELLIPSOID.sample_surface(2000, seed=2), seed=0)
    assert iou(ELLIPSOID, fit) >= 0.98
    np.testing.assert_allclose(axes_by_length(fit)[0], axes_by_length(ELLIPSOID)[0], rtol=0.02)
    np.testing.assert_allclose([fit.e1, fit.e2], [1.0, 1.0], atol=0.1)
    np.testing.assert_allclose(fit.translation, ELLIPSOID.translation, atol=5e-4)


def test_tapered_cylinder_is_recovered():
    fit = fit_superquadric(TAPERED_CYLINDER.sample_surface(2000, seed=3), seed=0)
    assert iou(TAPERED_CYLINDER, fit) >= 0.95
    # Tapering is along the part z axis, so z must be the long axis (its sign may flip, and K with it).
    z_dot = float(fit.rotation[:, 2] @ TAPERED_CYLINDER.rotation[:, 2])
    assert abs(z_dot) > 0.99
    np.testing.assert_allclose(fit.a3, 0.08, rtol=0.05)
    np.testing.assert_allclose(np.sign(z_dot) * np.array([fit.kx, fit.ky]), [0.4, 0.4], atol=0.1)
    assert fit.e1 < 0.4 and abs(fit.e2 - 1.0) < 0.2


def test_strong_opposite_tapers_are_recovered():
    # Untapered search stages settle on K ~ 0 here (IoU ~0.8); the survivors' taper starts reach the truth.
    sq = Superquadric(0.02, 0.03, 0.025, e1=1.0, e2=0.5, kx=-0.6, ky=0.6, **POSE)
    fit = fit_superquadric(sq.sample_surface(2000, seed=7), seed=0)
    assert iou(sq, fit) >= 0.97


def test_untapered_fit_has_no_tapering():
    fit = fit_superquadric(ELLIPSOID.sample_surface(1000, seed=4), taper=False)
    assert fit.kx == 0.0 and fit.ky == 0.0
    assert iou(ELLIPSOID, fit) >= 0.97


def test_survives_noise():
    rng = np.random.default_rng(5)
    pts = BOX.sample_surface(2000, seed=5)
    pts = pts + rng.normal(scale=0.02 * BOX.scale.mean(), size=pts.shape)
    assert iou(BOX, fit_superquadric(pts)) >= 0.95


def test_survives_twenty_percent_outliers():
    rng = np.random.default_rng(6)
    pts = ELLIPSOID.sample_surface(2000, seed=6)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = (lo + hi) / 2, 0.75 * (hi - lo)
    idx = rng.choice(len(pts), size=400, replace=False)
    pts[idx] = rng.uniform(mid - half, mid + half, size=(400, 3))
    report = fit_superquadric_report(pts)
    assert iou(ELLIPSOID, report.superquadric) >= 0.95
    assert 0.75 <= report.inlier_fraction <= 0.85
    assert report.residual_m < 5e-4


def _one_sided(sq: Superquadric, view, seed: int) -> tuple[np.ndarray, np.ndarray]:
    dense = sq.sample_surface(4000, seed=seed)
    normals = sq.surface_normals(dense)
    visible = normals @ np.asarray(view, dtype=float) > 0.0
    return dense[visible], normals[visible]


def test_survives_one_sided_view():
    pts, _ = _one_sided(ROUNDED, [0.3, 0.5, 0.8], seed=7)
    assert iou(ROUNDED, fit_superquadric(pts)) >= 0.9


def test_one_sided_view_with_normals():
    pts, normals = _one_sided(ROUNDED, [0.3, 0.5, 0.8], seed=7)
    assert iou(ROUNDED, fit_superquadric(pts, normals)) >= 0.9


THIN = Superquadric(0.007, 0.042, 0.02, e1=1.2, e2=1.35, **POSE)


@pytest.mark.parametrize("view", [[0.3, 0.5, 0.8], [-0.6, 0.2, 0.7]])
def test_one_sided_thin_part_stays_behind_the_visible_surface(view):
    # Without the data box the fit slid away behind the visible side (IoU 0.14 and 0.34).
    pts, _ = _one_sided(THIN, view, seed=7)
    pts = pts + np.random.default_rng(11).normal(scale=0.02 * THIN.scale.mean(), size=pts.shape)
    fit = fit_superquadric(pts)
    assert iou(THIN, fit) >= 0.75
    assert np.all(fit.translation >= pts.min(axis=0)) and np.all(fit.translation <= pts.max(axis=0))
    assert max(fit.scale) <= 1.1 * max(THIN.scale)


@pytest.mark.parametrize(("sq", "view", "min_iou"), [
    (TAPERED_CYLINDER, [0.3, 0.5, 0.8], 0.92),  # 0.50 when LM stalled without the factors' derivative
    (BOX, [-0.6, 0.2, 0.7], 0.95),  # 0.86 so
    (Superquadric(0.02, 0.03, 0.05, e1=1.5, e2=1.2, kx=0.5, ky=-0.4, **POSE), [0.3, 0.5, 0.8], 0.95),  # 0.88 so
])
def test_noisy_one_sided_views_are_recovered(sq, view, min_iou):
    pts, _ = _one_sided(sq, view, seed=7)
    pts = pts + np.random.default_rng(11).normal(scale=0.02 * sq.scale.mean(), size=pts.shape)
    assert iou(sq, fit_superquadric(pts)) >= min_iou


def test_jacobian_of_the_factored_distance_matches_finite_differences():
    from affordance_core import residuals

    rng = np.random.default_rng(12)
    theta = np.zeros((3, 13))
    theta[:, 0:3] = np.log(rng.uniform(0.3, 1.2, (3, 3)))
    theta[:, 3:5] = rng.uniform(0.3, 1.8, (3, 2))
    theta[:, 5:7] = rng.uniform(-0.6, 0.6, (3, 2))
    theta[:, 10:13] = rng.normal(scale=0.1, size=(3, 3))
    rot = Rotation.random(3, random_state=13).as_matrix()
    x = rng.normal(scale=0.8, size=(200, 3))
    d, factor, jac, _ = residuals._residuals(theta, rot, x, exact=True)
    h = 1e-6
    for k in range(13):
        step = np.zeros_like(theta)
        step[:, k] = h
        if 7 <= k < 10:  # rotation columns are for rot @ exp([w]x)
            d2, f2, _, _ = residuals._residuals(theta, rot @ residuals._rotvec_to_matrix(step[:, 7:10]), x, jac=False)
        else:
            d2, f2, _, _ = residuals._residuals(theta + step, rot, x, jac=False)
        numeric = (d2 * f2 - d * factor) / h
        close = np.abs(jac[..., k] - numeric) <= 1e-3 * (1.0 + np.abs(numeric))
        assert close.mean() > 0.99, k  # all but points at kinks (|x| = 0, clamped factors)


def _random_hypotheses(seed: int):
    """Three random fitter hypotheses (theta, rot) with the superquadrics they stand for."""
    rng = np.random.default_rng(seed)
    theta = np.zeros((3, 13))
    theta[:, 0:3] = np.log(rng.uniform(0.3, 1.2, (3, 3)))
    theta[:, 3:5] = rng.uniform(0.3, 1.8, (3, 2))
    theta[:, 5:7] = rng.uniform(-0.6, 0.6, (3, 2))
    theta[:, 10:13] = rng.normal(scale=0.1, size=(3, 3))
    rot = Rotation.random(3, random_state=seed + 1).as_matrix()
    shapes = [Superquadric(*np.exp(t[0:3]), e1=t[3], e2=t[4], kx=t[5], ky=t[6], rotation=r, translation=t[10:13])
              for t, r in zip(theta, rot)]
    return theta, rot, shapes


def _thin_hypotheses():
    """A thin plate and a thin blade tapered along its thin axis, as (theta, rot, shapes)."""
    theta = np.zeros((2, 13))
    theta[0, 0:5] = np.log(1.0), np.log(1.0), np.log(0.05), 0.3, 0.3
    theta[1, 0:7] = np.log(1.0), np.log(0.15), np.log(0.02), 0.5, 0.5, 0.3, 0.0
    rot = Rotation.random(2, random_state=3).as_matrix()
    shapes = [Superquadric(*np.exp(t[0:3]), e1=t[3], e2=t[4], kx=t[5], ky=t[6], rotation=r, translation=t[10:13])
              for t, r in zip(theta, rot)]
    return theta, rot, shapes


def test_closest_point_distances_match_dense_samples():
    from scipy.spatial import cKDTree

    from affordance_core import residuals

    theta, rot, shapes = _random_hypotheses(14)
    thin, thin_rot, thin_shapes = _thin_hypotheses()
    theta, rot, shapes = np.vstack([theta, thin]), np.concatenate([rot, thin_rot]), shapes + thin_shapes
    for s, sq in enumerate(shapes):
        noise = 0.3 * min(sq.scale)  # on thin parts, inside points near the mid-plane see the rim along their ray
        x = sq.sample_surface(500, seed=s) + np.random.default_rng(s).normal(scale=noise, size=(500, 3))
        start = None
        for _ in range(3):  # a cold call and two going on from it, as in the first iterations of a fit
            d, _, _, start = residuals._euclidean(theta[s:s + 1], rot[s:s + 1], x, start)
        d = d[0]
        exact = cKDTree(sq.sample_surface(400_000, seed=9)).query(x)[0]
        assert np.array_equal(d < 0, sq.contains(x))
        # Within 1% on the random shapes, 3% on the blade tapered along its 2 cm thickness.
        assert np.sqrt(np.mean(d**2)) <= 1.05 * np.sqrt(np.mean(exact**2))
        spacing = np.sqrt(sq.surface_area_m2 / 400_000)  # the samples' own error, about
        assert np.all(np.abs(d) >= exact - 2.0 * spacing)  # a surface point: never nearer than the nearest


def test_jacobian_of_the_closest_point_distance_matches_finite_differences():
    from affordance_core import residuals

    theta, rot, shapes = _random_hypotheses(12)
    thin, thin_rot, thin_shapes = _thin_hypotheses()
    theta, rot, shapes = np.vstack([theta, thin]), np.concatenate([rot, thin_rot]), shapes + thin_shapes
    h = 1e-6
    for s, sq in enumerate(shapes):
        th, r = theta[s:s + 1], rot[s:s + 1]
        noise = 0.3 * min(sq.scale)
        x = sq.sample_surface(200, seed=s) + np.random.default_rng(15).normal(scale=noise, size=(200, 3))
        start = residuals._euclidean(th, r, x)[3]
        for _ in range(3):  # as in a fit, each call goes on from the last closest points
            start = residuals._euclidean(th, r, x, start)[3]
        d, jac, _, _ = residuals._euclidean(th, r, x, start)
        for k in range(13):
            step = np.zeros_like(th)
            step[:, k] = h
            if 7 <= k < 10:  # rotation columns are for rot @ exp([w]x)
                d2 = residuals._euclidean(th, r @ residuals._rotvec_to_matrix(step[:, 7:10]), x, start)[0]
            else:
                d2 = residuals._euclidean(th + step, r, x, start)[0]
            numeric = (d2 - d) / h
            close = np.abs(jac[..., k] - numeric) <= 1e-2 * (1.0 + np.abs(numeric))
            assert close.mean() > 0.9, (s, k)  # the closest point is found to a tolerance, not exactly


def test_a_quick_fit_tells_one_part_from_two():
    # What segmentation's candidate search asks of it: on exact samples each shape explained as closely as a
    # full fit explains it; under noise (0.5 mm, where a tapered cylinder's quick fit is 3 times as far off as
    # its full fit) still far closer than two parts taken as one.
    handle = Superquadric(0.012, 0.012, 0.10, e1=0.3, e2=1.0, kx=0.2, ky=0.2, **POSE)
    head = Superquadric(0.015, 0.02, 0.05, e1=0.2, e2=0.4, rotation=POSE["rotation"] @ Rotation.from_euler(
        "y", 90, degrees=True).as_matrix(), translation=handle.part_to_world(np.array([0.0, 0.0, 0.115])))
    rng = np.random.default_rng(0)

    def misfit(points, quick):
        return float(np.mean(np.abs(fit_superquadric_report(points, quick=quick).superquadric.radial_distance(points))))

    shapes = ((handle, 11), (head, 12), (TAPERED_CYLINDER, 13), (ROUNDED, 14))
    for shape, seed in shapes:
        points = shape.sample_surface(400, seed=seed)
        assert misfit(points, quick=True) < 2.0 * misfit(points, quick=False) + 1e-6
    both = np.vstack([handle.sample_surface(300, seed=15), head.sample_surface(100, seed=16)])
    two_as_one = misfit(both + rng.normal(0.0, 5e-4, both.shape), quick=True)
    for shape, seed in shapes:
        points = shape.sample_surface(400, seed=seed)
        assert misfit(points + rng.normal(0.0, 5e-4, points.shape), quick=True) < 0.2 * two_as_one


def test_same_seed_same_result():
    pts = ROUNDED.sample_surface(600, seed=8)
    a, b = fit_superquadric(pts, seed=3), fit_superquadric(pts, seed=3)
    np.testing.assert_array_equal(a.scale, b.scale)
    np.testing.assert_array_equal(a.rotation, b.rotation)


def test_results_are_valid_superquadrics(box_fit):
    fit = box_fit.superquadric
    assert min(fit.scale) > 0 and 0.1 <= fit.e1 <= 2 and 0.1 <= fit.e2 <= 2
    assert max(abs(fit.kx), abs(fit.ky)) <= 1
    np.testing.assert_allclose(fit.rotation.T @ fit.rotation, np.eye(3), atol=1e-9)


def _line(n: int = 50) -> np.ndarray:
    return np.outer(np.linspace(0, 1, n), [1.0, 2.0, 3.0])


GOOD = ELLIPSOID.sample_surface(100, seed=9)


@pytest.mark.parametrize(
    ("points", "normals", "message"),
    [
        (GOOD[: MIN_POINTS - 1], None, f"need at least {MIN_POINTS} points to fit a superquadric, got {MIN_POINTS - 1}"),
        (np.zeros((0, 3)), None, "need at least 20 points"),
        (GOOD[:, :2], None, "points must have shape (N, 3), got (100, 2)"),
        (GOOD.reshape(10, 10, 3), None, "points must have shape (N, 3), got (10, 10, 3)"),
        (GOOD.ravel(), None, "points must have shape (N, 3), got (300,)"),
        ([["a", "b", "c"]] * 30, None, "points must be an (N, 3) array of numbers"),
        (np.where(np.arange(100)[:, None] == 5, np.nan, GOOD), None, "points contain 1 non-finite (NaN or inf) rows"),
        (np.where(np.arange(100)[:, None] < 2, np.inf, GOOD), None, "points contain 2 non-finite (NaN or inf) rows"),
        (np.tile([[0.1, 0.2, 0.3]], (50, 1)), None, "points are degenerate: all points coincide"),
        (_line(), None, "points are degenerate: all points lie on one line"),
        (GOOD, np.ones((99, 3)), "normals must have the points' shape (100, 3), got (99, 3)"),
        (GOOD, np.full((100, 3), np.nan), "normals contain non-finite (NaN or inf) values"),
        (GOOD, np.zeros((100, 3)), "normals contain zero-length vectors"),
    ],
)
def test_bad_input_raises_tool_input_error(points, normals, message):
    with pytest.raises(ToolInputError, match="^" + __import__("re").escape(message)):
        fit_superquadric(points, normals)


def test_planar_points_are_accepted_as_a_thin_part():
    rng = np.random.default_rng(10)
    xy = rng.uniform(-0.05, 0.05, size=(400, 2))
    fit = fit_superquadric(np.column_stack([xy, np.zeros(400)]))
    assert min(fit.scale) < 0.05 * max(fit.scale)  # the thickness stops at its lower bound
