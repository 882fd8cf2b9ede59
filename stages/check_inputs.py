"""Check a capture or a target before any heavy work: every file readable and consistent.

A capture's neutral and frames must be readable, complete (not cut off),
free of NaN/infinite coordinates, and each frame must be the neutral's mesh
with moved vertices (same vertex count and faces) at the neutral's scale (a
frame several times larger or smaller is another unit, not an expression).
Photos must be readable, complete images, a capture's frames of its
neutral's size, and any landmark file beside them (``landmarks.json`` beside
a neutral, ``<frame>.landmarks.json`` beside a frame) valid. A capture given
as one video (``--video``) is checked once, beside its unpacking and before
any analogy job: its neutral as a photo, and the video's frame size, as its
container gives it, against the neutral's. Its frames are then this
project's own PNGs (stages/video_capture.py), which the analogy reads and
checks again. A problem stops the workflow with one message naming the file
and saying what to do; inputs are only read, never modified.

pymeshlab drops vertices with NaN or infinite coordinates (and their faces)
without a word, and reads an OBJ cut off in its face list as a smaller mesh;
so a mesh's vertex count is compared with the count its file declares, and an
OBJ whose last line is cut off is refused.

    python -m stages.check_inputs --neutral N.obj [--frames F1.obj ...] --out checked.json
    python -m stages.check_inputs --neutral N.png --video frames.mp4 --out checked.json
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import write_json_atomically
from stages.core.frames import check_frame_topology
from stages.core.image_io import ImageError, read_image
from stages.core.landmarks import LandmarkError
from stages.core.mesh_io import (
    OBJ_VERTEX_LINES,
    PLY_TYPES,
    Mesh,
    MeshError,
    off_words,
    read_mesh,
    read_mesh_header,
)
from stages.core.video import VideoError, video_info
from stages.core.vtc import DegenerateMeshError, check_finite

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr")
SCALE_LIMIT = 2.0  # a frame's size against the neutral's, either way
REEXPORT = "export or copy the file again"


# -- meshes ----------------------------------------------------------------------------------------


def _obj_cut_off(data: bytes) -> str | None:
    """The last line of an OBJ when it is visibly cut off (an incomplete statement), else None."""
    if not data or data.endswith((b"\n", b"\r")):
        return None
    line = data.rsplit(b"\n", 1)[-1].decode("latin-1").strip()
    words = line.split()
    needed = {"v": 3, "vt": 1, "vn": 3, "f": 3}
    if not words or words[0] not in needed:
        return None
    values = words[1:]
    if len(values) < needed[words[0]]:
        return line
    if words[0] == "f":
        if any(v.endswith("/") for v in values) or len({v.count("/") for v in values}) > 1:
            return line
        return None
    try:
        [float(v) for v in values]
    except ValueError:
        return line
    return None


def _declared_vertices(path: Path, data: bytes) -> tuple[int | None, np.ndarray | None]:
    """The vertex count the file declares and its raw coordinates, where the format makes that cheap."""
    suffix = path.suffix.lower()
    header = read_mesh_header(path, data)
    if suffix == ".obj":
        lines = OBJ_VERTEX_LINES.findall(data)
        rows = []
        for values in lines:
            try:
                rows.append([float(v) for v in values.split()[:3]])
            except ValueError:
                rows.append([math.nan] * 3)
        coordinates = np.array([r + [math.nan] * (3 - len(r)) for r in rows], dtype=np.float64)
        return len(lines), coordinates.reshape(-1, 3)
    if suffix == ".off":
        words = off_words(data)
        if words[:1] != [b"OFF"] or header.vertices is None:
            return None, None  # COFF, NOFF, ...: other columns per vertex
        count = header.vertices
        try:
            values = np.array([float(w) for w in words[4 : 4 + 3 * count]])
        except ValueError:
            return None, None
        return count, values.reshape(-1, 3) if len(values) == 3 * count else None
    if suffix == ".ply":
        if not header.ply_vertex_properties:
            return None, None
        fmt, count, properties, body = (
            header.ply_format,
            header.vertices,
            header.ply_vertex_properties,
            header.ply_data_offset,
        )
        names = [name for name, _ in properties]
        if not {"x", "y", "z"} <= set(names) or any(t == "list" for _, t in properties):
            return count, None
        columns = [names.index(axis) for axis in "xyz"]
        try:
            if fmt == "ascii":
                rows = data[body:].decode("latin-1").splitlines()[:count]
                table = np.array([[float(v) for v in row.split()[: len(names)]] for row in rows])
            else:
                order = "<" if fmt == "binary_little_endian" else ">"
                dtype = np.dtype([(f"p{k}", order + PLY_TYPES[t]) for k, (_, t) in enumerate(properties)])
                raw = np.frombuffer(data, dtype=dtype, count=count, offset=body)
                table = np.stack([raw[f"p{k}"].astype(np.float64) for k in range(len(names))], axis=1)
        except (KeyError, ValueError):
            return count, None
        return count, table[:, columns] if len(table) == count else None
    return None, None


def _declared_faces(path: Path, data: bytes) -> int | None:
    """The face count an OBJ or PLY file declares (None for other formats)."""
    return read_mesh_header(path, data).faces if path.suffix.lower() in (".obj", ".ply") else None


def read_checked_mesh(path: Path) -> Mesh:
    """read_mesh, plus what it lets through: a cut-off OBJ, vertices dropped for NaN/inf coordinates."""
    data = path.read_bytes() if path.is_file() else b""
    if path.suffix.lower() == ".obj" and (line := _obj_cut_off(data)) is not None:
        raise MeshError(f"{path}: the file is cut off (truncated) at its last line {line[:40]!r}; {REEXPORT}")
    declared, coordinates = _declared_vertices(path, data) if data else (None, None)
    try:
        if coordinates is not None and len(coordinates):
            check_finite(coordinates, str(path))
        mesh = read_mesh(path)
        check_finite(mesh.vertices, str(path))
    except (MeshError, DegenerateMeshError) as error:
        raise MeshError(f"{error}; {REEXPORT}") from None
    faces = _declared_faces(path, data)
    if faces is not None and faces != mesh.n_faces:
        raise MeshError(
            f"{path}: the file has {faces} faces but {mesh.n_faces} could be read: duplicate faces, or faces "
            "that use a vertex twice, are dropped on reading, and the results would lose them; remove them "
            f"(MeshLab: Filters > Cleaning and Repairing > Remove Duplicate Faces) and export again"
        )
    if declared is not None and declared != mesh.n_vertices:
        raise MeshError(
            f"{path}: the file declares {declared} vertices but {mesh.n_vertices} could be read "
            f"(invalid or cut-off vertices?); {REEXPORT}"
        )
    return mesh


def check_meshes(neutral_path: Path, frame_paths: list[Path]) -> dict:
    neutral = read_checked_mesh(neutral_path)
    size = np.linalg.norm(np.ptp(neutral.vertices, axis=0))
    for path in frame_paths:
        frame = read_checked_mesh(path)
        check_frame_topology(neutral, frame, path)
        ratio = np.linalg.norm(np.ptp(frame.vertices, axis=0)) / size
        if not 1 / SCALE_LIMIT <= ratio <= SCALE_LIMIT:
            raise MeshError(
                f"{path}: the frame is {ratio:.3g} times the neutral's size; frames must be in the "
                "neutral's units and place (convert its units, or export it from the same scene)"
            )
    return {
        "kind": "mesh",
        "vertices": neutral.n_vertices,
        "faces": neutral.n_faces,
        "frames": len(frame_paths),
    }


# -- photos ----------------------------------------------------------------------------------------


def other_size(path: Path, what: str, size: tuple[int, int], neutral_path: Path, neutral_size, remedy: str):
    """The refusal of a capture's photo (``what``: the frame, the video's frames) whose (width, height)
    ``size`` is not its neutral's."""
    return ImageError(
        f"{path}: {what} {size[0]} x {size[1]} pixels and the capture's neutral {neutral_path.name} is "
        f"{neutral_size[0]} x {neutral_size[1]}; a capture's photos must all have one size (they are not "
        f"resized): {remedy}"
    )


