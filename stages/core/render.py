"""A shaded orthographic picture of a mesh from its front (Open3D's offscreen renderer, headless).

Used by the landmark detection (the picture FaceMesh reads), the landmark
pictures, the demo's photos and the result views. On a GPU where there is one,
else Mesa's llvmpipe.
"""

from __future__ import annotations

import numpy as np

from stages.core.mesh_io import Mesh


def view_axes(front, up) -> tuple[np.ndarray, np.ndarray]:
    """Unit ``front`` and ``up`` made orthogonal to it: the camera axes of a front view."""
    front = np.asarray(front, dtype=np.float64) / np.linalg.norm(front)
    up = np.asarray(up, dtype=np.float64) - np.dot(up, front) * front
    return front, up / np.linalg.norm(up)


def render_front(
    mesh: Mesh, front: np.ndarray, up: np.ndarray, size: int, framing=None, light=None, colours=None
):
    """A shaded orthographic picture of the mesh from ``front``; returns (RGB image, camera).

    ``framing`` (centre, span) keeps one camera for several meshes (a sequence);
    ``light`` is a sun direction (the light travels along it) instead of the default lighting;
    ``colours`` are per-vertex RGB in [0, 1] (a heat map).
    """
    from stages.core.open3d_lite import o3d

    rendering = o3d.visualization.rendering
    right = np.cross(up, front)
    centre = mesh.vertices.mean(0)
    span = 1.05 * max(np.ptp(mesh.vertices @ right), np.ptp(mesh.vertices @ up))
    if framing is not None:
        centre, span = framing
    # A renderer of its own for every picture, and with it a Filament engine of its own: the engine's
    # random-number generator dithers the colour grading and advances with every frame, so a renderer
    # kept for several pictures drew its second and later ones with other dithering (1-2 levels on most
    # pixels, up to 50 on a few, measured on llvmpipe), and a picture would depend on what was drawn
    # before it in the same process (a rerun that takes some pictures from the cache would not match a
    # clean run). Kept, a view costs 0.22-0.43 s against 0.49-0.74 s.
    renderer = rendering.OffscreenRenderer(size, size)
    try:
        geometry = o3d.t.geometry.TriangleMesh()
        geometry.vertex.positions = o3d.core.Tensor(mesh.vertices.astype(np.float32))
        geometry.triangle.indices = o3d.core.Tensor(mesh.triangles().astype(np.int32))
        geometry.compute_vertex_normals()
        material = rendering.MaterialRecord()
        material.shader = "defaultLit"
        if colours is not None:
            # Colours that mean something (a heat map's bins) must come out as given: unlit, no tone
            # mapping, shaded by hand by how much each vertex faces the camera.
            facing = np.abs(geometry.vertex.normals.numpy() @ np.asarray(front, dtype=np.float32))
            shaded = np.asarray(colours, dtype=np.float32) * (0.45 + 0.55 * facing)[:, None]
            geometry.vertex.colors = o3d.core.Tensor(shaded.astype(np.float32))
            material.shader = "defaultUnlit"
            renderer.scene.view.set_post_processing(False)
        renderer.scene.add_geometry("face", geometry, material)
        renderer.scene.set_background([0.2, 0.2, 0.2, 1.0])
        if light is not None:
            renderer.scene.scene.set_indirect_light_intensity(5000)
            renderer.scene.scene.set_sun_light(np.asarray(light, dtype=np.float32), [1.0, 1.0, 1.0], 100000)
            renderer.scene.scene.enable_sun_light(True)
        renderer.scene.camera.set_projection(
            rendering.Camera.Projection.Ortho,
            -span / 2,
            span / 2,
            -span / 2,
            span / 2,
            0.01 * span,
            10 * span,
        )
        renderer.scene.camera.look_at(centre, centre + 3 * span * front, up)
        image = np.ascontiguousarray(np.asarray(renderer.render_to_image()))
    finally:
        del renderer
    return image, (centre, right, up, front, span)
