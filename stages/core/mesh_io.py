"""Polygon meshes in and out of files, kept as they are.

Reading goes through pymeshlab, so every format it reads works (OBJ, PLY, OFF,
STL, ...), except OBJ and binary PLY files of plain positions and polygons,
which are parsed here alone (:func:`read_mesh`). MeshLab stores triangles
only and marks the interior edges of each polygon "faux";
:meth:`pymeshlab.Mesh.polygonal_face_list` gives the polygons
back, so a quad mesh stays a quad mesh. The vertex order of the file is kept.

Writing OBJ, PLY and OFF is done here rather than through pymeshlab because its
writers (measured with pymeshlab 2025.7) round OBJ coordinates to 7 digits, lose
per-corner UVs once coordinates are replaced, and triangulate PLY output. Our
writers keep float64 coordinates exactly (17 significant digits in text
formats, doubles in binary PLY), polygons, and UVs (OBJ: per corner, seams
kept; PLY: per vertex). Other formats are written by pymeshlab as triangles.

The in-memory layout is USD's: ``face_vertex_counts`` (one entry per polygon)
and ``face_vertex_indices`` (the polygons' corners, concatenated), plus
optional per-corner UVs (USD's ``faceVarying`` ``primvars:st``).

Every polygon is read starting at its smallest vertex index (same cyclic
order, same orientation), so that reads are deterministic. Known pymeshlab
behaviour on read: UVs are held in float32 (they come back to about 1e-7), and
a face that repeats a vertex index (for example ``f 1 2 2``) is dropped.
"""

from __future__ import annotations

import os
import re
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from stages.core.files import atomic_path

WRITABLE_EXACT = (".obj", ".ply", ".off")
USD_SUFFIXES = (".usd", ".usda", ".usdc")


def frame_suffix(neutral: str | os.PathLike) -> str:
    """The suffix result frames of a neutral are written with: its own, or OBJ for a USD asset (whose
    animation is its USD result)."""
    suffix = Path(neutral).suffix.lower()
    return ".obj" if suffix in USD_SUFFIXES else Path(neutral).suffix


# An OBJ's statements, one per line (the captured text stops at a comment): the
# readers, the input check and the job sizes all count and parse them alike.
OBJ_VERTEX_LINES = re.compile(rb"(?m)^[ \t]*v[ \t]+([^\r\n#]*)")
OBJ_TEXTURE_LINES = re.compile(rb"(?m)^[ \t]*vt[ \t]+([^\r\n#]*)")
OBJ_FACE_LINES = re.compile(rb"(?m)^[ \t]*f[ \t]+([^\r\n#]*)")


class MeshError(ValueError):
    """A mesh file that cannot be used, with the file named in the message."""


@dataclass(frozen=True)
class Mesh:
    """A polygon mesh: vertices, polygons in USD layout, optional corner UVs."""

    vertices: np.ndarray  # (V, 3) float64
    face_vertex_counts: np.ndarray  # (F,) int64, each >= 3
    face_vertex_indices: np.ndarray  # (sum(counts),) int64
    corner_uvs: np.ndarray | None = None  # (sum(counts), 2) float64

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.face_vertex_counts)

    @property
    def face_starts(self) -> np.ndarray:
        """Index into ``face_vertex_indices`` of each polygon's first corner."""
        return np.concatenate([[0], np.cumsum(self.face_vertex_counts)[:-1]]).astype(np.int64)

    def with_vertices(self, vertices: np.ndarray) -> Mesh:
        """The same topology and UVs with new vertex positions."""
        vertices = np.asarray(vertices, dtype=np.float64)
        if vertices.shape != self.vertices.shape:
            raise ValueError(f"expected vertices of shape {self.vertices.shape}, got {vertices.shape}")
        return replace(self, vertices=vertices)

    def same_topology(self, other: Mesh) -> bool:
        """True when both meshes have the same vertex count and the same polygons."""
        return (
            self.n_vertices == other.n_vertices
            and np.array_equal(self.face_vertex_counts, other.face_vertex_counts)
            and np.array_equal(self.face_vertex_indices, other.face_vertex_indices)
        )

    def triangles(self) -> np.ndarray:
        """Fan triangulation of every polygon, (T, 3), for renderers and ray casting."""
        counts = self.face_vertex_counts
        starts = self.face_starts
        n_tris = counts - 2
        face_of_tri = np.repeat(np.arange(self.n_faces), n_tris)
        k = np.arange(n_tris.sum()) - np.repeat(np.cumsum(n_tris) - n_tris, n_tris)
        first = starts[face_of_tri]
        idx = self.face_vertex_indices
        return np.stack([idx[first], idx[first + k + 1], idx[first + k + 2]], axis=1)


