"""Scan-like copies: seeded, labels carried, noise as the cameras' published fits, one-sided views, meshes."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.io import load_tool
from affordance_core.scanners import SCANNERS, STRUCTURED_LIGHT, TIME_OF_FLIGHT, ScanSpec
from affordance_core.scans import camera_positions_m, save_scan_mesh, scan, scan_mesh
from affordance_core.tools import BUILTIN_TOOLS


@pytest.fixture(scope="module")
def hammer():
    return BUILTIN_TOOLS["hammer"].cloud(n_points=30_000)


@pytest.fixture(scope="module")
def pan():
    return BUILTIN_TOOLS["fryingpan"].cloud(n_points=30_000)


@pytest.fixture(scope="module")
def toolweb_hammer(toolweb):
    return load_tool(toolweb / "hammer_1_3dwh.ply")


def surface_distance_m(source, points):
    """Each point's distance (m) to the tangent plane of its nearest source point (the source has normals)."""
    _, nearest = cKDTree(source.points).query(points)
    return np.abs(np.einsum("ij,ij->i", points - source.points[nearest], source.normals[nearest]))


def test_presets_carry_their_published_noise():
    # Nguyen et al. 2012 (Kinect v1): 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2 head-on.
    assert STRUCTURED_LIGHT.depth_sigma_m(0.5) == pytest.approx(0.001219)
    assert STRUCTURED_LIGHT.depth_sigma_m(1.0) == pytest.approx(0.001884)
    # Khoshelham & Elberink 2012: disparity in 1/8 px gives ~2.8 mm depth steps at 1 m (7 cm at 5 m).
    assert STRUCTURED_LIGHT.quantisation_step_m(1.0) == pytest.approx(0.00285, abs=1e-4)
    assert STRUCTURED_LIGHT.quantisation_step_m(5.0) == pytest.approx(0.07, abs=0.003)
    # Fankhauser et al. 2015 (Kinect v2): 1.5 - 0.5 z + 0.3 z^2 mm, flat over 0.5-1 m.
    for z in (0.5, 0.7, 1.0, 2.0):
        assert TIME_OF_FLIGHT.depth_sigma_m(z) == pytest.approx(1e-3 * (1.5 - 0.5 * z + 0.3 * z * z))
    # Steeper incidence is noisier.
    assert STRUCTURED_LIGHT.depth_sigma_m(0.7, np.radians(70)) > 2 * STRUCTURED_LIGHT.depth_sigma_m(0.7)
    assert set(SCANNERS) == {"structured_light", "time_of_flight", "ideal"}


def test_same_seed_same_scan_other_seed_differs(hammer):
    spec = ScanSpec(n_views=2, seed=5)
    first, again, other = scan(hammer, spec), scan(hammer, spec), scan(hammer, spec.replace(seed=6))
    np.testing.assert_array_equal(first.points, again.points)
    np.testing.assert_array_equal(first.labels, again.labels)
    assert len(first) != len(other) or not np.array_equal(first.points, other.points)


def test_a_scan_is_named_for_it_keeps_the_source_and_has_no_normals(hammer):
    scanned = scan(hammer, ScanSpec(seed=1))
    assert scanned.name == "hammer@scan" and scanned.source == hammer.source
    assert scanned.normals is None


@pytest.mark.parametrize("scanner", ["structured_light", "time_of_flight"])
def test_labels_are_carried_from_the_source(hammer, toolweb_hammer, scanner):
    for source in (hammer, toolweb_hammer):
        scanned = scan(source, ScanSpec(scanner, n_views=2, seed=2))
        _, nearest = cKDTree(source.points).query(scanned.points)
        assert np.mean(scanned.labels == source.labels[nearest]) >= 0.95
        assert set(scanned.part_labels) == set(source.part_labels)


