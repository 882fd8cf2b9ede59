"""Whole-head captures and characters built from the ICT FaceKit model, as a user's folders.

Two captures of one actor: ``actor_parts``, its whole head (skin, eyeballs,
teeth, gums and tongue, lashes and eye meshes: the model's 17 groups) and
``actor_skin``, the same actor as skin only (the face region, head and neck:
what a 4D capture delivers). Each has six frames: rest, a jaw open, a blink,
a look to the side, a smile with the brows up and a mix of them.

Eight targets, each a whole head of an identity mix (weights up to 1.2 in
magnitude): six on the model's own mesh (its OBJ with groups and UVs) and two
whose skin is remeshed to another topology (triangles, then quads) while the
eyes, teeth, gums and lashes keep theirs. Every target holds the known answer
``T + (S' - S)`` for both captures; on a remeshed skin, each new vertex
follows the model's surface point it was made at.

    python -m stages.datasets.ict_whole_heads --ict ../shared/data/ict-facekit \\
        --captures-dir C --targets-dir T
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.landmarks import Landmarks, closest_points, write_landmarks
from stages.core.mesh_io import Mesh, MeshWriter, write_mesh
from stages.core.part_motion import SurfacePoints
from stages.core.parts import obj_face_names, sub_mesh
from stages.datasets.ict_capture import ACTOR
from stages.datasets.ict_facekit import ICTFaceKit
from stages.datasets.remesh import remesh

SKIN_VERTICES = 14062  # the model's skin: face, head and neck, mouth socket, eye sockets
CAPTURED_SKIN = np.arange(11248)  # what a skin-only capture holds: the face region, head and neck
CAPTURES = {"actor_parts": True, "actor_skin": False}  # name: whether it has every part
FRAMES = {
    "f0_rest": {},
    "f1_jaw_open": {"jawOpen": 1.0},
    "f2_blink": {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0},
    "f3_look_left": {"eyeLookOut_L": 1.0, "eyeLookIn_R": 1.0},
    "f4_smile_brows": {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0, "browInnerUp_L": 1.0, "browInnerUp_R": 1.0},
    "f5_mix": {"jawOpen": 0.6, "mouthSmile_L": 0.7, "eyeBlink_R": 0.8, "browInnerUp_L": 0.5,
               "eyeLookUp_L": 0.5, "eyeLookUp_R": 0.5},
}  # fmt: skip
TARGETS = {  # name: (identity weights, remeshing of the skin: None, "triangles" or "quads")
    "head_b": ({"identity002": 1.4, "identity005": -1.0, "identity008": 0.6}, None),
    "head_c": ({"identity001": -0.9, "identity009": 1.1, "identity003": 0.8}, None),
    "head_d": ({"identity000": -1.2, "identity006": 1.0, "identity004": 0.9}, None),
    "head_e": ({"identity007": 1.2, "identity002": -1.1, "identity009": -0.6}, None),
    "head_f": ({"identity003": 1.2, "identity008": -1.2}, None),
    "head_g": ({"identity005": 0.8, "identity006": -0.9, "identity001": 1.0, "identity004": -0.5}, None),
    "head_h_remeshed": ({"identity009": -1.2, "identity000": 0.7, "identity007": 0.6}, "triangles"),
    "head_i_remeshed": ({"identity004": 1.1, "identity001": 0.6, "identity008": -0.8}, "quads"),
}


@dataclass
class WholeHead:
    """A target whole head: its mesh and face names, and how its vertices follow the model's."""

    mesh: Mesh
    face_names: list[str]
    follows: SurfacePoints | None  # the remeshed skin's points on the model's skin; None: the model's mesh

    def of_model(self, model_vertices: np.ndarray) -> np.ndarray:
        """This head's vertices where the model's vertices are ``model_vertices``."""
        if self.follows is None:
            return model_vertices
        skin = self.follows.on(model_vertices[None])[0]
        return np.concatenate([skin, model_vertices[SKIN_VERTICES:]])


