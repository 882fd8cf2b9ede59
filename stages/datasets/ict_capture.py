"""A 300-frame capture and targets built from the ICT FaceKit model (config/ict.yaml).

ICT FaceKit has no recorded performance, so one is made: an actor identity
whose expression weights move smoothly (overlapping sin^2 windows) through
blinks, jaw opening and closing, smiles, brow raises and a pucker; and two
other identities as targets, one on the model's mesh and one remeshed to
another topology. The face region is used (9.4k vertices, quads; the model's
eyeballs, teeth and mouth interior are left out). Landmarks come from the
model's own 68 landmark vertices. Frames are binary PLY (exact, fast to read).
The capture also holds the actor's shape set, ``shapes/<expression>.ply`` (all
53 of the model's expressions), so that its weights can be solved and checked
against the performance's own.

    python -m stages.datasets.ict_capture --ict ../shared/data/ict-facekit \\
        --captures-dir C --targets-dir T [--frames 300]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.landmarks import Landmarks, closest_points, write_landmarks
from stages.core.mesh_io import Mesh, MeshWriter, write_mesh
from stages.datasets.ict_facekit import ICTFaceKit
from stages.datasets.remesh import remesh

ACTOR = {"identity000": 1.2, "identity004": -0.8, "identity006": 0.5}
TARGETS = {
    "ict_b": {"identity002": 1.4, "identity005": -1.0, "identity008": 0.6},
    "ict_c_remeshed": {"identity003": -1.2, "identity007": 1.1, "identity001": 0.7},
}
REMESHED = {"ict_c_remeshed"}
CAPTURE = "ict_actor"
PERFORMANCE = [  # expression, start, end (fractions of the sequence), peak weight
    ("eyeBlink_L", 0.05, 0.12, 1.0),
    ("eyeBlink_R", 0.05, 0.12, 1.0),
    ("jawOpen", 0.10, 0.40, 0.9),
    ("mouthClose", 0.25, 0.40, 0.6),
    ("mouthSmile_L", 0.35, 0.65, 1.0),
    ("mouthSmile_R", 0.38, 0.68, 1.0),
    ("browInnerUp_L", 0.50, 0.80, 1.0),
    ("browInnerUp_R", 0.50, 0.80, 1.0),
    ("mouthPucker", 0.75, 0.95, 0.8),
    ("eyeBlink_L", 0.88, 0.94, 1.0),
    ("eyeBlink_R", 0.88, 0.94, 1.0),
]


def frame_names(n_frames: int) -> list[str]:
    return [f"f{k:04d}" for k in range(n_frames)]


def performance_weights(n_frames: int) -> list[dict[str, float]]:
    """Expression weights per frame: smooth sin^2 windows, overlapping."""
    t = np.linspace(0, 1, n_frames)
    frames = [dict() for _ in range(n_frames)]
    for name, start, end, peak in PERFORMANCE:
        phase = np.clip((t - start) / (end - start), 0, 1)
        weight = peak * np.sin(np.pi * phase) ** 2
        for k in np.flatnonzero(weight > 0):
            frames[k][name] = frames[k].get(name, 0.0) + float(weight[k])
    return frames


def shape_names(ict: str | Path) -> list[str]:
    """The capture's shape set: every expression of the model (53, ARKit-like names)."""
    return ICTFaceKit(ict).expression_names


def landmarks_of(kit: ICTFaceKit, mesh: Mesh) -> Landmarks:
    return Landmarks(mesh.vertices[kit.info["idx_to_landmark_verts"]])


def write_capture(kit: ICTFaceKit, captures_dir: Path, n_frames: int) -> None:
    folder = captures_dir / CAPTURE
    (folder / "frames").mkdir(parents=True, exist_ok=True)
    identity = kit.vertices(identity=ACTOR)
    neutral = kit.face_region(identity)
    write_mesh(neutral, folder / "neutral.obj")
    write_landmarks(landmarks_of(kit, neutral), folder / "landmarks.json")
    # frames need no UVs: PLY without them is exact and quick to read
    bare = Mesh(neutral.vertices, neutral.face_vertex_counts, neutral.face_vertex_indices)
    writer = MeshWriter(bare, ".ply")
    region = neutral.n_vertices
    for name, weights in zip(frame_names(n_frames), performance_weights(n_frames), strict=True):
        vertices = identity.copy()
        for expression, weight in weights.items():
            vertices += weight * kit.delta(expression)
        writer.write(vertices[:region], folder / "frames" / f"{name}.ply")
    # the same actor's shape set: the frames are these shapes mixed by performance_weights
    (folder / "shapes").mkdir(exist_ok=True)
    for name in kit.expression_names:
        writer.write((identity + kit.delta(name))[:region], folder / "shapes" / f"{name}.ply")


def write_targets(kit: ICTFaceKit, targets_dir: Path) -> None:
    for name, identity in TARGETS.items():
        folder = targets_dir / name
        folder.mkdir(parents=True, exist_ok=True)
        person = kit.face_region(kit.vertices(identity=identity))
        landmarks = landmarks_of(kit, person)
        if name in REMESHED:
            remeshed = remesh(person, edge_fraction=0.9)  # a triangle mesh: another topology
            landmarks = Landmarks(closest_points(remeshed, landmarks.points)[0])
            person = remeshed
        write_mesh(person, folder / "neutral.obj")
        write_landmarks(landmarks, folder / "landmarks.json")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.datasets.ict_capture", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--ict", required=True, type=Path, help="the ICT FaceKit folder (with FaceXModel/)")
    parser.add_argument("--captures-dir", type=Path)
    parser.add_argument("--targets-dir", type=Path)
    parser.add_argument("--frames", type=int, default=300)

    def work(args: argparse.Namespace) -> None:
        kit = ICTFaceKit(args.ict)
        if args.captures_dir:
            write_capture(kit, args.captures_dir, args.frames)
        if args.targets_dir:
            write_targets(kit, args.targets_dir)

    return run_stage(parser, argv, work, errors=(FileNotFoundError,))


if __name__ == "__main__":
    exit_now(main())
