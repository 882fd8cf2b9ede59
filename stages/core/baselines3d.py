"""3D baselines the paper compares with (Sect. VII), on the same correspondence as VTC.

- :class:`DeformationTransfer`: Sumner & Popovic 2004. Per triangle, the
  frame V = [v2 - v1, v3 - v1, v4 - v1] with the fourth vertex
  v4 = v1 + n / sqrt(|n|) (n the unnormalised normal); source deformation
  gradients S = V' V^-1; the target's vertices and per-triangle fourth
  vertices minimise sum ||T - S||_F^2, one sparse system that depends only on
  the target neutral and is factored once (like ours); translation pinned
  per connected part exactly as in :mod:`stages.vtc`, so it does not drift.
  Polygons are fanned into triangles.
- :class:`ExpressionCloning`: Noh & Neumann 2001. Each source vertex's motion
  vector is carried to its target partner, rotated by the rotation between
  the two local frames (normal and first ring edge) and scaled by the ratio
  of their local sizes (mean ring-edge length), the paper's adjustment of
  direction and magnitude to the local geometry.

Both are built from the source and target neutrals, in one topology (the
reduced source and the resampled target after topology correction, or two
meshes sharing a topology), aligned; ``transfer(frame)`` maps one source frame.
"""

from __future__ import annotations

import numpy as np

from stages.core.mesh_io import Mesh
from stages.core.vtc import DegenerateMeshError, Tents, check_finite, factorize_spd, project_off


def _frames(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Per triangle [v2 - v1, v3 - v1, v4 - v1] as columns, (T, 3, 3)."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    e1, e2 = b - a, c - a
    n = np.cross(e1, e2)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    if (length <= 1e-300).any():
        raise DegenerateMeshError(f"{int((length <= 1e-300).sum())} zero-area triangles cannot be encoded")
    return np.stack([e1, e2, n / np.sqrt(length)], axis=2)


class DeformationTransfer:
    """Sumner & Popovic's system for one target neutral, factored once; the source
    neutral's triangle frames inverted once, as VTC's SourceNeutral is."""

    def __init__(self, source_neutral: np.ndarray, target_neutral: Mesh, tents: Tents | None = None):
        import scipy.sparse as sp

        self.neutral = np.asarray(target_neutral.vertices, dtype=np.float64)
        check_finite(self.neutral, "target neutral")
        self.triangles = target_neutral.triangles()
        self.tents = tents or Tents.of(target_neutral)  # for the connected parts (translation) only
        n_v, n_t = len(self.neutral), len(self.triangles)
        inverse = np.linalg.inv(_frames(self.neutral, self.triangles))  # (T, 3, 3): V^-1
        # T_j = [x_b - x_a, x_c - x_a, x_tip - x_a] V^-1: row (j, c) is column c of T_j, with
        # coefficient inverse[j, k, c] on the k-th of (x_b, x_c, x_tip) and minus their sum on x_a.
        # Each fourth vertex appears only in its own triangle's three rows, through one column
        # t_j = inverse[j, 2, :]: eliminating it exactly projects those rows' other coefficients
        # orthogonally to t_j (as stages.vtc does with its tips), leaving the vertices alone.
        tip = inverse[:, 2, :]
        at_b, at_c = project_off(inverse[:, 0, :], tip), project_off(inverse[:, 1, :], tip)
        at_a = -(at_b + at_c)
        rows, cols, vals = [], [], []
        for c in range(3):
            rows += [3 * np.arange(n_t) + c] * 3
            cols += [self.triangles[:, 1], self.triangles[:, 2], self.triangles[:, 0]]
            vals += [at_b[:, c], at_c[:, c], at_a[:, c]]
        self.matrix = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n_t, n_v)
        )
        reduced = (self.matrix.T @ self.matrix).tocsr()
        part, active = self.tents.part, self.tents.active
        anchors = np.flatnonzero(active)[np.unique(part[active], return_index=True)[1]]
        diagonal = np.zeros(n_v)
        diagonal[anchors] = reduced.diagonal().mean()
        diagonal[~active] = 1.0
        self._factor = factorize_spd((reduced + sp.diags(diagonal)).tocsc())
        self.source_neutral = np.asarray(source_neutral, dtype=np.float64)
        self._source_inverse = np.linalg.inv(_frames(self.source_neutral, self.triangles))

    def source_gradients(self, deformed: np.ndarray) -> np.ndarray:
        """S = V' V^-1 per triangle, (T, 3, 3)."""
        check_finite(deformed, "source frame")
        return _frames(deformed, self.triangles) @ self._source_inverse

    def transfer(self, source_deformed: np.ndarray) -> np.ndarray:
        gradients = self.source_gradients(source_deformed)
        # R^T P b = R^T b: the projection is already in R = P M
        solution = self._factor(self.matrix.T @ gradients.transpose(0, 2, 1).reshape(-1, 3))
        tents = self.tents
        goal = tents.part_means(self.neutral) + tents.part_means(source_deformed - self.source_neutral)
        active = tents.active
        solution[active] += (goal - tents.part_means(solution))[tents.part[active]]
        solution[~active] = self.neutral[~active]
        return solution


def _local_frames(tents: Tents, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex an orthonormal frame (normal, first ring edge made tangent) and its size."""
    normals = tents.vertex_normals(vertices)
    first = np.unique(tents.tail, return_index=True)
    edge = np.zeros_like(vertices)
    edge[first[0]] = vertices[tents.head[first[1]]] - vertices[first[0]]
    tangent = edge - (edge * normals).sum(1, keepdims=True) * normals
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-300)
    frames = np.stack([tangent, np.cross(normals, tangent), normals], axis=2)  # columns
    ring = np.linalg.norm(vertices[tents.head] - vertices[tents.tail], axis=1)
    size = (tents.ring_sum @ ring) / np.maximum(tents.valence, 1)
    return frames, size


class ExpressionCloning:
    """Noh & Neumann's motion vectors, adjusted in direction and magnitude to the target's geometry.

    The per-vertex rotation (source local frame to target local frame) and
    scale depend only on the two neutrals, so they are computed once, and a
    frame costs one rotation of its motion vectors.
    """

    def __init__(self, source_neutral: np.ndarray, target_neutral: Mesh, tents: Tents | None = None):
        tents = tents or Tents.of(target_neutral)
        self.source_neutral = np.asarray(source_neutral, dtype=np.float64)
        self.target_neutral = np.asarray(target_neutral.vertices, dtype=np.float64)
        source_frames, source_size = _local_frames(tents, self.source_neutral)
        target_frames, target_size = _local_frames(tents, self.target_neutral)
        self.rotation = target_frames @ source_frames.transpose(0, 2, 1)  # source frame -> target frame
        self.scale = np.where(source_size > 0, target_size / np.maximum(source_size, 1e-300), 1.0)

    def transfer(self, source_deformed: np.ndarray) -> np.ndarray:
        check_finite(source_deformed, "source frame")
        motion = source_deformed - self.source_neutral
        return self.target_neutral + self.scale[:, None] * np.einsum("vij,vj->vi", self.rotation, motion)
