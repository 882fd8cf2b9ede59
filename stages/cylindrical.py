"""Cylindrical projection of a face around a vertical axis placed from its feature points.

The face frame (paper Sect. V-A.1), from the source's 68 iBUG landmarks:

- ``forward`` (z): normal of the least-squares plane through the outer eye and
  mouth corners, pointing to the nose tip;
- ``up`` (y): chin (8) to the mean of the eyebrows (17-26), made orthogonal to
  forward; ``right`` (x) = y x z;
- the axis: the vertical (y) line through the centre of the circle fitted, in
  the horizontal plane, to the 17 jaw-line landmarks (0-16); the origin is on
  the axis at the landmarks' mean height.

A point p in that frame gets ``u = atan2(x, z)`` (an angle, 0 straight ahead of
the face, so the seam at +-pi is behind the head), ``v = y`` (the height) and
``r = sqrt(x^2 + z^2)``. The paper writes ``u = arccos(x / r)``; atan2 is the
same angle measured from the front, defined all the way round.

    python -m stages.cylindrical --mesh M.obj --frame-landmarks SOURCE.json \\
        --out-mesh M_cyl.obj [--out-frame frame.json]

writes the mesh with vertices (u * radius, v, r) (the unrolled face, in the
mesh's units; faces that straddle the seam are dropped) and the frame as JSON.
Source and target (aligned onto the source) use the source's frame.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stages.core.cli import exit_now, run_stage
from stages.core.cylinder import cylindrical_mesh, face_frame
from stages.core.files import write_json_atomically
from stages.core.landmarks import (
    LandmarkError,
    read_landmarks,
)
from stages.core.mesh_io import MeshError, read_mesh, write_mesh


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.cylindrical", description=__doc__.split("\n")[0])
    parser.add_argument("--mesh", required=True, type=Path)
    parser.add_argument("--frame-landmarks", required=True, type=Path, help="the source's landmarks")
    parser.add_argument("--out-mesh", required=True, type=Path)
    parser.add_argument("--out-frame", type=Path, help="also write the frame (from the landmarks) as JSON")

    def work(args: argparse.Namespace) -> None:
        frame = face_frame(read_landmarks(args.frame_landmarks))
        unrolled = cylindrical_mesh(read_mesh(args.mesh), frame)
        args.out_mesh.parent.mkdir(parents=True, exist_ok=True)
        write_mesh(unrolled, args.out_mesh)
        if args.out_frame:
            write_json_atomically(args.out_frame, frame.to_json())

    return run_stage(parser, argv, work, errors=(LandmarkError, MeshError))


if __name__ == "__main__":
    exit_now(main())
