"""Similarity alignment from corresponding points (rotation, uniform scale, translation).

The least-squares similarity by SVD of the points' cross-covariance (Challis
1995, the paper's [32]; in the closed form of Umeyama 1991, which also rules
out reflections). Points: (N, 3) arrays in correspondence, N >= 3, not all on
one line; the 2D stage aligns (N, 2) pixel positions with the same functions.
"""

from __future__ import annotations

import numpy as np

from stages.core.cli import run_stage
from stages.core.files import write_json_atomically
from stages.core.similarity import AlignmentError, apply_transform, similarity_transform


def main(argv: list[str] | None = None) -> int:
    """``python -m stages.align``: align a target onto the source by their feature points."""
    import argparse
    from pathlib import Path

    from stages.core.landmarks import LandmarkError, read_landmarks, shared_feature_points, write_landmarks
    from stages.core.mesh_io import MeshError, read_mesh, write_mesh

    parser = argparse.ArgumentParser(prog="python -m stages.align", description=__doc__.split("\n")[0])
    parser.add_argument("--source-landmarks", required=True, type=Path)
    parser.add_argument("--target-mesh", required=True, type=Path)
    parser.add_argument("--target-landmarks", required=True, type=Path)
    parser.add_argument("--out-transform", required=True, type=Path, help="4 x 4 target-onto-source, JSON")
    parser.add_argument("--out-mesh", required=True, type=Path, help="the target aligned onto the source")
    parser.add_argument("--out-landmarks", required=True, type=Path, help="the target's landmarks, aligned")

    def work(args: argparse.Namespace) -> None:
        source = read_landmarks(args.source_landmarks)
        target = read_landmarks(args.target_landmarks)
        fixed, moving = shared_feature_points(source, target)
        matrix = similarity_transform(moving, fixed)
        mesh = read_mesh(args.target_mesh)
        residual = np.linalg.norm(apply_transform(matrix, moving) - fixed, axis=1)
        for path in (args.out_transform, args.out_mesh, args.out_landmarks):
            path.parent.mkdir(parents=True, exist_ok=True)
        report = {
            "matrix": matrix.tolist(),
            "scale": float(np.cbrt(np.linalg.det(matrix[:3, :3]))),
            "feature_points": len(moving),
            "rms_residual": float(np.sqrt((residual**2).mean())),
        }
        write_json_atomically(args.out_transform, report)
        write_mesh(mesh.with_vertices(apply_transform(matrix, mesh.vertices)), args.out_mesh)
        write_landmarks(target.mapped(lambda p: apply_transform(matrix, p)), args.out_landmarks)

    return run_stage(parser, argv, work, errors=(LandmarkError, MeshError, AlignmentError))


if __name__ == "__main__":
    raise SystemExit(main())
