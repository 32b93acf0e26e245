import warnings

import numpy as np
import open3d as o3d
import pytest
import trimesh

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.io import load_tool, save_ply
from affordance_core.tools import BUILTIN_TOOLS


@pytest.fixture(scope="module")
def hammer_cloud() -> ToolCloud:
    return BUILTIN_TOOLS["hammer"].cloud(n_points=3000)


def test_toolweb_labelled_ply(toolweb):
    cloud = load_tool(toolweb / "hammer_1_3dwh.ply")
    assert cloud.name == "hammer_1_3dwh"
    assert cloud.points.shape == (31945, 3) and cloud.points.dtype == np.float64
    assert cloud.normals is None
    assert cloud.part_labels.tolist() == [1, 2, 3, 4]
    # metres: a hammer is tens of centimetres long
    assert 0.2 < cloud.extent_m.max() < 0.6


def test_toolweb_ply_with_normals_and_no_labels(toolweb):
    with pytest.warns(ToolDataWarning):
        cloud = load_tool(toolweb / "bowl_2_3dwh.ply")
    assert cloud.labels is None
    assert cloud.normals is not None
    np.testing.assert_allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-6)


def test_zero_normals_in_a_file_are_repaired_with_a_warning(toolweb):
    # tablespoon_1 ships 513 all-zero normals among 6813
    with pytest.warns(ToolDataWarning, match="513 of 6813 normals are zero or invalid; re-estimated"):
        cloud = load_tool(toolweb / "tablespoon_1_3dwh.ply")
    np.testing.assert_allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-6)


def test_every_toolweb_cloud_loads(toolweb):
    files = sorted(toolweb.glob("*.ply"))
    assert len(files) == 116
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ToolDataWarning)
        clouds = [load_tool(f) for f in files]
    assert sum(c.labels is not None for c in clouds) == 88
    assert all(len(c) > 1000 for c in clouds)


@pytest.mark.parametrize("text", [False, True])
def test_ply_round_trip_binary_and_ascii(tmp_path, hammer_cloud, text):
    path = tmp_path / "hammer.ply"
    if text:
        from plyfile import PlyData, PlyElement

        vertex = np.empty(len(hammer_cloud), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("segm", "i4")])
        vertex["x"], vertex["y"], vertex["z"] = hammer_cloud.points.T
        vertex["segm"] = hammer_cloud.labels
        PlyData([PlyElement.describe(vertex, "vertex")], text=True).write(str(path))
    else:
        save_ply(hammer_cloud, path)
    loaded = load_tool(path)
    np.testing.assert_allclose(loaded.points, hammer_cloud.points, rtol=1e-12 if not text else 1e-6)
    np.testing.assert_array_equal(loaded.labels, hammer_cloud.labels)
    if not text:
        np.testing.assert_allclose(loaded.normals, hammer_cloud.normals, atol=1e-12)


def test_save_ply_is_atomic_and_leaves_no_temporary(tmp_path, hammer_cloud):
    path = tmp_path / "out" / "tool.ply"
    save_ply(hammer_cloud, path)
    save_ply(hammer_cloud, path)  # overwrite in place
    assert sorted(p.name for p in path.parent.iterdir()) == ["tool.ply"]


def test_ply_mesh_is_sampled_with_labels(tmp_path):
    from plyfile import PlyData, PlyElement

    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    vertex = np.empty(len(box.vertices), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("segm", "i4")])
    vertex["x"], vertex["y"], vertex["z"] = box.vertices.T
    vertex["segm"] = np.where(box.vertices[:, 2] > 0, 2, 1)
    face = np.empty(len(box.faces), dtype=[("vertex_indices", "i4", (3,))])
    face["vertex_indices"] = box.faces
    path = tmp_path / "box.ply"
    PlyData([PlyElement.describe(vertex, "vertex"), PlyElement.describe(face, "face")]).write(str(path))
    cloud = load_tool(path, n_points=5000)
    assert len(cloud) == 5000
    np.testing.assert_allclose(cloud.extent_m, [0.1, 0.2, 0.3], atol=0.01)
    assert set(cloud.part_labels.tolist()) <= {1, 2}


