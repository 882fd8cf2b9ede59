"""A character's parts: skin, eyeballs, teeth, gums and tongue, and the small meshes attached to the skin.

A whole head comes as one mesh of several pieces (or several USD prims). A
*part* is a connected piece: faces that share vertices, with coincident
vertices welded first where they carry the same name, so that the duplicated
vertices along UV seams of game, glTF or FBX exports join their piece again.
Names come from the file (OBJ ``g``/``o``, else ``usemtl``); without names
every coincident vertex is welded. Parts that merely touch (lashes on a lid)
keep apart when they are named apart.

Each part has a *role*, found from its shape and from where it sits relative
to the skin's feature points, or given in a ``parts.json`` beside the neutral
(the schema :func:`parts_document` writes, which the stage also writes with what
it detected)::

    {"parts": [{"name": "M_Teeth.3", "role": "upper_teeth", "vertices": [[17039, 17229], ...]}, ...]}

``vertices`` are ranges ``[first, last]`` (inclusive) of the neutral's vertex
indices. Roles: ``skin`` (the part carrying the landmarks; VTC moves it),
``eyeball`` and ``upper_teeth`` (rigid with the skull), ``lower_teeth`` and
``tongue`` (rigid with the jaw), ``gums`` (upper side with the skull, lower
side with the jaw, split at the bite), ``attached`` (follows the skin like a
wrap deformer: lashes, lacrimal fluid, eye occlusion and blend meshes, a mouth
bag of its own). Gums, tongue and attached parts follow the source's own part of
their role instead where the source has one (core/part_motion.py).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.files import write_json_atomically
from stages.core.landmarks import Landmarks, closest_points
from stages.core.mesh_io import Mesh

ROLES = ("skin", "eyeball", "upper_teeth", "lower_teeth", "gums", "tongue", "attached")
WELD_FRACTION = 1e-7  # coincident: closer than this fraction of the mesh's diagonal
SPHERE_RESIDUAL = 0.05  # an eyeball's vertices lie within this fraction of its radius of a sphere
STACKED = 0.5  # cosine: two faces on one coincident edge, run the same way, lie over each other (sheets)
ATTACHED_FRACTION = 0.04  # an attached part's median distance to the skin, in eye distances


class PartsError(ValueError):
    """A parts.json that cannot be used; the message names the file and what to fix."""


@dataclass
class Part:
    name: str
    role: str
    vertices: np.ndarray  # indices into the neutral, sorted


def obj_face_names(path: Path) -> list[str] | None:
    """Per face of an OBJ, its ``g``/``o`` name (else its ``usemtl`` material); None without names."""
    groups, materials, names = [], [], []
    group = material = ""
    for line in Path(path).read_bytes().decode("latin-1").splitlines():
        word = line.split(maxsplit=1)
        if not word:
            continue
        if word[0] in ("g", "o"):
            group = word[1].strip() if len(word) > 1 else ""
            names.append(group)
        elif word[0] == "usemtl":
            material = word[1].strip() if len(word) > 1 else ""
        elif word[0] == "f":
            groups.append(group)
            materials.append(material)
    if any(names):
        return groups
    return materials if any(materials) else None


def weld_map(mesh: Mesh, face_names: list[str] | None = None) -> np.ndarray:
    """Per vertex, the lowest index of the vertices coincident with it (of the same name)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = mesh.n_vertices
    tolerance = WELD_FRACTION * float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    pairs = cKDTree(mesh.vertices).query_pairs(max(tolerance, 1e-300), output_type="ndarray")
    if face_names is not None and len(pairs):
        # welded where the two share a name: a vertex on a material's border has two
        codes = np.unique(face_names, return_inverse=True)[1]
        faces = np.repeat(np.arange(mesh.n_faces), mesh.face_vertex_counts)
        incidence = coo_matrix((np.ones(len(faces)), (mesh.face_vertex_indices, codes[faces])))
        names = (incidence.tocsr() > 0).astype(np.int8)
        shared = np.asarray(names[pairs[:, 0]].multiply(names[pairs[:, 1]]).sum(1)).ravel() > 0
        pairs = pairs[shared]
    if not len(pairs):
        return np.arange(n)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    lowest = np.full(labels.max() + 1, n)
    np.minimum.at(lowest, labels, np.arange(n))
    return lowest[labels]


