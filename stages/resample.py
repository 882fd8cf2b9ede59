"""Resampling (paper Sect. V-A.3): the target surface sampled at every source vertex.

The parameterization mesh is the Delaunay triangulation of the source's
feature points in unrolled cylindrical coordinates (s = u * radius, v), plus
the four corners A, B, C, D of the source's (s, v) bounding box (the paper's
Fig. 6). Every source vertex gets the triangle it lies in and its barycentric
coordinates there (Eq. 8); the same barycentrics over the *target's* feature
points give where to sample the target. The corners stay where they are for
the target (it is aligned onto the source): with each mesh's own bounding
box, a few vertices near the seam (behind an ear) move a corner by
centimetres and skew every outer triangle (measured: 0.23 cm mean shift of
the sample locations in an ICT self-mapping; with shared corners, none).
Source vertices hidden behind other source surface in the cylindrical view
(inner lips, under the chin) have no partner through the cylinder and are
unmatched. Two samplers:

- ``mesh_image`` (the paper's): bilinear lookup of xyz in the mesh image; a
  sample whose four pixels are not all covered is unmatched;
- ``exact``: a ray down the r axis onto the target's unrolled mesh (Open3D
  ``RaycastingScene``), xyz from the hit triangle's barycentrics.

    python -m stages.resample --source-mesh S.obj --source-landmarks S.json \\
        --target-mesh T_aligned.obj --target-landmarks T_aligned.json --frame frame.json \\
        --mesh-image T.exr --target-cylindrical T_cyl.obj --sampler mesh_image \\
        --out correspondence.npz

``correspondence.npz`` holds ``matched`` (per source vertex), ``target_points``
(the resampled target, aligned frame; NaN where unmatched) and, when both
samplers ran, ``exact_points`` and the mesh image's error against them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.cylinder import CylinderFrame, hidden_vertices, unrolled
from stages.core.files import write_json_atomically, write_npz_atomically
from stages.core.landmarks import (
    LandmarkError,
    Landmarks,
    ray_casting_scene,
    read_landmarks,
    shared_feature_points,
)
from stages.core.mesh_image_file import ImageExtent, read_exr
from stages.core.mesh_io import Mesh, MeshError, read_mesh


def bounding_corners(sv: np.ndarray) -> np.ndarray:
    """The corners A, B, C, D of the (s, v) bounding box, slightly enlarged so every point is inside."""
    low, high = sv.min(0), sv.max(0)
    pad = 1e-3 * (high - low) + 1e-9
    low, high = low - pad, high + pad
    return np.array([[low[0], low[1]], [high[0], low[1]], [high[0], high[1]], [low[0], high[1]]])


def sample_locations(
    source_sv: np.ndarray,
    source_features_sv: np.ndarray,
    target_features_sv: np.ndarray,
) -> np.ndarray:
    """Where each source vertex samples the target, (V, 2) in the target's (s, v) (Eq. 8)."""
    corners = bounding_corners(source_sv)
    nodes_source = np.concatenate([source_features_sv, corners])
    nodes_target = np.concatenate([target_features_sv, corners])
    from scipy.spatial import Delaunay

    triangulation = Delaunay(nodes_source)
    simplex = triangulation.find_simplex(source_sv)
    if (simplex < 0).any():
        raise ValueError("a source vertex lies outside the parameterization mesh")
    affine = triangulation.transform[simplex]
    partial = np.einsum("nij,nj->ni", affine[:, :2], source_sv - affine[:, 2])
    barycentric = np.concatenate([partial, 1 - partial.sum(1, keepdims=True)], axis=1)
    corners = triangulation.simplices[simplex]
    return np.einsum("nk,nkd->nd", barycentric, nodes_target[corners])


