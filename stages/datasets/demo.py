"""Synthetic faces for the tests: made here, exact, quick (the demo itself uses real faces: sample_demo.py).

A face is a surface over parameters (theta, h): the point at angle theta
around a vertical axis and height h, at radius r(theta, h) built from smooth
bumps (brow ridge, eye sockets, nose, cheeks, lips, chin) whose sizes are the
person's proportions. Landmarks (68 iBUG points plus forehead and cheeks) are
placed in parameter space, so they lie exactly on the surface. An expression
is a displacement field over the same parameters: jaw drop, smile, brow raise
with forehead furrows (fine detail), blink. Units: centimetres.

    python -m stages.datasets.demo --captures-dir C --targets-dir T [--frames 30]

writes them in the folder layout the workflow reads (``inputs: folders``)::

    C/actor/neutral.obj, landmarks.json, frames/f0000.obj ..., shapes/smile.obj ...
    C/actor_photos/neutral.png, landmarks.json, frames/p0000.png, p0000.landmarks.json ...
    T/broad/neutral.obj, landmarks.json      (quads, other proportions)
    T/narrow/neutral.ply, landmarks.json     (triangles, other proportions)
    T/broad_photo/neutral.png, landmarks.json, reference/actor_photos/p0000.png ...
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now
from stages.core.landmarks import Landmarks, write_landmarks
from stages.core.mesh_io import Mesh, MeshWriter, write_mesh

THETA_MAX = 1.45  # radians either side of the face's front
H_MIN, H_MAX = -13.0, 11.0


@dataclass(frozen=True)
class Person:
    """Proportions of a synthetic face (centimetres, radians)."""

    radius: float = 8.0
    jaw_width: float = 0.9  # how far the jaw line reaches round, in radians
    eye_spacing: float = 0.36
    eye_height: float = 2.6
    nose_length: float = 4.2
    nose_height: float = 2.3
    mouth_height: float = -3.4
    mouth_width: float = 0.3
    chin_height: float = -8.4
    brow_ridge: float = 0.5


ACTOR = Person()
BROAD = replace(ACTOR, radius=8.8, jaw_width=0.98, eye_spacing=0.33, nose_length=3.8, nose_height=2.0,
                mouth_width=0.33, chin_height=-8.0, brow_ridge=0.7)  # fmt: skip
NARROW = replace(ACTOR, radius=7.4, jaw_width=0.82, eye_spacing=0.4, eye_height=2.9, nose_length=4.8,
                 nose_height=2.7, mouth_height=-3.8, mouth_width=0.27, chin_height=-9.0)  # fmt: skip


def _bump(theta, h, t0, h0, st, sh):
    return np.exp(-(((theta - t0) / st) ** 2) - ((h - h0) / sh) ** 2)


def radius_at(person: Person, theta: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The face surface: radius at parameters (theta, h)."""
    p = person
    r = p.radius * (1 - 0.12 * theta**2) * (1 - 0.002 * h**2)
    r += p.brow_ridge * _bump(theta, h, 0, p.eye_height + 1.6, 0.55, 0.9)
    for side in (-1, 1):
        r -= 0.7 * _bump(theta, h, side * p.eye_spacing, p.eye_height, 0.15, 0.9)  # eye socket
        r += 0.4 * _bump(theta, h, side * p.eye_spacing, p.eye_height, 0.09, 0.5)  # eyeball under the lid
        r += 0.6 * _bump(theta, h, side * 0.55, -0.8, 0.25, 1.6)  # cheek
    nose_tip = p.eye_height - p.nose_length
    along = np.clip((p.eye_height - h) / p.nose_length, 0, 1)
    r += p.nose_height * along**1.5 * np.exp(-((theta / (0.06 + 0.06 * along)) ** 2)) * (h > nose_tip - 0.6)
    r += p.nose_height * 0.35 * _bump(theta, h, 0, nose_tip, 0.13, 0.5)
    r += 0.5 * _bump(theta, h, 0, p.mouth_height, p.mouth_width, 0.6)  # lips
    r -= 0.25 * _bump(theta, h, 0, p.mouth_height, p.mouth_width * 0.8, 0.12)  # lip line
    r += 0.5 * _bump(theta, h, 0, p.chin_height + 1.2, 0.3, 1.0)  # chin
    jaw = np.clip((p.chin_height - h) / 4.0, 0, 1)
    return r * (1 - 0.25 * jaw)


def surface(person: Person, theta: np.ndarray, h: np.ndarray, dr: np.ndarray | float = 0.0) -> np.ndarray:
    r = radius_at(person, theta, h) + dr
    return np.stack([r * np.sin(theta), h, r * np.cos(theta)], axis=-1)