def check_photos(neutral_path: Path, frame_paths: list[Path]) -> dict:
    from stages.core.photo_landmarks import check_inside_image, given_landmarks_2d

    neutral, _ = read_image(neutral_path)
    height, width = neutral.shape[:2]
    landmarks = given_landmarks_2d(neutral_path)
    if landmarks is not None:
        check_inside_image(landmarks, neutral_path, neutral)
    for path in frame_paths:
        frame, _ = read_image(path)
        if frame.shape[:2] != (height, width):
            raise other_size(path, "the frame is", (frame.shape[1], frame.shape[0]), neutral_path,
                             (width, height), "crop or scale the frame to the neutral's size")  # fmt: skip
        landmarks = given_landmarks_2d(path)
        if landmarks is not None:
            check_inside_image(landmarks, path, frame)
    return {"kind": "photo", "width": width, "height": height, "frames": len(frame_paths)}


def check_video(neutral_path: Path, video_path: Path) -> dict:
    """A video capture: its neutral photo, and the video's frames of the neutral's size."""
    report = check_photos(neutral_path, [])
    info = video_info(video_path)
    width, height = info["size"]
    if (width, height) != (report["width"], report["height"]):
        raise other_size(video_path, "the video's frames are", (width, height), neutral_path,
                         (report["width"], report["height"]),
                         "give a neutral of the video's size, such as one of its frames")  # fmt: skip
    return report | {"frames": info["frames"], "video": video_path.name}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.check_inputs", description=__doc__.split("\n")[0])
    parser.add_argument("--neutral", required=True, type=Path)
    parser.add_argument("--frames", nargs="*", type=Path, default=[])
    parser.add_argument("--video", type=Path, help="the capture's frames as one video (with a photo neutral)")
    parser.add_argument("--out", required=True, type=Path)

    def work(args: argparse.Namespace) -> None:
        if args.video is not None:
            report = check_video(args.neutral, args.video)
        elif args.neutral.suffix.lower() in IMAGE_SUFFIXES:
            report = check_photos(args.neutral, args.frames)
        else:
            report = check_meshes(args.neutral, args.frames)
        write_json_atomically(args.out, report)

    return run_stage(
        parser, argv, work, errors=(MeshError, ImageError, DegenerateMeshError, LandmarkError, VideoError)
    )


if __name__ == "__main__":
    exit_now(main())