def welded(mesh: Mesh, face_names: list[str] | None = None) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """The mesh with its coincident vertices of one name merged, for the solve, so that a UV seam
    split into duplicate vertices cannot open; the kept vertices; per vertex its welded index."""
    keep, unweld = np.unique(weld_map(mesh, face_names), return_inverse=True)
    if len(keep) == mesh.n_vertices:
        return mesh, keep, unweld
    return Mesh(mesh.vertices[keep], mesh.face_vertex_counts, unweld[mesh.face_vertex_indices]), keep, unweld


def sub_mesh(mesh: Mesh, vertices: np.ndarray, face_names: list[str] | None = None):
    """The faces of ``mesh`` on these (sorted) vertices alone, renumbered, and their names."""
    faces = np.repeat(np.arange(mesh.n_faces), mesh.face_vertex_counts)
    inside = np.zeros(mesh.n_vertices, dtype=bool)
    inside[vertices] = True
    keep = np.ones(mesh.n_faces, dtype=bool)
    np.logical_and.at(keep, faces, inside[mesh.face_vertex_indices])
    corners = keep[faces]
    index = np.full(mesh.n_vertices, -1)
    index[vertices] = np.arange(len(vertices))
    uvs = None if mesh.corner_uvs is None else mesh.corner_uvs[corners]
    part = Mesh(
        mesh.vertices[vertices], mesh.face_vertex_counts[keep], index[mesh.face_vertex_indices[corners]], uvs
    )
    names = None if face_names is None else [n for n, k in zip(face_names, keep, strict=True) if k]
    return part, names


def read_named_mesh(path: str | Path) -> tuple[Mesh, list[str] | None]:
    """A mesh file and its faces' names where the format has them (OBJ groups, USD prim paths), else
    None; a USD asset is read once for both."""
    from stages.core.mesh_io import USD_SUFFIXES, read_mesh

    path = Path(path)
    if path.suffix.lower() in USD_SUFFIXES:
        from stages.core.usd_io import read_usd

        mesh, names, _ = read_usd(path)
        return mesh, names
    mesh = read_mesh(path)
    names = obj_face_names(path) if path.suffix.lower() == ".obj" else None
    return mesh, names if names is not None and len(names) == mesh.n_faces else None