def test_noise_grows_with_distance_as_the_structured_light_fit_says(hammer):
    # Straight down, no holes: the error left is the camera's noise along (nearly normal) rays.
    spec = ScanSpec(elevation_deg=90, azimuth_deg=0, hole_share=0.0, seed=3)
    rms_mm = {d: 1e3 * np.sqrt(np.mean(surface_distance_m(hammer, scan(hammer, spec.replace(distance_m=d)).points)
                                       ** 2))
              for d in (0.5, 1.0)}
    # Expected ~1.3 mm at 0.5 m, ~2 mm at 1 m (axial noise plus quantisation steps of 0.7 and 2.9 mm).
    assert 0.9 < rms_mm[0.5] < 1.8
    assert rms_mm[1.0] > 1.3 * rms_mm[0.5]
    ideal = scan(hammer, spec.replace(scanner="ideal"))
    assert 1e3 * np.sqrt(np.mean(surface_distance_m(hammer, ideal.points) ** 2)) < 0.3  # rendering adds none
    # Time of flight: ~1.3 mm at both distances (Fankhauser et al. 2015); flying pixels off, to see the noise.
    tof = spec.replace(scanner=dataclasses.replace(TIME_OF_FLIGHT, flying_pixel_share=0.0))
    tof_mm = [1e3 * np.sqrt(np.mean(surface_distance_m(hammer, scan(hammer, tof.replace(distance_m=d)).points) ** 2))
              for d in (0.5, 1.0)]
    assert 0.9 < tof_mm[0] < 1.8 and abs(tof_mm[1] / tof_mm[0] - 1) < 0.2


def test_a_view_from_above_sees_no_underside(pan):
    # The pan lies on its face (its thinnest axis, x, is up); over a third of its surface faces the table.
    down = pan.normals[:, 0] < -0.8
    assert down.mean() > 0.33
    spec = ScanSpec(elevation_deg=90, azimuth_deg=0, seed=4)
    for holes in (0.0, 0.3):  # a hole returns nothing but still hides what lies behind it
        scanned = scan(pan, spec.replace(hole_share=holes))
        _, nearest = cKDTree(pan.points).query(scanned.points)
        assert not down[nearest].any()
        assert not (scanned.points[:, 0] < -0.012).any()  # nothing below the handle, in the pan's lower half
    # The camera is where the spec says, above the table at the asked distance from the tool's centre.
    centre = 0.5 * (pan.points.min(axis=0) + pan.points.max(axis=0))
    np.testing.assert_allclose(camera_positions_m(pan, spec)[0], centre + [0.7, 0.0, 0.0], atol=1e-9)


def test_holes_and_more_views(pan):
    spec = ScanSpec("ideal", elevation_deg=45, hole_share=0.0, seed=7)
    one, three = scan(pan, spec), scan(pan, spec.replace(n_views=3))
    holed = scan(pan, spec.replace(hole_share=0.2))
    assert len(three) > 2 * len(one)
    assert 0.6 * len(one) < len(holed) < 0.95 * len(one)


def test_n_points_is_respected(toolweb):
    fork = load_tool(toolweb / "tablefork_14_3dwh.ply")
    native = scan(fork, ScanSpec(seed=1))
    assert len(native) < 5000  # a fork at 0.7 m fills few of a Kinect's pixels ...
    for n in (5000, 30_000):  # ... so a finer image gives the density asked, exactly
        scanned = scan(fork, ScanSpec(n_points=n, seed=1))
        assert len(scanned) == n
        assert len(np.unique(scanned.points, axis=0)) == n  # resampled, not repeated


def test_thin_structures_vanish_for_structured_light(toolweb):
    fork = load_tool(toolweb / "tablefork_14_3dwh.ply")
    spec = ScanSpec(seed=2, hole_share=0.0)
    kept, lost = scan(fork, spec.replace(thin_loss=0.0)), scan(fork, spec.replace(thin_loss=1.0))
    assert len(lost) < 0.97 * len(kept)
    # A time-of-flight camera has no matching window: thin_loss changes nothing.
    tof = spec.replace(scanner="time_of_flight")
    assert np.array_equal(scan(fork, tof.replace(thin_loss=0.0)).points, scan(fork, tof.replace(thin_loss=1.0)).points)


