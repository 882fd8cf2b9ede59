"""Check a capture or a target before any heavy work: every file readable and consistent.

A capture's neutral and frames must be readable, free of NaN/infinite
coordinates, and each frame must be the neutral's mesh with moved vertices
(same vertex count and faces) at the neutral's scale (a frame several times
larger or smaller is another unit, not an expression). Photos must be
readable images. A problem stops the workflow with one message naming the
file and saying what to do; inputs are only read, never modified.

    python -m stages.check_inputs --neutral N.obj [--frames F1.obj ...] --out checked.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stages.image_io import ImageError, read_image
from stages.mesh_io import MeshError, read_mesh
from stages.transfer import read_frames
from stages.vtc import DegenerateMeshError, check_finite

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr")
SCALE_LIMIT = 2.0  # a frame's size against the neutral's, either way


def check_meshes(neutral_path: Path, frame_paths: list[Path]) -> dict:
    neutral = read_mesh(neutral_path)
    check_finite(neutral.vertices, str(neutral_path))
    frames = read_frames(neutral, frame_paths)
    size = np.linalg.norm(np.ptp(neutral.vertices, axis=0))
    for path, vertices in zip(frame_paths, frames, strict=True):
        ratio = np.linalg.norm(np.ptp(vertices, axis=0)) / size
        if not 1 / SCALE_LIMIT <= ratio <= SCALE_LIMIT:
            raise MeshError(
                f"{path}: the frame is {ratio:.3g} times the neutral's size; frames must be in the "
                "neutral's units and place (convert its units, or export it from the same scene)"
            )
    return {"kind": "mesh", "vertices": neutral.n_vertices, "faces": neutral.n_faces, "frames": len(frames)}


def check_photos(neutral_path: Path, frame_paths: list[Path]) -> dict:
    neutral, _ = read_image(neutral_path)
    for path in frame_paths:
        read_image(path)
    return {
        "kind": "photo",
        "width": neutral.shape[1],
        "height": neutral.shape[0],
        "frames": len(frame_paths),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.check_inputs", description=__doc__.split("\n")[0])
    parser.add_argument("--neutral", required=True, type=Path)
    parser.add_argument("--frames", nargs="*", type=Path, default=[])
    parser.add_argument("--out", required=True, type=Path)
    args = parser.parse_args(argv)
    try:
        if args.neutral.suffix.lower() in IMAGE_SUFFIXES:
            report = check_photos(args.neutral, args.frames)
        else:
            report = check_meshes(args.neutral, args.frames)
    except (MeshError, ImageError, DegenerateMeshError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
