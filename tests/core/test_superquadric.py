import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from affordance_core.superquadric import Superquadric

ROTATION = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix()

SHAPES = {
    "sphere": Superquadric(0.05, 0.05, 0.05),
    "box_like": Superquadric(0.02, 0.03, 0.08, e1=0.1, e2=0.1, rotation=ROTATION, translation=[0.1, -0.2, 0.3]),
    "cylinder": Superquadric(0.015, 0.015, 0.12, e1=0.2, e2=1.0),
    "pinched": Superquadric(0.03, 0.02, 0.05, e1=1.9, e2=1.9, rotation=ROTATION),
    "tapered": Superquadric(0.02, 0.03, 0.1, e1=0.3, e2=0.7, kx=0.4, ky=-0.6, rotation=ROTATION,
                            translation=[0.0, 0.05, 0.0]),
    "cone": Superquadric(0.02, 0.02, 0.06, e1=0.2, e2=1.0, kx=-1.0, ky=-1.0),
    "bent": Superquadric(0.01, 0.012, 0.08, e1=0.5, e2=0.8, kx=-0.3, bend_k=6.0, bend_alpha=0.4,
                         rotation=ROTATION),
}


def monte_carlo(sq: Superquadric, n: int = 1_500_000, seed: int = 0):
    vertices, _ = sq.mesh(32, 64)
    lo, hi = vertices.min(axis=0) - 1e-3, vertices.max(axis=0) + 1e-3
    points = lo + (hi - lo) * np.random.default_rng(seed).random((n, 3))
    inside = points[sq.contains(points)]
    box_volume = np.prod(hi - lo)
    volume = len(inside) / n * box_volume
    centroid = inside.mean(axis=0)
    d = inside - centroid
    inertia = (np.eye(3) * np.einsum("ij,ij->", d, d) - d.T @ d) * box_volume / n
    return volume, centroid, inertia


@pytest.mark.parametrize("name", list(SHAPES))
def test_volume_centroid_inertia_match_monte_carlo(name):
    sq = SHAPES[name]
    volume, centroid, inertia = monte_carlo(sq)
    props = sq.mass_properties()
    assert props.volume_m3 == pytest.approx(volume, rel=0.01)
    assert np.linalg.norm(props.centroid_m - centroid) < 0.01 * max(sq.a1, sq.a2, sq.a3)
    np.testing.assert_allclose(np.linalg.eigvalsh(props.inertia_per_density_m5), np.linalg.eigvalsh(inertia),
                               rtol=0.01)
    # the full tensor, not just its eigenvalues, is in world axes
    np.testing.assert_allclose(props.inertia_per_density_m5, inertia, atol=0.01 * np.abs(inertia).max())


def test_sphere_closed_forms_are_exact():
    r = 0.05
    sq = SHAPES["sphere"]
    assert sq.volume == pytest.approx(4 / 3 * np.pi * r**3, rel=1e-12)
    assert sq.principal_moments(1000.0) == pytest.approx(np.full(3, 0.4 * 1000 * sq.volume * r**2), rel=1e-12)


def test_taper_shifts_the_centroid_towards_the_wide_end():
    wide_top = Superquadric(0.02, 0.02, 0.05, e1=0.3, kx=0.8, ky=0.8)
    assert wide_top.centroid[2] > 0.005


@pytest.mark.parametrize("name", list(SHAPES))
def test_surface_samples_lie_on_the_surface(name):
    sq = SHAPES[name]
    points = sq.sample_surface(3000, seed=1)
    assert points.shape == (3000, 3)
    np.testing.assert_allclose(sq.inside_outside(points), 1.0, atol=1e-8)


@pytest.mark.parametrize("name", ["box_like", "cylinder", "tapered", "pinched"])
def test_surface_sampling_is_near_uniform_in_area(name):
    sq = SHAPES[name]
    points = sq.sample_surface(4000, seed=2)
    # Density check: the share of samples in each of 8 octant-like regions of
    # the part frame matches that region's share of the mesh area.
    vertices, faces = sq.mesh(96, 192)
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    centre = sq.world_to_part(tri.mean(axis=1))
    local = sq.world_to_part(points)
    region_area = np.bincount(_octant(centre), weights=area, minlength=8) / area.sum()
    region_count = np.bincount(_octant(local), minlength=8) / len(points)
    np.testing.assert_allclose(region_count, region_area, atol=0.02)
    # Spacing check: nearest-neighbour gaps spread less than for independent draws.
    gaps = cKDTree(points).query(points, k=2)[0][:, 1]
    assert gaps.std() / gaps.mean() < 0.5
    assert gaps.max() < 6 * np.median(gaps)