def find_parts(mesh: Mesh, face_names: list[str] | None = None) -> list[Part]:
    """The mesh's connected pieces after welding, named ``<name>.<k>`` (roles not yet known)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = mesh.n_vertices
    welded = weld_map(mesh, face_names)
    faces = np.repeat(np.arange(mesh.n_faces), mesh.face_vertex_counts)
    corners = welded[mesh.face_vertex_indices]
    # vertices of a face are connected; welded vertices are connected to their representative
    first = corners[mesh.face_starts][faces]
    rows = np.concatenate([corners, np.arange(n)])
    cols = np.concatenate([first, welded])
    _, labels = connected_components(
        coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)), directed=False
    )
    used = np.zeros(n, dtype=bool)
    used[mesh.face_vertex_indices] = True
    names = face_names or ["part"] * mesh.n_faces
    vertex_face = np.zeros(n, dtype=np.int64)
    vertex_face[mesh.face_vertex_indices[::-1]] = faces[::-1]  # each vertex's first face
    parts, count = [], {}
    for label in np.unique(labels[used]):
        vertices = np.flatnonzero((labels == label) & used)
        name = names[vertex_face[vertices[0]]] or "part"
        count[name] = count.get(name, 0) + 1
        parts.append(Part(name, "", vertices))
    seen = {}
    for part in parts:  # a name that covers several pieces numbers them
        if count[part.name] > 1:
            seen[part.name] = seen.get(part.name, 0) + 1
            part.name = f"{part.name}.{seen[part.name]}"
    return parts


def sheets(mesh: Mesh) -> list[np.ndarray]:
    """A part's sheets (sorted vertex indices each): faces joined by their shared vertices, and across
    coincident edges where the surface goes on past the edge, as it does over a UV seam split into
    duplicate vertices, at any crease; not where a second sheet starts on the edge, runs it the same way
    and lies over the first (within 60 degrees), as ICT's stacked lash cards do on their shared roots:
    a strip of cards is one part but several sheets. Cards whose roots share vertices (welded) are one
    sheet, and are matched as one piece."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = mesh.n_vertices
    faces = np.repeat(np.arange(mesh.n_faces), mesh.face_vertex_counts)
    first = mesh.face_vertex_indices[mesh.face_starts][faces]
    graph = coo_matrix((np.ones(len(faces)), (mesh.face_vertex_indices, first)), shape=(n, n))
    pieces = connected_components(graph, directed=False)[1]
    # every face edge: its face, and its two ends as welded (coincident vertices as one)
    following = np.arange(len(faces)) + 1
    last = np.r_[mesh.face_starts[1:], len(faces)] - 1
    following[last] = mesh.face_starts
    representative = weld_map(mesh)
    ends = np.sort(
        representative[np.column_stack([mesh.face_vertex_indices, mesh.face_vertex_indices[following]])], 1
    )
    _, edge, uses = np.unique(ends, axis=0, return_inverse=True, return_counts=True)
    edge = edge.ravel()
    centres = np.zeros((mesh.n_faces, 3))
    np.add.at(centres, faces, mesh.vertices[mesh.face_vertex_indices])
    centres /= mesh.face_vertex_counts[:, None]
    order = np.argsort(edge, kind="stable")
    starts = np.r_[0, np.cumsum(uses)[:-1]]
    piece_of = pieces[mesh.face_vertex_indices[order]]  # each edge use's piece, grouped by edge
    between = np.minimum.reduceat(piece_of, starts) != np.maximum.reduceat(piece_of, starts)
    joined = []
    for group in np.flatnonzero(between):  # the coincident edges between two pieces
        corners = order[starts[group] : starts[group] + uses[group]]
        middle = mesh.vertices[mesh.face_vertex_indices[corners[0]]]  # an end; the edge's side test
        ahead = mesh.vertices[mesh.face_vertex_indices[following[corners[0]]]] - middle
        ahead /= max(float(np.linalg.norm(ahead)), 1e-300)
        side = centres[faces[corners]] - middle
        side -= np.outer(side @ ahead, ahead)  # each face's direction away from the edge
        # each face's way along the edge: a surface going on over a seam runs it the other way
        way = (
            representative[mesh.face_vertex_indices[corners]]
            < representative[mesh.face_vertex_indices[following[corners]]]
        )
        for i in range(len(corners)):
            for j in range(i + 1, len(corners)):
                a, b = pieces[mesh.face_vertex_indices[corners[[i, j]]]]
                lies_over = way[i] == way[j] and side[i] @ side[j] > STACKED * np.sqrt(
                    (side[i] @ side[i]) * (side[j] @ side[j])
                )  # the same way, on the same side: a second sheet laid over the first
                if a != b and not lies_over:
                    joined.append((a, b))
    count = pieces.max() + 1
    if joined:
        pairs = np.array(joined)
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(count, count))
        pieces = connected_components(graph, directed=False)[1][pieces]
    used = np.zeros(n, dtype=bool)
    used[mesh.face_vertex_indices] = True
    return [np.flatnonzero((pieces == k) & used) for k in np.unique(pieces[used])]


@dataclass(frozen=True)
class FaceAxes:
    """The face's own axes from its feature points: right (towards the subject's left), up, front."""

    origin: np.ndarray  # the nose tip
    axes: np.ndarray  # rows: right, up, front
    eye_distance: float

    @classmethod
    def of(cls, landmarks: Landmarks) -> FaceAxes:
        p = landmarks.points
        right = p[45] - p[36]
        eye_distance = float(np.linalg.norm(right))
        right = right / eye_distance
        up = p[17:27].mean(0) - p[8]
        up = up - (up @ right) * right
        up /= np.linalg.norm(up)
        return cls(p[30], np.stack([right, up, np.cross(right, up)]), eye_distance)

    def local(self, points: np.ndarray) -> np.ndarray:
        """Points in face units: (right, up, front) from the nose tip, in eye distances."""
        return (np.asarray(points) - self.origin) @ self.axes.T / self.eye_distance


