"""2D analogy across people with a known answer: ICT FaceKit heads rendered as photos.

Each person is an ICT identity rendered with Open3D's offscreen renderer, one
camera and one shading for all: skin with a procedural albedo (mottling, spots,
brows and lips: appearance, not shading alone), sclera, iris and pupil, teeth,
gums and tongue, and the mouth socket. The transparent eye meshes (lacrimal
fluid, eye blend, occlusion) and the lashes (strips of an alpha texture) are
left out, as a renderer without their shaders draws them as opaque black bands.
Person A's neutral and expression photos are mapped onto person B's neutral
photo; B's own render at the same expression weights is the answer. ICT's gaze
shapes move the lids only, so a look to the side also turns the eyeballs, about
their centres.

Landmarks are the model's 68 landmark vertices and the irises' centres projected
through the camera (exact: what is measured is the method, not a detector). Scores are PSNR and
SSIM of the luminance (``stages.evaluation.metrics.image_scores``) in three
regions of the answer: the face (the landmarks' hull), the eyes (each eye's six
points, grown by 40 % of the eye's width) and the mouth (the outer lip, grown
by 15 % of its width).

Used by ``benchmarks/bench_2d.py`` (``--ict``) and the tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from stages.core.landmarks import Landmarks
from stages.core.mesh_io import Mesh
from stages.core.parts import obj_face_names, sub_mesh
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
REGIONS = ("face", "eyes", "mouth")


@dataclass
class Photo:
    image: np.ndarray  # (SIZE, SIZE, 3) float32 in [0, 1]
    landmarks: Landmarks  # the 68 points, in pixels


class RenderedHeads:
    """Renders ICT identities at expression weights, one camera and one shading for all."""

    def __init__(self, kit: ICTFaceKit, size: int = SIZE):
        self.kit, self.size = kit, size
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
        centre = marks.mean(0) + [0.0, 0.05 * span, 0.0]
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
            offsets = rest[eyeball] - sphere_centre(rest[self.part_of_vertex == sclera])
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
            centre = sphere_centre(ball)
            radius = np.linalg.norm(ball - centre, axis=1).max()  # to the cornea's front
            vertices[eye] = (vertices[eye] - centre) @ yaw_matrix(yaw).T + centre
            irises[name] = centre + yaw_matrix(yaw) @ [0.0, 0.0, radius]  # the eyes look along +z
        return vertices, irises

    def pixels(self, points: np.ndarray) -> np.ndarray:
        centre, right, up, _, span = self.camera
        offset = np.atleast_2d(points) - centre
        return np.stack([offset @ right / span + 0.5, 0.5 - offset @ up / span], 1) * self.size

    def photo(self, person: str, expression: str) -> Photo:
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


def sphere_centre(points: np.ndarray) -> np.ndarray:
    """The least-squares sphere's centre: |p|^2 = 2 c.p + (r^2 - |c|^2), linear in c."""
    a = np.column_stack([2 * points, np.ones(len(points))])
    solution = np.linalg.lstsq(a, (points**2).sum(1), rcond=None)[0]
    return solution[:3]


def yaw_matrix(degrees: float) -> np.ndarray:
    """A turn about the vertical axis; + turns the front (+z) towards +x, the subject's left."""
    t = np.radians(degrees)
    return np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])


def region_masks(landmarks: Landmarks, shape: tuple[int, int]) -> dict[str, np.ndarray]:
    """Face, eyes and mouth of a photo, from its 68 points (see the module docstring)."""
    import cv2

    points = landmarks.points

    def hull(indices, grow: float = 0.0) -> np.ndarray:
        mask = np.zeros(shape, np.uint8)
        cv2.fillConvexPoly(mask, cv2.convexHull(points[indices].astype(np.float32)).astype(np.int32), 1)
        radius = int(round(grow * np.ptp(points[indices, 0])))
        if radius:
            mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1,) * 2))
        return mask.astype(bool)

    return {
        "face": hull(np.arange(68)),
        "eyes": hull(np.arange(36, 42), 0.4) | hull(np.arange(42, 48), 0.4),
        "mouth": hull(np.arange(48, 60), 0.15),
    }