def landmark_parameters(p: Person) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(theta, h) of the 68 iBUG points and the extras."""
    t = np.linspace(0, np.pi, 17)
    jaw = np.stack(
        [-p.jaw_width * np.cos(t), p.eye_height - 1.0 - (p.eye_height - 1.0 - p.chin_height) * np.sin(t)], 1
    )
    brows = []
    for side in (-1, 1):
        ts = np.linspace(-0.17, 0.17, 5) * side
        brows.append(
            np.stack([side * p.eye_spacing + ts, p.eye_height + 1.5 + 0.3 * np.cos(ts / 0.17 * 1.2)], 1)
        )
    nose_tip = p.eye_height - p.nose_length
    bridge = np.stack([np.zeros(4), np.linspace(p.eye_height, nose_tip, 4)], 1)
    nose_base = np.stack(
        [np.linspace(-0.14, 0.14, 5), nose_tip - 0.5 + 0.15 * np.abs(np.linspace(-1, 1, 5))], 1
    )
    eyes = []
    for side in (-1, 1):
        a = np.array([0, 1, 2, 3, 4, 5]) * np.pi / 3
        eyes.append(
            np.stack([side * p.eye_spacing - side * 0.11 * np.cos(a), p.eye_height + 0.3 * np.sin(a)], 1)
        )
    a_outer = np.arange(12) * np.pi / 6
    outer = np.stack([-p.mouth_width * np.cos(a_outer), p.mouth_height + 0.6 * np.sin(a_outer)], 1)
    a_inner = np.arange(8) * np.pi / 4
    inner = np.stack([-0.7 * p.mouth_width * np.cos(a_inner), p.mouth_height + 0.2 * np.sin(a_inner)], 1)
    points = np.concatenate([jaw, *brows, bridge, nose_base, *eyes, outer, inner])
    extra = {
        "forehead": np.array([0.0, p.eye_height + 4.5]),
        "cheek_right": np.array([-0.55, -0.8]),
        "cheek_left": np.array([0.55, -0.8]),
    }
    return points, extra


def expression_field(p: Person, theta, h, weights: dict[str, float]):
    """Parameter displacement (d_theta, d_h) and radial offset of an expression."""
    d_theta = np.zeros_like(theta)
    d_h = np.zeros_like(h)
    d_r = np.zeros_like(h)
    jaw = weights.get("jaw_open", 0.0)
    if jaw:
        below = 1 / (1 + np.exp((h - p.mouth_height) / 0.5))  # lower face
        d_h -= jaw * 1.6 * below * np.exp(-((theta / 0.9) ** 2))
        d_r -= jaw * 0.4 * below * np.exp(-((theta / 0.9) ** 2))
    smile = weights.get("smile", 0.0)
    if smile:
        for side in (-1, 1):
            corner = _bump(theta, h, side * p.mouth_width, p.mouth_height, 0.2, 1.2)
            d_theta += smile * side * 0.06 * corner
            d_h += smile * 0.7 * corner
            d_r += smile * 0.3 * _bump(theta, h, side * 0.45, -1.5, 0.15, 0.8)  # cheek bulge, nasolabial fold
    brows = weights.get("brow_raise", 0.0)
    if brows:
        forehead = _bump(theta, h, 0, p.eye_height + 4.0, 0.6, 2.2)
        d_h += brows * 0.8 * _bump(theta, h, 0, p.eye_height + 2.0, 0.6, 1.5)
        d_r += brows * 0.12 * forehead * np.sin(2 * np.pi * (h - p.eye_height) / 0.9)  # furrows
    blink = weights.get("blink", 0.0)
    if blink:
        for side in (-1, 1):
            lid = _bump(theta, h, side * p.eye_spacing, p.eye_height + 0.25, 0.12, 0.25)
            d_h -= blink * 0.5 * lid
            d_r += blink * 0.15 * lid
    return d_theta, d_h, d_r


@dataclass
class SyntheticFace:
    person: Person
    theta: np.ndarray  # per vertex parameters
    h: np.ndarray
    mesh: Mesh

    def landmarks(self) -> Landmarks:
        points, extra = landmark_parameters(self.person)
        return Landmarks(
            surface(self.person, points[:, 0], points[:, 1]),
            {name: surface(self.person, *value) for name, value in extra.items()},
        )

    def expression(self, weights: dict[str, float]) -> np.ndarray:
        d_theta, d_h, d_r = expression_field(self.person, self.theta, self.h, weights)
        return surface(self.person, self.theta + d_theta, self.h + d_h, d_r)


def grid_face(
    person: Person, n_theta: int, n_h: int, triangles: bool = False, seed: int = 0
) -> SyntheticFace:
    """A face meshed on a (theta, h) grid, denser at the front, slightly jittered.

    The spacing varies and the jitter breaks the symmetry a perfectly regular
    lattice would have (which the VTC system cannot resolve, see stages.vtc).
    """
    rng = np.random.default_rng(seed)
    a = np.linspace(-1, 1, n_theta)
    theta_1d = THETA_MAX * (0.6 * a + 0.4 * a**3)
    h_1d = np.linspace(H_MIN, H_MAX, n_h)
    theta, h = np.meshgrid(theta_1d, h_1d, indexing="ij")
    step_t, step_h = np.diff(theta_1d).min(), np.diff(h_1d).min()
    inner = np.zeros_like(theta, dtype=bool)
    inner[1:-1, 1:-1] = True
    theta = theta + inner * rng.uniform(-0.1, 0.1, theta.shape) * step_t
    h = h + inner * rng.uniform(-0.1, 0.1, h.shape) * step_h
    theta, h = theta.ravel(), h.ravel()
    i, j = np.meshgrid(np.arange(n_theta - 1), np.arange(n_h - 1), indexing="ij")
    v00 = (i * n_h + j).ravel()
    quads = np.stack([v00, v00 + 1, v00 + n_h + 1, v00 + n_h], 1)  # outward-facing
    uv = np.stack([(theta / THETA_MAX + 1) / 2, (h - H_MIN) / (H_MAX - H_MIN)], 1)
    if triangles:
        flip = ((i + j) % 2 == 0).ravel()
        tri_a = np.where(flip[:, None], quads[:, [0, 1, 2]], quads[:, [0, 1, 3]])
        tri_b = np.where(flip[:, None], quads[:, [0, 2, 3]], quads[:, [1, 2, 3]])
        faces = np.stack([tri_a, tri_b], 1).reshape(-1, 3)
        counts = np.full(len(faces), 3)
    else:
        faces, counts = quads, np.full(len(quads), 4)
    indices = faces.ravel()
    mesh = Mesh(surface(person, theta, h), counts, indices, uv[indices])
    return SyntheticFace(person, theta, h, mesh)


def demo_weights(n_frames: int) -> list[dict[str, float]]:
    """A performance: smile, jaw drop, brow raise and a blink, blending smoothly over time."""
    t = np.linspace(0, 1, n_frames)

    def pulse(centre, width):
        return np.exp(-(((t - centre) / width) ** 2))

    smile, jaw, brows = pulse(0.3, 0.15), pulse(0.6, 0.12), pulse(0.45, 0.2)
    blink = pulse(0.8, 0.04)
    return [
        {"smile": float(s), "jaw_open": float(j), "brow_raise": float(b), "blink": float(k)}
        for s, j, b, k in zip(smile, jaw, brows, blink, strict=True)
    ]


def actor(n_theta: int = 56, n_h: int = 64) -> SyntheticFace:
    return grid_face(ACTOR, n_theta, n_h, seed=1)


DEMO_CAPTURE = "actor"
DEMO_SHAPES = ("smile", "jaw_open", "brow_raise", "blink")  # its shape set: each expression at full weight
DEMO_TARGETS = {"broad": ".obj", "narrow": ".ply"}


def demo_frame_names(n_frames: int) -> list[str]:
    return [f"f{k:04d}" for k in range(n_frames)]


def write_demo(root: Path, n_frames: int = 30) -> None:
    """The demo capture and targets, in the workflow's folder layout."""
    write_demo_capture(root / "captures", n_frames)
    write_demo_targets(root / "targets")


