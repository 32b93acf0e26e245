"""Reading and writing tool files: .ply .pcd .obj .stl .off.

Every reader returns a :class:`~affordance_core.cloud.ToolCloud` in metres
(coordinates are taken as they are; see :mod:`affordance_core.preprocess`
to rescale). Point clouds keep their points; meshes are sampled
area-uniformly to ``n_points``, each sample with its face's normal, which
faces the way the face is wound. Per-point part labels are read from a
``segm`` (or ``label``/``part``) property in PLY and PCD files.
Any problem raises one
:class:`~affordance_core.errors.ToolInputError` naming the file.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.triangles import triangle_areas, uniform_in_triangles

POINT_CLOUD_FORMATS = (".ply", ".pcd")
MESH_FORMATS = (".obj", ".stl", ".off")
FORMATS = POINT_CLOUD_FORMATS + MESH_FORMATS
LABEL_FIELDS = ("segm", "label", "part")
"""Per-point integer properties read as part labels, first match wins."""
DEFAULT_MESH_POINTS = 30_000
FACE_NORMALS_COMMENT = "normals from mesh faces"
"""The PLY comment ``save_ply`` writes for a cloud whose normals are a mesh's faces' (``ToolCloud.normals_from_faces``),
so a cloud sampled from a mesh and saved keeps what its normals say when read back."""


def load_tool(
    path: str | os.PathLike[str],
    *,
    n_points: int = DEFAULT_MESH_POINTS,
    labels: np.ndarray | str | os.PathLike[str] | None = None,
    seed: int = 0,
) -> ToolCloud:
    """Read a tool file into a ``ToolCloud``.

    n_points: samples drawn from a mesh file (point clouds keep all points).
    labels: per-point part labels overriding the file's own: an integer
    array, or a text/.npy file with one label per point.
    seed: seeds mesh sampling, so a load is reproducible.
    """
    path = Path(path)
    if not path.exists():
        raise ToolInputError(path, "no such file")
    if path.is_dir():
        raise ToolInputError(path, "is a directory, not a tool file")
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ToolInputError(path, f"unknown format '{path.suffix or '(none)'}' (expected one of {', '.join(FORMATS)})")
    if n_points <= 0:
        raise ToolInputError(path, f"n_points must be positive, got {n_points}")
    if path.stat().st_size == 0:
        raise ToolInputError(path, "the file is empty")

    if suffix == ".ply":
        points, normals, file_labels, from_faces = _read_ply(path, n_points, seed)
    elif suffix == ".pcd":
        points, normals, file_labels, from_faces = *_read_pcd(path), False
    else:
        points, normals, file_labels, from_faces = _read_mesh(path, n_points, seed)

    if labels is not None:
        file_labels = _read_labels(labels, path)
    if normals is not None:
        normals = _usable_normals(points, normals, path)
    return ToolCloud(points=points, normals=normals, labels=file_labels, name=_tool_name(path), source=str(path),
                     normals_from_faces=from_faces and normals is not None)


def save_ply(cloud: ToolCloud, path: str | os.PathLike[str]) -> Path:
    """Write a binary little-endian PLY with x, y, z (double), optional nx, ny, nz and int ``segm``.

    The write is atomic: a temporary file in the same folder is renamed into place.
    """
    from plyfile import PlyData, PlyElement

    path = Path(path)
    fields = [("x", "f8"), ("y", "f8"), ("z", "f8")]
    if cloud.normals is not None:
        fields += [("nx", "f8"), ("ny", "f8"), ("nz", "f8")]
    if cloud.labels is not None:
        fields += [("segm", "i4")]
    vertex = np.empty(len(cloud), dtype=fields)
    vertex["x"], vertex["y"], vertex["z"] = cloud.points.T
    if cloud.normals is not None:
        vertex["nx"], vertex["ny"], vertex["nz"] = cloud.normals.T
    if cloud.labels is not None:
        vertex["segm"] = cloud.labels
    comments = [f"affordance-factory tool {cloud.name}"]
    if cloud.normals is not None and cloud.normals_from_faces:
        comments.append(FACE_NORMALS_COMMENT)
    data = PlyData([PlyElement.describe(vertex, "vertex")], text=False, byte_order="<", comments=comments)
    with atomic_path(path) as tmp:
        data.write(str(tmp))
    return path


def save_mesh(path: str | os.PathLike[str], vertices: np.ndarray, faces: np.ndarray,
              vertex_labels: np.ndarray | None = None, *, name: str = "tool") -> Path:
    """Write a triangle mesh by the path's suffix: ``.ply`` (binary little-endian; x, y, z double,
    optional int ``segm`` per vertex, int32 face indices) or ``.obj`` (text; OBJ has no per-vertex
    labels, so they are not written). Vertices (V, 3) m, faces (F, 3) indices. Atomic, like ``save_ply``.
    """
    path = Path(path)
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise ToolInputError(path, f"a mesh needs (V, 3) vertices and (F, 3) faces, got {vertices.shape} "
                                   f"and {faces.shape}")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ToolInputError(path, "faces index vertices that do not exist")
    if vertex_labels is not None and len(vertex_labels) != len(vertices):
        raise ToolInputError(path, f"{len(vertex_labels)} labels for {len(vertices)} vertices")
    suffix = path.suffix.lower()
    if suffix == ".ply":
        from plyfile import PlyData, PlyElement

        fields = [("x", "f8"), ("y", "f8"), ("z", "f8")] + ([("segm", "i4")] if vertex_labels is not None else [])
        vertex = np.empty(len(vertices), dtype=fields)
        vertex["x"], vertex["y"], vertex["z"] = vertices.T
        if vertex_labels is not None:
            vertex["segm"] = vertex_labels
        face = np.empty(len(faces), dtype=[("vertex_indices", "i4", (3,))])
        face["vertex_indices"] = faces
        data = PlyData([PlyElement.describe(vertex, "vertex"), PlyElement.describe(face, "face")], text=False,
                       byte_order="<", comments=[f"affordance-factory mesh {name}"])
        with atomic_path(path) as tmp:
            data.write(str(tmp))
    elif suffix == ".obj":
        with atomic_path(path) as tmp, open(tmp, "w", encoding="ascii") as out:
            out.write(f"# affordance-factory mesh {name}\n")
            np.savetxt(out, vertices, fmt="v %.9g %.9g %.9g")
            np.savetxt(out, faces + 1, fmt="f %d %d %d")  # OBJ counts vertices from 1
    else:
        raise ToolInputError(path, f"meshes are written as .ply or .obj, not '{path.suffix or '(none)'}'")
    return path


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()
"""Read once at import: os.umask can only be read by setting it, which is unsafe once threads run."""


class atomic_path:
    """Context manager yielding a temporary path that replaces ``path`` on success."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        os.close(fd)
        self.tmp = Path(name)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            os.chmod(self.tmp, 0o666 & ~_UMASK)  # mkstemp's file is private (0600); give the usual mode
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


