"""The demo (``inputs: demo``): real faces, from the small sample shipped in stages/datasets/demo_sample/.

3D: ICT FaceKit's face region (MIT; 9.4k vertices, mostly quads, with UVs).
The actor is the ICT capture's actor (stages/datasets/ict_capture.py) giving a
``--frames`` performance of blinks, jaw opening, smiles, brow raises and a
pucker (the ICT capture's own weights), and its shape set: the nine
expressions that performance mixes, so the demo makes a rig too. The targets
are two other people: ``ict_b`` on the model's mesh (OBJ, with UVs) and
``ict_c_remeshed`` remeshed to triangles (PLY), another topology. Landmarks
come from the model's 68 landmark vertices.

2D: two people of the Face Research Lab London Set (CC BY 4.0, DeBruine &
Jones 2017): person 001's neutral and smiling photos are the capture, person
002's neutral photo the target and 002's smile its reference. No landmark
file is given: the workflow detects them (MediaPipe FaceMesh, shipped).

The sample was made by ``workflow/scripts/make_demo_sample.py`` from
../shared/data; its licences are beside it. The synthetic faces of
stages/datasets/demo.py stay for the tests.

    python -m stages.datasets.sample_demo --captures-dir C --targets-dir T [--frames 30]
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now
from stages.core.landmarks import Landmarks, closest_points, write_landmarks
from stages.core.mesh_io import Mesh, MeshWriter, write_mesh
from stages.datasets.ict_capture import performance_weights
from stages.datasets.remesh import remesh

SAMPLE = Path(__file__).resolve().parent / "demo_sample"
CAPTURE = "actor"
TARGETS = {"ict_b": ".obj", "ict_c_remeshed": ".ply"}
REMESHED = "ict_c_remeshed"
PHOTO_CAPTURE = "actor_photos"
PHOTO_TARGET = "london_002"
PHOTO_FRAME = "smile"


class Sample:
    """The shipped ICT FaceKit sample: the face region's topology and UVs, three people, nine offsets."""

    def __init__(self, path: Path = SAMPLE / "ict_face.npz"):
        with np.load(path) as data:
            self.topology = Mesh(
                data["neutrals"][0].astype(np.float64),
                data["face_vertex_counts"].astype(np.int64),
                data["face_vertex_indices"].astype(np.int64),
                data["corner_uvs"].astype(np.float64),
            )
            self.people = {
                str(p): v.astype(np.float64) for p, v in zip(data["people"], data["neutrals"], strict=True)
            }
            self.offsets = {
                str(e): o.astype(np.float64)
                for e, o in zip(data["expressions"], data["offsets"], strict=True)
            }
            self.landmark_vertices = data["landmark_vertices"].astype(np.int64)

    def person(self, name: str) -> Mesh:
        return self.topology.with_vertices(self.people[name])

    def landmarks(self, mesh: Mesh) -> Landmarks:
        return Landmarks(mesh.vertices[self.landmark_vertices])


def frame_names(n_frames: int) -> list[str]:
    return [f"f{k:04d}" for k in range(n_frames)]


def shape_names() -> list[str]:
    with np.load(SAMPLE / "ict_face.npz") as data:
        return sorted(str(e) for e in data["expressions"])


def write_capture(sample: Sample, captures_dir: Path, n_frames: int) -> None:
    folder = captures_dir / CAPTURE
    for sub in ("frames", "shapes"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    actor = sample.person("actor")
    write_mesh(actor, folder / "neutral.obj")
    write_landmarks(sample.landmarks(actor), folder / "landmarks.json")
    bare = Mesh(actor.vertices, actor.face_vertex_counts, actor.face_vertex_indices)
    writer = MeshWriter(bare, ".ply")  # frames need no UVs: binary PLY is exact and quick to read
    for name, weights in zip(frame_names(n_frames), performance_weights(n_frames), strict=True):
        vertices = actor.vertices + sum(w * sample.offsets[e] for e, w in weights.items())
        writer.write(vertices, folder / "frames" / f"{name}.ply")
    for name, offset in sample.offsets.items():
        writer.write(actor.vertices + offset, folder / "shapes" / f"{name}.ply")


def write_targets(sample: Sample, targets_dir: Path) -> None:
    for name, suffix in TARGETS.items():
        person = sample.person(name)
        landmarks = sample.landmarks(person)
        if name == REMESHED:
            person = remesh(person, edge_fraction=0.9)  # a triangle mesh: another topology
            landmarks = Landmarks(closest_points(person, landmarks.points)[0])
        (targets_dir / name).mkdir(parents=True, exist_ok=True)
        write_mesh(person, targets_dir / name / f"neutral{suffix}")
        write_landmarks(landmarks, targets_dir / name / "landmarks.json")


def photo_paths(captures_dir: Path, targets_dir: Path) -> dict[str, Path]:
    """Where the demo's photos go, by what they are."""
    return {
        "capture": captures_dir / PHOTO_CAPTURE / "neutral.jpg",
        "frame": captures_dir / PHOTO_CAPTURE / "frames" / f"{PHOTO_FRAME}.jpg",
        "target": targets_dir / PHOTO_TARGET / "neutral.jpg",
        "reference": targets_dir / PHOTO_TARGET / "reference" / PHOTO_CAPTURE / f"{PHOTO_FRAME}.jpg",
    }


def write_photos(captures_dir: Path, targets_dir: Path) -> None:
    shipped = {
        "capture": "london_001_neutral.jpg",
        "frame": "london_001_smile.jpg",
        "target": "london_002_neutral.jpg",
        "reference": "london_002_smile.jpg",
    }
    for what, path in photo_paths(captures_dir, targets_dir).items():
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(SAMPLE / shipped[what], path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.datasets.sample_demo", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--captures-dir", required=True, type=Path)
    parser.add_argument("--targets-dir", required=True, type=Path)
    parser.add_argument("--frames", type=int, default=30, help="frames of the 3D performance")
    args = parser.parse_args(argv)
    sample = Sample()
    write_capture(sample, args.captures_dir, args.frames)
    write_targets(sample, args.targets_dir)
    write_photos(args.captures_dir, args.targets_dir)
    return 0


if __name__ == "__main__":
    exit_now(main())