UPPER_LIP = (50, 51, 52, 61, 62, 63)  # iBUG 68: the upper lip's outer and inner middle points
LOWER_LIP = (56, 57, 58, 65, 66, 67)  # the lower lip's
# eye distances: the lips' sides are told apart this far along the surface from their middles, which
# takes in the mouth's corners (0.35 from the middles). With 0.15 and a margin of 0.02 the corners had
# no side, and on head_g the upper lip's vertices at each corner bound to the lower lip and followed the
# jaw, 1.25 cm off on a jaw open against the perfect correspondence's 0.69 (six heads, both sources:
# worst 1.247 cm, 0.938 with these; spikes over the reference's 40 -> 31); with no margin at all a
# skin-only source's mix erred 1.20 cm outside the face.
LIP_REACH = 0.3
# The lips' hidden skin, inside them, takes its guide by its lip within this reach (HiddenSkin): past it lie
# the mouth's corners and socket, whose motion is neither lip's. With LIP_REACH, on a quad-remeshed head
# (bench_whole_head's head_i_remeshed) 25 hidden vertices at the inner corners, 0.2-0.3 eye distances in,
# took the upper lip's motion where the reference moves them half the jaw's: 0.66 cm off on a jaw open
# (0.10 before the rule); on the model's mesh 2-24 hidden vertices lie there, their guide unchanged.
INNER_LIP_REACH = 0.2
LIP_MARGIN = 0.01  # eye distances: closer than this to both, no side