def _tool_name(path: Path) -> str:
    return path.stem


def _usable_normals(points: np.ndarray, normals: np.ndarray, path: Path) -> np.ndarray | None:
    """The file's normals, with zero or non-finite ones re-estimated from their neighbours.

    Web models often carry a few zero normals (degenerate faces); a wholly
    unusable set is dropped so that the cloud counts as having none.
    """
    length = np.linalg.norm(normals, axis=1)
    bad = ~np.isfinite(length) | (length < 1e-6)
    if not bad.any():
        return normals
    if bad.all() or bad.sum() > len(points) - 3:
        warnings.warn(f"{path}: the file's normals are all zero or invalid; ignoring them",
                      ToolDataWarning, stacklevel=3)
        return None
    from scipy.spatial import cKDTree

    _, neighbours = cKDTree(points).query(points[bad], k=min(24, len(points)))
    patch = points[neighbours] - points[neighbours].mean(axis=1, keepdims=True)
    estimated = np.linalg.eigh(np.einsum("nki,nkj->nij", patch, patch))[1][:, :, 0]
    good = np.flatnonzero(~bad)
    _, nearest = cKDTree(points[good]).query(points[bad])
    reference = normals[good[nearest]]
    estimated *= np.where(np.einsum("ij,ij->i", estimated, reference) < 0, -1.0, 1.0)[:, None]
    repaired = normals.copy()
    repaired[bad] = estimated
    warnings.warn(f"{path}: {int(bad.sum())} of {len(normals)} normals are zero or invalid; "
                  "re-estimated them from their neighbours", ToolDataWarning, stacklevel=3)
    return repaired