def transfer_scores(source: Photo, expressive: Photo, target: Photo, truth: Photo) -> dict[str, dict]:
    """Method -> region -> (PSNR, SSIM) of A's expression mapped onto B, against B's own; and the images."""
    from stages.analogy2d import eri_appearance, fill_openings, frame_geometry, vtc_appearance
    from stages.evaluation.metrics import image_scores

    geometry = frame_geometry(source.image, source.landmarks, expressive.image, expressive.landmarks,
                              target.image, target.landmarks)  # fmt: skip
    vtc = vtc_appearance(geometry)
    results = {
        "vtc": fill_openings(vtc, geometry),  # what the 2D stage writes (stages.analogy2d.analogy)
        "eri": fill_openings(eri_appearance(geometry), geometry),
        "vtc without openings": vtc,
        "warp": geometry.target_warped,
        "nothing": target.image,
    }
    masks = region_masks(truth.landmarks, truth.image.shape[:2])
    scores = {}
    for method, image in results.items():
        scores[method] = {}
        for region, mask in masks.items():
            figures = image_scores(np.clip(image, 0, 1), truth.image, mask)
            scores[method][region] = (figures["psnr"], figures["ssim"])
    return {"scores": scores, "images": results}


METHODS = ("vtc", "eri", "vtc without openings", "warp", "nothing")
COLUMNS = ["expression", "method"] + [f"{region} {figure}" for region in REGIONS
                                      for figure in ("PSNR mean", "PSNR worst", "SSIM mean")]  # fmt: skip


def known_answer_experiment(kit: ICTFaceKit, picture=None, pairs=PAIRS, expressions=tuple(EXPRESSIONS)):
    """Every pair at every expression: rows of COLUMNS (the worst over the pairs beside the mean), and
    with ``picture`` (a path) a sheet of each expression's worst pair for VTC in the face."""
    heads = RenderedHeads(kit)
    people = sorted({p for pair in pairs for p in pair})
    photos = {(p, e): heads.photo(p, e) for p in people for e in ("neutral", *expressions)}
    rows, sheet = [], []
    for expression in expressions:
        by_method = {m: {r: [] for r in REGIONS} for m in METHODS}
        worst = None
        for a, b in pairs:
            out = transfer_scores(photos[a, "neutral"], photos[a, expression], photos[b, "neutral"],
                                  photos[b, expression])  # fmt: skip
            for method in METHODS:
                for region in REGIONS:
                    by_method[method][region].append(out["scores"][method][region])
            face_psnr = out["scores"]["vtc"]["face"][0]
            if worst is None or face_psnr < worst[0]:
                worst = (face_psnr, a, b, out["images"])
        for method in METHODS:
            row = [expression, method]
            for region in REGIONS:
                psnr, ssim = np.array(by_method[method][region]).T
                row += [
                    round(float(psnr.mean()), 2),
                    round(float(psnr.min()), 2),
                    round(float(ssim.mean()), 3),
                ]
            rows.append(row)
        _, a, b, images = worst
        faces = "; ".join(f"{r[1]} face {r[2]:.2f} dB (worst {r[3]:.2f})" for r in rows[-len(METHODS) :])
        print(f"{expression}: {faces}; VTC's worst pair {a} -> {b}")
        sheet.append(((a, b, expression), [photos[a, "neutral"].image, photos[a, expression].image,
                      photos[b, "neutral"].image, images["warp"], images["eri"], images["vtc"],
                      photos[b, expression].image]))  # fmt: skip
    if picture is not None:
        write_sheet(sheet, picture)
    return rows


def write_sheet(sheet, path) -> None:
    from pathlib import Path

    from stages.evaluation.pictures import side_by_side, to_uint8, write_png

    labels = ["A neutral", "A {e}", "B neutral", "warp", "ERI", "VTC", "B {e} (answer)"]
    rows = []
    for (a, b, expression), images in sheet:
        names = [label.format(e=expression) for label in labels]
        names[0], names[2] = f"A = {a}", f"B = {b}"
        rows.append(side_by_side([to_uint8(np.clip(i, 0, 1)) for i in images], names, 200))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_png(Path(path), np.concatenate(rows, axis=0))