def read_mesh(path: str | os.PathLike) -> Mesh:
    """Read any mesh format pymeshlab reads; raise MeshError naming the file on failure.

    OBJ and binary PLY files of plain positions and polygons (what every stage writes, and most
    exporters) are parsed here alone, as they are for the polygons anyway: the same numbers as
    pymeshlab's (tests/test_mesh_io.py), without its 0.3 s of import and plugins and its second parse
    (0.12 -> 0.06 s on ICT's 9.4k-vertex face), which every job paid for each mesh it read (issue #31).
    Anything else goes through pymeshlab, which reads and checks it."""
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: no such mesh file")
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: the file is empty")
    if path.suffix.lower() in USD_SUFFIXES:  # every Mesh prim, joined in world space
        from stages.core.usd_io import read_usd

        return read_usd(path)[0]
    if path.suffix.lower() == ".obj":
        obj = _obj_lines(path)
        plain = _plain_obj(*obj)
        return plain if plain is not None else _read_with_pymeshlab(path, obj)
    plain = _plain_ply(path.read_bytes()) if path.suffix.lower() == ".ply" else None
    return plain if plain is not None else _read_with_pymeshlab(path)


def _obj_lines(path: Path) -> tuple[list[bytes], tuple]:
    """An OBJ's vertex lines and its polygons as the file has them (_obj_polygons). Read before
    pymeshlab, which aborts the whole process on a face that refers to a missing vertex."""
    data = path.read_bytes()
    vertex_rows = OBJ_VERTEX_LINES.findall(data)
    return vertex_rows, _obj_polygons(path, data, len(vertex_rows))


def _read_with_pymeshlab(path: Path, obj: tuple[list[bytes], tuple] | None = None) -> Mesh:
    """Any format pymeshlab reads, its polygons as the file has them where we can read them; ``obj``:
    an OBJ's lines (_obj_lines) where already read."""
    import pymeshlab

    if obj is None and path.suffix.lower() == ".obj":
        obj = _obj_lines(path)
    vertex_lines, obj_polygons = (len(obj[0]), obj[1]) if obj is not None else (0, None)
    meshset = pymeshlab.MeshSet()
    try:
        with working_directory_kept():
            meshset.load_new_mesh(str(path))
    except pymeshlab.PyMeshLabException as error:
        detail = " ".join(str(error).split())
        raise MeshError(f"{path}: cannot be read as a mesh ({detail})") from None
    mesh = meshset.current_mesh()
    vertices = np.array(mesh.vertex_matrix(), dtype=np.float64)
    if len(vertices) == 0:
        raise MeshError(f"{path}: the mesh has no vertices")
    if mesh.face_number() == 0:
        raise MeshError(f"{path}: the mesh has no faces (a point cloud cannot be animated)")
    if obj_polygons is not None:
        if len(vertices) != vertex_lines:
            raise MeshError(
                f"{path}: the file has {vertex_lines} vertex lines but {len(vertices)} vertices "
                "could be read (invalid coordinates?)"
            )
        counts, indices, corner_uvs = obj_polygons
        order = _canonical_corner_order(counts, indices)
        return Mesh(vertices, counts, indices[order], None if corner_uvs is None else corner_uvs[order])
    polygons = _ply_polygons(path.read_bytes(), len(vertices)) if path.suffix.lower() == ".ply" else None
    if polygons is None:
        polygons = mesh.polygonal_face_list()
        counts = np.fromiter((len(p) for p in polygons), dtype=np.int64, count=len(polygons))
        indices = np.concatenate(polygons).astype(np.int64)
    else:
        counts, indices = polygons
        if len(indices) and (indices.min() < 0 or indices.max() >= len(vertices)):
            raise MeshError(f"{path}: a face refers to a vertex that does not exist")
    corner_uvs = None
    if mesh.has_wedge_tex_coord():
        corner_uvs = _corner_uvs_from_wedges(
            path, counts, indices, mesh.face_matrix(), mesh.wedge_tex_coord_matrix(), len(vertices)
        )
    elif mesh.has_vertex_tex_coord():
        corner_uvs = np.asarray(mesh.vertex_tex_coord_matrix(), dtype=np.float64)[indices]
    order = _canonical_corner_order(counts, indices)
    return Mesh(vertices, counts, indices[order], None if corner_uvs is None else corner_uvs[order])


