"""Feature points found on a 3D face: a front render, FaceMesh on it, rays back onto the mesh.

Used by the landmarks stage (stages/landmarks3d.py) and the landmark editor's
"reset to the automatic result" (stages/landmark_editor.py).
"""

from __future__ import annotations

import numpy as np

from stages.core.facemesh import FACEMESH_TO_IBUG68, facemesh_landmarks, facemesh_points
from stages.core.landmarks import LandmarkError, Landmarks, ray_casting_scene
from stages.core.mesh_io import Mesh
from stages.core.render import render_front, view_axes


def detect_landmarks(
    mesh: Mesh,
    front=(0.0, 0.0, 1.0),
    up=(0.0, 1.0, 0.0),
    size: int = 768,
    picture=None,
) -> Landmarks:
    """68 iBUG points plus forehead and cheeks, found on a front render and lifted onto the mesh.

    ``picture``: called with the render and the 68 points' pixels, to draw them."""
    image, (centre, right, up, front, span) = render_front(mesh, *view_axes(front, up), size)
    pixels = facemesh_points(image)
    if pixels is None:
        raise LandmarkError(
            "no face found in the front render of the mesh; check --front/--up (which way the face looks), "
            "or write a landmarks.json beside the mesh"
        )
    origins = centre + np.outer(pixels[:, 0] - 0.5, right * span) - np.outer(pixels[:, 1] - 0.5, up * span)
    points = lift_onto_surface(mesh, origins, front, span)
    if picture is not None:
        picture(image, pixels[FACEMESH_TO_IBUG68])
    return facemesh_landmarks(pixels, points)


def lift_onto_surface(mesh: Mesh, origins: np.ndarray, front: np.ndarray, span: float) -> np.ndarray:
    """Where rays from the picture plane, looking back along -front, first meet the mesh.

    A ray through a hole (an eye or mouth opening) takes the front-most vertex
    nearest to it in the picture plane instead.
    """
    from scipy.spatial import cKDTree

    from stages.core.open3d_lite import o3d

    scene = ray_casting_scene(mesh)
    start = origins + 3 * span * front
    rays = np.concatenate([start, np.broadcast_to(-front, start.shape)], axis=1).astype(np.float32)
    distance = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    missed = ~np.isfinite(distance)
    points = start - np.where(missed, 0.0, distance)[:, None] * front
    if missed.any():
        plane = mesh.vertices - np.outer(mesh.vertices @ front, front)
        _, near = cKDTree(plane).query(origins[missed] - np.outer(origins[missed] @ front, front), k=12)
        best = near[np.arange(len(near)), np.argmax(mesh.vertices[near] @ front, axis=1)]
        points[missed] = mesh.vertices[best]
    return points
