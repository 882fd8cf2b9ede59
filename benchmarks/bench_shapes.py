"""Shape sets: ICT FaceKit's 53 expression shapes of one identity onto others, and weights from a capture.

    python benchmarks/bench_shapes.py [--ict ../shared/data/ict-facekit] [--frames 300] [--out FILE]

The source is the ICT capture's actor (stages.datasets.ict_capture), its face
region; its shape set is every expression of the model at full weight. The
targets are the capture's two other identities, one on the model's mesh and one
remeshed to triangles (the ICT capture's own targets). Per shape: the mean
distance of the transferred shape from its reference T + (S_k − S) (on the
remeshed target, the reference carried by each new vertex's barycentric place
on the model mesh), against the reference's own mean motion. Then the time the
whole set takes after the correspondence: the target's system factored once,
all 53 shapes as right-hand sides, carried onto the target's own mesh.

Weights: a ``--frames`` performance made from known weights (the ICT capture's
smooth, overlapping curves, several shapes active at once) solved back over the
actor's own shapes (stages/shape_weights.py): the mean absolute difference from
the true weights, the mean distance that the weights leave unexplained, and the
solve time for all frames; then the same with 0.01 cm of noise on every
coordinate, where weights meet their bounds and the bounded solver runs.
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
from stages.chain import correspond  # noqa: E402
from stages.datasets.ict_capture import ACTOR, TARGETS, landmarks_of, performance_weights  # noqa: E402
from stages.datasets.ict_evaluation import target_of  # noqa: E402
from stages.datasets.ict_facekit import ICTFaceKit  # noqa: E402
from stages.retarget import Retargeter  # noqa: E402
from stages.shape_weights import ShapeBasis  # noqa: E402

REMESHED = "ict_c_remeshed"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument(
        "--frames", type=int, default=300, help="frames of the performance whose weights are solved"
    )
    add_out_argument(parser, "bench_shapes")
    args = parser.parse_args()
    figures = Figures("bench_shapes")
    kit = ICTFaceKit(args.ict)
    names = kit.expression_names
    actor_identity = kit.vertices(identity=ACTOR)
    source = kit.face_region(actor_identity)
    region = source.n_vertices
    shapes = np.stack([(actor_identity + kit.delta(n))[:region] for n in names])
    figures.number("shapes", len(names))

    rows = figures.table(
        "per_shape",
        "Per target and shape: mean distance of the transferred shape from T + (S_k - S), the same "
        "with a perfect correspondence (the model-mesh target: VTC of source vertex i onto target vertex i), "
        "and the reference's own mean motion (cm)",
        ["target", "shape", "distance", "perfect correspondence", "reference motion"],
    )
    summary = figures.table(
        "per_target",
        "Per target: the shapes' mean distance from their references, the worst shape, and the time the "
        "whole set takes after the correspondence (factor once, 53 right-hand sides, carry-back)",
        ["target", "vertices", "mean distance (cm)", "worst shape", "worst distance (cm)",
         "correspondence (s)", "shape set (s)"],
    )  # fmt: skip
    for target_name, identity in TARGETS.items():
        made = target_of(kit, identity, "triangles" if target_name == REMESHED else None)
        target, landmarks = made.mesh, made.landmarks
        references = np.stack(
            [made.reference((kit.vertices(identity=identity) + kit.delta(n))[:region]) for n in names]
        )
        start = time.perf_counter()
        chain = correspond(source, landmarks_of(kit, source), target, landmarks)
        correspondence_s = time.perf_counter() - start
        start = time.perf_counter()
        retarget = chain.retargeter(target, frames=len(names))
        moved = np.stack([chain.to_target_frame(p) for p in retarget.frames(list(shapes))])
        set_s = time.perf_counter() - start
        distance = np.linalg.norm(moved - references, axis=2).mean(1)
        motion = np.linalg.norm(references - target.vertices, axis=2).mean(1)
        floor = [None] * len(names)
        if target_name != REMESHED:  # one topology: what VTC itself gives, the correspondence aside
            perfect = Retargeter(source, np.arange(region), target, frames=len(names)).frames(list(shapes))
            floor = [round(float(f), 4) for f in np.linalg.norm(perfect - references, axis=2).mean(1)]
        for name, d, f, m in zip(names, distance, floor, motion, strict=True):
            rows.append([target_name, name, round(float(d), 4), f, round(float(m), 4)])
        worst = int(np.argmax(distance))
        summary.append([target_name, target.n_vertices, round(float(distance.mean()), 4), names[worst],
                        round(float(distance[worst]), 4), round(correspondence_s, 2),
                        round(set_s, 2)])  # fmt: skip
        print(f"{target_name}: mean {distance.mean():.4f} cm, worst {names[worst]} {distance[worst]:.4f} cm; "
              f"set {set_s:.2f} s after a {correspondence_s:.1f} s correspondence")  # fmt: skip

    truth = np.array([[w.get(n, 0.0) for n in names] for w in performance_weights(args.frames)])
    frames = source.vertices + np.einsum("fk,kvd->fvd", truth, shapes - source.vertices)
    start = time.perf_counter()
    basis = ShapeBasis.of(source.vertices, shapes, names)
    solved, explained = basis.weights(frames)
    weights_s = time.perf_counter() - start
    residual = np.linalg.norm(basis.mix(solved) - frames, axis=2)
    figures.number("weights_frames", args.frames)
    figures.number("weights_active_per_frame_max", int((truth > 0).sum(1).max()))
    figures.number("weights_mean_abs_error", float(np.abs(solved - truth).mean()))
    figures.number("weights_max_abs_error", float(np.abs(solved - truth).max()))
    figures.number("weights_residual_mean_cm", float(residual.mean()))
    figures.number("weights_explained_min", float(explained.min()))
    figures.number("weights_seconds", round(weights_s, 3))
    # the same frames with 0.01 cm of noise per coordinate: weights meet their bounds, the bounded solver runs
    noisy = frames + np.random.default_rng(0).normal(scale=0.01, size=frames.shape)
    start = time.perf_counter()
    noisy_solved, _ = ShapeBasis.of(source.vertices, shapes, names).weights(noisy)
    figures.number("weights_noisy_mean_abs_error", float(np.abs(noisy_solved - truth).mean()))
    figures.number("weights_noisy_seconds", round(time.perf_counter() - start, 3))
    print(f"weights of {args.frames} frames: mean abs error {np.abs(solved - truth).mean():.2e}, residual "
          f"{residual.mean():.2e} cm, {weights_s:.3f} s")  # fmt: skip
    figures.write(args.out)


if __name__ == "__main__":
    main()