# ---------------------------------------------------------------- PLY
def _read_ply(path: Path, n_points: int, seed: int):
    from plyfile import PlyData

    try:
        ply = PlyData.read(str(path))
    except Exception as err:  # plyfile raises many types for a malformed file
        raise ToolInputError(path, f"not a readable PLY file ({_short(err)})") from None
    names = [element.name for element in ply.elements]
    if "vertex" not in names:
        raise ToolInputError(path, "PLY file has no 'vertex' element")
    vertex = ply["vertex"].data
    props = vertex.dtype.names or ()
    missing = [axis for axis in "xyz" if axis not in props]
    if missing:
        raise ToolInputError(path, f"PLY vertices lack the {', '.join(missing)} coordinate(s)")
    points = np.column_stack([vertex[axis] for axis in "xyz"]).astype(np.float64)
    normals = (np.column_stack([vertex[n] for n in ("nx", "ny", "nz")]).astype(np.float64)
               if all(n in props for n in ("nx", "ny", "nz")) else None)
    label_field = next((f for f in LABEL_FIELDS if f in props), None)
    labels = _integer_labels(vertex[label_field], path) if label_field else None

    faces = _ply_faces(ply, path) if "face" in names else None
    if faces is None or len(faces) == 0:
        return points, normals, labels, FACE_NORMALS_COMMENT in ply.comments
    if len(points) == 0:
        raise ToolInputError(path, "the cloud has no points")
    if faces.max() >= len(points) or faces.min() < 0:
        raise ToolInputError(path, "PLY faces index vertices that do not exist")
    face_labels = None if labels is None else _face_labels(labels, faces)
    return *_sample_triangles(points, faces, face_labels, n_points, seed, path), True


def _ply_faces(ply, path: Path) -> np.ndarray | None:
    face = ply["face"].data
    if len(face) == 0:
        return None
    key = next((k for k in ("vertex_indices", "vertex_index") if k in (face.dtype.names or ())), None)
    if key is None:
        raise ToolInputError(path, "PLY faces have no vertex_indices property")
    rows = face[key]
    lengths = np.fromiter((len(r) for r in rows), dtype=np.int64, count=len(rows))
    if np.all(lengths == 3):
        return np.vstack(rows).astype(np.int64)
    # Polygons: fan-triangulate each face around its first vertex.
    polygons = [np.asarray(r, dtype=np.int64) for r in rows if len(r) >= 3]
    return np.vstack([np.column_stack([np.full(len(p) - 2, p[0]), p[1:-1], p[2:]]) for p in polygons])


def _face_labels(vertex_labels: np.ndarray, faces: np.ndarray) -> np.ndarray:
    corner = vertex_labels[faces]
    # Majority of the three corners; with three different labels, the first corner's.
    return np.where(corner[:, 1] == corner[:, 2], corner[:, 1], corner[:, 0])


# ---------------------------------------------------------------- PCD
_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4", ("I", 8): "i8",
              ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}


def _read_pcd(path: Path):
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    offset = 0
    while True:
        end = raw.find(b"\n", offset)
        if end < 0:
            raise ToolInputError(path, "PCD header has no DATA line")
        line = raw[offset:end].decode("ascii", errors="replace").strip()
        offset = end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        header[key.upper()] = values
        if key.upper() == "DATA":
            break
    try:
        fields = header["FIELDS"]
        sizes = [int(s) for s in header["SIZE"]]
        types = [t.upper() for t in header["TYPE"]]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
        n = int(header["POINTS"][0]) if "POINTS" in header else int(header["WIDTH"][0]) * int(header["HEIGHT"][0])
        data_kind = header["DATA"][0].lower()
        if not (len(fields) == len(sizes) == len(types) == len(counts)):
            raise ValueError("FIELDS, SIZE, TYPE and COUNT differ in length")
        dtype = np.dtype([(f, _PCD_TYPES[(t, s)], (c,)) if c > 1 else (f, _PCD_TYPES[(t, s)])
                          for f, s, t, c in zip(fields, sizes, types, counts)])
    except (KeyError, IndexError, ValueError) as err:
        raise ToolInputError(path, f"malformed PCD header ({_short(err)})") from None
    body = raw[offset:]
    try:
        if data_kind == "ascii":
            table = np.loadtxt(body.decode("ascii").splitlines(), dtype=np.float64, ndmin=2)
            if table.shape != (n, sum(counts)) and not (n == 0 and table.size == 0):
                raise ValueError(f"expected {n} rows of {sum(counts)} values, got {table.shape}")
            columns = np.cumsum([0] + counts)
            array = {f: table[:, columns[i]] for i, f in enumerate(fields)}
        elif data_kind == "binary":
            if len(body) < n * dtype.itemsize:
                raise ValueError(f"expected {n * dtype.itemsize} bytes of data, got {len(body)}")
            record = np.frombuffer(body, dtype=dtype, count=n)
            array = {f: record[f] for f in fields}
        elif data_kind == "binary_compressed":
            compressed, uncompressed = np.frombuffer(body[:8], dtype="<u4")
            plain = _lzf_decompress(body[8:8 + int(compressed)], int(uncompressed))
            array, start = {}, 0
            for f in fields:  # binary_compressed stores each field as one contiguous column
                column_dtype = dtype[f]
                size = column_dtype.itemsize * n
                array[f] = np.frombuffer(plain[start:start + size], dtype=column_dtype.base,
                                         count=n * max(1, column_dtype.shape[0] if column_dtype.shape else 1))
                start += size
        else:
            raise ValueError(f"unknown DATA kind '{data_kind}'")
    except (ValueError, UnicodeDecodeError) as err:
        raise ToolInputError(path, f"malformed PCD data ({_short(err)})") from None
    missing = [axis for axis in "xyz" if axis not in array]
    if missing:
        raise ToolInputError(path, f"PCD fields lack the {', '.join(missing)} coordinate(s)")
    points = np.column_stack([array[a] for a in "xyz"]).astype(np.float64)
    normal_fields = ("normal_x", "normal_y", "normal_z")
    normals = (np.column_stack([array[f] for f in normal_fields]).astype(np.float64)
               if all(f in array for f in normal_fields) else None)
    label_field = next((f for f in LABEL_FIELDS if f in array), None)
    labels = _integer_labels(array[label_field], path) if label_field else None
    return points, normals, labels


