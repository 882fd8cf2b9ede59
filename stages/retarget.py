"""Transfer across topologies: VTC on the resampled target, then back onto the target's own mesh.

After topology correction the reduced source and the resampled target share
one topology, so the VTC solver of :mod:`stages.vtc` applies unchanged: the
resampled target's system is factored once, each frame is one solve. The
result is then carried onto the **target's own mesh** (its vertex order,
faces and UVs): every target vertex is bound, in the neutral, to its closest
point on the resampled target surface (triangle and barycentric weights, plus
the small offset between the two), and follows that point. The source
(reduced) topology stays available as an option.

Everything happens in the source's frame (the target aligned onto it); the
results go back to the target's own frame through the inverse alignment.

    python -m stages.retarget --source-neutral S.obj --source-frames F1.obj [...] \\
        --reduced-source S_reduced.obj --resampled-target T_resampled.obj --index-map kept.npy \\
        --target-neutral T.obj --alignment alignment.json --out-dir DIR [--topology target|source]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stages.align import apply_transform
from stages.landmarks3d import closest_points
from stages.mesh_io import Mesh, MeshError, MeshWriter, read_mesh
from stages.transfer import output_paths, read_frames
from stages.vtc import DegenerateMeshError, SourceNeutral, VTCSolver


class Retargeter:
    """Factored once per (capture, target); :meth:`frame` maps one source frame."""

    def __init__(
        self,
        reduced_source: Mesh,
        kept: np.ndarray,
        resampled_target: Mesh,
        aligned_target: np.ndarray | None = None,
    ):
        if not reduced_source.same_topology(resampled_target):
            raise MeshError("the reduced source and the resampled target do not share one topology")
        self.kept = kept
        self.solver = VTCSolver(resampled_target)
        self.source = SourceNeutral(self.solver.tents, reduced_source.vertices)
        self.binding = None
        if aligned_target is not None:
            snapped, corners, weights = closest_points(resampled_target, aligned_target)
            self.binding = (corners, weights, aligned_target - snapped)

    def frame(self, source_frame: np.ndarray) -> np.ndarray:
        """Deformed resampled target (reduced source topology), or the target's own vertices."""
        deformed = source_frame[self.kept]
        result = self.solver.solve(self.source.transforms(deformed), self.source.part_displacement(deformed))
        if self.binding is None:
            return result
        corners, weights, offsets = self.binding
        return np.einsum("nk,nkd->nd", weights, result[corners]) + offsets


def read_alignment(path: Path) -> np.ndarray:
    return np.asarray(json.loads(path.read_text())["matrix"], dtype=np.float64)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.retarget", description=__doc__.split("\n")[0])
    parser.add_argument("--source-neutral", required=True, type=Path)
    parser.add_argument("--source-frames", required=True, nargs="+", type=Path)
    parser.add_argument("--reduced-source", required=True, type=Path)
    parser.add_argument("--resampled-target", required=True, type=Path)
    parser.add_argument("--index-map", required=True, type=Path)
    parser.add_argument("--target-neutral", required=True, type=Path)
    parser.add_argument("--alignment", required=True, type=Path, help="the target-onto-source transform")
    parser.add_argument("--out-dir", required=True, type=Path)
    parser.add_argument("--topology", choices=["target", "source"], default="target")
    parser.add_argument(
        "--points-out", type=Path, help="also write the frames' points (.npz, for USD export)"
    )
    args = parser.parse_args(argv)
    try:
        source_neutral = read_mesh(args.source_neutral)
        target_neutral = read_mesh(args.target_neutral)
        reduced = read_mesh(args.reduced_source)
        resampled = read_mesh(args.resampled_target)
        to_source = read_alignment(args.alignment)
        template = target_neutral if args.topology == "target" else resampled
        suffix = args.target_neutral.suffix if args.topology == "target" else args.resampled_target.suffix
        outputs = output_paths(args.source_frames, args.out_dir, suffix)
        frames = read_frames(source_neutral, args.source_frames)
        aligned_target = (
            apply_transform(to_source, target_neutral.vertices) if args.topology == "target" else None
        )
        retarget = Retargeter(reduced, np.load(args.index_map), resampled, aligned_target)
        to_target = np.linalg.inv(to_source)
        writer = MeshWriter(template, suffix)
        args.out_dir.mkdir(parents=True, exist_ok=True)
        results = []
        for frame, path in zip(frames, outputs, strict=True):
            results.append(apply_transform(to_target, retarget.frame(frame)))
            writer.write(results[-1], path)
        if args.points_out:
            tmp = args.points_out.with_name(f".{args.points_out.stem}.tmp.npz")
            np.savez(tmp, names=np.array([p.stem for p in args.source_frames]), points=np.stack(results))
            tmp.replace(args.points_out)
    except (MeshError, DegenerateMeshError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"retargeted {len(outputs)} frames to {args.out_dir}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
