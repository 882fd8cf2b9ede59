"""Same-topology expression transfer: a source's frames onto a target sharing its mesh.

    python -m stages.transfer --source-neutral S --source-frames F1 [F2 ...] \\
        --target-neutral T --out-dir DIR

writes ``DIR/<frame stem><T's extension>`` for every frame: the target making
the frame's expression, in T's topology, vertex order, UVs and format.

The source pair is first aligned onto the target by the least-squares
similarity over all vertices (they correspond one to one), so the result does
not depend on where the source was captured; then the VTC system of the target
is factored once and every frame is one back-substitution.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterable, Iterator
from itertools import islice
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.frames import output_paths, read_frames
from stages.core.mesh_io import Mesh, MeshError, MeshWriter, read_mesh
from stages.core.similarity import apply_transform, similarity_transform
from stages.core.vtc import DegenerateMeshError, SourceNeutral, VTCSolver, check_finite, frames_per_solve


def transfer(
    source_neutral: Mesh,
    source_frames: Iterable[np.ndarray],
    target_neutral: Mesh,
    align: bool = True,
) -> Iterator[np.ndarray]:
    """Yield the target's vertices for each source frame's vertices (pure; one factorization).

    Frames with a length (a list, an array) tell the solver how many solves
    its factor serves (it picks the sparse solver by that); an iterator
    counts as many. Frames are solved in batches (``frames_per_solve``), each
    one back-substitution.
    """
    if not source_neutral.same_topology(target_neutral):
        raise MeshError(
            "source and target neutral do not share one topology "
            f"({source_neutral.n_vertices} vs {target_neutral.n_vertices} vertices, "
            f"{source_neutral.n_faces} vs {target_neutral.n_faces} faces)"
        )
    to_target = similarity_transform(source_neutral.vertices, target_neutral.vertices) if align else np.eye(4)
    solves = len(source_frames) if hasattr(source_frames, "__len__") else None
    solver = VTCSolver(target_neutral, solves=solves)
    source = SourceNeutral(solver.tents, apply_transform(to_target, source_neutral.vertices))
    frames, size = iter(source_frames), frames_per_solve(target_neutral.n_vertices)
    while batch := [apply_transform(to_target, f) for f in islice(frames, size)]:
        yield from solver.solve(*source.frames(batch))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.transfer", description=__doc__.split("\n")[0])
    parser.add_argument("--source-neutral", required=True, type=Path)
    parser.add_argument("--source-frames", required=True, nargs="+", type=Path)
    parser.add_argument("--target-neutral", required=True, type=Path)
    parser.add_argument("--out-dir", required=True, type=Path)
    parser.add_argument(
        "--no-align",
        action="store_true",
        help="use the source as given (already in the target's frame) instead of aligning it",
    )

    def work(args: argparse.Namespace) -> None:
        source_neutral = read_mesh(args.source_neutral)
        target_neutral = read_mesh(args.target_neutral)
        check_finite(source_neutral.vertices, str(args.source_neutral))
        check_finite(target_neutral.vertices, str(args.target_neutral))
        outputs = output_paths(args.source_frames, args.out_dir, args.target_neutral.suffix)
        frames = read_frames(source_neutral, args.source_frames)
        start = time.perf_counter()
        try:
            writer = MeshWriter(target_neutral, args.target_neutral.suffix)
        except MeshError as error:
            raise MeshError(f"{args.target_neutral}: results cannot be written like it: {error}") from None
        try:
            results = transfer(source_neutral, frames, target_neutral, align=not args.no_align)
            for vertices, path in zip(results, outputs, strict=True):
                writer.write(vertices, path)
        except DegenerateMeshError as error:
            where = f"source neutral: {args.source_neutral}, target neutral: {args.target_neutral}"
            raise DegenerateMeshError(f"{error} [{where}]") from None
        elapsed = time.perf_counter() - start
        print(f"transferred {len(outputs)} frames to {args.out_dir} in {elapsed:.2f} s", file=sys.stderr)

    return run_stage(parser, argv, work, errors=(MeshError, DegenerateMeshError, ValueError))


if __name__ == "__main__":
    exit_now(main())
