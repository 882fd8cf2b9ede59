"""Pictures of results: shaded views, error heat maps and side-by-side sheets (Open3D offscreen).

Meshes are rendered orthographically and shaded, front and three-quarter
(45 degrees towards the subject's left), in the face frame of their landmarks
(stages/cylindrical.py) so every picture of a person shares one camera.
Heat maps colour each vertex by the paper's error bins (Fig. 11): green
< 0.1 %, blue 0.1-0.5 %, orange 0.5-2 %, red >= 2 %, grey where the reference
does not move. A sheet puts, for one frame, the source neutral, the source
expression, the target neutral and each method's result side by side with
their names; 2D sheets do the same with the photos. A preview is the whole
sequence's front views as an MP4 (OpenCV).

    python -m stages.evaluation.pictures views --template T.obj --landmarks T.json --points P.npz ...
        --frames f0010 ... --out-dir D [--references R.obj ...]
    python -m stages.evaluation.pictures sheet --labels A B ... --meshes M1 M2 ... --landmarks L1 L2 ... \
        --out S.png
    python -m stages.evaluation.pictures sheet --labels A B ... --photos P1 P2 ... --out S.png
    python -m stages.evaluation.pictures preview --template T.obj --landmarks T.json --points P.npz ... \
        --out V.mp4
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import atomic_path
from stages.core.mesh_io import Mesh, MeshError, read_mesh
from stages.core.output_cache import OutputCache, mesh_parts

SIZE = 512
BIN_COLOURS = np.array([[0.1, 0.7, 0.2], [0.15, 0.35, 0.9], [1.0, 0.55, 0.0], [0.85, 0.1, 0.1]])
STILL_COLOUR = np.array([0.75, 0.75, 0.75])


def camera_axes(landmarks: np.ndarray, turn_degrees: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(front, up) of a view of the face, turned about its up axis towards the subject's left."""
    from stages.core.cylinder import face_frame
    from stages.core.landmarks import Landmarks

    right, up, forward = face_frame(Landmarks(landmarks)).rotation
    angle = np.radians(turn_degrees)
    return np.cos(angle) * forward - np.sin(angle) * right, up


def framing(mesh: Mesh, front: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, float]:
    """One camera (centre, span) that holds the mesh, for all frames of a sequence."""
    right = np.cross(up, front)
    centre = mesh.vertices.mean(0)
    return centre, 1.15 * max(np.ptp(mesh.vertices @ right), np.ptp(mesh.vertices @ up))


def render(mesh: Mesh, front, up, frame, colours: np.ndarray | None = None, size: int = SIZE) -> np.ndarray:
    """Shaded RGB uint8 picture; ``colours`` per vertex in [0, 1] (else a neutral grey)."""
    from stages.core.render import render_front

    return render_front(mesh, front, up, size, framing=frame, colours=colours)[0]


def error_colours(n_vertices: int, error: np.ndarray, moving: np.ndarray) -> np.ndarray:
    from stages.evaluation.metrics import bin_index

    colours = np.tile(STILL_COLOUR, (n_vertices, 1))
    colours[moving] = BIN_COLOURS[bin_index(error)]
    return colours


