"""Time of each 3D correspondence stage on ~20k-vertex meshes (ICT FaceKit, remeshed).

    python benchmarks/bench_correspondence.py [--ict ../shared/data/ict-facekit] [--width 2048] [--out FILE]

Source: the ICT face region of one identity, remeshed to ~20k vertices; target:
another identity, remeshed likewise (another topology). Prints each stage's
time in-process (files not counted; the landmark render is not part of it; nor
are the libraries the stages import where they use them, scipy's spatial and
sparse modules, imported first here: a stage's start-up is bench_startup's),
the sum from alignment through the factored system, and the per-frame cost
(frames solved in batches, as stages.retarget solves them): for a whole
capture in one job (the factor serves many frames), for a workflow job of 25
frames (config ``frames_per_job``) and for a single pose (the sparse solver
depends on the count, see stages.core.vtc.factorize_spd).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import scipy.sparse.linalg  # noqa: E402, F401  (see the docstring: imports are not a stage's work)
import scipy.spatial  # noqa: E402, F401

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.core.cylinder import (  # noqa: E402
    cylindrical_mesh,
    face_frame,
    hidden_vertices,  # noqa: E402
)
from stages.core.landmarks import Landmarks, closest_points  # noqa: E402
from stages.core.mesh_image_file import ImageExtent  # noqa: E402
from stages.core.similarity import apply_transform, similarity_transform  # noqa: E402
from stages.core.vtc import frames_per_solve  # noqa: E402
from stages.datasets.ict_facekit import ICTFaceKit  # noqa: E402
from stages.datasets.remesh import remesh  # noqa: E402
from stages.mesh_image import mesh_image  # noqa: E402
from stages.resample import resample, sample_exact, sample_mesh_image  # noqa: E402
from stages.retarget import Retargeter  # noqa: E402
from stages.topology import correct_topology  # noqa: E402


def timed(times: dict, name: str, function):
    start = time.perf_counter()
    result = function()
    times[name] = time.perf_counter() - start
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument("--width", type=int, default=2048)
    add_out_argument(parser, "bench_correspondence")
    args = parser.parse_args()
    figures = Figures("bench_correspondence")
    kit = ICTFaceKit(args.ict)
    indices = kit.info["idx_to_landmark_verts"]

    def person(weights):
        face = kit.face_region(kit.vertices(identity=weights))
        fine = remesh(face, edge_fraction=0.7)
        return fine, Landmarks(closest_points(fine, face.vertices[indices])[0])

    source, source_landmarks = person({"identity000": 1.0, "identity004": -0.7})
    target, target_landmarks = person({"identity002": 1.4, "identity005": -1.0})
    print(f"source {source.n_vertices} vertices, target {target.n_vertices} vertices")
    figures.number("source vertices", source.n_vertices)
    figures.number("target vertices", target.n_vertices)
    times = {}
    to_source = timed(
        times, "alignment", lambda: similarity_transform(target_landmarks.points, source_landmarks.points)
    )
    aligned = target.with_vertices(apply_transform(to_source, target.vertices))
    aligned_landmarks = target_landmarks.mapped(lambda p: apply_transform(to_source, p))
    frame = timed(times, "cylindrical projection", lambda: face_frame(source_landmarks))
    unrolled = timed(times, "cylindrical projection", lambda: cylindrical_mesh(aligned, frame))
    extent = ImageExtent.around(unrolled.vertices, args.width)
    xyz, covered = timed(
        times, f"mesh image render ({args.width} px)", lambda: mesh_image(unrolled, frame, extent)
    )
    points, matched = timed(times, "resampling (mesh image)", lambda: resample(
        source, source_landmarks, aligned, aligned_landmarks, frame,
        lambda sv: sample_mesh_image(xyz, covered, extent, sv)))  # fmt: skip
    timed(times, "resampling (exact, ray casting)", lambda: resample(
        source, source_landmarks, aligned, aligned_landmarks, frame,
        lambda sv: sample_exact(unrolled, aligned.vertices, sv)))  # fmt: skip
    reduced, kept = timed(times, "topology correction", lambda: correct_topology(source, matched))
    resampled = reduced.with_vertices(points[kept])
    hidden = hidden_vertices(aligned, frame)
    frames = [source.vertices + 0.01 * k * np.sin(source.vertices) for k in range(24)]
    per_frame = {}
    # the factor's solver depends on how many frames it serves (stages.core.vtc.factorize_spd)
    for label, count in (("a capture in one job", None), ("a job of 25 frames", 25), ("a single pose", 1)):
        retarget = timed(times, f"factored system + binding, {label}", lambda count=count: Retargeter(
            reduced, kept, resampled, aligned.vertices, target, hidden, frames=count))  # fmt: skip
        start = time.perf_counter()
        size = frames_per_solve(max(resampled.n_vertices, target.n_vertices))
        for first in range(0, len(frames), size):  # batched, as stages.retarget solves them
            retarget.frames(frames[first : first + size])
        per_frame[label] = (time.perf_counter() - start) / len(frames)
    stage_rows = figures.table("stages", "Each stage's time, in-process", ["stage", "time (ms)"])
    for name, seconds in times.items():
        print(f"  {name:<44} {seconds * 1e3:8.0f} ms")
        stage_rows.append([name, round(seconds * 1e3)])
    path_rows = figures.table(
        "paths",
        "Alignment through the factored system, and then per frame (VTC solve + carrying back)",
        ["case", "mesh image path (s)", "without the render (s)", "exact path (s)", "per frame (ms)"],
    )
    for label in per_frame:
        steps = [k for k in times if "factored" not in k or label in k]
        chain = [k for k in steps if "exact" not in k]
        without_render = sum(times[k] for k in chain if "render" not in k)
        exact_chain = sum(times[k] for k in steps if "mesh image" not in k and "render" not in k)
        print(f"{label}: alignment through factored system, mesh image path: "
              f"{sum(times[k] for k in chain):.2f} s ({without_render:.2f} s without the render); "
              f"exact path: {exact_chain:.2f} s; per frame (VTC solve + carrying back onto the target): "
              f"{per_frame[label] * 1e3:.1f} ms")  # fmt: skip
        path_rows.append([label, round(sum(times[k] for k in chain), 2), round(without_render, 2),
                          round(exact_chain, 2), round(per_frame[label] * 1e3, 1)])  # fmt: skip
    figures.write(args.out)


if __name__ == "__main__":
    main()
