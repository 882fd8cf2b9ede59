"""Parts that must not pass through one another: a collision pass after the part motion (beyond the paper).

VTC moves the skin by the source's deformation and the rigid parts move by the
source's skull and jaw, each on its own, so nothing keeps a lid out of its
eyeball or the inner lips out of the teeth: on ICT's whole head, 200 skin and
gum vertices entered the teeth on a jaw open (bench_whole_head). The paper has
one surface and needs no such pass.

Each obstacle is a set of closed rigid parts with one rigid motion per frame
(an eyeball's sclera, the upper teeth), none of them inside another. A vertex
of a deformable part (skin, gums, attached parts) that lay outside it in the
neutral, within CONTACT_REACH, and has moved inside it is put back on its
surface along the surface's normal there, CLEARANCE outside (or as far as it
lay in the neutral, if that was nearer): a skin vertex a hair above the
surface would let the obstacle's own vertices poke through its triangles
(measured: triangles of lips and upper teeth crossing on a jaw open, 804 with
1e-3 eye distances, 548 with 5e-3).

- Inside means an odd number of crossings along a ray (Open3D's
  count_intersections), exact for a closed surface and some 25 times cheaper
  than a closest point (measured), so only the vertices found inside are
  looked up further. A part with holes has no inside and is no obstacle.
- A vertex is only tested in a frame where it has moved, relative to the
  obstacle, farther than it lay from it in the neutral.
- The work happens in the obstacle's rest frame, so its ray-casting scene is
  built once. Parts that move together share one scene (a ray's count stays
  exact over separate closed surfaces); a part that reaches inside another
  (an iris within its sclera) gets a scene of its own.
- Vertices inside an obstacle in the neutral (a lid tucked into the sclera, a
  tooth's root in the gums) are the model's design and are left there.
"""

from __future__ import annotations

import numpy as np

from stages.core.landmarks import closest_on, ray_casting_scene
from stages.core.mesh_io import Mesh

CONTACT_REACH = 0.1  # eye distances: vertices this close to an obstacle in the neutral may enter it
CLEARANCE = 5e-3  # eye distances (0.4 mm on ICT's heads): how far outside a pushed-back vertex lands
TOUCHING = 1e-5  # eye distances: a vertex this close to an obstacle in the neutral touches it and stays put
# The ray that counts crossings: oblique, so that it does not run along a mesh's rows of edges.
PROBE = np.array([0.2673, 0.5345, 0.8018], dtype=np.float32)


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    face = np.cross(b - a, c - a)
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, triangles[:, k], face)
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)


def outward_normals(surface: Mesh) -> np.ndarray:
    """Vertex normals of closed surfaces, each turned to point out of its own piece."""
    from scipy.sparse.csgraph import connected_components

    triangles = surface.triangles()
    normals = vertex_normals(surface.vertices, triangles)
    pieces = connected_components(adjacency(triangles, surface.n_vertices), directed=False)[1]
    a, b, c = (surface.vertices[triangles[:, k]] for k in range(3))
    volume = np.bincount(pieces[triangles[:, 0]], np.einsum("ij,ij->i", a, np.cross(b, c)))
    return normals * np.where(volume[pieces] >= 0, 1.0, -1.0)[:, None]


def adjacency(triangles: np.ndarray, n_vertices: int):
    """The triangles' edges as a sparse vertex graph (for its connected pieces)."""
    import scipy.sparse as sp

    edges = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    return sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))