def _plain_positions(table: np.ndarray | None) -> np.ndarray | None:
    """Vertex rows of exactly x, y, z, all finite; None for anything else (colours, weights, a NaN),
    which pymeshlab reads and judges."""
    if table is None or table.shape[1] != 3 or not len(table) or not np.isfinite(table).all():
        return None
    return table


def _plain_obj(vertex_rows: list[bytes], polygons: tuple) -> Mesh | None:
    """An OBJ of x, y, z vertex lines and faces (its vertex lines, and its polygons as _obj_polygons
    reads them), read here; None for anything else."""
    counts, indices, corner_uvs = polygons
    vertices = _plain_positions(_uniform_rows(vertex_rows))
    if vertices is None or not len(counts):
        return None
    order = _canonical_corner_order(counts, indices)
    return Mesh(vertices, counts, indices[order], None if corner_uvs is None else corner_uvs[order])


def _plain_ply(data: bytes) -> Mesh | None:
    """A binary PLY of only x, y, z per vertex and one list of corners per face, read here; None for
    anything else (UVs, normals, colours, other elements, ASCII)."""
    quick = ply_vertices(data)
    header = ply_header(data)
    if quick is None or header is None:
        return None
    _, elements, _ = header
    if [e[0] for e in elements] != ["vertex", "face"] or [w[1] for w in elements[0][2]] != ["x", "y", "z"]:
        return None
    vertices = _plain_positions(quick[0])
    try:
        polygons = _ply_polygons(data, len(quick[0]))
    except (ValueError, IndexError):  # cut off: pymeshlab says so
        return None
    if vertices is None or polygons is None or not len(polygons[0]):
        return None
    counts, indices = polygons
    if (counts < 3).any() or indices.min() < 0 or indices.max() >= len(vertices):
        return None
    order = _canonical_corner_order(counts, indices)
    return Mesh(vertices, counts, indices[order])


def obj_face_lines(data: bytes) -> bytes:
    """An OBJ's ``f`` statements as they are written: two files whose face lines agree share one topology."""
    return b"\n".join(OBJ_FACE_LINES.findall(data))


def obj_vertices(data: bytes) -> np.ndarray | None:
    """An OBJ's vertex positions (N, 3) from its ``v`` lines in one vectorized parse; None where
    the lines are not all alike (a reader then reads the file in full)."""
    table = _uniform_rows(OBJ_VERTEX_LINES.findall(data))
    return table[:, :3] if table is not None and table.shape[1] >= 3 else None