def whole_head(kit: ICTFaceKit, identity: dict[str, float], remeshing: str | None) -> WholeHead:
    model = kit.neutral.with_vertices(kit.vertices(identity=identity))
    names = obj_face_names(kit.model_dir / "generic_neutral_mesh.obj")
    if remeshing is None:
        return WholeHead(model, names, None)
    skin, _ = sub_mesh(model, np.arange(SKIN_VERTICES))
    new_skin = remesh(skin, edge_fraction=0.9, quads=remeshing == "quads")
    _, corners, weights = closest_points(skin, new_skin.vertices)  # where each new vertex was made
    skin_faces = model.face_vertex_indices[model.face_starts] < SKIN_VERTICES
    counts = model.face_vertex_counts[~skin_faces]
    corner_of_face = np.repeat(~skin_faces, model.face_vertex_counts)
    rest = model.face_vertex_indices[corner_of_face] - SKIN_VERTICES + new_skin.n_vertices
    mesh = Mesh(
        np.concatenate([new_skin.vertices, model.vertices[SKIN_VERTICES:]]),
        np.concatenate([new_skin.face_vertex_counts, counts]),
        np.concatenate([new_skin.face_vertex_indices, rest]),
    )
    kept_names = [name for name, is_skin in zip(names, skin_faces, strict=True) if not is_skin]
    return WholeHead(mesh, ["M_Face"] * new_skin.n_faces + kept_names, SurfacePoints(corners, weights))


def write_named_obj(mesh: Mesh, face_names: list[str], path: Path) -> None:
    """An OBJ whose faces carry their part's name (``usemtl``), as DCCs export characters."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    current = None
    for face, name in enumerate(face_names):
        if name != current:
            lines.append(f"usemtl {name}")
            current = name
        start, count = mesh.face_starts[face], mesh.face_vertex_counts[face]
        lines.append("f " + " ".join(str(v + 1) for v in mesh.face_vertex_indices[start : start + count]))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def write_model_obj(kit: ICTFaceKit, vertices: np.ndarray, path: Path) -> None:
    """The model's own OBJ (groups, UVs) with other vertex positions."""
    lines = (kit.model_dir / "generic_neutral_mesh.obj").read_text().splitlines()
    rows = iter(vertices)
    for k, line in enumerate(lines):
        if line.startswith("v "):
            x, y, z = next(rows)
            lines[k] = f"v {x:.9g} {y:.9g} {z:.9g}"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def bare(mesh: Mesh) -> Mesh:
    return Mesh(mesh.vertices, mesh.face_vertex_counts, mesh.face_vertex_indices)


def landmarks_of(kit: ICTFaceKit, model_vertices: np.ndarray, mesh: Mesh) -> Landmarks:
    """The model's 68 landmark vertices, on ``mesh``'s surface."""
    points = model_vertices[kit.info["idx_to_landmark_verts"]]
    return Landmarks(closest_points(mesh, points)[0])


def write_captures(kit: ICTFaceKit, captures_dir: Path) -> None:
    head = kit.neutral.with_vertices(kit.vertices(identity=ACTOR))
    for name, whole in CAPTURES.items():
        folder = captures_dir / name
        mesh = head if whole else sub_mesh(head, CAPTURED_SKIN)[0]
        if whole:
            write_model_obj(kit, head.vertices, folder / "neutral.obj")
        else:
            write_mesh(mesh, folder / "neutral.obj")
        write_landmarks(landmarks_of(kit, head.vertices, mesh), folder / "landmarks.json")
        writer = MeshWriter(bare(mesh), ".ply")
        (folder / "frames").mkdir(parents=True, exist_ok=True)
        for frame, weights in FRAMES.items():
            moved = kit.vertices(identity=ACTOR, expression=weights)[: mesh.n_vertices]
            writer.write(moved, folder / "frames" / f"{frame}.ply")


def write_targets(kit: ICTFaceKit, targets_dir: Path) -> None:
    for name, (identity, remeshing) in TARGETS.items():
        folder = targets_dir / name
        made = whole_head(kit, identity, remeshing)
        model = kit.vertices(identity=identity)
        if remeshing is None:
            write_model_obj(kit, model, folder / "neutral.obj")
        else:
            write_named_obj(made.mesh, made.face_names, folder / "neutral.obj")
        write_landmarks(landmarks_of(kit, model, made.mesh), folder / "landmarks.json")
        writer = MeshWriter(bare(made.mesh), ".ply")
        for capture in CAPTURES:
            (folder / "reference" / capture).mkdir(parents=True, exist_ok=True)
            for frame, weights in FRAMES.items():
                moved = made.of_model(kit.vertices(identity=identity, expression=weights))
                writer.write(moved, folder / "reference" / capture / f"{frame}.ply")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.datasets.ict_whole_heads", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--ict", required=True, type=Path, help="the ICT FaceKit folder (with FaceXModel/)")
    parser.add_argument("--captures-dir", required=True, type=Path)
    parser.add_argument("--targets-dir", required=True, type=Path)

    def work(args: argparse.Namespace) -> None:
        kit = ICTFaceKit(args.ict)
        write_captures(kit, args.captures_dir)
        write_targets(kit, args.targets_dir)

    return run_stage(parser, argv, work, errors=(FileNotFoundError, ValueError))


if __name__ == "__main__":
    exit_now(main())
