"""A capture's frames: read them, check each is the neutral's mesh with moved vertices, name the results.

A frame must share the neutral's topology (the paper's source sequence); one
that does not, or that holds NaNs, is an error naming the file. Results keep the
frame's file stem, with the suffix of the mesh they are written like.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stages.core.mesh_io import (
    Mesh,
    MeshError,
    obj_face_lines,
    obj_vertices,
    ply_vertices,
    read_mesh,
)
from stages.core.vtc import check_finite


def check_frame_topology(source_neutral: Mesh, frame: Mesh, path: Path) -> None:
    """A frame must be the neutral's mesh with moved vertices."""
    if not frame.same_topology(source_neutral):
        why = ""
        if Path(path).suffix.lower() == ".stl":
            # STL keeps no vertex list: readers rebuild one by merging equal corners
            why = (
                "; STL stores each triangle's corners apart and they are merged where they are equal, "
                "so a frame in which two vertices meet (closed lips, a blink) loses one: export the "
                "capture as OBJ, PLY or OFF, which keep every vertex"
            )
        raise MeshError(
            f"{path}: frame does not have the source neutral's topology "
            f"({frame.n_vertices} vertices, {frame.n_faces} faces; neutral has "
            f"{source_neutral.n_vertices} and {source_neutral.n_faces}); frames must be the "
            f"neutral mesh with moved vertices{why}"
        )


def read_frames(source_neutral: Mesh, paths: list[Path]) -> list[np.ndarray]:
    """Read every frame and check it has the neutral's topology, before any heavy work.

    A frame is read in full (read_mesh: its vertices and polygons) and checked
    against the neutral. OBJ frames whose face lines then repeat that frame's
    byte for byte share its topology, so only their vertex lines are parsed
    (about 30 ms a frame on ICT's 9.4k-vertex face region, where a full read
    takes about 60; the same numbers: the parse is checked against the frame
    read in full).
    Binary PLY frames likewise, whose header and faces repeat that frame's:
    their vertex records are read as they lie.
    """
    frames = []
    checked_obj = None  # the face lines of an OBJ frame read in full and checked
    checked_ply = None  # (header, faces) of a binary PLY frame read in full and checked
    for path in paths:
        vertices = None
        suffix = path.suffix.lower()
        if checked_obj is not None and suffix == ".obj":
            data = path.read_bytes()
            if obj_face_lines(data) == checked_obj:
                vertices = obj_vertices(data)
        elif checked_ply is not None and suffix == ".ply":
            data = path.read_bytes()
            quick = ply_vertices(data)
            header, faces = checked_ply
            if quick is not None and data[: quick[1]] == header and data[quick[2] :] == faces:
                vertices = quick[0]
        if vertices is not None and len(vertices) != source_neutral.n_vertices:
            vertices = None
        if vertices is None:
            frame = read_mesh(path)
            check_frame_topology(source_neutral, frame, path)
            vertices = frame.vertices
            if suffix == ".obj":
                data = path.read_bytes()
                quick = obj_vertices(data)
                same = quick is not None and np.array_equal(quick, vertices)
                checked_obj = obj_face_lines(data) if same else None
            elif suffix == ".ply":
                data = path.read_bytes()
                quick = ply_vertices(data)
                same = quick is not None and np.array_equal(quick[0], vertices)
                checked_ply = (data[: quick[1]], data[quick[2] :]) if same else None
        check_finite(vertices, str(path))
        frames.append(vertices)
    return frames


def output_paths(frame_paths: list[Path], out_dir: Path, suffix: str) -> list[Path]:
    names = [p.stem for p in frame_paths]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise MeshError(
            f"several frames share the name {duplicates[0]!r}; outputs would overwrite each other"
        )
    return [out_dir / f"{name}{suffix}" for name in names]


def read_points(paths: list[Path]) -> tuple[list[str], np.ndarray]:
    """Names and points (N, V, 3) from the transfer jobs' .npz files (``names``, ``points``), as stored."""
    names, points = [], []
    for path in paths:
        with np.load(path) as data:
            names += [str(n) for n in data["names"]]
            points.append(data["points"])
    return names, np.concatenate(points)


def read_named_points(paths: list[Path]) -> tuple[list[str], np.ndarray]:
    """:func:`read_points` in name order: frames in time order (their names sort so), a shape set by name."""
    names, points = read_points(paths)
    order = np.argsort(names, kind="stable")
    return [names[i] for i in order], points[order]
