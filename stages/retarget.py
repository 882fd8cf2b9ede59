"""Transfer across topologies: VTC on the resampled target, then back onto the target's own mesh.

After topology correction the reduced source and the resampled target share
one topology, so the VTC solver of :mod:`stages.vtc` applies unchanged: the
resampled target's system is factored once, each frame is one solve. The
result is then carried onto the **target's own mesh** (its vertex order,
faces and UVs): every target vertex is bound, in the neutral, to its closest
point on the resampled target surface (triangle and barycentric weights, plus
the small offset between the two; where the surface there faces another way,
to the nearest vertex facing the same way; never on a curtain the cylinder
hung between two surfaces, :func:`curtain_triangles`), and follows that point. Target
vertices hidden from the cylinder (inside the lips) have no partner; they
move by the harmonic extension of their visible neighbours' motion. The source
(reduced) topology stays available as an option.

Everything happens in the source's frame (the target aligned onto it); the
results go back to the target's own frame through the inverse alignment.

    python -m stages.retarget --source-neutral S.obj --source-frames F1.obj [...] \\
        --reduced-source S_reduced.obj --resampled-target T_resampled.obj --index-map kept.npy \\
        --target-neutral T.obj --alignment alignment.json --frame frame.json --out-dir DIR \\
        [--topology target|source] [--points-out chunk.npz] \\
        [--method vtc|deformation_transfer|expression_cloning]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.baselines3d import DeformationTransfer, ExpressionCloning
from stages.core.cli import exit_now, run_stage
from stages.core.cylinder import CylinderFrame, hidden_vertices
from stages.core.files import write_json_atomically, write_npz_atomically
from stages.core.frames import output_paths, read_frames
from stages.core.landmarks import LandmarkError, Landmarks, closest_points, read_landmarks
from stages.core.mesh_io import Mesh, MeshError, MeshWriter, frame_suffix, read_mesh
from stages.core.part_motion import PartMotion, SurfacePoints, role_vertices
from stages.core.parts import (
    INNER_LIP_REACH,
    FaceAxes,
    Part,
    PartsError,
    bite_of,
    corner_off_one_lip,
    lip_sides,
    on_other_lip,
    read_named_mesh,
    read_parts,
    sub_mesh,
    welded,
)
from stages.core.similarity import apply_transform
from stages.core.vtc import (
    DegenerateMeshError,
    SourceNeutral,
    Tents,
    VTCSolver,
    factorize_spd,
    frames_per_solve,
)

METHODS = ("vtc", "deformation_transfer", "expression_cloning")
NORMAL_AGREEMENT = 0.5  # cosine: a binding whose surface faces another way is not trusted
# What the source keeps still, the target keeps still (hold_still): below STILL_MOTION of the resampled
# target's size a source point is still, from STILL_MOTION to STILL_FADE its hold fades out
STILL_MOTION = 1e-3
STILL_FADE = 4e-3
# Visible skin bound farther than UNREACHED eye distances from the resampled target has no partner
# there (unpartnered); bound past a surface that faces another way, farther than TURNED_REACH times that
UNREACHED = 0.1
TURNED_REACH = 0.25
# A triangle of the resampled target whose longest edge is more than CURTAIN_STRETCH times that of the
# same triangle of the reduced source is a curtain (curtain_triangles): no target vertex binds to it
CURTAIN_STRETCH = 5.0


def curtain_triangles(reduced_source: Mesh, resampled_target: Mesh) -> np.ndarray:
    """(T,) bool per triangle of the resampled target: stretched past CURTAIN_STRETCH times its source.

    The mesh image holds the target's outermost surface only, so where a chin overhangs its neck the
    source's neck points just below its chin sample the target's chin, while their neighbours sample the
    neck behind it: the resampled surface hangs a curtain between chin and neck, triangles many times
    their source's size. The target's jaw line bound to it and stayed with the neck on a jaw open while
    the chin went down, a fold under the chin up to 0.94 cm off. A correspondence stretches no face of
    a person that far (a head's size differs by some tenths): the triangles the fold was bound to on
    bench_whole_head's head_e are 6.7-7.2 times their source's, half of all lie within 1.01. Bound past
    them (the closest point on the other triangles), on the eight heads of bench_whole_head (the
    workflow's arguments in-process, both sources), the worst skin vertex (the sockets' too) from the
    mouth's corners to 6 cm below the chin on the jaw open went from 0.68 to 0.49-0.51 cm off at the
    median head (the worst head 0.94 to 0.85), the largest difference of its displacement's Laplacian
    from the reference's from 3.97 to 2.07. Swept: past 3 a lower-lip vertex of the quad-remeshed head
    bound to the upper lip (2.4 cm off); past 8 nothing changed; 4 left more of the bend (3.18), 6 more
    of the error (0.56-0.57)."""
    triangles = resampled_target.triangles()

    def longest_edge(vertices: np.ndarray) -> np.ndarray:
        corners = vertices[triangles]
        return np.linalg.norm(corners - corners[:, [1, 2, 0]], axis=2).max(axis=1)

    return longest_edge(resampled_target.vertices) > CURTAIN_STRETCH * longest_edge(reduced_source.vertices)


def bind_to_surface(target: Tents, points: np.ndarray, surface: Mesh, surface_tents: Tents, sides=None):
    """Bind each target vertex to the surface.

    The closest surface point, unless the surface there faces another way than
    the target does (an upper lip next to a lower one, a lid over an eyeball):
    then the nearest surface vertex whose normal agrees, so that parts that
    move apart stay apart (``turned``). ``sides``: (per point, per surface
    vertex) the lip each lies on (core.parts.lip_sides): a vertex of one lip
    binds to no face touching the other lip, a mouth's corner (neither lip) to
    no face of one lip alone. Returns (corners (N, 3), weights
    (N, 3), offsets (N, 3), turned (N,)).
    """
    from scipy.spatial import cKDTree

    snapped, corners, weights = closest_points(surface, points)
    if sides is not None:
        on_other_lip(points, surface, sides, snapped, corners, weights)
        corner_off_one_lip(points, surface, sides, snapped, corners, weights)
    target_normals = target.vertex_normals(points)
    surface_normals = surface_tents.vertex_normals(surface.vertices)
    at_binding = np.einsum("nk,nkd->nd", weights, surface_normals[corners])
    at_binding /= np.maximum(np.linalg.norm(at_binding, axis=1, keepdims=True), 1e-300)
    wrong = np.flatnonzero((target_normals * at_binding).sum(1) < NORMAL_AGREEMENT)
    turned = np.zeros(len(points), dtype=bool)
    if len(wrong):
        k = min(32, surface.n_vertices)
        _, near = cKDTree(surface.vertices).query(points[wrong], k=k)
        near = near.reshape(len(wrong), k)
        agree = np.einsum("nd,nkd->nk", target_normals[wrong], surface_normals[near]) >= NORMAL_AGREEMENT
        has = agree.any(1)
        chosen = near[np.arange(len(wrong)), agree.argmax(1)]
        rows = wrong[has]
        corners[rows] = chosen[has, None]
        weights[rows] = [1.0, 0.0, 0.0]
        snapped[rows] = surface.vertices[chosen[has]]
        turned[rows] = True
    return corners, weights, points - snapped, turned


@dataclass
class SkinBinding:
    """The target's mesh, its coincident vertices of one name welded (core.parts.welded), bound to the
    resampled target but its curtains (:func:`bind_to_surface`, :func:`curtain_triangles`): what the
    Retargeter carries its frames back through and what :func:`unpartnered` reads. Bound once for both
    (0.1 s of a whole head's transfer job)."""

    tents: Tents  # of the welded mesh
    keep: np.ndarray  # the mesh's vertices that the welded one keeps
    unweld: np.ndarray  # per vertex of the mesh, its welded vertex
    corners: np.ndarray  # per welded vertex: the resampled target's triangle corners it is bound to,
    weights: np.ndarray  # their weights,
    offsets: np.ndarray  # and its offset from there
    turned: np.ndarray  # whether it is bound past a surface that faces another way (bind_to_surface)
    face_names: list[str] | None  # what the weld kept apart

    @classmethod
    def of(cls, mesh: Mesh, points, correspondence, face_names=None, sides=None, resampled_tents=None):
        """``mesh``'s vertices at ``points`` (in the source's frame); ``correspondence``: (reduced source,
        kept, resampled target); ``sides``: the mesh's and the source's lips (core.parts.lip_sides)."""
        reduced, kept, resampled = correspondence
        welded_mesh, keep, unweld = welded(mesh, face_names)
        tents = Tents.of(welded_mesh)
        lips = None if sides is None else (sides[0][keep], sides[1][kept])
        surface_tents = Tents.of(resampled) if resampled_tents is None else resampled_tents
        curtain = curtain_triangles(reduced, resampled)
        surface = resampled
        if curtain.any() and not curtain.all():
            kept_triangles = resampled.triangles()[~curtain]
            surface = Mesh(resampled.vertices, np.full(len(kept_triangles), 3), kept_triangles.ravel())
        bound = bind_to_surface(tents, points[keep], surface, surface_tents, lips)
        return cls(tents, keep, unweld, *bound, face_names)

    def points_on(self, vertices: np.ndarray) -> np.ndarray:
        """Per vertex of the mesh, its bound point on the resampled target's topology at ``vertices``:
        on the reduced source's, its partner on the source."""
        return np.einsum("nk,nkd->nd", self.weights, vertices[self.corners])[self.unweld]


class HiddenMotion:
    """Motion of target vertices the cylinder cannot see, from the visible ones around them.

    The correspondence only reaches the outermost surface, so the inside of
    the lips or of a mouth bag has no partner. Their displacement is the
    harmonic extension of the visible vertices' displacement over the
    target's own mesh (uniform graph Laplacian, factored once): the inner
    upper lip follows the upper lip, the inner lower lip the lower one. Hidden
    parts with no visible neighbour at all keep their surface binding.
    """

    def __init__(self, tents: Tents, hidden: np.ndarray):
        from scipy.sparse.csgraph import connected_components

        n = len(hidden)
        adjacency = tents.adjacency()
        hidden_graph = adjacency[hidden][:, hidden]
        _, labels = connected_components(hidden_graph, directed=False)
        touches_visible = np.asarray(adjacency[hidden][:, ~hidden].sum(1)).ravel() > 0
        reachable_labels = np.unique(labels[touches_visible])
        self.inner = np.flatnonzero(hidden)[np.isin(labels, reachable_labels)]
        self.boundary = np.setdiff1d(np.arange(n), self.inner)
        laplacian = tents.graph_laplacian()
        self._coupling = laplacian[self.inner][:, self.boundary]
        self._factor = (
            factorize_spd(laplacian[self.inner][:, self.inner].tocsc()) if len(self.inner) else None
        )

    def extend(self, displacement: np.ndarray) -> np.ndarray:
        """The displacement with its hidden rows replaced by the harmonic extension."""
        if self._factor is None:
            return displacement
        out = displacement.copy()
        out[self.inner] = self._factor(-(self._coupling @ displacement[self.boundary]))
        return out


def hold_still(results: np.ndarray, target: np.ndarray, source: np.ndarray, deformed: np.ndarray):
    """A method's results (N, V, 3) on the resampled target (its neutral ``target``, (V, 3)), where each
    vertex's source point (``source`` (V, 3) in the neutral, ``deformed`` (N, V, 3) in the frames) keeps
    still: the target's neutral moved by the source's displacement there, fading to the method's own as
    the source moves from STILL_MOTION to STILL_FADE of its mesh's size. Applied to VTC and to the
    baselines alike.

    Why: VTC (and deformation transfer, and expression cloning's Laplacian) fits every vertex in the
    least-squares sense, so its residual spreads over the whole mesh. On a whole head's jaw open, 807
    skin vertices the source keeps still, down to the base of the neck 14 cm below the hinge, moved
    more than 0.05 cm (up to 0.21). The source's own displacement is what the method gives where
    nothing deforms, and a self-map is untouched (its results are the source's displacement
    everywhere)."""
    size = float(np.linalg.norm(np.ptp(source, axis=0)))
    motion = deformed - source
    moved = np.linalg.norm(motion, axis=2) / size
    hold = np.clip((STILL_FADE - moved) / (STILL_FADE - STILL_MOTION), 0.0, 1.0)[:, :, None]
    return results + hold * (target + motion - results)


class Retargeter:
    """Factored once per (capture, target); :meth:`frame` maps one source frame."""

    def __init__(
        self,
        reduced_source: Mesh,
        kept: np.ndarray,
        resampled_target: Mesh,
        aligned_target: np.ndarray | None = None,
        target_topology: Mesh | None = None,
        hidden: np.ndarray | None = None,
        method: str = "vtc",
        frames: int | None = None,
        face_names: list[str] | None = None,
        sides: tuple[np.ndarray, np.ndarray] | None = None,
        binding: SkinBinding | None = None,
    ):
        """``frames``: how many frames this will map, where known (it picks the sparse solver).

        The target's coincident vertices (of one name, ``face_names``) are solved as one:
        a UV seam split into duplicate vertices stays closed, and gives the welded result.
        ``sides``: the lip of each target vertex and of each source vertex (core.parts.lip_sides),
        so that one lip binds to that lip alone. ``binding``: the target's, made already
        (:class:`SkinBinding`, the same ``face_names`` and ``sides``): not bound again.
        """
        if not reduced_source.same_topology(resampled_target):
            raise MeshError("the reduced source and the resampled target do not share one topology")
        if method not in METHODS:
            raise ValueError(f"unknown 3D method {method!r}; choose one of {', '.join(METHODS)}")
        self.kept = kept
        self.method = method
        self.source_neutral, self.resampled_neutral = reduced_source.vertices, resampled_target.vertices
        tents = Tents.of(resampled_target)
        self.solver = self.source = self.baseline = None
        if method == "vtc":
            self.solver = VTCSolver(resampled_target, tents=tents, solves=frames)
            self.source = SourceNeutral(tents, reduced_source.vertices)
        elif method == "deformation_transfer":
            self.baseline = DeformationTransfer(reduced_source.vertices, resampled_target, tents)
        else:
            self.baseline = ExpressionCloning(reduced_source.vertices, resampled_target, tents)
        self.binding = None
        self.hidden_motion = None
        self.unweld = None
        if aligned_target is not None:
            made = binding is not None and binding.face_names == face_names
            if not made or len(binding.unweld) != len(aligned_target):
                correspondence = (reduced_source, kept, resampled_target)
                binding = SkinBinding.of(target_topology, aligned_target, correspondence, face_names, sides,
                                         tents)  # fmt: skip
            keep = binding.keep
            if len(keep) < len(aligned_target):
                self.unweld = binding.unweld
                aligned_target = aligned_target[keep]
                hidden = None if hidden is None else hidden[keep]
            self.offsets = binding.offsets
            # a sparse matrix: faster than gathering corners
            self.binding = SurfacePoints(binding.corners, binding.weights)
            self.aligned_target = aligned_target
            if hidden is not None and hidden.any():
                self.hidden_motion = HiddenMotion(binding.tents, hidden)

    def frame(self, source_frame: np.ndarray) -> np.ndarray:
        """Deformed resampled target (reduced source topology), or the target's own vertices."""
        return self.frames([source_frame])[0]

    def frames(self, source_frames: Sequence[np.ndarray]) -> np.ndarray:
        """:meth:`frame` for several frames at once (N, ..., 3): VTC solves them as one batch."""
        deformed = [frame[self.kept] for frame in source_frames]
        if self.method == "vtc":
            results = self.solver.solve(*self.source.frames(deformed))
        else:
            results = np.stack([self.baseline.transfer(frame) for frame in deformed])
        # every method alike, so that the evaluation compares them on equal terms
        results = hold_still(results, self.resampled_neutral, self.source_neutral, np.stack(deformed))
        if self.binding is None:
            return results
        moved = self.binding.on(results) + self.offsets
        if self.hidden_motion is not None:
            # every frame's displacement as columns of one (N, 3 frames) array: one solve
            n, frames = len(self.offsets), len(deformed)
            displacement = (moved - self.aligned_target).transpose(1, 0, 2).reshape(n, 3 * frames)
            extended = self.hidden_motion.extend(displacement).reshape(n, frames, 3).transpose(1, 0, 2)
            moved = self.aligned_target + extended
        return moved if self.unweld is None else moved[:, self.unweld]


def read_alignment(path: Path) -> np.ndarray:
    return np.asarray(json.loads(path.read_text())["matrix"], dtype=np.float64)


def read_jaw(path: Path, frames: list[str]) -> np.ndarray:
    """(N, 4, 4): a capture's ``jaw.json``, its lower jaw's rigid motion from the neutral to each of
    ``frames`` (README), ``{"frames": {"<frame>": [[r, r, r, t], [r, r, r, t], [r, r, r, t], [0, 0, 0, 1]]}}``
    in the capture's own frame and units, applied to points as columns."""
    try:
        given = json.loads(path.read_text())["frames"]
        missing = [name for name in frames if name not in given]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{path}: not a jaw file ({error}); see the README's jaw.json") from None
    if missing:
        more = " ..." if len(missing) > 5 else ""
        raise ValueError(f"{path}: no jaw motion for {', '.join(missing[:5])}{more}")
    try:
        matrices = np.array([np.asarray(given[name], dtype=np.float64) for name in frames])
    except (ValueError, TypeError):
        matrices = np.zeros(0)
    if matrices.shape[1:] != (4, 4) or not np.isfinite(matrices).all():
        raise ValueError(f"{path}: each frame's jaw motion must be a 4 x 4 matrix of numbers")
    rotations = matrices[:, :3, :3]
    off = np.abs(rotations @ rotations.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2))
    rigid = (
        (off <= 1e-3)
        & (np.linalg.det(rotations) > 0)
        & (np.abs(matrices[:, 3] - [0, 0, 0, 1]) <= 1e-9).all(1)
    )
    if not rigid.all():
        bad = ", ".join(name for name, ok in zip(frames, rigid, strict=True) if not ok)
        raise ValueError(f"{path}: the jaw motion of {bad} is not a rigid motion")
    return matrices


def unpartnered(binding: SkinBinding, kept: np.ndarray, source_skin, reach: float) -> np.ndarray:
    """(skin vertices,): which of the target's skin vertices (``binding``: the skin's, :class:`SkinBinding`)
    the correspondence gives no partner on the source's skin, though the cylinder sees them: those that
    bind to the resampled target (``kept``: its source vertices, topology correction's) where its faces
    come from another part of the source than its skin (``source_skin``: its skin's vertices; None for a
    skin-only source), and those that bind farther than ``reach`` from it. Both move as the skin the
    cylinder cannot see.

    A source with parts shows the cylinder its lashes and the eye meshes on its lids, so they take
    partners like its skin; the target's lid margins, next to them, then bound to those faces and
    followed the source's lashes, and VTC folded them (bench_whole_head, a blink: the skin crossed
    itself on 366 triangles against the reference's 162). Skin bound far off lies where the resampled
    target has no surface: the back of the head at the cylinder's seam, and the corners of the eye
    sockets, which faced away from the surface nearest them and bound to a vertex up to 2.5 cm away
    that faces their way, and took its motion where the reference keeps them still (on a look to the
    left, 0.14 cm). So has skin bound past a surface that faces another way farther than TURNED_REACH
    of ``reach``: a skin-only source's lids end at their margins, and there the target's upper-lid
    margins, whose closest points faced away, bound to the nearest vertex facing their way, on the lower
    lid 0.17-0.42 cm off, and stayed open on a blink (0.52 cm off at the median of six heads; 0.31 as
    hidden skin). The skin's own binding, the one its Retargeter carries frames back through, so that
    a UV seam's duplicates agree with the welded skin."""
    distance = np.linalg.norm(binding.offsets, axis=1)
    far = (distance > reach) | (binding.turned & (distance > TURNED_REACH * reach))
    if source_skin is not None:
        far |= ~np.isin(kept[binding.corners], source_skin).all(1)
    return far[binding.unweld]


def character_motion(
    target: Mesh,
    aligned: np.ndarray,
    parts: list[Part],
    target_landmarks: Landmarks,
    source: Mesh,
    source_parts: list[Part],
    source_landmarks: Landmarks,
    frame: CylinderFrame | None = None,
    correspondence=None,
    sides=None,
    face_names: list[str] | None = None,
) -> PartMotion | None:
    """How a character's parts move by their roles (core.part_motion); None where the target is one skin.

    ``aligned``: the target's vertices in the source's frame; ``source_parts``: [] or one skin part for a
    skin-only source; ``frame``: the paper's cylinder, whose hidden skin follows a guide (None with the
    refined correspondence, which matches it); ``correspondence``: (reduced source, kept, resampled
    target), so that skin partnered on the source's other parts moves as hidden skin does; ``sides``:
    the target's and the source's lips (:func:`lips_of`); ``face_names``: the target's, as its skin's
    Retargeter welds by them (:func:`skin_retargeter`), which then takes the skin's binding made here
    (``skin_binding``)."""
    if len(parts) == 1 and len(parts[0].vertices) == target.n_vertices:
        return None
    axes = FaceAxes.of(target_landmarks)
    bite = bite_of(target, parts, axes, target_landmarks)
    source_parts = source_parts if len(source_parts) > 1 else []
    elsewhere = binding = inner_lips = None
    if frame is not None and correspondence is not None:
        skin = role_vertices(parts, "skin")
        source_skin = role_vertices(source_parts, "skin") if source_parts else None
        lips = None if sides is None else (sides[0][skin], sides[1])
        skin_mesh, skin_names = sub_mesh(target, skin, face_names)
        binding = SkinBinding.of(skin_mesh, aligned[skin], correspondence, skin_names, lips)
        reach = UNREACHED * FaceAxes.of(source_landmarks).eye_distance
        elsewhere = unpartnered(binding, correspondence[1], source_skin, reach)
        if sides is not None:  # what the hidden skin's guide keeps apart (core.part_motion.HiddenSkin)
            inner_lips = lip_sides(target, target_landmarks, INNER_LIP_REACH), sides[1]
    partners = None if binding is None else binding.points_on(correspondence[0].vertices)
    return PartMotion(target, aligned, parts, axes, bite, source, source_parts, source_landmarks, frame,
                      elsewhere, target_landmarks, binding, inner_lips, partners)  # fmt: skip


def lips_of(target: Mesh, target_landmarks: Landmarks, source: Mesh, source_landmarks: Landmarks):
    """(per target vertex, per source vertex): the lip each lies on, 1 upper, -1 lower, 0 neither
    (core.parts.lip_sides): what keeps one lip bound to the same lip of the other face."""
    return lip_sides(target, target_landmarks), lip_sides(source, source_landmarks)


def skin_retargeter(
    correspondence,
    aligned,
    target,
    frame,
    motion,
    method="vtc",
    frames=None,
    face_names=None,
    dense=False,
    sides=None,
):
    """The Retargeter onto the target's skin: all of the target, or a character's skin alone (the
    other parts follow it, ``motion.pose``). ``correspondence``: (reduced source, kept, resampled target).

    ``dense``: the correspondence matches every source vertex (stages/refine.py), so the target's
    vertices that the cylinder cannot see bind to it like any other, with no harmonic guess. ``sides``:
    the target's and the source's lips (:func:`lips_of`)."""
    skin_mesh, skin = target, aligned
    if motion is not None:
        skin_mesh, face_names = sub_mesh(target, motion.skin, face_names)
        skin = aligned[motion.skin]
        sides = None if sides is None else (sides[0][motion.skin], sides[1])
    hidden = None
    # VTC's harmonic guess for the skin the cylinder cannot see, unless a character's part motion moves it
    # (core.part_motion.HiddenSkin solves its own extension from the visible skin: one solve per frame less)
    if not dense and (motion is None or motion.hidden_skin is None):
        known = None if motion is None else motion.skin_hidden
        hidden = known if known is not None else hidden_vertices(skin_mesh.with_vertices(skin), frame)
    binding = None if motion is None else motion.skin_binding
    return Retargeter(*correspondence, skin, skin_mesh, hidden, method, frames, face_names, sides, binding)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.retarget", description=__doc__.split("\n")[0])
    parser.add_argument("--source-neutral", required=True, type=Path)
    parser.add_argument("--source-frames", required=True, nargs="+", type=Path)
    parser.add_argument("--reduced-source", required=True, type=Path)
    parser.add_argument("--resampled-target", required=True, type=Path)
    parser.add_argument("--index-map", required=True, type=Path)
    parser.add_argument("--target-neutral", required=True, type=Path)
    parser.add_argument("--alignment", required=True, type=Path, help="the target-onto-source transform")
    parser.add_argument("--frame", required=True, type=Path, help="the cylinder frame (hidden vertices)")
    parser.add_argument("--out-dir", required=True, type=Path)
    parser.add_argument("--topology", choices=["target", "source"], default="target")
    parser.add_argument(
        "--points-out", type=Path, help="also write the frames' points (.npz, for USD export)"
    )
    parser.add_argument(
        "--timing-out",
        type=Path,
        help="also write each frame's solve time in seconds (JSON; file I/O excluded; "
        "frames solved together share their batch's time)",
    )
    parser.add_argument(
        "--method", choices=METHODS, default="vtc", help="VTC or a baseline (paper Sect. VII)"
    )
    parser.add_argument(
        "--correspondence", choices=["paper", "refined"], default="paper",
        help="refined: every source vertex is matched (stages/refine.py), hidden target vertices included",
    )  # fmt: skip
    parser.add_argument("--target-parts", type=Path, help="the target's parts and roles (stages/parts.py)")
    parser.add_argument(
        "--target-landmarks",
        type=Path,
        help="the target's landmarks (with --target-parts; they keep each lip bound to its lip)",
    )
    parser.add_argument("--source-parts", type=Path, help="the source's parts (with --target-parts)")
    parser.add_argument(
        "--source-landmarks", type=Path, help="the source's landmarks (with --target-landmarks)"
    )
    parser.add_argument(
        "--source-jaw", type=Path, help="the capture's jaw.json: its jaw's motion per frame (README)"
    )

    def work(args: argparse.Namespace) -> None:
        source_neutral = read_mesh(args.source_neutral)
        target_neutral, face_names = read_named_mesh(args.target_neutral)
        reduced = read_mesh(args.reduced_source)
        resampled = read_mesh(args.resampled_target)
        to_source = read_alignment(args.alignment)
        template = target_neutral if args.topology == "target" else resampled
        suffix = (
            frame_suffix(args.target_neutral) if args.topology == "target" else args.resampled_target.suffix
        )
        outputs = output_paths(args.source_frames, args.out_dir, suffix)
        frames = read_frames(source_neutral, args.source_frames)
        kept = np.load(args.index_map)
        parts = None  # the target is one skin: VTC moves all of it
        correspondence = (reduced, kept, resampled)
        if args.topology == "target":
            aligned = apply_transform(to_source, target_neutral.vertices)
            frame = CylinderFrame.from_json(json.loads(args.frame.read_text()))
            sides = None
            if args.target_parts and not (args.target_landmarks and args.source_landmarks):
                raise ValueError("--target-parts needs --target-landmarks and --source-landmarks")
            if args.target_landmarks and args.source_landmarks:  # one lip binds to the same lip of the other
                landmarks = (read_landmarks(args.target_landmarks), read_landmarks(args.source_landmarks))
                sides = lips_of(target_neutral, landmarks[0], source_neutral, landmarks[1])
            if args.target_parts:  # eyes, teeth, lashes...: each part by its role
                own = read_parts(args.source_parts, source_neutral.n_vertices) if args.source_parts else []
                target_parts = read_parts(args.target_parts, target_neutral.n_vertices)
                hidden_of = None if args.correspondence == "refined" else frame
                parts = character_motion(target_neutral, aligned, target_parts, landmarks[0], source_neutral,
                                         own, landmarks[1], hidden_of, correspondence, sides,
                                         face_names)  # fmt: skip
            retarget = skin_retargeter(
                correspondence,
                aligned,
                target_neutral,
                frame,
                parts,
                args.method,
                len(frames),
                face_names,
                dense=args.correspondence == "refined",
                sides=sides,
            )
        else:
            retarget = Retargeter(reduced, kept, resampled, method=args.method, frames=len(frames))
        to_target = np.linalg.inv(to_source)
        writer = MeshWriter(template, suffix)
        args.out_dir.mkdir(parents=True, exist_ok=True)
        results, seconds = [], []
        size = frames_per_solve(max(resampled.n_vertices, template.n_vertices))
        jaw = None
        if args.source_jaw and parts is not None:  # the capture gives its jaw: the target's follows it
            jaw = read_jaw(args.source_jaw, [p.stem for p in args.source_frames])
        for first in range(0, len(frames), size):
            batch = frames[first : first + size]
            start = time.perf_counter()
            solved = retarget.frames(batch)
            if parts is not None:
                given = None if jaw is None else jaw[first : first + size]
                solved = parts.pose(np.asarray(solved), np.stack(batch), given)
            moved = [apply_transform(to_target, m) for m in solved]
            # each frame's share of its batch's solve and carry-back, not the file I/O
            seconds += [(time.perf_counter() - start) / len(batch)] * len(batch)
            for vertices, path in zip(moved, outputs[first : first + len(batch)], strict=True):
                writer.write(vertices, path)
            results += moved
        if args.points_out:
            names = np.array([p.stem for p in args.source_frames])
            write_npz_atomically(args.points_out, names=names, points=np.stack(results))
        if args.timing_out:
            timing = {"frames": [p.stem for p in args.source_frames], "seconds": seconds}
            write_json_atomically(args.timing_out, timing)
        print(f"retargeted {len(outputs)} frames to {args.out_dir}", file=sys.stderr)

    return run_stage(
        parser, argv, work, errors=(MeshError, DegenerateMeshError, PartsError, LandmarkError, ValueError)
    )


if __name__ == "__main__":
    exit_now(main())