def _octant(local: np.ndarray) -> np.ndarray:
    return (local[:, 0] > 0) * 4 + (local[:, 1] > 0) * 2 + (local[:, 2] > 0)


def test_angle_uniform_sampling_would_fail_the_uniformity_check():
    # Guards the test itself: a naive sampler of a box-like shape clusters on edges.
    sq = SHAPES["box_like"]
    rng = np.random.default_rng(0)
    naive = sq.surface_points(rng.uniform(-np.pi / 2, np.pi / 2, 4000), rng.uniform(-np.pi, np.pi, 4000))
    gaps = cKDTree(naive).query(naive, k=2)[0][:, 1]
    assert gaps.max() > 6 * np.median(gaps)


@pytest.mark.parametrize("name", list(SHAPES))
def test_mesh_is_watertight_and_outward(name):
    sq = SHAPES[name]
    vertices, faces = sq.mesh()
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.volume > 0
    assert mesh.volume == pytest.approx(sq.volume, rel=0.02)


def test_inside_outside_is_safe_at_small_exponents_and_on_axes():
    sq = Superquadric(0.02, 0.03, 0.05, e1=0.1, e2=0.1)
    axes = np.array([[0, 0, 0], [0.02, 0, 0], [0, 0.03, 0], [0, 0, 0.05], [0, 0, -0.05], [1.0, 0, 0], [0, 0, 5.0]])
    f = sq.inside_outside(axes)
    assert np.all(np.isfinite(f))
    assert f[0] == 0.0
    np.testing.assert_allclose(f[1:5], 1.0, atol=1e-12)
    assert np.all(f[5:] > 1e10)
    far = sq.inside_outside(np.array([[1e6, 1e6, 1e6]]))
    assert np.isfinite(far).all() and far[0] > 1.0


def test_radial_distance_sign_and_sphere_exactness():
    sphere = SHAPES["sphere"]
    d = sphere.radial_distance(np.array([[0.08, 0, 0], [0, 0.03, 0], [0, 0, 0.05], [0, 0, 0]]))
    np.testing.assert_allclose(d[:3], [0.03, -0.02, 0.0], atol=1e-12)
    assert d[3] < 0


def test_normals_point_outward():
    for sq in SHAPES.values():
        points = sq.sample_surface(500, seed=3)
        normals = sq.surface_normals(points)
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
        assert np.all(sq.inside_outside(points + 1e-4 * normals) > 1.0)
        assert np.all(sq.inside_outside(points - 1e-4 * normals) < 1.0)


def test_transformed_moves_points_and_mass_properties_consistently():
    sq = SHAPES["tapered"]
    rot = Rotation.from_euler("z", 0.5).as_matrix()
    shift = np.array([0.1, 0.0, -0.2])
    moved = sq.transformed(rot, shift)
    points = sq.sample_surface(200, seed=4)
    np.testing.assert_allclose(moved.inside_outside(points @ rot.T + shift), 1.0, atol=1e-8)
    np.testing.assert_allclose(moved.centroid, rot @ sq.centroid + shift, atol=1e-12)
    np.testing.assert_allclose(moved.principal_moments(7900), sq.principal_moments(7900), rtol=1e-9)


def test_deform_undeform_round_trip():
    for name in ("tapered", "bent"):
        sq = SHAPES[name]
        canonical = np.random.default_rng(5).normal(size=(200, 3)) * sq.scale * 0.3
        np.testing.assert_allclose(sq.undeform(sq.deform(canonical)), canonical, atol=1e-12)


@pytest.mark.parametrize("changes, message", [
    ({"a1": 0.0}, "scale must be > 0"),
    ({"a2": float("nan")}, "a2 must be finite"),
    ({"e1": 0.05}, "e1, e2 must lie in"),
    ({"e2": 2.5}, "e1, e2 must lie in"),
    ({"kx": 1.2}, "tapering must lie in"),
    ({"bend_k": 100.0}, "bending radius"),
    ({"rotation": np.diag([1.0, 1.0, -1.0])}, "proper rotation"),
    ({"translation": [0.0, np.inf, 0.0]}, "translation must be finite"),
])
def test_invalid_parameters_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        SHAPES["cylinder"].replace(**changes)


def test_fields_are_read_only():
    sq = SHAPES["box_like"]
    with pytest.raises(ValueError):
        sq.rotation[0, 0] = 2.0
