"""2D inputs with a known answer across people: ICT FaceKit heads rendered as photos.

Each person is an ICT identity rendered with Open3D's offscreen renderer, one
camera and one shading for all: skin with a procedural albedo (mottling, spots,
brows and lips: appearance, not shading alone), sclera, iris and pupil, teeth,
gums and tongue, and the mouth socket. The transparent eye meshes (lacrimal
fluid, eye blend, occlusion) and the lashes (strips of an alpha texture) are
left out, as a renderer without their shaders draws them as opaque black bands.
ICT's gaze shapes move the lids only, so a look to the side also turns the
eyeballs, about their centres. Landmarks are the model's 68 landmark vertices
and the irises' centres projected through the camera (exact: what is measured
is the method, not a detector).

As workflow inputs (``inputs: ict_photos``, config/ict_photos.yaml): each
capture person A (``actor_<id>``) is its neutral photo and one frame per
expression; each target person B (``person_<id>``) its neutral photo and, for
each capture it is paired with, B's own render of every expression as the
reference. Every photo has its landmarks beside it.
``benchmarks/rendered_heads.py`` scores the same renders in-process by region.

    python -m stages.datasets.ict_photos --ict ../shared/data/ict-facekit --captures-dir C --targets-dir T
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.landmarks import Landmarks, write_landmarks
from stages.core.mesh_io import Mesh
from stages.core.parts import obj_face_names, sphere_fit, sub_mesh
from stages.datasets.ict_facekit import MOUTH_SOCKET_VERTICES, ICTFaceKit

PEOPLE = ("identity001", "identity003", "identity005", "identity007", "identity009")
PAIRS = [("identity001", "identity003"), ("identity003", "identity005"), ("identity005", "identity007"),
         ("identity007", "identity009"), ("identity009", "identity001"), ("identity001", "identity005"),
         ("identity003", "identity007"), ("identity005", "identity009")]  # fmt: skip
GAZE_DEGREES = 20.0  # a look to the side turns both eyeballs this far
EXPRESSIONS = {  # name: (ICT expression weights, gaze yaw in degrees, + to the subject's left)
    "jaw_open": ({"jawOpen": 0.8}, 0.0),
    "blink": ({"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}, 0.0),
    "smile": ({"mouthSmile_L": 1.0, "mouthSmile_R": 1.0}, 0.0),
    "brows": ({"browInnerUp_L": 1.0, "browInnerUp_R": 1.0, "browOuterUp_L": 1.0, "browOuterUp_R": 1.0}, 0.0),
    "look_left": ({"eyeLookOut_L": 1.0, "eyeLookIn_R": 1.0}, GAZE_DEGREES),
    "smile_open": ({"mouthSmile_L": 0.8, "mouthSmile_R": 0.8, "jawOpen": 0.5}, 0.0),
}
SIZE = 384
HIDDEN_PARTS = ("M_LacrimalFluid", "M_EyeBlend", "M_EyeOcclusion", "M_EyeLashes")
COLOURS = {  # albedo per part (RGB in [0, 1]); the skin's is procedural (skin_albedo)
    "M_GumsTongue": (0.72, 0.33, 0.33),
    "M_Teeth": (0.93, 0.91, 0.84),
    "M_ScleraLeft": (0.94, 0.93, 0.90),
    "M_ScleraRight": (0.94, 0.93, 0.90),
    "M_IrisLeft": (0.25, 0.35, 0.45),
    "M_IrisRight": (0.25, 0.35, 0.45),
}
SOCKET_COLOUR = (0.30, 0.08, 0.08)
PUPIL_COLOUR = (0.04, 0.03, 0.03)
IRIS_DEGREES, PUPIL_DEGREES = 24.0, 9.0  # half-angles on the eyeball, from its axis


@dataclass
class Photo:
    image: np.ndarray  # (SIZE, SIZE, 3) float32 in [0, 1]
    landmarks: Landmarks  # the 68 points, in pixels


class RenderedHeads:
    """Renders ICT identities at expression weights, one camera and one shading for all."""

    def __init__(self, kit: ICTFaceKit, size: int = SIZE):
        self.kit, self.size = kit, size
        self.photos: dict[tuple[str, str], Photo] = {}
        names = np.array(obj_face_names(kit.model_dir / "generic_neutral_mesh.obj"))
        mesh = kit.neutral
        corner_face = np.repeat(np.arange(mesh.n_faces), mesh.face_vertex_counts)
        self.part_of_vertex = np.empty(mesh.n_vertices, dtype=object)
        self.part_of_vertex[mesh.face_vertex_indices] = names[corner_face]
        shown = ~np.isin(self.part_of_vertex, HIDDEN_PARTS)
        self.shown = np.flatnonzero(shown)
        # one camera: framed on the generic face's landmarks, from the front
        marks = mesh.vertices[kit.info["idx_to_landmark_verts"]]
        span = 1.35 * np.ptp(marks[:, 0])
        # lowered so that every person's landmarks stay inside at every expression, the open jaw's chin
        # too (20 pixels of margin or more at 384)
        centre = marks.mean(0) - [0.0, 0.065 * span, 0.0]
        self.camera = (centre, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), span)

    @cached_property
    def albedo(self) -> np.ndarray:
        """Per vertex of the model, its colour: the skin's procedural, the parts' flat."""
        colours = skin_albedo(self.kit)
        for part, colour in COLOURS.items():
            colours[self.part_of_vertex == part] = colour
        colours[MOUTH_SOCKET_VERTICES] = SOCKET_COLOUR
        rest = self.kit.neutral.vertices
        for sclera, iris in (("M_ScleraLeft", "M_IrisLeft"), ("M_ScleraRight", "M_IrisRight")):
            # the sclera's cornea covers the iris (a shell, textured in ICT), and drawn opaque it would
            # hide it: colour the eyeball by the angle from its forward axis (ICT's eyes look ahead)
            eyeball = np.flatnonzero(np.isin(self.part_of_vertex, (sclera, iris)))
            offsets = rest[eyeball] - sphere_fit(rest[self.part_of_vertex == sclera])[0]
            angle = np.degrees(np.arccos(np.clip(offsets[:, 2] / np.linalg.norm(offsets, axis=1), -1, 1)))
            colours[eyeball[angle < IRIS_DEGREES]] = COLOURS[iris]
            colours[eyeball[angle < PUPIL_DEGREES]] = PUPIL_COLOUR
        return colours

    def vertices(self, person: str, expression: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The head's vertices, and each iris' centre (``iris_right``: the subject's right, at -x)."""
        weights, yaw = EXPRESSIONS[expression] if expression != "neutral" else ({}, 0.0)
        vertices = self.kit.vertices(identity={person: 1.0}, expression=weights)
        irises = {}
        for name, sclera, iris in (("iris_left", "M_ScleraLeft", "M_IrisLeft"),
                                   ("iris_right", "M_ScleraRight", "M_IrisRight")):  # fmt: skip
            eye = np.isin(self.part_of_vertex, (sclera, iris))
            ball = vertices[self.part_of_vertex == sclera]
            centre = sphere_fit(ball)[0]
            radius = np.linalg.norm(ball - centre, axis=1).max()  # to the cornea's front
            vertices[eye] = (vertices[eye] - centre) @ yaw_matrix(yaw).T + centre
            irises[name] = centre + yaw_matrix(yaw) @ [0.0, 0.0, radius]  # the eyes look along +z
        return vertices, irises

    def pixels(self, points: np.ndarray) -> np.ndarray:
        centre, right, up, _, span = self.camera
        offset = np.atleast_2d(points) - centre
        return np.stack([offset @ right / span + 0.5, 0.5 - offset @ up / span], 1) * self.size

    def photo(self, person: str, expression: str) -> Photo:
        """The person's render at the expression (each rendered once per RenderedHeads)."""
        if (person, expression) not in self.photos:
            self.photos[person, expression] = self.render(person, expression)
        return self.photos[person, expression]

    def render(self, person: str, expression: str) -> Photo:
        from stages.core.render import render_front

        vertices, irises = self.vertices(person, expression)
        mesh, _ = sub_mesh(self.kit.neutral.with_vertices(vertices), self.shown)
        bare = Mesh(mesh.vertices, mesh.face_vertex_counts, mesh.face_vertex_indices)
        centre, right, up, front, span = self.camera
        image, _ = render_front(bare, front, up, self.size, (centre, span), colours=self.albedo[self.shown])
        marks = self.pixels(vertices[self.kit.info["idx_to_landmark_verts"]])
        return Photo(image.astype(np.float32) / 255,
                     Landmarks(marks, {name: self.pixels(p)[0] for name, p in irises.items()}))  # fmt: skip


