"""Reading the ICT FaceKit model (USC ICT, MIT licence) for tests, benchmarks and captures.

The model is additive on one topology (units: centimetres):
``V = N + sum_k a_k (identity_k - N) + sum_j b_j (expression_j - N)``.
Vertices 0-9408 and polygons 0-9229 form the face region, a self-contained
sub-mesh. The data is never copied into this project; point at its folder.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import numpy as np

from stages.core.mesh_io import Mesh, read_mesh

FACE_REGION_VERTICES = 9409
FACE_REGION_POLYGONS = 9230
# Pieces of the model's skin, as its README lists their vertices: inside the skin part, not parts of their own
MOUTH_SOCKET_VERTICES = np.arange(11248, 13294)
EYE_SOCKET_VERTICES = np.arange(13294, 14062)  # left, then right


class ICTFaceKit:
    """Lazy access to the model's meshes under ``root`` (the folder holding FaceXModel/)."""

    def __init__(self, root: str | Path):
        self.model_dir = Path(root) / "FaceXModel"
        if not (self.model_dir / "generic_neutral_mesh.obj").is_file():
            raise FileNotFoundError(
                f"{root}: not an ICT FaceKit folder (no FaceXModel/generic_neutral_mesh.obj)"
            )
        self._deltas: dict[str, np.ndarray] = {}

    @cached_property
    def neutral(self) -> Mesh:
        return read_mesh(self.model_dir / "generic_neutral_mesh.obj")

    @cached_property
    def info(self) -> dict:
        return json.loads((self.model_dir / "vertex_indices.json").read_text())

    @property
    def expression_names(self) -> list[str]:
        return list(self.info["expressions"])

    def delta(self, name: str) -> np.ndarray:
        """Vertex offsets of an expression or identity mode (``identity003``, ``jawOpen``)."""
        if name not in self._deltas:
            mesh = read_mesh(self.model_dir / f"{name}.obj")
            self._deltas[name] = mesh.vertices - self.neutral.vertices
        return self._deltas[name]

    def vertices(self, identity: dict[str, float] | None = None, expression: dict[str, float] | None = None):
        """The additive model's vertices for identity and expression weights."""
        out = self.neutral.vertices.copy()
        for weights in (identity or {}, expression or {}):
            for name, weight in weights.items():
                out += weight * self.delta(name)
        return out

    def face_region(self, vertices: np.ndarray | None = None) -> Mesh:
        """The face sub-mesh (~9.4k vertices, mostly quads), optionally with other vertices."""
        return face_region(self.neutral if vertices is None else self.neutral.with_vertices(vertices))


def face_region(mesh: Mesh) -> Mesh:
    """Cut the ICT face region (vertices 0-9408, polygons 0-9229) out of a full-head mesh."""
    n_corners = int(mesh.face_vertex_counts[:FACE_REGION_POLYGONS].sum())
    indices = mesh.face_vertex_indices[:n_corners]
    if indices.max() >= FACE_REGION_VERTICES:
        raise ValueError("the face-region polygons refer to vertices outside the face region")
    uvs = None if mesh.corner_uvs is None else mesh.corner_uvs[:n_corners]
    return Mesh(
        mesh.vertices[:FACE_REGION_VERTICES],
        mesh.face_vertex_counts[:FACE_REGION_POLYGONS],
        indices,
        uvs,
    )
