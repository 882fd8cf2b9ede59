"""Dense refinement of the correspondence: every source vertex matched on the target surface, no slide.

The paper's chain (cylinder, mesh image, feature-point triangulation) leaves
the resampled target sliding along the surface wherever the feature points
disagree, and cannot see what the cylinder hides (inner lips, lid margins,
under the chin): topology correction then drops those source vertices. This
stage goes further than the paper (``correspondence: refined``):

1. the aligned source is fitted rigidly (a similarity, ICP on closest points)
   onto the aligned target;
2. it is deformed onto the target by non-rigid ICP in the style of Amberg et
   al.'s optimal-step NICP, simplified to a displacement per vertex: each
   round finds every vertex's closest point on the target (kept where the
   normals agree within 60 degrees, and not on the target's border, whose
   closest points would drag the surface along it), then solves the sparse
   SPD system ``min Σ w_i ‖x_i − c_i‖² + α ‖L (x − x₀)‖² + β Σ_l ‖x_l − t_l‖²``
   (L the source's graph Laplacian, the landmark term β fading with α), for
   a falling stiffness α. A stiff start keeps the map one-to-one; the
   landmarks are soft constraints;
3. each deformed vertex's closest point on the target is its partner; a
   vertex beyond the target's border (a part of the face the target lacks)
   keeps its deformed place, which the smoothness extends from the rest.

Every source vertex gets one, so topology correction removes none, and the
target vertices the cylinder cannot see take the motion of the refined map
rather than a harmonic guess. Started from the paper's map instead of the
aligned source, the same rounds keep its slide (measured on ICT's remeshed
self-map: 0.024 cm against 0.026 cm; a closest point has no pull along the
surface), so the paper's map is the comparison, written beside the result.

    python -m stages.refine --source-mesh S.obj --source-landmarks S.json --target-mesh T_aligned.obj \\
        --target-landmarks T_aligned.json --paper-correspondence correspondence.npz \\
        --out correspondence_refined.npz --report refinement.json [--picture slide.png]

The output has the schema of ``correspondence.npz`` (``matched``, every vertex;
``target_points``, in the aligned frame) plus ``paper_slide``: per source
vertex, how far the paper's partner is from the refined one (NaN where the
paper had none).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import write_json_atomically, write_npz_atomically
from stages.core.landmarks import LandmarkError, Landmarks, ray_casting_scene, read_landmarks
from stages.core.mesh_io import Mesh, MeshError, read_mesh
from stages.core.similarity import apply_transform, similarity_transform
from stages.core.vtc import Tents, factorize_spd

STIFFNESS = (30.0, 10.0, 3.0, 1.0, 0.3)  # α per round set, falling (relative to the data weights of 1)
ROUNDS = 2  # closest-point updates per stiffness
ICP_ROUNDS = 10
LANDMARK_WEIGHT = 1.0  # β at the stiffest α, falling with it
NORMAL_AGREEMENT = 0.5  # cosine: a closest point on a surface facing another way is no partner
FAR = 10.0  # mean edge lengths: a closest point farther than this is no partner


@dataclass
class Refinement:
    points: np.ndarray  # (V, 3): every source vertex's partner on the target, aligned frame
    seconds: float
    kept_share: float  # of the closest points used in the last round
    landmark_distance: float  # mean, the refined landmarks' vertices to the target's landmarks


class TargetSurface:
    """The aligned target for closest-point queries (Open3D), and which of its triangles touch its border."""

    def __init__(self, mesh: Mesh):
        from stages.core.open3d_lite import o3d

        self.o3d = o3d
        triangles = mesh.triangles()
        self.scene = ray_casting_scene(mesh)
        edges = np.sort(
            np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1
        )
        unique, counts = np.unique(edges, axis=0, return_counts=True)
        border = np.zeros(mesh.n_vertices, dtype=bool)
        border[unique[counts == 1].ravel()] = True
        self.on_border = border[triangles].any(axis=1)

    def closest(self, points: np.ndarray):
        """(closest points, their triangles' normals, whether the triangle touches the border)."""
        answer = self.scene.compute_closest_points(self.o3d.core.Tensor(points.astype(np.float32)))
        triangle = answer["primitive_ids"].numpy()
        return (
            answer["points"].numpy().astype(np.float64),
            answer["primitive_normals"].numpy().astype(np.float64),
            self.on_border[triangle],
        )


def partners(surface: TargetSurface, tents: Tents, x: np.ndarray, far: float):
    """Closest points of x on the target and their weights (0 where they are no partner)."""
    closest, normals, border = surface.closest(x)
    facing = (tents.vertex_normals(x) * normals).sum(1) >= NORMAL_AGREEMENT
    near = np.linalg.norm(closest - x, axis=1) <= far
    return closest, (facing & near & ~border).astype(np.float64)


def refine_correspondence(
    source: Mesh, source_landmarks: Landmarks, target: Mesh, target_landmarks: Landmarks
) -> Refinement:
    """Every source vertex's partner on the target (both in the aligned frame: the target onto the source)."""
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    start = time.perf_counter()
    n = source.n_vertices
    tents = Tents.of(source)
    surface = TargetSurface(target)
    far = FAR * float(
        np.linalg.norm(source.vertices[tents.tail] - source.vertices[tents.head], axis=1).mean()
    )
    x = source.vertices.copy()
    for _ in range(ICP_ROUNDS):  # a similarity first: the landmarks' alignment is only as good as they are
        closest, weight = partners(surface, tents, x, far)
        used = weight > 0
        x = apply_transform(similarity_transform(x[used], closest[used]), x)
    rest = x.copy()
    laplacian = tents.graph_laplacian()
    smoothness = (laplacian.T @ laplacian).tocsr()
    _, landmark_vertices = cKDTree(source.vertices).query(source_landmarks.points)
    pins = sp.csr_matrix(
        (np.ones(len(landmark_vertices)), (landmark_vertices, landmark_vertices)), shape=(n, n)
    )
    pinned = np.zeros((n, 3))
    np.add.at(pinned, landmark_vertices, target_landmarks.points)
    smooth_rest = smoothness @ rest
    weight = np.ones(n)
    identity = sp.identity(n, format="csr")
    for alpha in STIFFNESS:
        beta = LANDMARK_WEIGHT * alpha / STIFFNESS[0]
        # one factor per stiffness: a vertex without a partner is held where it is (its data term
        # pulls it to itself) rather than left out, so the matrix stays the same through the rounds
        solve = factorize_spd((identity + alpha * smoothness + beta * pins).tocsc(), solves=3 * ROUNDS)
        for _ in range(ROUNDS):
            closest, weight = partners(surface, tents, x, far)
            held = np.where(weight[:, None] > 0, closest, x)
            x = solve(held + alpha * smooth_rest + beta * pinned)
    # a vertex with a partner takes it; one beyond the target's border (or facing away) keeps its
    # smooth deformed place: projected, a region the target lacks would fold onto the border
    closest, weight = partners(surface, tents, x, far)
    points = np.where(weight[:, None] > 0, closest, x)
    landmark_distance = float(
        np.linalg.norm(points[landmark_vertices] - target_landmarks.points, axis=1).mean()
    )
    return Refinement(points, time.perf_counter() - start, float(weight.mean()), landmark_distance)


def slide_picture(path: Path, source: Mesh, slide: np.ndarray) -> None:
    """The source from the front, coloured by how far the paper's partner is from the refined one."""
    import cv2

    from stages.core.render import render_front, view_axes

    finite = np.nan_to_num(slide, nan=0.0)
    scale = max(float(np.percentile(finite, 99)), 1e-12)
    level = np.clip(finite / scale, 0, 1)
    colours = np.stack([level, 1 - np.abs(2 * level - 1), 1 - level], axis=1)  # blue (none) .. red (most)
    colours[np.isnan(slide)] = (0.6, 0.6, 0.6)  # no partner in the paper's map
    image, _ = render_front(source, *view_axes((0, 0, 1), (0, 1, 0)), 768, colours=colours)
    bgr = cv2.cvtColor(np.asarray(image, dtype=np.uint8)[..., :3], cv2.COLOR_RGB2BGR)
    text = f"paper vs refined partner: red = {scale:.3g} or more, grey = none in the paper's map"
    cv2.putText(bgr, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), bgr):
        raise OSError(f"{path}: cannot write the picture")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.refine", description=__doc__.split("\n")[0])
    parser.add_argument("--source-mesh", required=True, type=Path)
    parser.add_argument("--source-landmarks", required=True, type=Path)
    parser.add_argument("--target-mesh", required=True, type=Path, help="the target aligned onto the source")
    parser.add_argument("--target-landmarks", required=True, type=Path, help="its landmarks, aligned")
    parser.add_argument("--paper-correspondence", type=Path, help="the paper's correspondence.npz, compared")
    parser.add_argument("--out", required=True, type=Path, help="correspondence_refined.npz")
    parser.add_argument("--report", type=Path, help="figures of the refinement (JSON)")
    parser.add_argument("--picture", type=Path, help="the slide between the paper's map and this one (PNG)")

    def work(args: argparse.Namespace) -> None:
        source = read_mesh(args.source_mesh)
        refined = refine_correspondence(
            source, read_landmarks(args.source_landmarks), read_mesh(args.target_mesh),
            read_landmarks(args.target_landmarks),
        )  # fmt: skip
        slide = np.full(source.n_vertices, np.nan)
        if args.paper_correspondence:
            with np.load(args.paper_correspondence) as paper:
                matched = paper["matched"]
                slide[matched] = np.linalg.norm(
                    paper["target_points"][matched] - refined.points[matched], axis=1
                )
        write_npz_atomically(
            args.out,
            matched=np.ones(source.n_vertices, dtype=bool),
            target_points=refined.points,
            paper_slide=slide,
        )
        report = {
            "vertices": source.n_vertices,
            "matched": source.n_vertices,
            "seconds": round(refined.seconds, 3),
            "closest_points_used": round(refined.kept_share, 4),
            "landmark_distance_mean": refined.landmark_distance,
            "paper_matched": int(np.isfinite(slide).sum()) if args.paper_correspondence else None,
            "paper_slide_mean": float(np.nanmean(slide)) if np.isfinite(slide).any() else None,
            "paper_slide_p95": float(np.nanpercentile(slide, 95)) if np.isfinite(slide).any() else None,
        }
        if args.report:
            write_json_atomically(args.report, report)
        if args.picture:
            slide_picture(args.picture, source, slide)
        print(f"refined: every one of {source.n_vertices} source vertices matched in {refined.seconds:.2f} s",
              file=sys.stderr)  # fmt: skip

    return run_stage(parser, argv, work, errors=(MeshError, LandmarkError, ValueError))


if __name__ == "__main__":
    exit_now(main())
