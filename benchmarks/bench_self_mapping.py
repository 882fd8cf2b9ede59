"""Where a self-mapping through the correspondence chain loses the paper's E = 0.1 %.

    snakemake --cores 2 --configfile config/evaluate.yaml     # first: the evaluation's results
    python benchmarks/bench_self_mapping.py [--capture ict_actor] [--target actor_remeshed] [--out FILE]

Reads the evaluation's folders (``config/evaluate.yaml``: captures, targets,
results) and splits the error of one pair into its stages:

- how far the target's vertices are from the source's surface (a remesh of the
  source: zero up to rounding) and how far the target's landmarks are from the
  source's after alignment;
- how far the resampled target (the target sampled at the source's vertices
  through the landmark triangulation) is from the source neutral, along the
  surface (a slide of the correspondence) and off it;
- E on the shared (reduced source) topology, before the carry-back, and E on
  the target's own mesh against the reference, per frame;
- E on the target's own mesh with a perfect correspondence: the source's own
  neutral vertices as the resampled target (the same kept vertices), so that
  only topology correction and the carry-back remain.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.core.cylinder import CylinderFrame, hidden_vertices  # noqa: E402
from stages.core.landmarks import closest_points, read_landmarks  # noqa: E402
from stages.core.mesh_io import read_mesh  # noqa: E402
from stages.core.similarity import apply_transform  # noqa: E402
from stages.evaluation.metrics import error_bins, per_vertex_error  # noqa: E402
from stages.retarget import Retargeter, read_alignment  # noqa: E402


def percent_bins(error: np.ndarray) -> str:
    return ", ".join(f"{name} {share:.1%}" for name, share in error_bins(error).items())


def percent_values(error: np.ndarray) -> list[float]:
    return [round(share * 100, 1) for share in error_bins(error).values()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--evaluation", type=Path, default=ROOT / "evaluation")
    parser.add_argument("--results", type=Path, default=ROOT / "results_evaluation")
    parser.add_argument("--capture", default="ict_actor")
    parser.add_argument("--target", default="actor_remeshed")
    add_out_argument(parser, "bench_self_mapping")
    args = parser.parse_args()
    figures = Figures("bench_self_mapping")
    capture = args.evaluation / "captures" / args.capture
    target_dir = args.evaluation / "targets" / args.target
    pair = args.results / args.capture / args.target
    if not (pair / "topology" / "kept.npy").is_file():
        sys.exit(f"no results in {pair}: run the evaluation first (see this file's docstring)")
    source = read_mesh(capture / "neutral.obj")
    target = read_mesh(target_dir / "neutral.obj")
    reduced = read_mesh(pair / "topology" / "source_reduced.obj")
    resampled = read_mesh(pair / "topology" / "target_resampled.obj")
    kept = np.load(pair / "topology" / "kept.npy")
    to_source = read_alignment(pair / "alignment.json")
    aligned = target.with_vertices(apply_transform(to_source, target.vertices))
    frame = CylinderFrame.from_json(json.loads((pair.parent / "cylindrical" / "frame.json").read_text()))

    on_source, _, _ = closest_points(source, target.vertices)
    off = np.linalg.norm(on_source - target.vertices, axis=1)
    print(f"{args.capture} -> {args.target} (cm)")
    print(f"  target vertices off the source surface: mean {off.mean():.2e}, max {off.max():.2e}")
    figures.number("pair", f"{args.capture} -> {args.target}")
    figures.number("target vertices off the source surface, mean (cm)", float(f"{off.mean():.2e}"))
    figures.number("target vertices off the source surface, max (cm)", float(f"{off.max():.2e}"))
    marks = np.linalg.norm(
        apply_transform(to_source, read_landmarks(target_dir / "landmarks.json").points)
        - read_landmarks(capture / "landmarks.json").points,
        axis=1,
    )
    print(f"  aligned target landmarks to the source's: mean {marks.mean():.4f}, max {marks.max():.4f}")
    figures.number("aligned target landmarks to the source's, mean (cm)", round(marks.mean(), 4))
    figures.number("aligned target landmarks to the source's, max (cm)", round(marks.max(), 4))
    foot, _, _ = closest_points(source, resampled.vertices)
    slide = np.linalg.norm(foot - source.vertices[kept], axis=1)
    normal = np.linalg.norm(resampled.vertices - foot, axis=1)
    print(
        f"  resampled target to the source neutral: along the surface mean {slide.mean():.4f} "
        f"(p95 {np.percentile(slide, 95):.4f}), off it mean {normal.mean():.4f}"
    )
    figures.number(
        "resampled target to the source neutral, along the surface, mean (cm)", round(slide.mean(), 4)
    )
    figures.number(
        "resampled target to the source neutral, along the surface, p95 (cm)",
        round(np.percentile(slide, 95), 4),
    )
    figures.number(
        "resampled target to the source neutral, off the surface, mean (cm)", round(normal.mean(), 4)
    )
    bins = figures.table(
        "frames",
        "Per frame: share of the moving vertices in each of the paper's E bins (%)",
        ["frame", "E measured", *error_bins(np.zeros(0)).keys()],
    )
    shared = Retargeter(reduced, kept, resampled)
    hidden = hidden_vertices(aligned, frame)
    own = Retargeter(reduced, kept, resampled, aligned.vertices, target, hidden)
    perfect = Retargeter(
        reduced, kept, reduced.with_vertices(source.vertices[kept]), target.vertices, target, hidden
    )
    to_target = np.linalg.inv(to_source)
    for path in sorted((capture / "frames").iterdir()):
        expressive = read_mesh(path).vertices
        on_shared = shared.frame(expressive)
        error_shared, _ = per_vertex_error(
            expressive[kept] - source.vertices[kept], on_shared - resampled.vertices
        )
        result = apply_transform(to_target, own.frame(expressive))
        reference = read_mesh(next((target_dir / "reference" / args.capture).glob(f"{path.stem}.*"))).vertices
        error_own, _ = per_vertex_error(reference - target.vertices, result - target.vertices)
        error_perfect, _ = per_vertex_error(
            reference - target.vertices, perfect.frame(expressive) - target.vertices
        )
        print(f"  {path.stem}:")
        print(f"    E on the shared topology     {percent_bins(error_shared)}")
        print(f"    E on the target's mesh       {percent_bins(error_own)}")
        print(f"    the same, with a perfect correspondence {percent_bins(error_perfect)}")
        bins.append([path.stem, "on the shared topology", *percent_values(error_shared)])
        bins.append([path.stem, "on the target's mesh", *percent_values(error_own)])
        bins.append([path.stem, "the same, with a perfect correspondence", *percent_values(error_perfect)])
    figures.write(args.out)


if __name__ == "__main__":
    main()