def lip_sides(mesh: Mesh, landmarks: Landmarks, reach: float = LIP_REACH) -> np.ndarray:
    """Per vertex: 1 on the upper lip, -1 on the lower lip, 0 elsewhere.

    A lip is the skin nearer, along the surface, to that lip's middle points than to the other's: lips
    that touch in the neutral lie together in space but apart along the skin, which goes round the
    mouth's corners or through the mouth. Geodesics over the mesh's edges (Dijkstra), coincident
    vertices welded so that a UV seam does not cut them; within ``reach`` of the lips only (eye distances)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    from stages.core.vtc import Tents

    joined, _, unweld = welded(mesh)
    edges = Tents.of(joined)
    tail, head = edges.tail, edges.head
    length = np.linalg.norm(joined.vertices[head] - joined.vertices[tail], axis=1)
    n = joined.n_vertices
    graph = sp.csr_matrix((length, (tail, head)), shape=(n, n))
    used = np.unique(joined.face_vertex_indices)
    nearest = cKDTree(joined.vertices[used])
    seeds = [used[nearest.query(landmarks.points[list(lip)])[1]] for lip in (UPPER_LIP, LOWER_LIP)]
    # A vertex nearest to a point of each lip seeds neither. Where the inner lips touch on a coarse mesh
    # their middle points may share vertices, and from a seed of both every vertex lies as far from one
    # lip as from the other: on bench_whole_head's quad-remeshed head_i two vertices were nearest to an
    # inner point of each, only 432 vertices had a side (539 now), and a lower-lip vertex near the corner
    # bound to the upper lip: it stayed 1.88 cm above the reference on a jaw open, 1.6 cm off its
    # neighbours' mean (0.11 cm off now). Given instead to the lip it lies nearer to from the other
    # seeds, a shared seed did as well there, but where it lay on one lip the other's vertices around it
    # took that lip (84 on ICT's face with the lower lip's inner points 66 and 67 moved onto the upper
    # lip's).
    shared = np.intersect1d(*seeds)
    seeds = [np.setdiff1d(seed, shared) for seed in seeds]
    if not all(len(seed) for seed in seeds):
        return np.zeros(mesh.n_vertices, dtype=int)
    along = [dijkstra(graph, directed=False, indices=seed, min_only=True) for seed in seeds]
    eye_distance = FaceAxes.of(landmarks).eye_distance
    sides = np.where(along[0] < along[1], 1, -1)
    with np.errstate(invalid="ignore"):  # inf - inf off the skin: no side there either
        undecided = np.abs(along[0] - along[1]) < LIP_MARGIN * eye_distance
    sides[(np.minimum(*along) > reach * eye_distance) | undecided] = 0
    return sides[unweld]


def bind_past(points, surface: Mesh, sides, side: int, barred, snapped, corners, weights) -> None:
    """Rebind, in place, the points of lip ``side`` (0: neither) whose closest surface point lies on a
    face ``barred`` by its corners' lips (a function of their (F, 3) sides): to their closest point on
    the faces that are not."""
    own, surface_sides = sides
    wrong = np.flatnonzero((own == side) & barred(surface_sides[corners]))
    if len(wrong) == 0:
        return
    triangles = surface.triangles()
    allowed = np.unique(triangles[~barred(surface_sides[triangles])])
    if len(allowed) == 0:
        return
    found, near, at = closest_points(sub_mesh(surface, allowed)[0], points[wrong])
    snapped[wrong], corners[wrong], weights[wrong] = found, allowed[near], at


def on_other_lip(points, surface: Mesh, sides, snapped, corners, weights) -> None:
    """Rebind, in place, the points of a lip whose closest surface point lies on a face touching the other
    lip: to their closest point on the faces that do not. Lips that touch in the neutral lie together in
    space, so a closest point may take the other lip (bench_whole_head: on one target 101 upper-lip
    vertices bound to the lower lip and went down with the jaw, 3.1 cm off on a jaw open; 0.79 after)."""
    for side in (1, -1):
        bind_past(points, surface, sides, side, lambda lips, other=-side: (lips == other).any(1),
                  snapped, corners, weights)  # fmt: skip


def corner_off_one_lip(points, surface: Mesh, sides, snapped, corners, weights) -> None:
    """Rebind, in place, the points of neither lip whose closest surface point lies on a face of one lip
    alone: to their closest point on the faces that are not. A mouth's corner, where neither lip is
    nearer along the skin by the margin (lip_sides), bound to one lip went down with the jaw: on
    bench_whole_head's head_g the corner vertex moved 2.55 cm on a jaw open where the reference moves
    it 1.64 (0.94 cm off, the face region's worst; the same transfer with a perfect correspondence 0.69).
    Bound off one lip alone (344 vertices of head_g's skin), 0.10 cm off. Over the eight heads with the
    workflow's arguments in-process, the worst vertex within 3 cm of a mouth's corner changed on head_g
    (0.94 -> 0.40 and 0.51, with parts and skin only) and head_i_remeshed (1.16 -> 1.13, 1.15 -> 1.12)
    alone, and flipped faces over all frames went from 3,437 and 3,067 to 3,428 and 3,057."""

    def of_one_lip(lips: np.ndarray) -> np.ndarray:
        return (lips == 1).all(1) | (lips == -1).all(1)

    bind_past(points, surface, sides, 0, of_one_lip, snapped, corners, weights)


def sphere_fit(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares sphere: centre, radius, and the RMS distance of the points from it."""
    a = np.column_stack([2 * points, np.ones(len(points))])
    solution, *_ = np.linalg.lstsq(a, (points**2).sum(1), rcond=None)
    centre = solution[:3]
    radius = float(np.sqrt(max(solution[3] + centre @ centre, 0.0)))
    rms = float(np.sqrt(((np.linalg.norm(points - centre, axis=1) - radius) ** 2).mean()))
    return centre, radius, rms


def bite(heights: np.ndarray, fallback: float) -> float:
    """The bite: the middle of the widest vertical gap between the teeth's centres (face units)."""
    heights = np.sort(heights)
    if len(heights) < 2:
        return fallback
    gap = int(np.argmax(np.diff(heights)))
    return float((heights[gap] + heights[gap + 1]) / 2)


@dataclass(frozen=True)
class Roles:
    """The detected parts, and the face's axes they were found in."""

    parts: list[Part]
    axes: FaceAxes


def detect_roles(mesh: Mesh, parts: list[Part], landmarks: Landmarks) -> Roles:
    """Give every part a role from its shape and place (module docstring)."""
    from scipy.spatial import cKDTree

    axes = FaceAxes.of(landmarks)
    marks = axes.local(landmarks.points)
    lips = float(marks[60:68, 1].mean())  # where the inner lips meet
    owner = np.full(mesh.n_vertices, -1)
    for k, part in enumerate(parts):
        owner[part.vertices] = k
    nearest = cKDTree(mesh.vertices).query(landmarks.points)[1]
    skin = int(np.bincount(owner[nearest], minlength=len(parts)).argmax())
    eyes = [marks[36:42].mean(0), marks[42:48].mean(0)]
    mouth = marks[48:68]
    skin_tree = cKDTree(mesh.vertices[parts[skin].vertices])
    touching = 1e-4 * axes.eye_distance
    mouth_parts = []
    for k, part in enumerate(parts):
        if k == skin:
            part.role = "skin"
            continue
        points = mesh.vertices[part.vertices]
        local = axes.local(points)
        centre = local.mean(0)
        if skin_tree.query(points)[0].min() < touching:  # shares a seam with the skin
            part.role = "attached"
            continue
        if len(points) >= 10:
            _, radius, rms = sphere_fit(points)
            radius_local = radius / axes.eye_distance
            round_part = (
                rms < SPHERE_RESIDUAL * radius and (np.ptp(local, axis=0) >= 1.5 * radius_local).all()
            )
            near_eye = min(np.linalg.norm((centre - eye)[:2]) for eye in eyes) < 0.35
            if round_part and near_eye and centre[2] < max(e[2] for e in eyes):
                part.role = "eyeball"
                continue
        inside_mouth = (
            mouth[:, 0].min() - 0.3 < centre[0] < mouth[:, 0].max() + 0.3
            and marks[8, 1] < centre[1] < marks[33, 1]
            and centre[2] < mouth[:, 2].max()
        )
        if inside_mouth:
            mouth_parts.append((part, local))
            continue
        part.role = "attached"
    width = float(np.ptp(mouth[:, 0]))
    wide = [np.ptp(local[:, 0]) > 0.6 * width for _, local in mouth_parts]
    teeth = [local[:, 1].mean() for (_, local), w in zip(mouth_parts, wide, strict=True) if not w]
    split = bite(np.array(teeth), lips)
    for (part, local), is_wide in zip(mouth_parts, wide, strict=True):
        if is_wide and local[:, 1].min() < split < local[:, 1].max():
            part.role = "gums"  # gums and tongue in one piece: split per vertex at the bite
        elif is_wide:
            part.role = "tongue" if local[:, 1].mean() < split else "gums"
        else:
            part.role = "upper_teeth" if local[:, 1].mean() > split else "lower_teeth"
    return Roles(parts, axes)


def bite_of(mesh: Mesh, parts: list[Part], axes: FaceAxes, landmarks: Landmarks) -> float:
    """The bite of parts with roles (given or detected): between the upper and the lower teeth."""
    centres = {role: [axes.local(mesh.vertices[p.vertices]).mean(0)[1] for p in parts if p.role == role]
               for role in ("upper_teeth", "lower_teeth")}  # fmt: skip
    if centres["upper_teeth"] and centres["lower_teeth"]:
        return float((min(centres["upper_teeth"]) + max(centres["lower_teeth"])) / 2)
    return float(axes.local(landmarks.points[60:68])[:, 1].mean())  # where the inner lips meet


def ranges(indices: np.ndarray) -> list[list[int]]:
    """Sorted indices as inclusive [first, last] runs."""
    if len(indices) == 0:
        return []
    breaks = np.flatnonzero(np.diff(indices) != 1)
    starts = np.concatenate([[indices[0]], indices[breaks + 1]])
    ends = np.concatenate([indices[breaks], [indices[-1]]])
    return [[int(a), int(b)] for a, b in zip(starts, ends, strict=True)]


def parts_document(parts: list[Part]) -> dict:
    return {"parts": [{"name": p.name, "role": p.role, "vertices": ranges(p.vertices)} for p in parts]}


def write_parts(parts: list[Part], path: str | Path) -> None:
    write_json_atomically(path, parts_document(parts))


def read_parts(path: str | Path, n_vertices: int) -> list[Part]:
    """A parts.json, checked against the mesh it describes: every vertex in at most one part."""
    path = Path(path)
    try:
        document = json.loads(path.read_text())
        parts = []
        for entry in document["parts"]:
            vertices = np.concatenate(
                [np.arange(a, b + 1) for a, b in entry["vertices"]] or [np.zeros(0, dtype=np.int64)]
            ).astype(np.int64)
            parts.append(Part(str(entry["name"]), str(entry["role"]), np.unique(vertices)))
    except FileNotFoundError:
        raise PartsError(f"{path}: no such parts file") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
        raise PartsError(
            f"{path}: not a parts file ({error}); expected "
            '{"parts": [{"name": ..., "role": ..., "vertices": [[first, last], ...]}, ...]}'
        ) from None
    for part in parts:
        if part.role not in ROLES:
            raise PartsError(
                f"{path}: part {part.name!r} has role {part.role!r}; roles are {', '.join(ROLES)}"
            )
        if len(part.vertices) and (part.vertices[0] < 0 or part.vertices[-1] >= n_vertices):
            raise PartsError(f"{path}: part {part.name!r} names vertices beyond the mesh's {n_vertices}")
    counts = np.bincount(
        np.concatenate([p.vertices for p in parts] or [[]]).astype(np.int64), minlength=n_vertices
    )
    if (counts > 1).any():
        raise PartsError(f"{path}: vertex {int(np.argmax(counts > 1))} is in more than one part")
    if sum(p.role == "skin" for p in parts) != 1:
        raise PartsError(f"{path}: exactly one part must have the role 'skin'")
    return parts
