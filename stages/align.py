"""Similarity alignment from corresponding points (rotation, uniform scale, translation).

The least-squares similarity by SVD of the points' cross-covariance (Challis
1995, the paper's [32]; in the closed form of Umeyama 1991, which also rules
out reflections). Points: (N, 3) arrays in correspondence, N >= 3, not all on
one line; the 2D stage aligns (N, 2) pixel positions with the same functions.
"""

from __future__ import annotations

import numpy as np


class AlignmentError(ValueError):
    """The points cannot define a similarity transform."""


def similarity_transform(moving: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """The matrix T = [sR | t] minimising sum ||s R moving_i + t - fixed_i||^2.

    4 x 4 for 3D points, 3 x 3 for 2D ones.
    """
    moving = np.asarray(moving, dtype=np.float64)
    fixed = np.asarray(fixed, dtype=np.float64)
    if moving.shape != fixed.shape or moving.ndim != 2 or moving.shape[1] not in (2, 3):
        raise AlignmentError(
            f"need two (N, 3) or (N, 2) point sets of one shape, got {moving.shape} and {fixed.shape}"
        )
    dimension = moving.shape[1]
    if len(moving) < dimension:
        raise AlignmentError(f"need at least {dimension} corresponding points, got {len(moving)}")
    if not (np.isfinite(moving).all() and np.isfinite(fixed).all()):
        raise AlignmentError("corresponding points contain NaN or infinite values")
    mu_m, mu_f = moving.mean(0), fixed.mean(0)
    a, b = moving - mu_m, fixed - mu_f
    u, sigma, vt = np.linalg.svd(b.T @ a / len(a))
    if sigma[1] <= 1e-12 * max(sigma[0], 1e-300):
        raise AlignmentError("the corresponding points are (nearly) collinear; rotation is undefined")
    reflect = np.diag([1.0] * (dimension - 1) + [np.sign(np.linalg.det(u @ vt)) or 1.0])
    rotation = u @ reflect @ vt
    scale = np.trace(np.diag(sigma) @ reflect) / (a**2).sum(1).mean()
    matrix = np.eye(dimension + 1)
    matrix[:dimension, :dimension] = scale * rotation
    matrix[:dimension, dimension] = mu_f - scale * rotation @ mu_m
    return matrix


def apply_transform(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) mapped by a 4 x 4 affine matrix, or (N, 2) by a 3 x 3 one."""
    d = len(matrix) - 1
    return points @ matrix[:d, :d].T + matrix[:d, d]


def main(argv: list[str] | None = None) -> int:
    """``python -m stages.align``: align a target onto the source by their feature points."""
    import argparse
    import json
    import sys
    from pathlib import Path

    from stages.landmarks3d import LandmarkError, read_landmarks, shared_extras, write_landmarks
    from stages.mesh_io import MeshError, read_mesh, write_mesh

    parser = argparse.ArgumentParser(prog="python -m stages.align", description=__doc__.split("\n")[0])
    parser.add_argument("--source-landmarks", required=True, type=Path)
    parser.add_argument("--target-mesh", required=True, type=Path)
    parser.add_argument("--target-landmarks", required=True, type=Path)
    parser.add_argument("--out-transform", required=True, type=Path, help="4 x 4 target-onto-source, JSON")
    parser.add_argument("--out-mesh", required=True, type=Path, help="the target aligned onto the source")
    parser.add_argument("--out-landmarks", required=True, type=Path, help="the target's landmarks, aligned")
    args = parser.parse_args(argv)
    try:
        source = read_landmarks(args.source_landmarks)
        target = read_landmarks(args.target_landmarks)
        names = shared_extras(source, target)
        moving, fixed = target.feature_points(names), source.feature_points(names)
        matrix = similarity_transform(moving, fixed)
        mesh = read_mesh(args.target_mesh)
    except (LandmarkError, MeshError, AlignmentError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    residual = np.linalg.norm(apply_transform(matrix, moving) - fixed, axis=1)
    for path in (args.out_transform, args.out_mesh, args.out_landmarks):
        path.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "matrix": matrix.tolist(),
        "scale": float(np.cbrt(np.linalg.det(matrix[:3, :3]))),
        "feature_points": len(moving),
        "rms_residual": float(np.sqrt((residual**2).mean())),
    }
    args.out_transform.write_text(json.dumps(report, indent=1) + "\n")
    write_mesh(mesh.with_vertices(apply_transform(matrix, mesh.vertices)), args.out_mesh)
    write_landmarks(target.mapped(lambda p: apply_transform(matrix, p)), args.out_landmarks)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
