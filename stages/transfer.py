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

from stages.align import apply_transform, similarity_transform
from stages.mesh_io import Mesh, MeshError, MeshWriter, obj_face_lines, obj_vertices, read_mesh
from stages.vtc import DegenerateMeshError, SourceNeutral, VTCSolver, check_finite, frames_per_solve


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


def check_frame_topology(source_neutral: Mesh, frame: Mesh, path: Path) -> None:
    """A frame must be the neutral's mesh with moved vertices."""
    if not frame.same_topology(source_neutral):
        why = ""
        if Path(path).suffix.lower() == ".stl":
            # STL keeps no vertex list: readers rebuild one by merging equal corners
            why = (
                "; STL stores each triangle's corners apart and they are merged where they are equal, "
                "so a frame in which two vertices meet (closed lips, a blink) loses one: export the "
                "capture as OBJ, PLY or OFF, which keep every vertex"
            )
        raise MeshError(
            f"{path}: frame does not have the source neutral's topology "
            f"({frame.n_vertices} vertices, {frame.n_faces} faces; neutral has "
            f"{source_neutral.n_vertices} and {source_neutral.n_faces}); frames must be the "
            f"neutral mesh with moved vertices{why}"
        )


def read_frames(source_neutral: Mesh, paths: list[Path]) -> list[np.ndarray]:
    """Read every frame and check it has the neutral's topology, before any heavy work.

    A frame is read in full (pymeshlab, and its polygons) and checked against
    the neutral. OBJ frames whose face lines then repeat that frame's byte for
    byte share its topology, so only their vertex lines are parsed: 28-34 ms
    instead of 83-86 ms a frame on ICT's 9.4k-vertex face region (the same
    numbers: the parse is checked against pymeshlab on the frame read in full).
    """
    frames = []
    checked_faces = None  # the face lines of an OBJ frame read in full and checked
    for path in paths:
        vertices = None
        if checked_faces is not None and path.suffix.lower() == ".obj":
            data = path.read_bytes()
            if obj_face_lines(data) == checked_faces:
                vertices = obj_vertices(data)
            if vertices is not None and len(vertices) != source_neutral.n_vertices:
                vertices = None
        if vertices is None:
            frame = read_mesh(path)
            check_frame_topology(source_neutral, frame, path)
            vertices = frame.vertices
            if path.suffix.lower() == ".obj":
                data = path.read_bytes()
                quick = obj_vertices(data)
                same = quick is not None and np.array_equal(quick, vertices)
                checked_faces = obj_face_lines(data) if same else None
        check_finite(vertices, str(path))
        frames.append(vertices)
    return frames


def output_paths(frame_paths: list[Path], out_dir: Path, suffix: str) -> list[Path]:
    names = [p.stem for p in frame_paths]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise MeshError(
            f"several frames share the name {duplicates[0]!r}; outputs would overwrite each other"
        )
    return [out_dir / f"{name}{suffix}" for name in names]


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
    args = parser.parse_args(argv)
    try:
        source_neutral = read_mesh(args.source_neutral)
        target_neutral = read_mesh(args.target_neutral)
        check_finite(source_neutral.vertices, str(args.source_neutral))
        check_finite(target_neutral.vertices, str(args.target_neutral))
        outputs = output_paths(args.source_frames, args.out_dir, args.target_neutral.suffix)
        frames = read_frames(source_neutral, args.source_frames)
        args.out_dir.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        results = transfer(source_neutral, frames, target_neutral, align=not args.no_align)
        try:
            writer = MeshWriter(target_neutral, args.target_neutral.suffix)
        except MeshError as error:
            raise MeshError(f"{args.target_neutral}: results cannot be written like it: {error}") from None
        for vertices, path in zip(results, outputs, strict=True):
            writer.write(vertices, path)
    except DegenerateMeshError as error:
        print(
            f"error: {error} [source neutral: {args.source_neutral}, target neutral: {args.target_neutral}]",
            file=sys.stderr,
        )
        return 2
    except (MeshError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    print(f"transferred {len(outputs)} frames to {args.out_dir} in {elapsed:.2f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
