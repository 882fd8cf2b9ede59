"""The evaluation set (config/evaluate.yaml): ICT FaceKit captures, targets and their reference results.

Two actors (identities of the model) each make the expressions whose answer
is known: blinks, jaw opening, lips closed over an open jaw, a smile, raised
brows, a pucker and a mix. Four targets: the first actor's own face remeshed
to a triangle mesh (a self-mapping: the truth is the actor's own motion), one
identity on the model's mesh, one remeshed to triangles, one remeshed to
quads. Each target folder gets ``reference/<capture>/<frame>.ply``: the target
identity making the same expression in the model (ICT FaceKit is additive, so
this is T + (S' - S)), carried onto a remeshed target through the barycentric
coordinates of its vertices on the model's surface. On the self-mapping it is
the truth; across people only a sanity check, since an additive model favours
plain displacement copying.

    python -m stages.datasets.ict_evaluation --ict ../shared/data/ict-facekit --captures-dir C --targets-dir T
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.landmarks import Landmarks, closest_points, write_landmarks
from stages.core.mesh_io import Mesh, MeshWriter, write_mesh
from stages.datasets.ict_capture import ACTOR, landmarks_of
from stages.datasets.ict_capture import TARGETS as PERFORMANCE_TARGETS
from stages.datasets.ict_facekit import FACE_REGION_VERTICES, ICTFaceKit
from stages.datasets.remesh import remesh

ACTORS = {"ict_actor": ACTOR, "ict_actor_2": {"identity009": 1.3, "identity002": -0.6, "identity005": 0.8}}
# name: (identity, remeshing: None, "triangles" or "quads")
TARGETS = {
    "actor_remeshed": (ACTOR, "triangles"),
    "b": (PERFORMANCE_TARGETS["ict_b"], None),
    "c_remeshed": (PERFORMANCE_TARGETS["ict_c_remeshed"], "triangles"),
    "d_quads": ({"identity001": 1.2, "identity008": -0.9, "identity006": 0.6}, "quads"),
}
EXPRESSIONS = {  # frame name: expression weights; names sort in this order
    "e1_blink_left": {"eyeBlink_L": 1.0},
    "e2_blink": {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0},
    "e3_jaw_open": {"jawOpen": 0.8},
    "e4_lips_closed_jaw_open": {"jawOpen": 0.5, "mouthClose": 0.5},
    "e5_smile": {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0},
    "e6_brows_up": {"browInnerUp_L": 1.0, "browInnerUp_R": 1.0},
    "e7_pucker": {"mouthPucker": 0.8},
    "e8_mixed": {
        "eyeBlink_L": 0.5,
        "eyeBlink_R": 0.5,
        "jawOpen": 0.4,
        "mouthSmile_L": 0.6,
        "mouthSmile_R": 0.6,
    },
}


def capture_paths(captures_dir: Path) -> dict[str, tuple[Path, list[Path]]]:
    return {
        name: (
            captures_dir / name / "neutral.obj",
            [captures_dir / name / "frames" / f"{f}.ply" for f in EXPRESSIONS],
        )
        for name in ACTORS
    }


def target_paths(targets_dir: Path) -> dict[str, Path]:
    return {name: targets_dir / name / "neutral.obj" for name in TARGETS}


def reference_paths(captures_dir: Path, targets_dir: Path) -> dict[tuple[str, str], list[Path]]:
    return {
        (capture, target): [targets_dir / target / "reference" / capture / f"{f}.ply" for f in EXPRESSIONS]
        for capture in ACTORS
        for target in TARGETS
    }


def expressive(kit: ICTFaceKit, identity: dict[str, float], weights: dict[str, float]) -> np.ndarray:
    vertices = kit.vertices(identity=identity)
    for expression, weight in weights.items():
        vertices = vertices + weight * kit.delta(expression)
    return vertices


def bare(mesh: Mesh) -> Mesh:
    return Mesh(mesh.vertices, mesh.face_vertex_counts, mesh.face_vertex_indices)


def write_captures(kit: ICTFaceKit, captures_dir: Path) -> None:
    for name, identity in ACTORS.items():
        neutral = kit.face_region(kit.vertices(identity=identity))
        folder = captures_dir / name
        write_mesh(neutral, folder / "neutral.obj")
        write_landmarks(landmarks_of(kit, neutral), folder / "landmarks.json")
        writer = MeshWriter(bare(neutral), ".ply")
        (folder / "frames").mkdir(parents=True, exist_ok=True)
        for frame, weights in EXPRESSIONS.items():
            writer.write(
                expressive(kit, identity, weights)[: neutral.n_vertices], folder / "frames" / f"{frame}.ply"
            )


@dataclass
class Target:
    """An evaluation target: its mesh and landmarks, and how to carry the model's answer onto it."""

    mesh: Mesh
    landmarks: Landmarks
    binding: tuple[np.ndarray, np.ndarray] | None  # a remeshed target's place on the model mesh

    def reference(self, model_vertices: np.ndarray) -> np.ndarray:
        """The model's vertices (an expression of this identity) on this target's own mesh."""
        if self.binding is None:
            return model_vertices
        corners, weights = self.binding
        return np.einsum("nk,nkd->nd", weights, model_vertices[corners])


def target_of(kit: ICTFaceKit, identity: dict[str, float], remeshing: str | None) -> Target:
    model = kit.face_region(kit.vertices(identity=identity))
    landmarks = landmarks_of(kit, model)
    if not remeshing:
        return Target(model, landmarks, None)
    target = remesh(model, edge_fraction=0.9, quads=remeshing == "quads")
    _, corners, weights = closest_points(model, target.vertices)  # where each new vertex sits
    return Target(target, Landmarks(closest_points(target, landmarks.points)[0]), (corners, weights))


def write_targets(kit: ICTFaceKit, targets_dir: Path) -> None:
    for name, (identity, remeshing) in TARGETS.items():
        made = target_of(kit, identity, remeshing)
        target, landmarks = made.mesh, made.landmarks
        folder = targets_dir / name
        write_mesh(target, folder / "neutral.obj")
        write_landmarks(landmarks, folder / "landmarks.json")
        writer = MeshWriter(bare(target), ".ply")
        for capture in ACTORS:
            (folder / "reference" / capture).mkdir(parents=True, exist_ok=True)
            for frame, weights in EXPRESSIONS.items():
                moved = made.reference(expressive(kit, identity, weights)[:FACE_REGION_VERTICES])
                writer.write(moved, folder / "reference" / capture / f"{frame}.ply")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.datasets.ict_evaluation", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--ict", required=True, type=Path, help="the ICT FaceKit folder (with FaceXModel/)")
    parser.add_argument("--captures-dir", type=Path)
    parser.add_argument("--targets-dir", type=Path)

    def work(args: argparse.Namespace) -> None:
        kit = ICTFaceKit(args.ict)
        if args.captures_dir:
            write_captures(kit, args.captures_dir)
        if args.targets_dir:
            write_targets(kit, args.targets_dir)

    return run_stage(parser, argv, work, errors=(FileNotFoundError,))


if __name__ == "__main__":
    exit_now(main())