def test_a_meshs_face_normals_say_which_side_was_seen_and_a_saved_copy_keeps_it(tmp_path, toolweb):
    from affordance_core.preprocess import estimate_normals

    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))  # wound to face out
    box.export(tmp_path / "box.obj")
    cloud = load_tool(tmp_path / "box.obj", n_points=2000)
    assert cloud.normals_from_faces
    outward = np.einsum("ij,ij->i", cloud.normals, cloud.points)  # the box is centred on the origin
    assert (outward > 0).all()
    assert load_tool(save_ply(cloud, tmp_path / "box.ply")).normals_from_faces
    assert not estimate_normals(cloud).normals_from_faces  # estimated normals may face either way
    # A point cloud's own normals (ToolWeb's bottle_2 has some) are not a mesh's faces'.
    assert not load_tool(toolweb / "bottle_2_3dwh.ply").normals_from_faces
    assert not load_tool(save_ply(cloud.replace(normals_from_faces=False), tmp_path / "points.ply")).normals_from_faces


@pytest.mark.parametrize("compressed, ascii", [(False, True), (False, False), (True, False)])
def test_pcd_ascii_binary_and_compressed(tmp_path, hammer_cloud, compressed, ascii):
    path = tmp_path / "hammer.pcd"
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(hammer_cloud.points)))
    pcd.normals = o3d.utility.Vector3dVector(np.array(hammer_cloud.normals))
    assert o3d.io.write_point_cloud(str(path), pcd, write_ascii=ascii, compressed=compressed)
    loaded = load_tool(path)
    np.testing.assert_allclose(loaded.points, hammer_cloud.points, atol=1e-6)
    np.testing.assert_allclose(loaded.normals, hammer_cloud.normals, atol=1e-5)


def test_pcd_with_label_field(tmp_path):
    path = tmp_path / "labelled.pcd"
    rows = "\n".join(f"{i * 0.01} {i * 0.02} 0.5 {1 + i % 2}" for i in range(30))
    path.write_text("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z label\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n"
                    f"WIDTH 30\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 30\nDATA ascii\n{rows}\n")
    cloud = load_tool(path)
    assert cloud.part_labels.tolist() == [1, 2]
    assert cloud.points[3] == pytest.approx([0.03, 0.06, 0.5])


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".off"])
def test_mesh_formats_are_sampled_area_uniformly(tmp_path, suffix):
    sq = BUILTIN_TOOLS["hammer"].part(2).superquadric
    vertices, faces = sq.mesh(48, 96)
    path = tmp_path / f"head{suffix}"
    trimesh.Trimesh(vertices, faces, process=False).export(str(path))
    cloud = load_tool(path, n_points=4000, seed=1)
    assert len(cloud) == 4000
    assert cloud.labels is None
    np.testing.assert_allclose(sq.inside_outside(cloud.points), 1.0, atol=0.05)
    # normals come from the faces and point outward
    assert np.mean(sq.inside_outside(cloud.points + 1e-3 * cloud.normals) > 1.0) > 0.99
    # seeded: the same load twice is identical
    np.testing.assert_array_equal(load_tool(path, n_points=4000, seed=1).points, cloud.points)


def test_labels_from_separate_file(tmp_path, toolweb):
    source = toolweb / "hammer_2_3dwh.ply"
    n = len(load_tool(source))
    labels = tmp_path / "labels.txt"
    np.savetxt(labels, np.arange(n) % 3, fmt="%d")
    assert load_tool(source, labels=labels).part_labels.tolist() == [0, 1, 2]
    with pytest.raises(ToolInputError, match=r"labels\.txt\.missing: no such label file"):
        load_tool(source, labels=tmp_path / "labels.txt.missing")


# ------------------------------------------------------------- bad input
def _ply(path, points, extra=None):
    from plyfile import PlyData, PlyElement

    fields = [("x", "f4"), ("y", "f4"), ("z", "f4")] + ([("segm", extra.dtype.str)] if extra is not None else [])
    vertex = np.empty(len(points), dtype=fields)
    vertex["x"], vertex["y"], vertex["z"] = np.asarray(points, dtype=float).T if len(points) else ([], [], [])
    if extra is not None:
        vertex["segm"] = extra
    PlyData([PlyElement.describe(vertex, "vertex")]).write(str(path))
    return path


