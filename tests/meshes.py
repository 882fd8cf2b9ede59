"""Small meshes made by the tests: quad grids with fine detail, their triangulated twins, a closed sphere."""

from __future__ import annotations

import numpy as np

from stages.core.mesh_io import Mesh


def quad_grid(nx: int = 12, ny: int = 10, size: float = 10.0) -> Mesh:
    """A bumpy open quad height field with per-corner UVs; vertex (i, j) is i * ny + j."""
    x, y = np.meshgrid(np.linspace(0, size, nx), np.linspace(0, 0.8 * size, ny), indexing="ij")
    z = 0.15 * size * np.exp(-((x - size / 2) ** 2 + (y - 0.4 * size) ** 2) / (0.1 * size**2))
    z += 0.01 * size * np.sin(3 * x) * np.cos(2 * y)
    vertices = np.stack([x, y, z], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    v00 = (i * ny + j).ravel()
    quads = np.stack([v00, v00 + ny, v00 + ny + 1, v00 + 1], 1)
    uv = np.stack([x.ravel() / size, y.ravel() / size], 1)
    return Mesh(vertices, np.full(len(quads), 4), quads.ravel(), uv[quads.ravel()])


def triangulated(mesh: Mesh) -> Mesh:
    """The same surface with every polygon split into a fan of triangles."""
    tris = mesh.triangles()
    return Mesh(mesh.vertices, np.full(len(tris), 3), tris.ravel())


def uv_sphere(n_around: int = 16, n_rings: int = 9, radius: float = 5.0) -> Mesh:
    """A closed sphere of quads with triangle fans at the poles."""
    theta = np.linspace(0, np.pi, n_rings + 2)[1:-1]
    phi = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    vertices = radius * np.concatenate([[[0, 0, 1]], ring, [[0, 0, -1]]])
    south = len(vertices) - 1
    faces = []
    for a in range(n_around):
        b = (a + 1) % n_around
        faces.append([0, 1 + a, 1 + b])
        for r in range(n_rings - 1):
            faces.append(
                [
                    1 + r * n_around + a,
                    1 + (r + 1) * n_around + a,
                    1 + (r + 1) * n_around + b,
                    1 + r * n_around + b,
                ]
            )
        last = 1 + (n_rings - 1) * n_around
        faces.append([last + a, south, last + b])
    return Mesh(vertices, np.array([len(f) for f in faces]), np.concatenate(faces))


def expression(mesh: Mesh, strength: float = 1.0) -> np.ndarray:
    """A smooth non-rigid deformation with fine wrinkles: what a frame of a capture does."""
    v = mesh.vertices
    centre = v.mean(0)
    extent = np.ptp(v, axis=0).max()
    d = (v - centre) / extent
    moved = v.copy()
    moved[:, 2] += (
        strength * extent * (0.05 * np.exp(-8 * (d[:, 0] ** 2 + d[:, 1] ** 2)) + 0.004 * np.sin(25 * d[:, 0]))
    )
    moved[:, 1] += strength * extent * 0.03 * d[:, 0] ** 2
    return moved


def random_rigid(seed: int, with_scale: bool = False) -> np.ndarray:
    """A random rotation and translation (and scale) as a 4 x 4 matrix."""
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    m = np.eye(4)
    m[:3, :3] = q * (rng.uniform(0.5, 2.0) if with_scale else 1.0)
    m[:3, 3] = rng.normal(scale=20.0, size=3)
    return m
