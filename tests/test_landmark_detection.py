"""Automatic 3D landmarks: a front render, FaceMesh, rays back onto the surface."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stages import landmarks3d
from stages.core.landmarks import LandmarkError, closest_points
from stages.core.mesh_io import write_mesh
from stages.core.mesh_landmarks import detect_landmarks
from stages.datasets.demo import actor
from tests.conftest import ICT_DIR
from tests.meshes import uv_sphere


def test_detected_points_lie_on_the_face_in_ibug_order():
    face = actor()
    found = detect_landmarks(face.mesh)
    assert found.points.shape == (68, 3) and set(found.extra) == {"forehead", "cheek_right", "cheek_left"}
    on_surface, _, _ = closest_points(face.mesh, found.points)
    assert np.abs(on_surface - found.points).max() < 1e-3
    p = found.points
    assert p[0, 0] < p[8, 0] < p[16, 0]  # jaw line from the subject's right (-x) to the left
    assert p[8, 1] < p[57, 1] < p[33, 1] < p[27, 1] < p[19, 1]  # chin, lip, nose base, bridge, brow: upwards
    assert p[30, 2] > p[[0, 16, 36, 45, 48, 54], 2].max()  # the nose tip stands in front of eyes, mouth, jaw
    # the synthetic face's own points follow the same layout; FaceMesh places them within ~1 cm
    assert np.linalg.norm(p - face.landmarks().points, axis=1).mean() < 1.5


def test_detection_on_ict_faces_is_within_millimetres_of_the_models_landmarks(ict):
    errors = []
    for weights in ({}, {"identity002": 1.5, "identity005": -1.0}, {"identity008": -1.3, "identity001": 1.0}):
        face = ict.face_region(ict.vertices(identity=weights))
        found = detect_landmarks(face)
        truth = face.vertices[ict.info["idx_to_landmark_verts"]]
        errors.append(np.linalg.norm(found.points - truth, axis=1).mean() * 10)  # cm -> mm
    assert max(errors) < 6.0, errors  # measured 3.4-4.6 mm


def test_a_mesh_without_a_face_is_a_clear_error():
    with pytest.raises(LandmarkError, match="no face found.*landmarks.json"):
        detect_landmarks(uv_sphere())


def test_the_stage_detects_when_there_is_no_landmarks_file_and_writes_the_schema(tmp_path):
    write_mesh(actor().mesh, tmp_path / "neutral.obj")
    out = tmp_path / "out" / "landmarks.json"
    code = landmarks3d.main(["--mesh", str(tmp_path / "neutral.obj"), "--out", str(out),
                             "--picture", str(tmp_path / "out" / "front.png")])  # fmt: skip
    assert code == 0 and (tmp_path / "out" / "front.png").stat().st_size > 0
    data = json.loads(out.read_text())
    assert data["layout"] == "ibug68" and len(data["points"]) == 68
    # the written file reads back through the same checks a user's file gets
    landmarks3d.read_landmarks(out)


def test_on_london_set_photos_the_eyes_are_found_at_the_annotated_pupils():
    """The shipped FaceMesh models through our own crop (core/facemesh.py), on real photos: each eye's
    centre (the mean of its six iBUG points) lies near the set's own pupil annotation (points 0 and 1
    of the .tem file). Measured: 3.8 % of the pupil distance on average, 6.7 % at worst, mostly
    downwards (the upper lid hides more of the eye than the lower one); a crop off the face misses by
    far more."""
    import cv2

    from stages.core.photo_landmarks import detect_landmarks_2d

    folder = ICT_DIR.parent / "london-face-set" / "neutral_front"
    photos = sorted(folder.glob("*_03.jpg"))
    if not photos:
        pytest.skip(f"London Set photos not found at {folder} (see ../shared/data/README.md)")
    misses = []
    for photo in photos:
        rows = (photo.with_suffix(".tem")).read_text().split("\n")[1:3]
        pupils = np.array([[float(v) for v in row.split()] for row in rows])
        image = cv2.cvtColor(cv2.imread(str(photo)), cv2.COLOR_BGR2RGB) / 255.0
        found = detect_landmarks_2d(image, photo.name).points
        eyes = np.stack([found[36:42].mean(0), found[42:48].mean(0)])
        pupils = pupils[np.argsort(pupils[:, 0])]  # image left first, like iBUG 36-41
        eye_distance = np.linalg.norm(pupils[1] - pupils[0])
        misses += list(np.linalg.norm(eyes - pupils, axis=1) / eye_distance)
    assert np.mean(misses) < 0.045 and max(misses) < 0.08, misses
