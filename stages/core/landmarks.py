"""Feature points: the ``landmarks.json`` schema, reading, writing and snapping them onto a mesh.

Schema (also in the README)::

    {"layout": "ibug68",
     "points": [[x, y, z], ... 68 of them],
     "extra": {"forehead": [x, y, z], "cheek_left": [x, y, z], ...}}

``points`` follow the 68-point iBUG / Multi-PIE layout (0-16 jaw line from the
subject's right ear to the left, 17-26 eyebrows, 27-35 nose, 36-47 eyes, 48-67
mouth), in the mesh's own units and frame (photos: ``[x, y]`` in pixels).
``extra`` holds named points such as cheeks and forehead; source and target
share the extras they both name. Points are snapped onto the mesh surface
(closest point); one farther than ``MAX_SNAP_FRACTION`` of the face size from
the surface is an error, since it is almost surely in the wrong place or the
wrong units.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stages.core.files import write_json_atomically
from stages.core.mesh_io import Mesh

IBUG68 = "ibug68"


N_IBUG = 68


MAX_SNAP_FRACTION = 0.05


# iBUG 68 index groups used by the later stages (0-based).
JAW = list(range(0, 17))


CHIN = 8


NOSE_TIP = 30


NOSE_BRIDGE = 27


RIGHT_EYE_OUTER, LEFT_EYE_OUTER = 36, 45


MOUTH_RIGHT, MOUTH_LEFT = 48, 54


UPPER_LID = {"right": [37, 38], "left": [43, 44]}


LOWER_LID = {"right": [41, 40], "left": [47, 46]}


# The points expressions leave in place: the jaw line's ends at the temples, the nose, the eyes'
# corners (ICT FaceKit's own rigid landmarks, idx_to_rigid_landmark_idx). A photo of an expression is
# aligned onto its neutral by these: over all 68, an open jaw pulls the fit (scale 0.91 on ICT's
# jawOpen, rendered) and so moves eyes that did not move by up to 8 pixels of 384.
STILL_IN_EXPRESSIONS = [0, 16, 28, 31, 35, 36, 39, 42, 45]
# Of those, a point whose miss after the fit exceeds STILL_SPREAD times the median miss (at least
# STILL_FLOOR eye distances) moved with the expression after all, and the fit is made again without it
# (still_alignment), keeping at least STILL_KEPT points.
STILL_SPREAD = 2.0
STILL_FLOOR = 0.002
STILL_KEPT = 5


def still_alignment(moving: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """The similarity taking one photo's points (``moving``, iBUG 68 first) onto another's of the same face
    (``fixed``) over the points expressions leave in place, fitted again without those that moved anyway.

    ICT's jaw open, rendered, moves the jaw line's ends (0 and 16) by 2.5 pixels of 384 with the jaw: fitted
    over all nine, the eyes, which did not move, moved 0.8 pixels, and the warp that followed lost 13 dB
    in the eyes against the answer (bench_2d, 8 pairs: 28.9 dB there, 42.1 refitted)."""
    from stages.core.similarity import apply_transform, similarity_transform

    kept = np.array(STILL_IN_EXPRESSIONS)
    floor = STILL_FLOOR * float(np.linalg.norm(fixed[45] - fixed[36]))
    while True:
        matrix = similarity_transform(moving[kept], fixed[kept])
        miss = np.linalg.norm(apply_transform(matrix, moving[kept]) - fixed[kept], axis=1)
        stays = miss <= STILL_SPREAD * max(float(np.median(miss)), floor)
        if stays.all() or stays.sum() < STILL_KEPT:
            return matrix
        kept = kept[stays]


class LandmarkError(ValueError):
    """A landmark file that cannot be used; the message names the file and what to fix."""


@dataclass
class Landmarks:
    points: np.ndarray  # (68, D)
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    layout: str = IBUG68

    def feature_points(self, extra_names: list[str]) -> np.ndarray:
        """The 68 points followed by the named extras, in the order given."""
        return np.concatenate([self.points, *[self.extra[n][None] for n in extra_names]])

    def mapped(self, function) -> Landmarks:
        """The same landmarks with every point passed through ``function`` ((N, D) -> (N, D'))."""
        return Landmarks(function(self.points), {k: function(v[None])[0] for k, v in self.extra.items()})

    def to_json(self) -> dict:
        return {
            "layout": self.layout,
            "points": self.points.tolist(),
            "extra": {name: value.tolist() for name, value in sorted(self.extra.items())},
        }


def shared_extras(a: Landmarks, b: Landmarks) -> list[str]:
    """The extra points both sets name, sorted: the ones usable as correspondences."""
    return sorted(set(a.extra) & set(b.extra))


def shared_feature_points(a: Landmarks, b: Landmarks) -> tuple[np.ndarray, np.ndarray]:
    """Both sets' feature points in correspondence (the 68 and the extras both name): (a's, b's)."""
    names = shared_extras(a, b)
    return a.feature_points(names), b.feature_points(names)


def parse_landmarks(data: dict, dims: int, source: str) -> Landmarks:
    """Check the schema; raise LandmarkError naming ``source`` and the problem."""
    if not isinstance(data, dict):
        raise LandmarkError(
            f"{source}: expected a JSON object with 'layout' and 'points' (schema in the README)"
        )
    if data.get("layout", IBUG68) != IBUG68:
        raise LandmarkError(f"{source}: layout {data.get('layout')!r} is not supported; use 'ibug68'")
    try:
        points = np.asarray(data["points"], dtype=np.float64)
    except KeyError:
        raise LandmarkError(f"{source}: no 'points' list") from None
    except (TypeError, ValueError):
        raise LandmarkError(f"{source}: 'points' must be a list of {_point(dims)} numbers") from None
    if points.ndim != 2 or points.shape[1] != dims:
        raise LandmarkError(
            f"{source}: points must each have {dims} coordinates ({_point(dims)}, {_units(dims)}), "
            f"got shape {points.shape}"
        )
    if len(points) != N_IBUG:
        raise LandmarkError(
            f"{source}: the ibug68 layout needs 68 points, the file has {len(points)}; "
            "give all 68 in iBUG order (schema in the README)"
        )
    extra = {}
    for name, value in (data.get("extra") or {}).items():
        value = np.asarray(value, dtype=np.float64)
        if value.shape != (dims,):
            raise LandmarkError(
                f"{source}: extra point {name!r} must have {dims} coordinates ({_point(dims)})"
            )
        extra[str(name)] = value
    everything = np.concatenate([points, *[v[None] for v in extra.values()]])
    labels = [str(i) for i in range(len(points))] + list(extra)
    bad = np.flatnonzero(~np.isfinite(everything).all(axis=1))
    if len(bad):
        raise LandmarkError(
            f"{source}: landmarks {', '.join(labels[i] for i in bad[:5])} contain NaN or infinite values; "
            "give every point real coordinates"
        )
    _, inverse, counts = np.unique(everything, axis=0, return_inverse=True, return_counts=True)
    same = np.flatnonzero(counts[inverse.ravel()] > 1)
    if len(same):
        raise LandmarkError(
            f"{source}: several landmarks lie at exactly the same place (duplicates: "
            f"{', '.join(labels[i] for i in same[:5])}); each must mark its own feature"
        )
    return Landmarks(points, extra)


def _point(dims: int) -> str:
    return "[x, y, z]" if dims == 3 else "[x, y]"


def _units(dims: int) -> str:
    return "in the mesh's units" if dims == 3 else "in pixels"


def read_landmarks(path: str | Path, dims: int = 3) -> Landmarks:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise LandmarkError(f"{path}: no such landmark file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise LandmarkError(f"{path}: not valid JSON ({error}); fix it (schema in the README)") from None
    return parse_landmarks(data, dims, str(path))


def write_landmarks(landmarks: Landmarks, path: str | Path) -> None:
    write_json_atomically(path, landmarks.to_json())


def ray_casting_scene(mesh: Mesh):
    """An Open3D ray-casting scene of the mesh's triangles (float32, as Open3D works)."""
    from stages.core.open3d_lite import o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.triangles().astype(np.uint32))
    )
    return scene


def closest_on(scene, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per point, the scene's closest triangle and the barycentric coordinates of the closest point."""
    from stages.core.open3d_lite import o3d

    answer = scene.compute_closest_points(o3d.core.Tensor(np.asarray(points, dtype=np.float32)))
    triangle = answer["primitive_ids"].numpy().astype(np.int64)
    uv = answer["primitive_uvs"].numpy().astype(np.float64)
    return triangle, np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)


class ClosestPoints:
    """Closest-point queries on one mesh, its ray-casting scene built once for all of them (a fit that
    asks round after round)."""

    def __init__(self, mesh: Mesh):
        self.mesh, self.scene, self.triangles = mesh, ray_casting_scene(mesh), mesh.triangles()

    def __call__(self, points: np.ndarray):
        """Closest surface points, their triangle's corners and barycentric coordinates (Open3D)."""
        triangle, weights = closest_on(self.scene, points)
        # Recompute the points in float64 from the barycentrics (Open3D works in float32).
        corners = self.triangles[triangle]
        snapped = np.einsum("nk,nkd->nd", weights, self.mesh.vertices[corners])
        return snapped, corners, weights


def closest_points(mesh: Mesh, points: np.ndarray):
    """Closest surface points, their triangle's corners and barycentric coordinates (Open3D)."""
    return ClosestPoints(mesh)(points)


def snap_to_surface(mesh: Mesh, landmarks: Landmarks, source: str) -> Landmarks:
    """Landmarks moved onto the surface; far-off points are an error."""
    names = sorted(landmarks.extra)
    points = landmarks.feature_points(names)
    snapped, _, _ = closest_points(mesh, points)
    distance = np.linalg.norm(snapped - points, axis=1)
    size = np.linalg.norm(np.ptp(mesh.vertices, axis=0))
    far = np.flatnonzero(distance > MAX_SNAP_FRACTION * size)
    if len(far):
        labels = [str(i) if i < N_IBUG else names[i - N_IBUG] for i in far[:5]]
        raise LandmarkError(
            f"{source}: landmarks {', '.join(labels)} lie {distance[far].max():.3g} units off the mesh "
            f"surface (more than {MAX_SNAP_FRACTION:.0%} of the face size {size:.3g}); "
            "are they in the mesh's units and frame?"
        )
    return Landmarks(snapped[:N_IBUG], {n: snapped[N_IBUG + i] for i, n in enumerate(names)})