def skin_albedo(kit: ICTFaceKit) -> np.ndarray:
    """A skin tone with mottling and spots that move with the skin, redder lips and darker brows.

    Fixed by a seed, on the generic neutral's positions (so every identity has the same pattern at
    corresponding places, as the model's vertices correspond)."""
    import cv2

    rest = kit.neutral.vertices
    rng = np.random.default_rng(7)
    tone = np.array([0.80, 0.60, 0.50])
    mottling = np.zeros(len(rest))
    for wavelength, amplitude in ((2.5, 0.035), (1.0, 0.025), (0.5, 0.02)):
        for _ in range(4):
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            mottling += amplitude * np.sin(
                2 * np.pi * rest @ direction / wavelength + rng.uniform(0, 2 * np.pi)
            )
    colours = tone[None] * (1 + mottling)[:, None]
    marks = rest[kit.info["idx_to_landmark_verts"]]
    face = rest[:, 2] > marks[:, 2].min() - 2.0
    spots = marks.min(0) + rng.uniform(size=(80, 3)) * np.ptp(marks, axis=0)
    for spot in spots:  # small darker spots (freckles, moles) over the face
        near = np.linalg.norm(rest[:, :2] - spot[:2], axis=1) < 0.25
        colours[near & face] *= (0.85, 0.80, 0.78)
    brows = np.concatenate([np.linspace(marks[k], marks[k + 1], 8) for k in range(17, 26) if k != 21])
    near_brow = distance_to(rest, brows + [0, 0.15, 0]) < 0.45
    colours[near_brow & face] = (0.28, 0.19, 0.13)
    outer_lip = marks[48:60, :2].astype(np.float32)
    inside = np.array([cv2.pointPolygonTest(outer_lip, tuple(map(float, p)), True) for p in rest[:, :2]])
    colours[(inside > -0.15) & face] = (0.70, 0.36, 0.36)
    return np.clip(colours, 0, 1)