def _lzf_decompress(data: bytes, expected: int) -> bytes:
    """LZF (liblzf) decompression, as PCL's binary_compressed uses. Loops over tokens, not points."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            out += data[i:i + ctrl + 1]
            i += ctrl + 1
        else:  # back reference
            length = ctrl >> 5
            if length == 7:
                length += data[i]
                i += 1
            ref = len(out) - ((ctrl & 0x1F) << 8) - data[i] - 1
            i += 1
            if ref < 0:
                raise ValueError("corrupt LZF stream")
            for _ in range(length + 2):  # references may overlap their own output
                out.append(out[ref])
                ref += 1
    if len(out) != expected:
        raise ValueError(f"LZF data decompressed to {len(out)} bytes, expected {expected}")
    return bytes(out)


# ---------------------------------------------------------------- meshes
def _read_mesh(path: Path, n_points: int, seed: int):
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as err:
        raise ToolInputError(path, f"not a readable mesh file ({_short(err)})") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64)
    if len(vertices) == 0:
        raise ToolInputError(path, "the mesh has no vertices")
    if len(faces) == 0:  # a bare vertex list is a point cloud
        return vertices, None, None, False
    return *_sample_triangles(vertices, faces, None, n_points, seed, path), True


def _sample_triangles(vertices: np.ndarray, faces: np.ndarray, face_labels: np.ndarray | None,
                      n_points: int, seed: int, path: Path):
    """Area-uniform samples on a triangle mesh, with face normals and labels carried over."""
    if not np.isfinite(vertices).all():
        raise ToolInputError(path, "mesh vertices have NaN or infinite coordinates")
    tri = vertices[faces]
    area = triangle_areas(tri)
    if area.sum() <= 0:
        raise ToolInputError(path, "the mesh has zero surface area")
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(faces), size=n_points, p=area / area.sum())
    points = uniform_in_triangles(tri[chosen], rng)
    cross = np.cross(tri[chosen, 1] - tri[chosen, 0], tri[chosen, 2] - tri[chosen, 0])
    normals = cross / np.maximum(2.0 * area[chosen], 1e-300)[:, None]
    labels = None if face_labels is None else face_labels[chosen]
    return points, normals, labels


# ---------------------------------------------------------------- labels
def _integer_labels(values: np.ndarray, path: Path) -> np.ndarray:
    values = np.asarray(values)
    if values.dtype.kind == "f" and (not np.isfinite(values).all() or np.any(values != np.round(values))):
        raise ToolInputError(path, "part labels must be integers")
    return values.astype(np.int64)


def _read_labels(labels: np.ndarray | str | os.PathLike[str], tool_path: Path) -> np.ndarray:
    if isinstance(labels, (str, os.PathLike)):
        label_path = Path(labels)
        if not label_path.is_file():
            raise ToolInputError(label_path, "no such label file")
        try:
            values = np.load(label_path) if label_path.suffix == ".npy" else np.loadtxt(label_path, ndmin=1)
        except (ValueError, OSError) as err:
            raise ToolInputError(label_path, f"not a readable label file ({_short(err)})") from None
        return _integer_labels(np.ravel(values), label_path)
    return _integer_labels(np.ravel(labels), tool_path)


def _short(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= 160 else text[:157] + "..."