def test_missing_file(tmp_path):
    with pytest.raises(ToolInputError, match=r"missing\.ply: no such file$"):
        load_tool(tmp_path / "missing.ply")


def test_directory_is_refused(tmp_path):
    with pytest.raises(ToolInputError, match="is a directory"):
        load_tool(tmp_path)


def test_unknown_format(tmp_path):
    path = tmp_path / "tool.xyz"
    path.write_text("0 0 0\n")
    with pytest.raises(ToolInputError, match=r"tool\.xyz: unknown format '\.xyz' \(expected one of \.ply, \.pcd"):
        load_tool(path)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.ply"
    path.write_bytes(b"")
    with pytest.raises(ToolInputError, match=r"empty\.ply: the file is empty"):
        load_tool(path)


def test_cloud_with_no_points(tmp_path):
    path = _ply(tmp_path / "none.ply", np.zeros((0, 3)))
    with pytest.raises(ToolInputError, match=r"none\.ply: the cloud has no points"):
        load_tool(path)


def test_nan_and_inf_coordinates(tmp_path):
    points = np.random.default_rng(0).random((50, 3))
    points[3, 1], points[7, 2] = np.nan, np.inf
    path = _ply(tmp_path / "nan.ply", points)
    with pytest.raises(ToolInputError, match=r"nan\.ply: 2 of 50 points have NaN or infinite coordinates"):
        load_tool(path)


def test_label_array_of_the_wrong_length(tmp_path, toolweb):
    source = toolweb / "hammer_1_3dwh.ply"
    with pytest.raises(ToolInputError, match=r"hammer_1_3dwh\.ply: has 10 labels for 31945 points"):
        load_tool(source, labels=np.ones(10, dtype=int))
    with pytest.raises(ToolInputError, match="has 2 labels for 3 points"):
        ToolCloud(points=np.zeros((3, 3)), labels=[1, 2], source="cloud.ply")


def test_non_integer_labels(tmp_path):
    path = _ply(tmp_path / "float_labels.ply", np.random.default_rng(0).random((30, 3)),
                extra=np.full(30, 1.5, dtype="f4"))
    with pytest.raises(ToolInputError, match=r"float_labels\.ply: part labels must be integers"):
        load_tool(path)


def test_malformed_ply(tmp_path):
    path = tmp_path / "broken.ply"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\nend_header\n\x00\x01")
    with pytest.raises(ToolInputError, match=r"broken\.ply: not a readable PLY file"):
        load_tool(path)


def test_ply_without_coordinates(tmp_path):
    from plyfile import PlyData, PlyElement

    vertex = np.zeros(5, dtype=[("x", "f4"), ("y", "f4")])
    path = tmp_path / "flat.ply"
    PlyData([PlyElement.describe(vertex, "vertex")]).write(str(path))
    with pytest.raises(ToolInputError, match=r"flat\.ply: PLY vertices lack the z coordinate"):
        load_tool(path)


def test_malformed_pcd(tmp_path):
    path = tmp_path / "broken.pcd"
    path.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n0 0 0\n")
    with pytest.raises(ToolInputError, match=r"broken\.pcd: malformed PCD header"):
        load_tool(path)
    path.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 3\nDATA ascii\n0 0 0\n")
    with pytest.raises(ToolInputError, match=r"broken\.pcd: malformed PCD data"):
        load_tool(path)


def test_unreadable_mesh(tmp_path):
    path = tmp_path / "broken.stl"
    path.write_bytes(b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n")
    with pytest.raises(ToolInputError, match=r"broken\.stl: "):
        load_tool(path)


def test_error_message_is_one_line(tmp_path):
    path = tmp_path / "nan.ply"
    points = np.ones((20, 3))
    points[0, 0] = np.nan
    _ply(path, points)
    with pytest.raises(ToolInputError) as info:
        load_tool(path)
    assert "\n" not in str(info.value)
    assert info.value.source == str(path)