def welded(surface: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """The surface's distinct vertex positions and its triangles on them: a UV seam split into
    duplicate vertices is no hole."""
    points, index = np.unique(surface.vertices, axis=0, return_inverse=True)
    return points, index.ravel()[surface.triangles()]


def is_closed(surface: Mesh) -> bool:
    """Every edge, seams welded, shared by exactly two triangles."""
    triangles = welded(surface)[1]
    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    return bool((np.unique(edges, axis=0, return_counts=True)[1] == 2).all())


def crossing_count(scene, points: np.ndarray) -> np.ndarray:
    """Per point, how many times a ray from it along PROBE crosses the scene's surfaces."""
    from stages.core.open3d_lite import o3d

    rays = np.empty((len(points), 6), dtype=np.float32)
    rays[:, :3], rays[:, 3:] = points, PROBE
    return scene.count_intersections(o3d.core.Tensor(rays)).numpy()


def apart_groups(surfaces: list[Mesh]) -> list[list[int]]:
    """Closed surfaces in groups within which none has a vertex inside another (greedily, in order)."""
    scenes = [ray_casting_scene(surface) for surface in surfaces]
    groups: list[list[int]] = []
    for k, surface in enumerate(surfaces):
        for group in groups:
            if not any(
                (crossing_count(scenes[j], surface.vertices) % 2).any()
                or (crossing_count(scenes[k], surfaces[j].vertices) % 2).any()
                for j in group
            ):
                group.append(k)
                break
        else:
            groups.append([k])
    return groups


class RigidObstacle:
    """Closed rigid parts moving together, none inside another, and the deformable vertices that must
    stay out of them.

    ``surface``: the parts alone, at their neutral place (the frame its motions start from); ``movers``:
    indices of the deformable vertices that may be pushed out of it, ``aligned`` their neutral places.
    """

    def __init__(self, surface: Mesh, aligned: np.ndarray, movers: np.ndarray, eye_distance: float):
        from scipy.spatial import cKDTree

        self.points, self.triangles = welded(surface)
        surface = Mesh(self.points, np.full(len(self.triangles), 3), self.triangles.ravel())
        self.normals = outward_normals(surface)
        self.scene = ray_casting_scene(surface)
        self.clearance = CLEARANCE * eye_distance
        reach = cKDTree(self.points).query(aligned[movers], distance_upper_bound=CONTACT_REACH * eye_distance)
        movers = movers[np.isfinite(reach[0])]
        closest, _ = self.closest(aligned[movers])
        distance = np.linalg.norm(aligned[movers] - closest, axis=1)
        outside = ~self.inside(aligned[movers]) & (distance > TOUCHING * eye_distance)
        self.movers, self.rest = movers[outside], aligned[movers[outside]]
        self.rest_distance = distance[outside]  # a vertex must move this far to enter
        # where a pushed-back vertex lands: CLEARANCE out, or as far as it lay in the neutral if nearer
        self.landing = np.minimum(self.rest_distance, self.clearance)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Per point (in the rest frame): whether it lies inside the obstacle."""
        return crossing_count(self.scene, points) % 2 == 1

    def closest(self, points: np.ndarray):
        """The closest surface points and the surface's outward normal there (interpolated)."""
        triangle, weights = closest_on(self.scene, points)
        corners = self.triangles[triangle]
        normal = np.einsum("nk,nkd->nd", weights, self.normals[corners])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-30)
        return np.einsum("nk,nkd->nd", weights, self.points[corners]), normal

    def push_out(self, out: np.ndarray, motions: np.ndarray, only: np.ndarray | None = None) -> np.ndarray:
        """Put the movers of ``out`` (N, V, 3) that entered the obstacle back outside it, in place.

        ``motions`` (N, 4, 4): the obstacle's rigid motion from the neutral per frame; ``only`` (N, V): if
        given, the vertices to look at. Returns the pushed ones as flat indices into (N, V)."""
        if len(self.movers) == 0:
            return np.zeros(0, dtype=np.int64)
        rotation, shift = motions[:, :3, :3], motions[:, :3, 3]
        still = bool((motions == np.eye(4)).all())  # a stabilised capture's skull: no frame to change
        if only is None:
            at_rest = np.take(out, self.movers, axis=1)  # take: some 2.5 times faster than out[:, movers]
            if not still:
                at_rest = np.matmul(at_rest - shift[:, None], rotation)  # into the obstacle's rest frame
            offset = at_rest - self.rest
            frame, row = np.nonzero(np.einsum("nvd,nvd->nv", offset, offset) >= self.rest_distance**2)
            at_rest = at_rest[frame, row]
        else:
            frame, row = np.nonzero(only[:, self.movers])
            at_rest = np.einsum("nd,ndk->nk", out[frame, self.movers[row]] - shift[frame], rotation[frame])
        entered = self.inside(at_rest)
        frame, row = frame[entered], row[entered]
        if len(frame):
            closest, normal = self.closest(at_rest[entered])
            placed = closest + self.landing[row, None] * normal
            out[frame, self.movers[row]] = np.einsum("nij,nj->ni", rotation[frame], placed) + shift[frame]
        return frame * out.shape[1] + self.movers[row]