def write_demo_capture(captures_dir: Path, n_frames: int) -> None:
    source = actor()
    capture = captures_dir / DEMO_CAPTURE
    (capture / "frames").mkdir(parents=True, exist_ok=True)
    write_mesh(source.mesh, capture / "neutral.obj")
    write_landmarks(source.landmarks(), capture / "landmarks.json")
    writer = MeshWriter(source.mesh, ".obj")
    for name, weights in zip(demo_frame_names(n_frames), demo_weights(n_frames), strict=True):
        writer.write(source.expression(weights), capture / "frames" / f"{name}.obj")
    (capture / "shapes").mkdir(exist_ok=True)
    for name in DEMO_SHAPES:
        writer.write(source.expression({name: 1.0}), capture / "shapes" / f"{name}.obj")


DEMO_PHOTO_CAPTURE = "actor_photos"
DEMO_PHOTO_TARGET = "broad_photo"
DEMO_PHOTO_FRAMES = 4
PHOTO_SIZE = 320


def photo_frame_names(n_frames: int) -> list[str]:
    return [f"p{k:04d}" for k in range(n_frames)]


def _photo(mesh: Mesh, framing) -> tuple[np.ndarray, tuple]:
    from stages.core.render import render_front

    front, up = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    image, camera = render_front(mesh, front, up, PHOTO_SIZE, framing)
    return image.astype(np.float32) / 255, camera