def distance_to(points: np.ndarray, samples: np.ndarray) -> np.ndarray:
    from scipy.spatial import cKDTree

    return cKDTree(samples).query(points)[0]


def yaw_matrix(degrees: float) -> np.ndarray:
    """A turn about the vertical axis; + turns the front (+z) towards +x, the subject's left."""
    t = np.radians(degrees)
    return np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])


# -- as workflow inputs ----------------------------------------------------------------------------


def capture_name(person: str) -> str:
    return f"actor_{person[-3:]}"


def target_name(person: str) -> str:
    return f"person_{person[-3:]}"


def capture_paths(captures_dir: Path, pairs=PAIRS) -> dict[str, tuple[Path, list[Path]]]:
    return {
        capture_name(a): (
            captures_dir / capture_name(a) / "neutral.png",
            [captures_dir / capture_name(a) / "frames" / f"{e}.png" for e in EXPRESSIONS],
        )
        for a in dict.fromkeys(a for a, _ in pairs)
    }


def target_paths(targets_dir: Path, pairs=PAIRS) -> dict[str, Path]:
    return {
        target_name(b): targets_dir / target_name(b) / "neutral.png"
        for b in dict.fromkeys(b for _, b in pairs)
    }


def reference_paths(targets_dir: Path, pairs=PAIRS) -> dict[tuple[str, str], list[Path]]:
    return {
        (capture_name(a), target_name(b)): [
            targets_dir / target_name(b) / "reference" / capture_name(a) / f"{e}.png" for e in EXPRESSIONS
        ]
        for a, b in pairs
    }


def landmarks_path(photo: Path) -> Path:
    """Where a photo's landmarks go: landmarks.json beside a neutral, <stem>.landmarks.json otherwise."""
    return (
        photo.with_name("landmarks.json") if photo.stem == "neutral" else photo.with_suffix(".landmarks.json")
    )


def landmark_paths(captures_dir: Path, targets_dir: Path, pairs=PAIRS) -> list[Path]:
    captures = capture_paths(captures_dir, pairs).values()
    photos = [neutral for neutral, _ in captures] + [f for _, frames in captures for f in frames]
    photos += list(target_paths(targets_dir, pairs).values())
    photos += [r for refs in reference_paths(targets_dir, pairs).values() for r in refs]
    return [landmarks_path(p) for p in photos]


def write_inputs(heads: RenderedHeads, captures_dir: Path, targets_dir: Path, pairs=PAIRS) -> None:
    """Every photo of ``capture_paths``, ``target_paths`` and ``reference_paths``, each with its landmarks;
    each (person, expression) rendered once."""
    from stages.core.image_io import write_image

    person = {capture_name(a): a for a, _ in pairs} | {target_name(b): b for _, b in pairs}
    photos: dict[tuple[str, str], list[Path]] = {}
    for capture, (neutral, frames) in capture_paths(captures_dir, pairs).items():
        photos.setdefault((person[capture], "neutral"), []).append(neutral)
        for expression, frame in zip(EXPRESSIONS, frames, strict=True):
            photos.setdefault((person[capture], expression), []).append(frame)
    for target, neutral in target_paths(targets_dir, pairs).items():
        photos.setdefault((person[target], "neutral"), []).append(neutral)
    for (_, target), references in reference_paths(targets_dir, pairs).items():
        for expression, reference in zip(EXPRESSIONS, references, strict=True):
            photos.setdefault((person[target], expression), []).append(reference)
    for (who, expression), paths in photos.items():
        photo = heads.photo(who, expression)
        for path in paths:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_image(path, photo.image)
            write_landmarks(photo.landmarks, landmarks_path(path))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.datasets.ict_photos", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "--ict", required=True, type=Path, help="the ICT FaceKit folder (holding FaceXModel/)"
    )
    parser.add_argument("--captures-dir", required=True, type=Path)
    parser.add_argument("--targets-dir", required=True, type=Path)

    def work(args: argparse.Namespace) -> None:
        write_inputs(RenderedHeads(ICTFaceKit(args.ict)), args.captures_dir, args.targets_dir)
        print(f"ICT photos: {len(PAIRS)} pairs, {len(EXPRESSIONS)} expressions", file=sys.stderr)

    return run_stage(parser, argv, work, errors=(FileNotFoundError,))


if __name__ == "__main__":
    exit_now(main())
