"""Automatic 3D landmarks against ICT FaceKit's own 68 landmark vertices.

    python benchmarks/bench_landmarks.py [--ict ../shared/data/ict-facekit] [--identities 10] [--out FILE]

For random identities (weights ~ N(0, 1) on the ten identity modes, seeds 0..N-1),
detects the landmarks (front render, FaceMesh, ray lift) on the face region
and prints the mean distance to the model's landmark vertices in millimetres,
per iBUG group and overall, with the time per detection. The FaceMesh-to-iBUG
table was calibrated on the identities of seeds 0-4; seeds 5-9 are held out.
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
from stages.core.mesh_landmarks import detect_landmarks  # noqa: E402
from stages.datasets.ict_facekit import ICTFaceKit  # noqa: E402

GROUPS = {"jaw": range(0, 17), "brows": range(17, 27), "nose": range(27, 36), "eyes": range(36, 48),
          "mouth": range(48, 68)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument("--identities", type=int, default=10)
    add_out_argument(parser, "bench_landmarks")
    args = parser.parse_args()
    figures = Figures("bench_landmarks")
    per_identity = figures.table(
        "per_identity",
        "Per identity: distance of the detected landmarks to the model's landmark vertices",
        ["seed", "set", "mean (mm)", "max (mm)", "detection (s)"],
    )
    kit = ICTFaceKit(args.ict)
    rows = []
    for seed in range(args.identities):
        rng = np.random.default_rng(seed)
        face = kit.face_region(
            kit.vertices(identity={f"identity{j:03d}": float(rng.normal()) for j in range(10)})
        )
        start = time.perf_counter()
        found = detect_landmarks(face)
        elapsed = time.perf_counter() - start
        error = np.linalg.norm(found.points - face.vertices[kit.info["idx_to_landmark_verts"]], axis=1) * 10
        rows.append(error)
        held = "held out" if seed >= 5 else "calibration"
        print(f"seed {seed} ({held}): mean {error.mean():.2f} mm, max {error.max():.1f} mm, {elapsed:.2f} s")
        per_identity.append([seed, held, round(error.mean(), 2), round(error.max(), 1), round(elapsed, 2)])
    errors = np.array(rows)
    print(
        "mean error by group (mm): "
        + ", ".join(f"{g} {errors[:, list(i)].mean():.1f}" for g, i in GROUPS.items())
    )
    held_out = errors[5:].mean() if len(errors) > 5 else float("nan")
    print(f"overall mean {errors.mean():.2f} mm; held-out mean {held_out:.2f} mm")
    groups = figures.table("groups", "Mean distance by iBUG group, all identities", ["group", "mean (mm)"])
    groups.extend([g, round(errors[:, list(i)].mean(), 1)] for g, i in GROUPS.items())
    figures.number("identities", len(errors))
    figures.number("overall mean (mm)", round(errors.mean(), 2))
    figures.number("held-out mean, seeds 5 and up (mm)", round(held_out, 2))
    figures.write(args.out)


if __name__ == "__main__":
    main()
