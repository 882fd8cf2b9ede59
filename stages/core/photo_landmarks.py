"""Feature points on a photo: a ``landmarks.json`` beside it (pixels, x right, y down), else detected.

Detection runs FaceMesh on the photo (core/facemesh.py). Given points must lie
inside the image; a photo without a face is an error that says to write the
points by hand. ``face_mask`` is the region the 2D solve and its metrics use.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stages.core.facemesh import facemesh_landmarks, facemesh_points, iris_centres
from stages.core.landmarks import LandmarkError, Landmarks, read_landmarks

FACE_MARGIN = 8  # pixels around the landmarks' hull solved for; the rest is held fixed


def detect_landmarks_2d(rgb: np.ndarray, source: str) -> Landmarks:
    """68 iBUG points (+ forehead, cheeks, iris centres) in pixels, by FaceMesh and MediaPipe's iris model."""
    image = (np.clip(rgb, 0, 1) * 255).astype(np.uint8)
    pixels = facemesh_points(image)
    if pixels is None:
        raise LandmarkError(
            f"{source}: no face found; write a landmarks.json beside the photo (schema in the README)"
        )
    in_pixels = pixels * [image.shape[1], image.shape[0]]
    return facemesh_landmarks(pixels, in_pixels, iris_centres(image, in_pixels))


def given_landmarks_2d(photo: Path) -> Landmarks | None:
    """``<photo stem>.landmarks.json``, or ``landmarks.json`` beside a neutral, checked; None if neither."""
    for candidate in (photo.with_suffix(".landmarks.json"), photo.with_name("landmarks.json")):
        if candidate.is_file() and (candidate.name != "landmarks.json" or photo.stem == "neutral"):
            return read_landmarks(candidate, dims=2)
    return None


def check_inside_image(landmarks: Landmarks, photo: Path, rgb: np.ndarray) -> None:
    everything = landmarks.feature_points(sorted(landmarks.extra))
    h, w = rgb.shape[:2]
    if (everything < 0).any() or (everything[:, 0] >= w).any() or (everything[:, 1] >= h).any():
        raise LandmarkError(
            f"{photo}: landmarks lie outside the {w} x {h} image; give them in this photo's pixels "
            "(x right, y down from the top-left corner)"
        )


def landmarks_2d(photo: Path, rgb: np.ndarray) -> Landmarks:
    """``<photo stem>.landmarks.json`` or ``landmarks.json`` beside the photo, else detected; checked."""
    landmarks = given_landmarks_2d(photo)
    if landmarks is None:
        landmarks = detect_landmarks_2d(rgb, str(photo))
    check_inside_image(landmarks, photo, rgb)
    return landmarks


def face_mask(points: np.ndarray, shape: tuple[int, int], margin: int = FACE_MARGIN) -> np.ndarray:
    """Pixels inside the landmarks' convex hull, grown by ``margin``."""
    import cv2

    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, cv2.convexHull(points.astype(np.float32)).astype(np.int32), 1)
    if margin:
        mask = cv2.dilate(mask, np.ones((2 * margin + 1, 2 * margin + 1), np.uint8))
    return mask.astype(bool)