def sample_mesh_image(
    xyz: np.ndarray, covered: np.ndarray, extent: ImageExtent, sv: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear xyz at (s, v); matched where all four pixels are covered."""
    col, row = extent.to_pixel(sv[:, 0], sv[:, 1])
    c0, r0 = np.floor(col).astype(np.int64), np.floor(row).astype(np.int64)
    inside = (c0 >= 0) & (r0 >= 0) & (c0 + 1 < extent.width) & (r0 + 1 < extent.height)
    c0, r0 = np.clip(c0, 0, extent.width - 2), np.clip(r0, 0, extent.height - 2)
    fc, fr = (col - c0)[:, None], (row - r0)[:, None]
    corners = [(r0, c0, (1 - fr) * (1 - fc)), (r0, c0 + 1, (1 - fr) * fc), (r0 + 1, c0, fr * (1 - fc)),
               (r0 + 1, c0 + 1, fr * fc)]  # fmt: skip
    points = sum(weight * xyz[r, c].astype(np.float64) for r, c, weight in corners)
    matched = inside & np.logical_and.reduce([covered[r, c] for r, c, _ in corners])
    points[~matched] = np.nan
    return points, matched


def sample_exact(target_unrolled: Mesh, target_points: np.ndarray, sv: np.ndarray):
    """xyz where a ray down the r axis at (s, v) meets the target's unrolled mesh."""
    from stages.core.open3d_lite import o3d

    scene = ray_casting_scene(target_unrolled)
    triangles = target_unrolled.triangles()
    top = float(target_unrolled.vertices[:, 2].max()) + 1.0
    rays = np.zeros((len(sv), 6), dtype=np.float32)
    rays[:, :2], rays[:, 2], rays[:, 5] = sv, top, -1.0
    answer = scene.cast_rays(o3d.core.Tensor(rays))
    matched = np.isfinite(answer["t_hit"].numpy())
    triangle = answer["primitive_ids"].numpy().astype(np.int64)[matched]
    uv = answer["primitive_uvs"].numpy().astype(np.float64)[matched]
    weights = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
    points = np.full((len(sv), 3), np.nan)
    points[matched] = np.einsum("nk,nkd->nd", weights, target_points[triangles[triangle]])
    return points, matched


def sampling_plan(
    source: Mesh, source_landmarks: Landmarks, target_landmarks: Landmarks, frame: CylinderFrame
) -> tuple[np.ndarray, np.ndarray]:
    """Where each source vertex samples the target, (V, 2) in the target's (s, v), and the source
    vertices hidden in the cylinder's view (unmatched, whatever the sampler): the same for every
    sampler, so the stage that runs two computes them once."""
    on_source, on_target = shared_feature_points(source_landmarks, target_landmarks)
    locations = sample_locations(
        unrolled(frame, source.vertices), unrolled(frame, on_source), unrolled(frame, on_target)
    )
    return locations, hidden_vertices(source, frame)


def sampled(sampler, locations: np.ndarray, hidden: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A sampler's (points (V, 3), matched (V,)) at the plan's locations, hidden vertices unmatched."""
    points, matched = sampler(locations)
    points[hidden] = np.nan
    return points, matched & ~hidden


def resample(
    source: Mesh,
    source_landmarks: Landmarks,
    target: Mesh,
    target_landmarks: Landmarks,
    frame: CylinderFrame,
    sampler,
) -> tuple[np.ndarray, np.ndarray]:
    """The target sampled at each source vertex: (points (V, 3), matched (V,)).

    ``target`` and its landmarks are aligned onto the source; ``sampler``
    maps (V, 2) target (s, v) locations to (points, matched).
    """
    return sampled(sampler, *sampling_plan(source, source_landmarks, target_landmarks, frame))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.resample", description=__doc__.split("\n")[0])
    parser.add_argument("--source-mesh", required=True, type=Path)
    parser.add_argument("--source-landmarks", required=True, type=Path)
    parser.add_argument("--target-mesh", required=True, type=Path, help="the target aligned onto the source")
    parser.add_argument("--target-landmarks", required=True, type=Path, help="aligned like the target")
    parser.add_argument("--frame", required=True, type=Path)
    parser.add_argument("--mesh-image", required=True, type=Path)
    parser.add_argument("--target-cylindrical", required=True, type=Path)
    parser.add_argument("--sampler", choices=["mesh_image", "exact"], default="mesh_image")
    parser.add_argument("--out", required=True, type=Path)

    def work(args: argparse.Namespace) -> None:
        source = read_mesh(args.source_mesh)
        target = read_mesh(args.target_mesh)
        target_unrolled = read_mesh(args.target_cylindrical)
        source_landmarks = read_landmarks(args.source_landmarks)
        target_landmarks = read_landmarks(args.target_landmarks)
        frame = CylinderFrame.from_json(json.loads(args.frame.read_text()))
        xyz, covered, extent = read_exr(args.mesh_image)

        def image_sampler(sv):
            return sample_mesh_image(xyz, covered, extent, sv)

        def exact_sampler(sv):
            return sample_exact(target_unrolled, target.vertices, sv)

        plan = sampling_plan(source, source_landmarks, target_landmarks, frame)
        image_points, image_matched = sampled(image_sampler, *plan)
        exact_points, exact_matched = sampled(exact_sampler, *plan)
        both = image_matched & exact_matched
        error = np.linalg.norm(image_points[both] - exact_points[both], axis=1)
        chosen = (
            (image_points, image_matched) if args.sampler == "mesh_image" else (exact_points, exact_matched)
        )
        report = {
            "sampler": args.sampler,
            "source_vertices": int(len(source.vertices)),
            "matched": int(chosen[1].sum()),
            "mesh_image_vs_exact": {
                "mean": float(error.mean()) if len(error) else None,
                "p95": float(np.percentile(error, 95)) if len(error) else None,
                "max": float(error.max()) if len(error) else None,
                "matched_only_by_one": int((image_matched ^ exact_matched).sum()),
            },
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_npz_atomically(args.out, matched=chosen[1], target_points=chosen[0], exact_points=exact_points)
        write_json_atomically(args.out.with_suffix(".json"), report)
        print(
            f"resampled: {report['matched']} of {report['source_vertices']} source vertices matched",
            file=sys.stderr,
        )

    return run_stage(parser, argv, work, errors=(MeshError, LandmarkError))


if __name__ == "__main__":
    exit_now(main())