def _obj_polygons(
    path: Path, data: bytes, n_vertices: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """An OBJ's polygons and per-corner UVs as the file has them.

    pymeshlab triangulates polygons on reading and rebuilds them from "faux"
    edges: measured on a quad-dominant remesh, that merged 61 pairs of quads
    into octagons, and on re-reading those it did not return (an endless
    loop); it also drops faces that repeat a vertex or another face, and keeps
    UVs in float32. So the ``f`` and ``vt`` lines are read here (vertices still
    come from pymeshlab, which parses and checks the file).
    """
    lines = OBJ_FACE_LINES.findall(data)
    counts = np.fromiter((len(line.split()) for line in lines), dtype=np.int64, count=len(lines))
    joined = b" ".join(lines)
    corners = _uniform_obj_corners(joined, int(counts.sum()))
    if corners is None:  # corners written in more than one way: one by one
        vertex_refs, uv_refs = [], []
        for corner in joined.split():
            refs = corner.split(b"/")
            vertex_refs.append(int(refs[0]))
            uv_refs.append(int(refs[1]) if len(refs) > 1 and refs[1] else 0)
        corners = np.array(vertex_refs, dtype=np.int64), np.array(uv_refs, dtype=np.int64)
    if (counts < 3).any():
        raise MeshError(f"{path}: a face has fewer than 3 corners")
    indices, uv_index = corners
    indices = np.where(indices < 0, n_vertices + indices, indices - 1)  # negative: relative to the end
    if len(indices) and (indices.min() < 0 or indices.max() >= n_vertices):
        raise MeshError(f"{path}: a face refers to a vertex that does not exist")
    corner_uvs = None
    if len(uv_index) and (uv_index != 0).all():
        rows = OBJ_TEXTURE_LINES.findall(data)
        uvs = _uniform_rows(rows)
        if uvs is None:  # rows of more than one width: one by one
            uvs = [[float(v) for v in row.split()[:2]] for row in rows]
        uvs = np.array(uvs, dtype=np.float64)[..., :2].reshape(-1, 2)
        uv_index = np.where(uv_index < 0, len(uvs) + uv_index, uv_index - 1)
        if uv_index.min() < 0 or uv_index.max() >= len(uvs):
            raise MeshError(f"{path}: a face refers to a texture coordinate that does not exist")
        corner_uvs = uvs[uv_index]
    return counts, indices, corner_uvs


def _numbers(text: bytes, dtype) -> np.ndarray | None:
    """The whitespace-separated numbers of ``text`` in one vectorized parse; None where a word is none."""
    with warnings.catch_warnings():  # a word that is no number ends the parse with a warning
        warnings.simplefilter("error")
        try:
            return np.fromstring(text, dtype=dtype, sep=" ")
        except (ValueError, DeprecationWarning):
            return None


def _uniform_rows(rows: list[bytes]) -> np.ndarray | None:
    """Rows of numbers (``v`` or ``vt`` lines) as one (N, width) array; None where the rows are not all
    of one width or hold a word that is no number."""
    if not rows:
        return None
    width = len(rows[0].split())
    values = _numbers(b" ".join(rows), np.float64)
    if values is None or not width or len(values) != width * len(rows):
        return None
    return values.reshape(len(rows), width)


def _uniform_obj_corners(corners: bytes, n_corners: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertex refs, texture refs, 0 where none) of OBJ face corners (``v``, ``v/vt``, ``v//vn`` or
    ``v/vt/vn`` words) written all alike, in one vectorized parse: a Python loop over a 9.4k-vertex face's
    corners took 0.19 s, and every stage reads such files. None where they are not all alike."""
    first = corners[: corners.find(b" ")] if b" " in corners else corners
    slashes = first.count(b"/")
    if corners.count(b"/") != slashes * n_corners:
        return None
    no_texture = slashes == 2 and b"//" in first
    if corners.count(b"//") != (n_corners if no_texture else 0):
        return None
    fields = 1 if slashes == 0 else 2 if no_texture else slashes + 1
    values = _numbers(corners.replace(b"/", b" "), np.int64)
    if values is None or len(values) != fields * n_corners:
        return None
    values = values.reshape(n_corners, fields)
    texture = values[:, 1] if fields > 1 and not no_texture else np.zeros(n_corners, dtype=np.int64)
    return values[:, 0], texture


PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
             "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
             "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}  # fmt: skip


def ply_header(data: bytes) -> tuple[str, list[tuple[str, int, list[list[str]]]], int] | None:
    """A PLY's format, its elements (name, count, properties as the words after ``property``),
    and the offset of its data; None if it is not PLY."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        return None
    elements, fmt = [], ""
    for line in data[:end].decode("latin-1").splitlines():
        words = line.split()
        if words[:1] == ["format"]:
            fmt = words[1]
        elif words[:1] == ["element"] and len(words) == 3:
            elements.append((words[1], int(words[2]), []))
        elif words[:1] == ["property"] and elements:
            elements[-1][2].append(words[1:])
    return fmt, elements, data.index(b"\n", end) + 1


def ply_vertices(data: bytes) -> tuple[np.ndarray, int, int] | None:
    """A binary PLY's vertex positions (N, 3) read straight from its vertex records, and the offsets where
    the records start (the header's end) and end; None for anything but fixed-size vertex properties
    with x, y, z, first in the file (a reader then reads the file in full)."""
    header = ply_header(data)
    if header is None:
        return None
    fmt, elements, body = header
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    if order is None or not elements or elements[0][0] != "vertex":
        return None
    _, n_vertices, properties = elements[0]
    if any(len(words) != 2 or words[0] not in PLY_TYPES for words in properties):
        return None
    names = [words[1] for words in properties]
    if not {"x", "y", "z"} <= set(names) or len(set(names)) != len(names):
        return None
    record = np.dtype([(name, order + PLY_TYPES[kind]) for kind, name in properties])
    end = body + n_vertices * record.itemsize
    if end > len(data):
        return None
    records = np.frombuffer(data, record, n_vertices, body)
    return np.column_stack([records[axis].astype(np.float64) for axis in "xyz"]), body, end


def off_words(data: bytes) -> list[bytes]:
    """An OFF file's words, comments removed: keyword, counts, then the numbers."""
    return re.sub(rb"#[^\n]*", b"", data).split()


@dataclass(frozen=True)
class MeshHeader:
    """What a mesh file says of itself before its data: the one header reader for the input checks,
    the job sizes and the readers. Counts are None where the format declares none (STL)."""

    vertices: int | None
    faces: int | None
    ply_format: str | None = None  # ascii, binary_little_endian, binary_big_endian
    ply_vertex_properties: tuple[tuple[str, str], ...] = ()  # (name, type) when vertices come first
    ply_data_offset: int | None = None


HEADER_BYTES = 1 << 16  # PLY and OFF headers end well within this


def read_mesh_header(path: str | os.PathLike, data: bytes | None = None) -> MeshHeader:
    """The header of a mesh file (``data``: its bytes where the caller has them; an OBJ's counts
    need the whole file, PLY and OFF only the first ``HEADER_BYTES``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if data is None:
        with path.open("rb") as stream:
            data = stream.read() if suffix == ".obj" else stream.read(HEADER_BYTES)
    if suffix == ".obj":
        return MeshHeader(len(OBJ_VERTEX_LINES.findall(data)), len(OBJ_FACE_LINES.findall(data)))
    if suffix == ".off":
        words = off_words(data[:HEADER_BYTES])
        counts = [int(w) if w.isdigit() else None for w in words[1:3]] + [None, None]
        return MeshHeader(counts[0], counts[1])
    if suffix == ".ply":
        header = ply_header(data)
        if header is None:
            return MeshHeader(None, None)
        fmt, elements, body = header
        counts = {name: count for name, count, _ in elements}
        properties = ()
        if elements and elements[0][0] == "vertex":  # vertices after another element: not decoded here
            properties = tuple((words[-1], words[0]) for words in elements[0][2])
        return MeshHeader(counts.get("vertex"), counts.get("face"), fmt, properties, body)
    return MeshHeader(None, None)


def _ply_polygons(data: bytes, n_vertices: int) -> tuple[np.ndarray, np.ndarray] | None:
    """A PLY's polygons as the file has them (pymeshlab merges some, as for OBJ).

    Handles the common layout: fixed-size vertex properties, then a face
    element holding one list of corner indices. None for anything else (the
    caller falls back to pymeshlab's polygons).
    """
    header = ply_header(data)
    if header is None:
        return None
    fmt, elements, body = header
    if [e[0] for e in elements][:2] != ["vertex", "face"] or elements[0][1] != n_vertices:
        return None
    _, n_faces, face_properties = elements[1]
    vertex_types = [p[0] for p in elements[0][2]]
    if len(face_properties) != 1 or face_properties[0][0] != "list" or "list" in vertex_types:
        return None
    count_type, index_type = (PLY_TYPES.get(t) for t in face_properties[0][1:3])
    if count_type is None or index_type is None or any(t not in PLY_TYPES for t in vertex_types):
        return None
    if fmt == "ascii":
        lines = data[body:].decode("latin-1").split("\n")[n_vertices : n_vertices + n_faces]
        rows = [[int(v) for v in line.split()] for line in lines]
        if len(rows) != n_faces or any(len(r) != r[0] + 1 for r in rows if r):
            return None
        counts = np.array([r[0] for r in rows], dtype=np.int64)
        return counts, np.array([v for r in rows for v in r[1:]], dtype=np.int64)
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    if order is None:
        return None
    start = body + n_vertices * sum(np.dtype(PLY_TYPES[t]).itemsize for t in vertex_types)
    count_dtype, index_dtype = np.dtype(order + count_type), np.dtype(order + index_type)
    first = int(np.frombuffer(data, count_dtype, 1, start)[0]) if n_faces else 0
    uniform = np.dtype([("n", count_dtype), ("corners", index_dtype, (first,))]) if first else None
    if uniform is not None and start + n_faces * uniform.itemsize == len(data):
        records = np.frombuffer(data, uniform, n_faces, start)
        if (records["n"] == first).all():  # every face has as many corners: one read
            return np.full(n_faces, first, dtype=np.int64), records["corners"].astype(np.int64).ravel()
    # Polygons of mixed sizes: walk the records for their counts (plain integers, which is
    # quick), then read every corner index in one gather.
    counts, corner_starts, position = np.empty(n_faces, dtype=np.int64), np.empty(n_faces, np.int64), start
    read_count = (lambda at: data[at]) if count_dtype.itemsize == 1 else (
        lambda at: int(np.frombuffer(data, count_dtype, 1, at)[0])
    )  # fmt: skip
    for k in range(n_faces):
        counts[k] = read_count(position)
        corner_starts[k] = position + count_dtype.itemsize
        position = corner_starts[k] + counts[k] * index_dtype.itemsize
    face = np.repeat(np.arange(n_faces), counts)
    corner = np.arange(len(face)) - np.repeat(np.cumsum(counts) - counts, counts)
    byte = corner_starts[face] + corner * index_dtype.itemsize
    raw = np.frombuffer(data, np.uint8)[byte[:, None] + np.arange(index_dtype.itemsize)]
    return counts, raw.copy().view(index_dtype).ravel().astype(np.int64)


def _canonical_corner_order(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Corner permutation that starts every polygon at its smallest vertex index.

    pymeshlab returns a polygon starting at a corner of its choosing, and not
    the same one after a write and re-read; starting each at its smallest
    vertex (same cyclic order, same orientation) makes reads deterministic, so
    a mesh, its frames and our outputs compare equal.
    """
    face = np.repeat(np.arange(len(counts)), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    first_min = np.lexsort((indices, face))[starts]  # corner holding each face's smallest vertex
    shift = first_min - starts
    position = np.arange(len(indices)) - starts[face]
    return starts[face] + (position + shift[face]) % counts[face]


def _corner_uvs_from_wedges(path, counts, indices, triangles, wedge_uvs, n_vertices):
    """Per-polygon-corner UVs from MeshLab's per-triangle-corner ("wedge") UVs.

    MeshLab fans each polygon into ``count - 2`` consecutive triangles, in
    polygon order, so polygon p owns the triangles starting at
    ``cumsum(counts - 2)[p - 1]``; a corner's UV is the wedge UV of that vertex
    in any of its polygon's triangles.
    """
    n_tris = counts - 2
    if n_tris.sum() != len(triangles):
        raise MeshError(f"{path}: its polygons and triangles disagree (faces with invalid vertices?)")
    face_of_tri = np.repeat(np.arange(len(counts)), n_tris)
    wedge_keys = (np.repeat(face_of_tri, 3) * n_vertices + triangles.reshape(-1)).astype(np.int64)
    order = np.argsort(wedge_keys, kind="stable")
    sorted_keys = wedge_keys[order]
    corner_keys = np.repeat(np.arange(len(counts)), counts) * n_vertices + indices
    found = np.searchsorted(sorted_keys, corner_keys)
    found = np.minimum(found, len(sorted_keys) - 1)
    if not np.array_equal(sorted_keys[found], corner_keys):
        raise MeshError(f"{path}: a polygon corner has no triangle corner; its UVs cannot be recovered")
    return np.asarray(wedge_uvs, dtype=np.float64).reshape(-1, 2)[order[found]]


def write_mesh(mesh: Mesh, path: str | os.PathLike) -> None:
    """Write a mesh, choosing the format by extension, atomically (no half-written file).

    OBJ, PLY and OFF keep polygons, float64 coordinates and (OBJ, PLY) UVs;
    other formats go through pymeshlab as triangles.
    """
    try:
        writer = MeshWriter(mesh, Path(path).suffix)
    except MeshError as error:
        raise MeshError(f"{path}: {error}") from None
    writer.write(mesh.vertices, path)


class MeshWriter:
    """Writes many vertex sets on one topology (the frames of a result) quickly.

    Everything but the vertex positions (faces, UVs, headers) is encoded once.
    """

    def __init__(self, template: Mesh, suffix: str):
        self.template = template
        self.suffix = suffix.lower()
        if self.suffix == ".obj":
            self._static = _obj_static(template)
        elif self.suffix == ".ply":
            self._static = _ply_static(template)
        elif self.suffix == ".off":
            self._static = _off_static(template)
        else:
            self._static = None

    def write(self, vertices: np.ndarray, path: str | os.PathLike) -> None:
        path = Path(path)
        vertices = np.asarray(vertices, dtype=np.float64)
        if vertices.shape != self.template.vertices.shape:
            raise ValueError(f"need vertices of shape {self.template.vertices.shape}, not {vertices.shape}")
        with atomic_path(path) as tmp:
            if self.suffix == ".obj":
                header, tail = self._static
                tmp.write_text(header + _float_lines("v ", vertices) + tail)
            elif self.suffix == ".ply":
                header, vertex_fields, uvs, faces = self._static
                records = np.empty(len(vertices), dtype=vertex_fields)
                records["x"], records["y"], records["z"] = vertices.T
                if uvs is not None:
                    records["u"], records["v"] = uvs.T
                tmp.write_bytes(header + records.tobytes() + faces)
            elif self.suffix == ".off":
                header, faces = self._static
                tmp.write_text(header + _float_lines("", vertices) + faces)
            else:
                _write_with_pymeshlab(self.template.with_vertices(vertices), tmp)


def _float_lines(prefix: str, rows: np.ndarray) -> str:
    # %r is the shortest text that reads back as exactly the same float64. One format over every row:
    # 30 % faster than a format per row (28 -> 20 ms on a 9.4k-vertex face), the same text.
    fmt = prefix + " ".join(["%r"] * rows.shape[1]) + "\n"
    return (fmt * len(rows)) % tuple(rows.ravel().tolist())


def _polygon_lines(prefix: str, counts: np.ndarray, corner_tokens: list[str]) -> str:
    lines = []
    pos = 0
    for count in counts.tolist():
        lines.append(prefix + " ".join(corner_tokens[pos : pos + count]))
        pos += count
    return "\n".join(lines) + "\n"


def _obj_static(mesh: Mesh) -> tuple[str, str]:
    vertex_tokens = (mesh.face_vertex_indices + 1).astype(str)
    uv_lines = ""
    if mesh.corner_uvs is not None:
        # One vt per distinct UV value keeps seams as they are and files small.
        uvs, uv_index = np.unique(mesh.corner_uvs, axis=0, return_inverse=True)
        uv_lines = _float_lines("vt ", uvs)
        tokens = np.char.add(np.char.add(vertex_tokens, "/"), (uv_index.reshape(-1) + 1).astype(str))
    else:
        tokens = vertex_tokens
    header = "# written by expression-analogy (stages.mesh_io)\n"
    return header, uv_lines + _polygon_lines("f ", mesh.face_vertex_counts, tokens.tolist())


def _off_static(mesh: Mesh) -> tuple[str, str]:
    tokens = mesh.face_vertex_indices.astype(str).tolist()
    lines = []
    pos = 0
    for count in mesh.face_vertex_counts.tolist():
        lines.append(f"{count} " + " ".join(tokens[pos : pos + count]))
        pos += count
    return f"OFF\n{mesh.n_vertices} {mesh.n_faces} 0\n", "\n".join(lines) + "\n"


def per_vertex_uvs(mesh: Mesh) -> np.ndarray | None:
    """UVs as one value per vertex when the mesh has no UV seams, else None."""
    if mesh.corner_uvs is None:
        return None
    uvs = np.full((mesh.n_vertices, 2), np.nan)
    uvs[mesh.face_vertex_indices] = mesh.corner_uvs
    if not np.array_equal(uvs[mesh.face_vertex_indices], mesh.corner_uvs):
        return None
    return np.nan_to_num(uvs)


def _ply_static(mesh: Mesh):
    """Binary little-endian PLY with double coordinates, polygons, per-vertex UVs.

    MeshLab reads PLY UVs per vertex (``texture_u``, ``texture_v``) on polygon
    meshes, and per-corner ``texcoord`` lists only on triangles; a polygon mesh
    with UV seams therefore cannot be written as PLY without loss: use OBJ.
    """
    vertex_uvs = per_vertex_uvs(mesh)
    if mesh.corner_uvs is not None and vertex_uvs is None:
        raise MeshError(
            "this polygon mesh has UV seams, which PLY cannot hold for MeshLab-based "
            "readers; write it as .obj instead"
        )
    if mesh.face_vertex_counts.max() > 255:
        raise MeshError("a polygon has more than 255 corners, which PLY lists cannot hold")
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    header = [
        "ply",
        "format binary_little_endian 1.0",
        "comment written by expression-analogy (stages.mesh_io)",
        f"element vertex {mesh.n_vertices}",
        "property double x",
        "property double y",
        "property double z",
    ]
    if vertex_uvs is not None:
        fields += [("u", "<f4"), ("v", "<f4")]
        header += ["property float texture_u", "property float texture_v"]
    header += [f"element face {mesh.n_faces}", "property list uchar int vertex_indices", "end_header"]
    # Each face record is its corner count (uchar) followed by the corners (int32).
    counts = mesh.face_vertex_counts
    face_bytes = np.empty(len(counts) + 4 * len(mesh.face_vertex_indices), dtype=np.uint8)
    record_starts = np.concatenate([[0], np.cumsum(1 + 4 * counts)[:-1]])
    face_bytes[record_starts] = counts
    corner_byte = np.delete(np.arange(len(face_bytes)), record_starts)
    face_bytes[corner_byte] = np.frombuffer(mesh.face_vertex_indices.astype("<i4").tobytes(), np.uint8)
    return ("\n".join(header) + "\n").encode("ascii"), fields, vertex_uvs, face_bytes.tobytes()


@contextmanager
def working_directory_kept():
    """The process's working directory as it was, whatever pymeshlab does: its loaders move it to the
    file's folder (to find an OBJ's materials) and leave it there when a load fails, so a stage, or the
    editor's server, would then write its relative paths into the input folder (a test's process was left
    in a capture's frames/ by one unreadable frame)."""
    before = os.getcwd()
    try:
        yield
    finally:
        os.chdir(before)


def _write_with_pymeshlab(mesh: Mesh, path: Path) -> None:
    import pymeshlab

    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(mesh.vertices, mesh.triangles().astype(np.int32)))
    try:
        with working_directory_kept():
            meshset.save_current_mesh(str(path))
    except pymeshlab.PyMeshLabException as error:
        raise MeshError(f"{path}: cannot be written ({' '.join(str(error).split())})") from None
