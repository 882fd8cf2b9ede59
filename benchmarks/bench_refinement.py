"""The paper's correspondence against the refined one (stages/refine.py), on the ICT FaceKit evaluation pairs.

    python benchmarks/bench_refinement.py [--ict ../shared/data/ict-facekit] [--out FILE]

The ICT evaluation's actor (stages/datasets/ict_evaluation.py) onto each of its
targets (itself remeshed, another identity on the model's mesh, one remeshed to
triangles, one to quads), its eight expressions, each result against T + (S' − S)
on the target's own mesh: the paper's E bins (share of moving vertices), the
mean distance, the drift (the largest mean offset over the frames), the largest
lid-gap difference to the reference on blinks, the share of source vertices that
topology correction removes, and the seconds the refinement takes. Then the
same refinement's time on a 20k-vertex source (the face region remeshed finer).

The E bins also come with an exact correspondence on the self-map, where the
truth is known (each source vertex's own place on the remeshed target, its
closest point there): the ceiling that any correspondence sampling the target's
surface can reach.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.chain import Correspondence, correspond  # noqa: E402
from stages.core.landmarks import Landmarks, closest_points  # noqa: E402
from stages.core.similarity import apply_transform  # noqa: E402
from stages.datasets import ict_evaluation as evaluation  # noqa: E402
from stages.datasets.ict_capture import landmarks_of  # noqa: E402
from stages.datasets.ict_facekit import ICTFaceKit  # noqa: E402
from stages.datasets.remesh import remesh  # noqa: E402
from stages.evaluation.metrics import error_bins, mesh_metrics, per_vertex_error, summary  # noqa: E402
from stages.refine import refine_correspondence  # noqa: E402

ACTOR = "ict_actor"


def scored(kit, chain, source, source_marks, made, identity):
    """The figures of one correspondence over the evaluation's expressions."""
    target, target_marks = made.mesh, made.landmarks
    actor = evaluation.ACTORS[ACTOR]
    retarget = chain.retargeter(target)
    frames, results, references, bins, distance, drift = [], [], [], [], [], []
    for weights in evaluation.EXPRESSIONS.values():
        expressive = evaluation.expressive(kit, actor, weights)[: source.n_vertices]
        result = chain.to_target_frame(retarget.frame(expressive))
        reference = made.reference(evaluation.expressive(kit, identity, weights)[: source.n_vertices])
        error, _ = per_vertex_error(reference - target.vertices, result - target.vertices)
        bins.append(list(error_bins(error).values()))
        distance.append(np.linalg.norm(result - reference, axis=1).mean())
        drift.append(np.linalg.norm((result - reference).mean(0)))
        frames.append(expressive)
        results.append(result)
        references.append(reference)
    rows = mesh_metrics(source, frames, source_marks.points, target, target_marks.points, results, references)
    lids = summary(rows)["lid_difference_to_reference_on_blinks"]
    shares = np.mean(bins, axis=0) * 100
    means = [round(float(np.mean(distance)), 4), round(float(np.max(drift)), 4), round(float(lids), 3)]
    return [round(float(v), 1) for v in shares] + means


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    add_out_argument(parser, "bench_refinement")
    args = parser.parse_args()
    figures = Figures("bench_refinement")
    kit = ICTFaceKit(args.ict)
    source = kit.face_region(kit.vertices(identity=evaluation.ACTORS[ACTOR]))
    source_marks = landmarks_of(kit, source)
    rows = figures.table(
        "pairs",
        "Per target and correspondence, over the eight expressions against T + (S' - S): E bins (% of moving "
        "vertices), mean distance and drift (cm), lid-gap difference to the reference on blinks, the share "
        "of source vertices topology correction removes, and the refinement's seconds",
        ["target", "correspondence", "E <0.1%", "0.1-0.5%", "0.5-2%", ">=2%", "mean distance", "drift",
         "lids", "removed", "seconds"],
    )  # fmt: skip
    for name, (identity, remeshing) in evaluation.TARGETS.items():
        made = evaluation.target_of(kit, identity, remeshing)
        target, target_marks = made.mesh, made.landmarks
        paper = correspond(source, source_marks, target, target_marks)
        aligned = target.with_vertices(apply_transform(paper.to_source, target.vertices))
        aligned_marks = target_marks.mapped(lambda p, t=paper.to_source: apply_transform(t, p))
        refinement = refine_correspondence(source, source_marks, aligned, aligned_marks)
        every = np.arange(source.n_vertices)
        refined = Correspondence(paper.to_source, paper.frame, np.ones(source.n_vertices, dtype=bool), source,
                                 every, source.with_vertices(refinement.points), dense=True)  # fmt: skip
        chains = [("paper", paper, None), ("refined", refined, refinement.seconds)]
        if name == "actor_remeshed":  # the self-map: each source vertex's own place on the target is known
            truth = apply_transform(paper.to_source, source.vertices)
            exact = closest_points(aligned, truth)[0]
            ceiling = Correspondence(paper.to_source, paper.frame, refined.matched, source, every,
                                     source.with_vertices(exact), dense=True)  # fmt: skip
            chains.append(("exact (ceiling)", ceiling, None))
        for label, chain, seconds in chains:
            figures_row = scored(kit, chain, source, source_marks, made, identity)
            removed = round(100 * (1 - len(chain.kept) / source.n_vertices), 1)
            rows.append([name, label, *figures_row, removed, None if seconds is None else round(seconds, 2)])
            print(rows[-1])
    finer = remesh(source, edge_fraction=0.66)
    finer_marks = Landmarks(closest_points(finer, source_marks.points)[0])
    target = kit.face_region(kit.vertices(identity=evaluation.TARGETS["b"][0]))
    paper = correspond(finer, finer_marks, target, landmarks_of(kit, target))
    aligned = target.with_vertices(apply_transform(paper.to_source, target.vertices))
    start = time.perf_counter()
    refine_correspondence(finer, finer_marks, aligned, landmarks_of(kit, target).mapped(
        lambda p: apply_transform(paper.to_source, p)))  # fmt: skip
    figures.number("large_source_vertices", finer.n_vertices)
    figures.number("large_refinement_seconds", round(time.perf_counter() - start, 2))
    print(f"refinement of a {finer.n_vertices}-vertex source: {time.perf_counter() - start:.2f} s")
    figures.write(args.out)


if __name__ == "__main__":
    main()
