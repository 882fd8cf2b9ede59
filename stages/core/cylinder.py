"""The cylinder of the paper's projection (Sect. V-A.1): its frame, the unrolled mesh, what it cannot see.

``face_frame`` fits the cylinder to the feature points (axis along the face's
up direction, centred behind the nose); ``CylinderFrame`` maps xyz to (u, v, r)
and back; ``cylindrical_mesh`` unrolls a mesh to (u * radius, v, r), which the
mesh image renders and the resampling looks up; ``hidden_vertices`` are those
the outward projection cannot reach (behind the lips, under the chin), whose
motion later comes from their neighbours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.core.landmarks import (
    CHIN,
    JAW,
    LEFT_EYE_OUTER,
    MOUTH_LEFT,
    MOUTH_RIGHT,
    NOSE_TIP,
    RIGHT_EYE_OUTER,
    LandmarkError,
    Landmarks,
    ray_casting_scene,
)
from stages.core.mesh_io import Mesh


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


def unrolled(frame: CylinderFrame, points: np.ndarray) -> np.ndarray:
    """(s = u * radius, v) of world points, (N, 2)."""
    uvr = frame.project(points)
    return np.stack([uvr[:, 0] * frame.radius, uvr[:, 1]], axis=1)


def hidden_vertices(mesh: Mesh, frame: CylinderFrame) -> np.ndarray:
    """Vertices behind another part of the same mesh when seen from outside the cylinder.

    The cylinder maps only the outermost surface one to one (inner lips, the
    underside of the chin, nostrils are covered by other surface at the same
    (u, v)); such a source vertex has no partner through the mesh image, so
    it is unmatched rather than matched to the wrong surface.
    """
    from stages.core.open3d_lite import o3d

    flat = cylindrical_mesh(mesh, frame)
    scene = ray_casting_scene(flat)
    top = float(flat.vertices[:, 2].max()) + 1.0
    rays = np.zeros((mesh.n_vertices, 6), dtype=np.float32)
    rays[:, :2], rays[:, 2], rays[:, 5] = flat.vertices[:, :2], top, -1.0
    outermost = top - scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    # A visible vertex is hit at its own radius, up to float32 rounding of the scene.
    tolerance = 1e-4 * float(np.ptp(flat.vertices[:, 2])) + 1e-5 * top
    return ~(outermost <= flat.vertices[:, 2] + tolerance)