def labelled(image: np.ndarray, label: str) -> np.ndarray:
    """The picture with its label written in a strip above it."""
    import cv2

    strip = np.full((32, image.shape[1], 3), 255, dtype=np.uint8)
    cv2.putText(strip, label, (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([strip, image], axis=0)


def side_by_side(images: list[np.ndarray], labels: list[str], height: int = SIZE) -> np.ndarray:
    """Pictures scaled to one height and put in a row, each under its label."""
    import cv2

    row = []
    for image, label in zip(images, labels, strict=True):
        width = round(image.shape[1] * height / image.shape[0])
        row.append(labelled(cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA), label))
    return np.concatenate(row, axis=1)


def write_png(path: Path, rgb: np.ndarray) -> None:
    from stages.core.image_io import write_image

    write_image(path, rgb.astype(np.float32) / 255.0)


def to_uint8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(np.round(rgb * 255), 0, 255).astype(np.uint8)


def picture_cache(folder: Path | None) -> OutputCache:
    """What keeps pictures of frames that did not change (core.output_cache): this module and the
    renderer make them, Open3D draws them, OpenCV labels them and core.image_io encodes them."""
    from stages.core import image_io
    from stages.core import render as renderer

    return OutputCache(folder, [__file__, renderer.__file__, image_io.__file__],
                       ("open3d", "opencv-contrib-python-headless"))  # fmt: skip


def views(
    template: Mesh,
    landmarks: np.ndarray,
    frames: dict[str, np.ndarray],
    references: dict[str, np.ndarray] | None,
    out_dir: Path,
    cache: OutputCache | None = None,
) -> list[Path]:
    """Front and three-quarter shaded views of each frame, and heat maps where a reference is given;
    a frame whose pictures ``cache`` holds is not drawn again."""
    from stages.evaluation.metrics import per_vertex_error

    cache = cache or OutputCache(None, [])
    written = []
    cameras = {}
    for view, turn in (("front", 0.0), ("three_quarter", 45.0)):
        front, up = camera_axes(landmarks, turn)
        cameras[view] = (front, up, framing(template, front, up))
    made_of = cache.key("views", SIZE, mesh_parts(template), landmarks)  # what every frame's views share
    for name, vertices in frames.items():
        reference = None if references is None else references[name]
        pictures = {view: out_dir / f"{name}_{view}.png" for view in cameras}
        if reference is not None:
            pictures["error"] = out_dir / f"{name}_error.png"
        keys = {view: cache.key(made_of, vertices, reference, view) for view in pictures}
        written += pictures.values()
        if all(cache.take(keys[view], path) for view, path in pictures.items()):
            continue
        mesh = template.with_vertices(vertices)
        for view, (front, up, frame) in cameras.items():
            picture = render(mesh, front, up, frame)
            write_png(pictures[view], picture)
            if view == "front":  # the very view of this result that its sheet shows (mesh_sheet)
                cache.keep_array(sheet_view_key(cache, mesh, front, up, frame), picture)
        if reference is not None:
            error, moving = per_vertex_error(reference - template.vertices, vertices - template.vertices)
            front, up, frame = cameras["front"]
            colours = error_colours(template.n_vertices, error, moving)
            write_png(pictures["error"], render(mesh, front, up, frame, colours))
        for view, path in pictures.items():
            cache.keep(keys[view], path)
    return written


def preview(
    template: Mesh, landmarks: np.ndarray, frames: np.ndarray, path: Path, fps: float, size: int = 384
):
    """The whole sequence's front views as an MP4 (OpenCV's writer, MPEG-4 Part 2), one camera."""

    import cv2

    front, up = camera_axes(landmarks)
    frame = framing(template, front, up)
    with atomic_path(path) as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (size, size))
        if not writer.isOpened():
            raise ValueError(f"{path}: OpenCV cannot write MP4 video here")
        try:
            for vertices in frames:
                writer.write(render(template.with_vertices(vertices), front, up, frame, size=size)[..., ::-1])
        finally:
            writer.release()


def sheet_view_key(cache: OutputCache, mesh: Mesh, front, up, frame) -> str:
    """The key of a front view in a sheet. The views of a pictured frame keep their front view under it
    too: it is the same picture of that result (the target's camera, the same size), so a sheet made
    after them takes it rather than render it again."""
    centre, span = frame
    return cache.key("sheet view", SIZE, mesh_parts(mesh), front, up, centre, span)


def mesh_sheet(
    meshes: list[Mesh], landmarks: list[np.ndarray], labels: list[str], cache: OutputCache | None = None
) -> np.ndarray:
    """Front views side by side; each person keeps the camera of its first mesh (its neutral). A view
    that ``cache`` holds is not drawn again: a neutral's is in every sheet of its pairs."""
    cache = cache or OutputCache(None, [])
    pictures, cameras = [], {}
    for mesh, points in zip(meshes, landmarks, strict=True):
        person = points.tobytes()
        if person not in cameras:
            front, up = camera_axes(points)
            cameras[person] = (front, up, framing(mesh, front, up))
        key = sheet_view_key(cache, mesh, *cameras[person])
        picture = cache.take_array(key)
        if picture is None:
            picture = render(mesh, *cameras[person])
            cache.keep_array(key, picture)
        pictures.append(picture)
    return side_by_side(pictures, labels)


