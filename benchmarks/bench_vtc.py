"""VTC solver speed on ICT FaceKit: factor once, then one back-substitution per frame.

    python benchmarks/bench_vtc.py [--ict ../shared/data/ict-facekit] [--frames 100] [--out FILE]

Prints, for the face region (~9.4k vertices, 9.2k quads) and its triangulated
twin (18k triangles) and for the full head (~26.7k vertices): the factorization
time, the per-frame compute (source transforms + solve, in batches of
``frames_per_solve`` frames as the stages solve them), the same frame done
naively (the system rebuilt and refactored every frame, as public
deformation-transfer code does), their ratio measured in this run, and the
per-frame cost of the `stages.transfer` command line over many frames (reading
and writing OBJ files included). Then the two sparse solvers of
`stages.core.vtc.factorize_spd` on each mesh: factor and per-frame solve times, and
the frame count up to which feral's factor-and-solve beats cholespy's.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.core.mesh_io import Mesh, write_mesh  # noqa: E402
from stages.core.vtc import SourceNeutral, VTCSolver, frames_per_solve  # noqa: E402
from stages.datasets.ict_facekit import ICTFaceKit  # noqa: E402


def expression_frames(kit: ICTFaceKit, n: int, n_vertices: int) -> list[np.ndarray]:
    """n frames whose expression weights move smoothly through a few expressions."""
    names = ["jawOpen", "mouthSmile_L", "mouthSmile_R", "eyeBlink_L", "browInnerUp_L"]
    frames = []
    for i in range(n):
        phase = 2 * np.pi * i / n
        weights = {name: 0.5 + 0.5 * np.sin(phase * (k + 1)) for k, name in enumerate(names)}
        frames.append(kit.vertices(expression=weights)[:n_vertices])
    return frames


def best_of(repeats: int, function) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def bench_mesh(label: str, neutral: Mesh, frames: list[np.ndarray], naive_frames: int) -> list:
    factor = best_of(3, lambda: VTCSolver(neutral))
    solver = VTCSolver(neutral)
    source = SourceNeutral(solver.tents, neutral.vertices)

    size = frames_per_solve(neutral.n_vertices)
    start = time.perf_counter()
    for first in range(0, len(frames), size):  # batched, as stages.transfer solves them
        solver.solve(*source.frames(frames[first : first + size]))
    per_frame = (time.perf_counter() - start) / len(frames)

    def naive(frame):
        fresh = VTCSolver(neutral)
        fresh_source = SourceNeutral(fresh.tents, neutral.vertices)
        return fresh.solve(fresh_source.transforms(frame), fresh_source.part_displacement(frame))

    start = time.perf_counter()
    for frame in frames[:naive_frames]:
        naive(frame)
    naive_per_frame = (time.perf_counter() - start) / naive_frames
    print(
        f"{label:<34} {neutral.n_vertices:>7} {factor * 1e3:>10.0f} {per_frame * 1e3:>10.1f} "
        f"{naive_per_frame * 1e3:>10.0f} {naive_per_frame / per_frame:>8.0f}x"
    )
    return [label, neutral.n_vertices, round(factor * 1e3), round(per_frame * 1e3, 1),
            round(naive_per_frame * 1e3), round(naive_per_frame / per_frame)]  # fmt: skip


def bench_solvers(label: str, neutral: Mesh, frames: list[np.ndarray]) -> list:
    """cholespy (a factor for many frames) against feral (for a few), on one mesh, interleaved."""
    figures = {}
    for solves, name in ((None, "cholespy"), (1, "feral")):
        factor = best_of(3, lambda solves=solves: VTCSolver(neutral, solves=solves))
        solver = VTCSolver(neutral, solves=solves)
        source = SourceNeutral(solver.tents, neutral.vertices)
        # in batches, one back-substitution each, as the stages solve them
        size = frames_per_solve(neutral.n_vertices)
        batches = [source.frames(frames[i : i + size]) for i in range(0, 24, size)]
        start = time.perf_counter()
        for q, shift in batches:
            solver.solve(q, shift)
        figures[name] = factor, (time.perf_counter() - start) / 24
    (many_factor, many_solve), (few_factor, few_solve) = figures["cholespy"], figures["feral"]
    even = (many_factor - few_factor) / (few_solve - many_solve) if few_solve > many_solve else float("inf")
    print(
        f"{label:<34} cholespy {many_factor * 1e3:5.0f} ms + {many_solve * 1e3:4.1f} ms/frame, "
        f"feral {few_factor * 1e3:5.0f} ms + {few_solve * 1e3:4.1f} ms/frame: "
        f"feral ahead up to {even:.0f} frames"
    )
    return [label, round(many_factor * 1e3), round(many_solve * 1e3, 1), round(few_factor * 1e3),
            round(few_solve * 1e3, 1), round(even) if np.isfinite(even) else even]  # fmt: skip


def bench_cli(neutral: Mesh, frames: list[np.ndarray]) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_mesh(neutral, tmp / "neutral.obj")
        paths = []
        for i, frame in enumerate(frames):
            paths.append(tmp / f"frame{i:04d}.obj")
            write_mesh(neutral.with_vertices(frame), paths[-1])
        command = [sys.executable, "-m", "stages.transfer", "--source-neutral", str(tmp / "neutral.obj")]
        command += ["--target-neutral", str(tmp / "neutral.obj"), "--out-dir", str(tmp / "out")]
        start = time.perf_counter()
        subprocess.run(command + ["--source-frames", *map(str, paths[:1])], cwd=ROOT, check=True)
        one = time.perf_counter() - start
        start = time.perf_counter()
        subprocess.run(command + ["--source-frames", *map(str, paths)], cwd=ROOT, check=True)
        many = time.perf_counter() - start
    # the per-frame cost is the slope between a one-frame call and a many-frame call
    return many, (many - one) / (len(frames) - 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument("--frames", type=int, default=100)
    add_out_argument(parser, "bench_vtc")
    args = parser.parse_args()
    figures = Figures("bench_vtc")
    kit = ICTFaceKit(args.ict)
    face = kit.face_region()
    face_frames = expression_frames(kit, args.frames, face.n_vertices)
    tris = face.triangles()
    face_tris = Mesh(face.vertices, np.full(len(tris), 3), tris.ravel())
    head_frames = expression_frames(kit, args.frames, kit.neutral.n_vertices)

    print(f"{'mesh':<34} {'verts':>7} {'factor ms':>10} {'frame ms':>10} {'naive ms':>10} {'ratio':>9}")
    rows = figures.table(
        "per_frame",
        f"Factor once, then per frame, against refactoring every frame ({args.frames} frames)",
        ["mesh", "vertices", "factor (ms)", "per frame (ms)", "naive per frame (ms)", "ratio"],
    )
    rows.append(bench_mesh(f"ICT face region, {face.n_faces} quads", face, face_frames, naive_frames=5))
    rows.append(
        bench_mesh(f"ICT face region, {face_tris.n_faces} triangles", face_tris, face_frames, naive_frames=5)
    )
    rows.append(
        bench_mesh(f"ICT full head, {kit.neutral.n_faces} polygons", kit.neutral, head_frames, naive_frames=3)
    )

    on_face, on_head = frames_per_solve(face.n_vertices), frames_per_solve(kit.neutral.n_vertices)
    batches = f"in batches of {on_face} ({on_head} on the head)"
    print(f"\nsparse solvers (stages.core.vtc.factorize_spd), factor, then per frame {batches}:")
    rows = figures.table(
        "solvers",
        f"The two sparse solvers: factor, then per frame {batches}",
        ["mesh", "cholespy factor (ms)", "cholespy per frame (ms)", "feral factor (ms)",
         "feral per frame (ms)", "feral ahead up to (frames)"],
    )  # fmt: skip
    rows.append(bench_solvers(f"ICT face region, {face.n_faces} quads", face, face_frames))
    rows.append(bench_solvers(f"ICT face region, {face_tris.n_faces} triangles", face_tris, face_frames))
    rows.append(bench_solvers(f"ICT full head, {kit.neutral.n_faces} polygons", kit.neutral, head_frames))

    total, per_frame = bench_cli(face, face_frames)
    print(
        f"\nstages.transfer CLI, face region, {len(face_frames)} OBJ frames: {total:.2f} s wall, "
        f"{per_frame * 1e3:.1f} ms per extra frame (read + solve + write)"
    )
    figures.number("stages.transfer CLI, face region: OBJ frames", len(face_frames))
    figures.number("stages.transfer CLI, face region: wall time (s)", round(total, 2))
    figures.number(
        "stages.transfer CLI, face region: per extra frame, read + solve + write (ms)",
        round(per_frame * 1e3, 1),
    )
    figures.write(args.out)


if __name__ == "__main__":
    main()