def test_time_of_flight_flying_pixels_trail_off_the_edges(hammer):
    spec = ScanSpec("time_of_flight", hole_share=0.0, seed=8)
    clean_edges = spec.replace(scanner=dataclasses.replace(TIME_OF_FLIGHT, flying_pixel_share=0.0))
    off = {name: np.mean(surface_distance_m(hammer, scan(hammer, s).points) > 0.006)
           for name, s in (("flying", spec), ("none", clean_edges))}
    assert off["flying"] > 0.01 and off["none"] < 0.002


def test_the_mesh_round_trips_through_load_tool(hammer, tmp_path):
    spec = ScanSpec(n_views=2, seed=9)
    vertices, faces, labels = scan_mesh(hammer, spec)
    assert faces.min() == 0 and faces.max() == len(vertices) - 1 and len(labels) == len(vertices)
    # Triangles face the camera that saw them, as a range image's mesh does.
    one_view = spec.replace(n_views=1)
    v1, f1, _ = scan_mesh(hammer, one_view)
    normal = np.cross(v1[f1[:, 1]] - v1[f1[:, 0]], v1[f1[:, 2]] - v1[f1[:, 0]])
    camera = camera_positions_m(hammer, one_view)[0]
    assert np.mean(np.einsum("ij,ij->i", normal, camera - v1[f1].mean(axis=1)) > 0) > 0.9
    tree = cKDTree(vertices)
    for suffix in (".ply", ".obj"):
        path = save_scan_mesh(hammer, spec, tmp_path / f"hammer_scan{suffix}")
        back = load_tool(path, n_points=4000, seed=0)
        assert len(back) == 4000 and back.name == "hammer_scan"
        distance, nearest = tree.query(back.points)
        assert distance.max() < 0.01  # samples lie on the triangles, between their vertices
        if suffix == ".ply":
            assert np.mean(back.labels == labels[nearest]) > 0.95
        else:
            assert back.labels is None  # OBJ has no per-vertex labels
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically, no temporary left


@pytest.mark.parametrize("changes", [
    {"n_views": 0}, {"n_views": 5}, {"distance_m": 0.2}, {"distance_m": 9.0}, {"elevation_deg": 0.0},
    {"elevation_deg": 95.0}, {"n_points": 10}, {"hole_share": 0.6}, {"n_holes": -1}, {"thin_loss": 1.5},
    {"scanner": "lidar"}, {"up": (0.0, 0.0, 0.0)}, {"azimuth_deg": float("nan")}, {"seed": -1}, {"seed": 1.5},
])
def test_bad_specs_raise(changes):
    with pytest.raises(ToolInputError, match="scan spec"):
        ScanSpec(**changes)


def test_bad_scanner_models_raise():
    with pytest.raises(ValueError, match="range"):
        dataclasses.replace(STRUCTURED_LIGHT, min_range_m=2.0, max_range_m=1.0)
    with pytest.raises(ValueError, match="non-negative"):
        dataclasses.replace(TIME_OF_FLIGHT, sigma_const_m=-1.0)


def test_a_tool_out_of_sight_is_an_error_and_a_density_out_of_reach_a_warning(hammer):
    speck = hammer.replace(points=hammer.points * 1e-3)  # the hammer shrunk to 0.3 mm: under one pixel
    with pytest.raises(ToolInputError, match="see no point of the tool"):
        scan(speck, ScanSpec(seed=1))
    tiny = BUILTIN_TOOLS["pencil"].cloud(n_points=5000)
    tiny = tiny.replace(points=tiny.points * 0.25)  # a 45 mm pencil: some 50 of the camera's pixels
    with pytest.warns(ToolDataWarning, match="fewer than the 100000 asked"):
        scanned = scan(tiny, ScanSpec("ideal", n_points=100_000, seed=1))
    assert 0 < len(scanned) < 100_000