def _pixels(points: np.ndarray, camera) -> np.ndarray:
    centre, right, up, _, span = camera
    offset = points - centre
    return np.stack([offset @ right / span + 0.5, 0.5 - offset @ up / span], 1) * PHOTO_SIZE


def _write_photo(path: Path, image: np.ndarray, landmarks: Landmarks, camera, landmarks_path: Path) -> None:
    from stages.core.image_io import write_image

    write_image(path, image)
    write_landmarks(landmarks.mapped(lambda p: _pixels(p, camera)), landmarks_path)


def expression_landmarks(face: SyntheticFace, weights: dict[str, float]) -> Landmarks:
    """The landmarks carried along by an expression (the same field on their parameters)."""
    points, extra = landmark_parameters(face.person)
    d_theta, d_h, d_r = expression_field(face.person, points[:, 0], points[:, 1], weights)
    moved = surface(face.person, points[:, 0] + d_theta, points[:, 1] + d_h, d_r)
    moved_extra = {}
    for name, (t, h) in extra.items():
        dt, dh, dr = expression_field(face.person, np.array([t]), np.array([h]), weights)
        moved_extra[name] = surface(face.person, t + dt, h + dh, dr)[0]
    return Landmarks(moved, moved_extra)


def write_demo_photos(captures_dir: Path, targets_dir: Path, n_frames: int = DEMO_PHOTO_FRAMES) -> None:
    """The 2D demo: photos rendered from the synthetic faces, landmarks beside them."""
    source = actor()
    neutral, camera = _photo(source.mesh, None)
    framing = (camera[0], camera[4])
    folder = captures_dir / DEMO_PHOTO_CAPTURE
    (folder / "frames").mkdir(parents=True, exist_ok=True)
    _write_photo(folder / "neutral.png", neutral, source.landmarks(), camera, folder / "landmarks.json")
    weights = demo_weights(n_frames + 2)[1:-1]  # the middle of the performance
    for name, w in zip(photo_frame_names(n_frames), weights, strict=True):
        image, frame_camera = _photo(source.mesh.with_vertices(source.expression(w)), framing)
        frame = folder / "frames" / f"{name}.png"
        _write_photo(
            frame, image, expression_landmarks(source, w), frame_camera, frame.with_suffix(".landmarks.json")
        )
    target = grid_face(BROAD, 44, 50, seed=2)
    image, target_camera = _photo(target.mesh, None)
    folder = targets_dir / DEMO_PHOTO_TARGET
    folder.mkdir(parents=True, exist_ok=True)
    _write_photo(folder / "neutral.png", image, target.landmarks(), target_camera, folder / "landmarks.json")
    # The target person rendered making each frame's expression in the synthetic model: a
    # reference the metrics score the results against (a sanity check, not the one answer).
    references = folder / "reference" / DEMO_PHOTO_CAPTURE
    references.mkdir(parents=True, exist_ok=True)
    target_framing = (target_camera[0], target_camera[4])
    for name, w in zip(photo_frame_names(n_frames), weights, strict=True):
        expressive, camera = _photo(target.mesh.with_vertices(target.expression(w)), target_framing)
        reference = references / f"{name}.png"
        _write_photo(
            reference,
            expressive,
            expression_landmarks(target, w),
            camera,
            reference.with_suffix(".landmarks.json"),
        )


def write_demo_targets(targets_dir: Path) -> None:
    faces = {
        "broad": grid_face(BROAD, 44, 50, seed=2),
        "narrow": grid_face(NARROW, 40, 58, triangles=True, seed=3),
    }
    for name, suffix in DEMO_TARGETS.items():
        face = faces[name]
        folder = targets_dir / name
        folder.mkdir(parents=True, exist_ok=True)
        write_mesh(face.mesh, folder / f"neutral{suffix}")  # the grid has no UV seams, so PLY can hold them
        write_landmarks(face.landmarks(), folder / "landmarks.json")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.datasets.demo", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--captures-dir", required=True, type=Path, help="the capture folders go here")
    parser.add_argument("--targets-dir", required=True, type=Path, help="the target folders go here")
    parser.add_argument("--frames", type=int, default=30, help="frames of the 3D capture")
    args = parser.parse_args(argv)
    write_demo_capture(args.captures_dir, args.frames)
    write_demo_targets(args.targets_dir)
    write_demo_photos(args.captures_dir, args.targets_dir)
    return 0


if __name__ == "__main__":
    exit_now(main())