def main(argv: list[str] | None = None) -> int:
    from stages.core.frames import read_frames, read_points
    from stages.core.image_io import ImageError, read_image
    from stages.core.landmarks import LandmarkError, read_landmarks

    parser = argparse.ArgumentParser(
        prog="python -m stages.evaluation.pictures", description=__doc__.split("\n")[0]
    )
    commands = parser.add_subparsers(dest="command", required=True)
    view = commands.add_parser("views", help="shaded views and heat maps of result frames")
    view.add_argument("--template", required=True, type=Path, help="the target neutral (faces)")
    view.add_argument("--landmarks", required=True, type=Path, help="the target's landmarks (face frame)")
    view.add_argument("--points", required=True, nargs="+", type=Path, help="the transfer jobs' .npz files")
    view.add_argument("--frames", required=True, nargs="+", help="names of the frames to picture")
    view.add_argument("--references", nargs="*", type=Path, default=[], help="one per pictured frame")
    view.add_argument("--out-dir", required=True, type=Path)
    view.add_argument("--cache-dir", type=Path, help="keeps the pictures of frames that did not change")
    video = commands.add_parser("preview", help="an MP4 of the whole sequence, front view")
    video.add_argument("--template", required=True, type=Path)
    video.add_argument("--landmarks", required=True, type=Path)
    video.add_argument("--points", required=True, nargs="+", type=Path)
    video.add_argument("--fps", type=float, default=30.0)
    video.add_argument("--out", required=True, type=Path)
    sheet = commands.add_parser("sheet", help="pictures side by side with labels")
    sheet.add_argument("--labels", required=True, nargs="+")
    sheet.add_argument("--meshes", nargs="*", type=Path, default=[])
    sheet.add_argument("--landmarks", nargs="*", type=Path, default=[], help="one per mesh (its person's)")
    sheet.add_argument("--photos", nargs="*", type=Path, default=[])
    sheet.add_argument("--out", required=True, type=Path)
    sheet.add_argument("--cache-dir", type=Path, help="keeps the views of meshes that did not change")

    def work(args: argparse.Namespace) -> None:
        if args.command == "views":
            template = read_mesh(args.template)
            names, points = read_points(args.points)
            missing = sorted(set(args.frames) - set(names))
            if missing:
                raise ValueError(
                    f"frames {', '.join(missing)} are not among the results of {args.points[0].parent}"
                )
            frames = {name: points[names.index(name)] for name in args.frames}
            references = None
            if args.references:
                references = dict(zip(args.frames, read_frames(template, args.references), strict=True))
            landmarks = read_landmarks(args.landmarks).points
            views(template, landmarks, frames, references, args.out_dir, picture_cache(args.cache_dir))
        elif args.command == "preview":
            template = read_mesh(args.template)
            _, points = read_points(args.points)
            preview(template, read_landmarks(args.landmarks).points, points, args.out, args.fps)
        elif args.meshes:
            cache = picture_cache(args.cache_dir)
            # the whole sheet too: taken, it is not put together and encoded again (0.25 of the 0.8 s
            # of a sheet whose views were all kept), nor its meshes read (0.15 of the 0.5 s left): it is
            # kept by its files' bytes, and by what they hold
            files = [path.read_bytes() for path in (*args.meshes, *args.landmarks)]
            files_key = cache.key("sheet of files", args.labels, files)
            if cache.take(files_key, args.out):
                return
            meshes = [read_mesh(p) for p in args.meshes]
            points = [read_landmarks(p).points for p in args.landmarks]
            key = cache.key("sheet", args.labels, [mesh_parts(mesh) for mesh in meshes], points)
            if not cache.take(key, args.out):
                write_png(args.out, mesh_sheet(meshes, points, args.labels, cache))
                cache.keep(key, args.out)
            cache.keep(files_key, args.out)
        else:  # nothing to draw: photos put side by side
            photos = [to_uint8(read_image(p)[0]) for p in args.photos]
            write_png(args.out, side_by_side(photos, args.labels))

    return run_stage(parser, argv, work, errors=(MeshError, ImageError, LandmarkError, ValueError))


if __name__ == "__main__":
    exit_now(main())
