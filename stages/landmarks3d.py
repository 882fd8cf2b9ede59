"""Feature points on a 3D face (paper Sect. V-A): a ``landmarks.json`` snapped onto the mesh, or detected.

The schema and the snapping are in ``stages/core/landmarks.py``: a given file's
points are moved onto the surface, and one far off it is an error.

Without a ``landmarks.json`` they are detected: the mesh is rendered from the
front (Open3D offscreen, orthographic, shaded), MediaPipe's FaceMesh model
(Apache-2.0, shipped in ``stages/core/facemesh_models/``, run by LiteRT; nothing
is downloaded; core/facemesh.py) finds 468 points in the picture, and rays lift them onto the surface (Open3D
``RaycastingScene``). ``core.facemesh.FACEMESH_TO_IBUG68`` picks the 68 iBUG points among
them, plus forehead and cheeks. The front is +z with +y up unless told.

    python -m stages.landmarks3d --mesh M.obj [--landmarks landmarks.json] [--out OUT.json] \
        [--front 0 0 1] [--up 0 1 0] [--picture front.png]

writes the snapped (or detected) landmarks in the same schema, so a user can
correct them, save them as ``landmarks.json`` beside the mesh, and rerun what
depends on them; ``--picture`` marks them on a front render (the workflow makes
it in a job of its own, given the landmarks it wrote).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import atomic_path
from stages.core.landmarks import LandmarkError, Landmarks, read_landmarks, snap_to_surface, write_landmarks
from stages.core.mesh_io import Mesh, MeshError, read_mesh
from stages.core.mesh_landmarks import detect_landmarks
from stages.core.render import render_front, view_axes


def write_picture(path: Path, image: np.ndarray, pixels: np.ndarray) -> None:
    """The front render with the 68 points marked and numbered (pixels in [0, 1])."""
    import cv2

    marked = image[..., ::-1].copy()
    size = image.shape[0]
    for k, (x, y) in enumerate((pixels * size).astype(int).tolist()):
        cv2.circle(marked, (x, y), 3, (0, 0, 255), -1)
        cv2.putText(marked, str(k), (x + 3, y - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (255, 255, 0), 1)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), marked):
            raise OSError(f"{path}: cannot write the picture")


def picture_of(mesh: Mesh, landmarks: Landmarks, path: Path, front, up, size: int = 768) -> None:
    """Render the mesh from the front and mark given landmarks, for a user to check them."""
    image, (centre, right, up, front, span) = render_front(mesh, *view_axes(front, up), size)
    offset = landmarks.points - centre
    write_picture(path, image, np.stack([offset @ right / span + 0.5, 0.5 - offset @ up / span], axis=1))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.landmarks3d", description=__doc__.split("\n")[0])
    parser.add_argument("--mesh", required=True, type=Path)
    parser.add_argument("--landmarks", type=Path, help="default: landmarks.json beside the mesh, else detect")
    parser.add_argument("--out", type=Path, help="the landmarks as used (JSON)")
    parser.add_argument("--front", type=float, nargs=3, default=(0.0, 0.0, 1.0), help="where the face looks")
    parser.add_argument("--up", type=float, nargs=3, default=(0.0, 1.0, 0.0))
    parser.add_argument("--picture", type=Path, help="also save the front render, points marked (PNG)")

    def work(args: argparse.Namespace) -> None:
        if args.out is None and args.picture is None:
            parser.error("nothing to write: give --out, --picture or both")
        mesh = read_mesh(args.mesh)
        given = args.landmarks or args.mesh.with_name("landmarks.json")
        if given.is_file():
            landmarks = snap_to_surface(mesh, read_landmarks(given), str(given))
            if args.picture:
                picture_of(mesh, landmarks, args.picture, args.front, args.up)
        else:
            draw = (
                (lambda image, pixels: write_picture(args.picture, image, pixels)) if args.picture else None
            )
            landmarks = detect_landmarks(mesh, args.front, args.up, picture=draw)
            print(
                f"{args.mesh}: landmarks detected; correct them and save as {given} to override",
                file=sys.stderr,
            )
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            write_landmarks(landmarks, args.out)

    return run_stage(parser, argv, work, errors=(LandmarkError, MeshError))


if __name__ == "__main__":
    exit_now(main())
