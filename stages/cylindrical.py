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
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.landmarks3d import (
    CHIN,
    JAW,
    LEFT_EYE_OUTER,
    MOUTH_LEFT,
    MOUTH_RIGHT,
    NOSE_TIP,
    RIGHT_EYE_OUTER,
    LandmarkError,
    Landmarks,
    read_landmarks,
)
from stages.mesh_io import Mesh, MeshError, read_mesh, write_mesh


@dataclass(frozen=True)
class CylinderFrame:
    """World -> face-frame rotation and origin, and the fitted radius (for arc lengths)."""

    rotation: np.ndarray  # (3, 3), rows: right, up, forward
    origin: np.ndarray  # (3,)
    radius: float

    def to_frame(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points) - self.origin) @ self.rotation.T

    def from_frame(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points) @ self.rotation + self.origin

    def project(self, points: np.ndarray) -> np.ndarray:
        """(u, v, r) of world points, (N, 3)."""
        x, y, z = self.to_frame(points).T
        return np.stack([np.arctan2(x, z), y, np.hypot(x, z)], axis=1)

    def unproject(self, uvr: np.ndarray) -> np.ndarray:
        """World points from (u, v, r)."""
        u, v, r = np.asarray(uvr).T
        return self.from_frame(np.stack([r * np.sin(u), v, r * np.cos(u)], axis=1))

    def to_json(self) -> dict:
        return {"rotation": self.rotation.tolist(), "origin": self.origin.tolist(), "radius": self.radius}

    @classmethod
    def from_json(cls, data: dict) -> CylinderFrame:
        return cls(np.asarray(data["rotation"]), np.asarray(data["origin"]), float(data["radius"]))


def face_frame(landmarks: Landmarks) -> CylinderFrame:
    """The documented face frame and cylinder axis from 68 iBUG landmarks."""
    p = landmarks.points
    corners = p[[RIGHT_EYE_OUTER, LEFT_EYE_OUTER, MOUTH_RIGHT, MOUTH_LEFT]]
    forward = np.linalg.svd(corners - corners.mean(0))[2][2]
    if np.dot(p[NOSE_TIP] - corners.mean(0), forward) < 0:
        forward = -forward
    up = p[17:27].mean(0) - p[CHIN]
    up -= np.dot(up, forward) * forward
    if np.linalg.norm(up) < 1e-12:
        raise LandmarkError("the landmarks give no up direction (chin and brows coincide)")
    up /= np.linalg.norm(up)
    right = np.cross(up, forward)
    rotation = np.stack([right, up, forward])
    # Circle through the jaw line in the horizontal (x, z) plane: x^2 + z^2 + a x + b z + c = 0.
    jaw = (p[JAW] - p.mean(0)) @ rotation.T
    x, z = jaw[:, 0], jaw[:, 2]
    a, b, c = np.linalg.lstsq(np.stack([x, z, np.ones_like(x)], 1), -(x**2 + z**2), rcond=None)[0]
    centre_x, centre_z = -a / 2, -b / 2
    radius = float(np.sqrt(max(centre_x**2 + centre_z**2 - c, 0.0)))
    if not np.isfinite(radius) or radius <= 0:
        raise LandmarkError("the jaw-line landmarks do not bound a face (circle fit failed)")
    origin = p.mean(0) + rotation.T @ np.array([centre_x, 0.0, centre_z])
    return CylinderFrame(rotation, origin, radius)


def cylindrical_mesh(mesh: Mesh, frame: CylinderFrame) -> Mesh:
    """The mesh unrolled: vertices (u * radius, v, r); faces straddling the seam dropped."""
    uvr = frame.project(mesh.vertices)
    unrolled = np.stack([uvr[:, 0] * frame.radius, uvr[:, 1], uvr[:, 2]], axis=1)
    u_of_corner = uvr[mesh.face_vertex_indices, 0]
    face = np.repeat(np.arange(mesh.n_faces), mesh.face_vertex_counts)
    span = np.zeros(mesh.n_faces)
    np.maximum.at(span, face, u_of_corner)
    low = np.full(mesh.n_faces, np.inf)
    np.minimum.at(low, face, u_of_corner)
    keep = (span - low) < np.pi
    corner_keep = keep[face]
    uvs = None if mesh.corner_uvs is None else mesh.corner_uvs[corner_keep]
    return Mesh(unrolled, mesh.face_vertex_counts[keep], mesh.face_vertex_indices[corner_keep], uvs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.cylindrical", description=__doc__.split("\n")[0])
    parser.add_argument("--mesh", required=True, type=Path)
    parser.add_argument("--frame-landmarks", required=True, type=Path, help="the source's landmarks")
    parser.add_argument("--out-mesh", required=True, type=Path)
    parser.add_argument("--out-frame", type=Path, help="also write the frame (from the landmarks) as JSON")
    args = parser.parse_args(argv)
    try:
        frame = face_frame(read_landmarks(args.frame_landmarks))
        unrolled = cylindrical_mesh(read_mesh(args.mesh), frame)
    except (LandmarkError, MeshError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    args.out_mesh.parent.mkdir(parents=True, exist_ok=True)
    write_mesh(unrolled, args.out_mesh)
    if args.out_frame:
        args.out_frame.write_text(json.dumps(frame.to_json(), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
