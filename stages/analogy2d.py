"""2D expression analogy between photographs (paper Sect. VI), on the same VTC solver as 3D.

Given a source neutral photo S, source expressive photos S', and a target
neutral photo T:

1. landmarks on S, S', T (68 iBUG points, pixels, x right, y down): a
   ``landmarks.json`` beside the photo, else FaceMesh (core/facemesh.py);
2. alignment: S' onto S by the similarity of their landmarks (removes head
   motion); S onto T, to carry the feature motion into T's face frame;
3. geometric warp: T's landmarks plus points on the image border, moved by the
   source's feature motion, warp T piecewise-affinely (Delaunay triangles,
   OpenCV remap); the jaw-line points are pulled slightly inwards first, as the
   paper does, so the face contour is not dragged. Beyond the paper, the warp
   then follows the motion between the points that they do not give, found on
   the source as optical flow (``residual_motion``);
4. image grids: each picture's luminance Y (of YUV) as a height field on the
   pixel grid, a quad mesh whose rings are the four pixel neighbours
   (``stages.vtc`` encodes it like any mesh);
5. appearance transfer: S warped to S''s shape and S' give a VTC transform per
   pixel (Eq. 2); each face pixel of the warped target takes the transform of
   its corresponding source pixel (through the landmark triangulation), and
   the VTC system of the warped target is solved for luminance only, with the
   pixels outside the face held at the warped target's values brightened as
   the source's face brightens around it (low-passed, faded out: no seam;
   ``exterior_luminance``, beyond the paper); the warped target's chroma
   completes the colour. The face solved for is the
   landmarks' hull grown by a margin; in that margin, which lies on hair, ears
   and background, the transforms are the identity, since the source changes
   there (hair moving, light on the background) are neither expression nor
   registered by the landmark warp, and carried over they shift the whole
   face's luminance (up to 6 % darker on the London Set pairs of
   ``benchmarks/bench_2d.py``).

6. openings (beyond the paper): where the source's mouth opens and the target's
   is closed, or the source closes an eye, neither step 5 can show what the
   target's photo lacks (teeth, lid skin over an open eye): those pixels come
   from the source's own photo through the landmark correspondence, matched to
   the target's brightness and blended at the region's contour
   (``fill_openings``).

``method="eri"`` replaces step 5 by expression ratio images (Liu et al. 2001):
the target is multiplied by the source's per-channel ratio S' / S_warped, on
the same landmarks and warp (without the original's adaptive filter).

    python -m stages.analogy2d --source-neutral S.png --source-frames F1.png [...] \\
        --target-neutral T.png --out-dir DIR [--method vtc|eri]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.image_io import ImageError, ImageInfo, read_image, rgb_to_yuv, write_image, yuv_to_rgb
from stages.core.landmarks import (
    JAW,
    N_IBUG,
    LandmarkError,
    Landmarks,
    shared_extras,
    still_alignment,
    write_landmarks,
)
from stages.core.mesh_io import Mesh
from stages.core.photo_landmarks import FACE_MARGIN, face_mask, landmarks_2d
from stages.core.similarity import apply_transform, similarity_transform
from stages.core.vtc import RepeatedFactor, SourceNeutral, Tents, VTCSolver

HEIGHT_SCALE = 255.0  # luminance units per pixel spacing: Y in 8-bit steps
CONTOUR_PULL = 0.04  # jaw-line points move this fraction towards the face centre


# -- landmarks -----------------------------------------------------------------------------------


# -- geometry ------------------------------------------------------------------------------------


def border_points(width: int, height: int, per_side: int = 4) -> np.ndarray:
    t = np.linspace(0, 1, per_side + 1)[:-1]
    w, h = width - 1, height - 1
    return np.concatenate([
        np.stack([t * w, np.zeros_like(t)], 1), np.stack([np.full_like(t, w), t * h], 1),
        np.stack([(1 - t) * w, np.full_like(t, h)], 1), np.stack([np.zeros_like(t), (1 - t) * h], 1),
    ])  # fmt: skip


def pull_contour_inwards(points: np.ndarray) -> np.ndarray:
    """The jaw-line points moved a little towards the face centre (the paper's contour adjustment)."""
    out = points.copy()
    centre = points.mean(0)
    out[JAW] += CONTOUR_PULL * (centre - points[JAW])
    return out


def backward_map(to_points: np.ndarray, from_points: np.ndarray, width: int, height: int) -> np.ndarray:
    """For each output pixel, where to read: piecewise affine over Delaunay triangles of ``to_points``.

    Each triangle's map is one affine map of the pixel (its barycentrics, then ``from_points``' corners),
    and each pixel's triangle comes from drawing the triangles (OpenCV), except on their edges, where a
    pixel is looked up exactly (scipy's find_simplex): the same map as looking up every pixel and
    gathering its triangle's barycentric transform, which took 0.8-1.5 s per map on a 720p frame, three
    maps a frame (now about 0.26 s, profiled on two 720p frames)."""
    import cv2
    from scipy.spatial import Delaunay

    triangulation = Delaunay(to_points)
    # source = F2 + b0 (F0 - F2) + b1 (F1 - F2), (b0, b1) = T (p - r): an affine map A p + c per triangle
    corners = from_points[triangulation.simplices]
    to_corners = np.stack([corners[:, 0] - corners[:, 2], corners[:, 1] - corners[:, 2]], axis=2)
    linear = to_corners @ triangulation.transform[:, :2]
    offset = corners[:, 2] - np.einsum("kij,kj->ki", linear, triangulation.transform[:, 2])
    drawn = np.full((height, width), -1, np.int32)
    for k, triangle in enumerate(np.round(to_points[triangulation.simplices] * 16).astype(np.int32)):
        cv2.fillConvexPoly(drawn, triangle, k, lineType=cv2.LINE_8, shift=4)
    index = drawn.astype(np.float32)  # exact below 2**24 triangles
    square = np.ones((3, 3), np.uint8)
    edge = (cv2.erode(index, square) != cv2.dilate(index, square)) | (drawn < 0)
    ys, xs = np.nonzero(edge)
    drawn[ys, xs] = triangulation.find_simplex(np.stack([xs, ys], 1).astype(np.float64))
    simplex = np.maximum(drawn, 0)
    # the same products and sums as on full coordinate grids, broadcast from one row and one column, and
    # in place: half the time (a 720p map 0.025-0.029 -> 0.014-0.016 s), the same floats
    xs, ys = np.arange(width, dtype=np.float64)[None, :], np.arange(height, dtype=np.float64)[:, None]
    outside = drawn < 0
    out = np.empty((height, width, 2), np.float32)
    for axis in range(2):
        mapped = np.take(linear[:, axis, 0], simplex)
        mapped *= xs
        mapped += np.take(linear[:, axis, 1], simplex) * ys
        mapped += np.take(offset[:, axis], simplex)
        if outside.any():
            mapped[outside] = np.broadcast_to((xs, ys)[axis], outside.shape)[outside]
        out[..., axis] = mapped
    return out


def remap(image: np.ndarray, where: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.remap(image, where[..., 0], where[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def warp_map(from_points: np.ndarray, to_points: np.ndarray, width: int, height: int) -> np.ndarray:
    """The backward map (H, W, 2) of the warp that moves ``from_points`` onto ``to_points`` (the image's
    borders stay)."""
    border = border_points(width, height)
    return backward_map(
        np.concatenate([to_points, border]), np.concatenate([from_points, border]), width, height
    )


def warp(image: np.ndarray, from_points: np.ndarray, to_points: np.ndarray) -> np.ndarray:
    """The image warped so that ``from_points`` land on ``to_points`` (image borders stay)."""
    h, w = image.shape[:2]
    return remap(image, warp_map(from_points, to_points, w, h))


# -- image grids (paper Sect. VI-A) --------------------------------------------------------------


def grid_mesh(height: int, width: int) -> Mesh:
    """The pixel grid as a quad mesh: vertex (row i, column j) = i * width + j at (j, i, 0)."""
    i, j = np.mgrid[0 : height - 1, 0 : width - 1]
    v00 = (i * width + j).ravel()
    quads = np.stack([v00, v00 + 1, v00 + width + 1, v00 + width], 1)
    ys, xs = np.mgrid[0:height, 0:width]
    vertices = np.stack([xs.ravel(), ys.ravel(), np.zeros(height * width)], 1).astype(np.float64)
    return Mesh(vertices, np.full(len(quads), 4), quads.ravel())


def height_field(grid: Mesh, luminance: np.ndarray) -> np.ndarray:
    vertices = grid.vertices.copy()
    vertices[:, 2] = HEIGHT_SCALE * luminance.ravel()
    return vertices


# -- appearance transfer ---------------------------------------------------------------------------


@dataclass
class FrameGeometry:
    """Everything the appearance step needs about one source frame and the target."""

    source_warped: np.ndarray  # S warped to S''s shape, in S's frame (H_s, W_s, 3)
    source_expressive: np.ndarray  # S' aligned into S's frame
    target_warped: np.ndarray  # T warped by the feature motion (H_t, W_t, 3)
    target_to_source: np.ndarray  # per target pixel, the source pixel it corresponds to (H_t, W_t, 2)
    face: np.ndarray  # target pixels that are solved for: the landmarks' hull and a margin (H_t, W_t) bool
    features: np.ndarray  # target pixels inside the landmarks' hull, where the source's transforms apply
    # where the source shows what the target's photo cannot (its mouth opens, its eye closes): region
    # name -> (target pixels that take the source's, ring width in pixels); see fill_openings
    openings: dict[str, tuple[np.ndarray, int]]
    eye_distances: tuple[float, float]  # the source's and the target's, outer eye corners (pixels)


@dataclass
class FeatureMotion:
    """One frame's feature points (the 68 and the extras the three photos share), in pixels."""

    s: np.ndarray  # the source neutral's
    e_to_s: np.ndarray  # the similarity (3, 3) that takes S' into S's frame
    e_in_s: np.ndarray  # S''s points in S's frame (a closed eye's iris at its neutral place)
    t: np.ndarray  # the target neutral's
    s_to_t: np.ndarray  # the similarity (3, 3) from S's face frame to T's
    t_moved: np.ndarray  # T's points moved by the source's motion


def feature_motion(source_landmarks: Landmarks, expressive_landmarks: Landmarks,
                   target_landmarks: Landmarks) -> FeatureMotion:  # fmt: skip
    """Step 2 on the points alone: S' aligned onto S, and its motion carried onto T."""
    names = sorted(set(shared_extras(source_landmarks, target_landmarks)) & set(expressive_landmarks.extra))
    s = source_landmarks.feature_points(names)
    e = expressive_landmarks.feature_points(names)
    t = target_landmarks.feature_points(names)
    # S' into S's frame, by the points expressions leave in place
    e_to_s = still_alignment(e, s)
    e_in_s = apply_transform(e_to_s, e)
    for iris, eye in zip(("iris_right", "iris_left"), EYES.values(), strict=True):
        # a closed eye shows no iris: what was found there is noise, so it keeps its neutral place
        if iris in names and eye_opening(e_in_s, eye) < EYE_CLOSED * eye_opening(s, eye):
            e_in_s[N_IBUG + names.index(iris)] = s[N_IBUG + names.index(iris)]
    # the feature motion, carried into T's face frame by the S -> T similarity's linear part
    s_to_t = similarity_transform(s, t)
    t_moved = t + (e_in_s - s) @ s_to_t[:2, :2].T
    return FeatureMotion(s, e_to_s, e_in_s, t, s_to_t, t_moved)


def solved_region(motion: FeatureMotion, shape: tuple[int, int]) -> np.ndarray:
    """The target pixels (H_t, W_t) whose luminance the appearance step solves for (FrameGeometry.face)."""
    return face_mask(pull_contour_inwards(motion.t_moved), shape)


def frame_geometry(
    source: np.ndarray,
    source_landmarks: Landmarks,
    expressive: np.ndarray,
    expressive_landmarks: Landmarks,
    target: np.ndarray,
    target_landmarks: Landmarks,
) -> FrameGeometry:
    """Steps 2-4: alignment, the warps, and the target-to-source pixel correspondence."""
    import cv2

    motion = feature_motion(source_landmarks, expressive_landmarks, target_landmarks)
    s, e_in_s, t, s_to_t, t_moved = motion.s, motion.e_in_s, motion.t, motion.s_to_t, motion.t_moved
    hs, ws = source.shape[:2]
    ht, wt = target.shape[:2]
    # S' into S's frame, then S warped onto that shape: both now share S''s geometry
    expressive_aligned = cv2.warpAffine(expressive, motion.e_to_s[:2], (ws, hs), flags=cv2.INTER_LINEAR,
                                        borderMode=cv2.BORDER_REPLICATE)  # fmt: skip
    s_pulled, e_pulled = pull_contour_inwards(s), pull_contour_inwards(e_in_s)
    source_map = warp_map(s_pulled, e_pulled, ws, hs)
    t_pulled, t_moved_pulled = pull_contour_inwards(t), pull_contour_inwards(t_moved)
    target_map = warp_map(t_pulled, t_moved_pulled, wt, ht)
    # each warped-target pixel reads the source pixel with the same barycentrics among the moved features
    t_border = border_points(wt, ht)
    correspondence = backward_map(
        np.concatenate([t_moved_pulled, t_border]),
        np.concatenate([e_pulled, apply_transform(similarity_transform(t, s), t_border)]),
        wt,
        ht,
    )
    eye_distances = tuple(float(np.linalg.norm(p[45] - p[36])) for p in (s, t))
    # the motion between the points that they do not give (residual_motion), followed by S and T alike;
    # none in an eye the source closes, whose lids now cover what S showed (an opening mouth keeps it,
    # since its lips move with it: the rendered open smile's face 35.0 dB without it there, 35.6 with)
    closing = opening_regions(s[:N_IBUG], e_in_s[:N_IBUG], s[:N_IBUG], e_in_s[:N_IBUG], (hs, ws))
    unmatched = np.zeros((hs, ws), bool)
    for eye in EYES:
        if eye in closing:
            unmatched |= closing[eye][0]
    warped = remap(source, source_map)
    flow = residual_motion(expressive_aligned, warped, e_pulled, eye_distances[0], unmatched)
    source_map = follow(source_map, flow)
    target_map = follow(target_map, remap(flow, correspondence) @ s_to_t[:2, :2].T.astype(np.float32))
    source_warped, target_warped = remap(source, source_map), remap(target, target_map)
    face = solved_region(motion, (ht, wt))
    features = face_mask(t_moved_pulled, (ht, wt), margin=0)
    openings = opening_regions(s[:N_IBUG], e_in_s[:N_IBUG], t[:N_IBUG], t_moved[:N_IBUG], (ht, wt))
    return FrameGeometry(source_warped, expressive_aligned, target_warped, correspondence, face, features,
                         openings, eye_distances)  # fmt: skip


# The landmark warp moves the skin between the points piecewise affinely, which the skin does not: a
# smile's cheeks bulge, a turning eyeball slides the iris under the lids. What the points leave is
# found on the source, as the optical flow from S' to S warped to its shape (DIS, Kroeger et al. 2016,
# OpenCV's medium preset: the fast one found less of it), and the target follows it too, through the
# correspondence and the S -> T similarity. Clipped to FLOW_LIMIT eye distances (the flow's own errors
# where the source shows what it did not, teeth parting lips); reaching FLOW_REACH of them past the
# landmarks' hull, since the face's contour moves with the face (an open jaw's chin), and faded in from
# there over FLOW_FADE (farther out, hair and background are not the face's motion). bench_2d, VTC's
# face on the rendered known answer 37.36 -> 39.41 dB (jaw open), 37.33 -> 38.51 (smile), 36.91 ->
# 40.38 (look to the side), 36.37 -> 35.85 (blink); the London self-maps 38.0 -> 40.5 (docs/method.md).
# Stopped at the hull, the contour stayed behind: the jaw open's face 37.86, the self-maps 39.2.
FLOW_LIMIT = 0.05
FLOW_REACH = 0.05
FLOW_FADE = 0.05
FLOW_CONTEXT = 0.5


def residual_motion(
    expressive: np.ndarray, warped: np.ndarray, points: np.ndarray, eye_distance: float, unmatched: np.ndarray
) -> np.ndarray:
    """Per pixel of ``expressive``, the offset (H, W, 2) at which ``warped`` shows what it shows: within
    FLOW_REACH eye distances of the hull of ``points`` and away from the ``unmatched`` pixels (zero
    elsewhere)."""
    import cv2

    inside = face_mask(points, warped.shape[:2], margin=0)
    # the flow of the face's box and some context (a fraction of a 720p frame's cost): with 8 pixels of
    # context it found less (bench_2d's rendered look to the side, VTC's face 39.9 -> 39.5 dB)
    rows, cols = crop_box(inside, round(FLOW_CONTEXT * eye_distance))

    def gray(luminance):
        return np.ascontiguousarray(np.clip(luminance * 255 + 0.5, 0, 255), np.uint8)

    # the flow compares shapes, not light: S' is first brought to S's low-passed brightness (a source
    # 8 % brighter in its expression otherwise moved the face's contour, tests/test_analogy2d.py)
    moved, still = (
        rgb_to_yuv(image[rows, cols])[..., 0].astype(np.float32) for image in (expressive, warped)
    )
    sigma = EXTERIOR_BLUR * eye_distance  # the low-pass of the face's surroundings (exterior_luminance)
    moved *= (cv2.GaussianBlur(still, (0, 0), sigma) + 1e-3) / (cv2.GaussianBlur(moved, (0, 0), sigma) + 1e-3)
    flow = np.zeros((*warped.shape[:2], 2), np.float32)
    found = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(gray(moved), gray(still), None)
    length = np.linalg.norm(found, axis=-1, keepdims=True)
    flow[rows, cols] = found * np.minimum(1.0, FLOW_LIMIT * eye_distance / np.maximum(length, 1e-12))
    # the face's contour moves with the face: the flow reaches past the hull, and fades in from there
    reach = face_mask(points, warped.shape[:2], margin=round(FLOW_REACH * eye_distance))
    kept = reach & ~unmatched
    weight = cv2.GaussianBlur(kept.astype(np.float32), (0, 0), FLOW_FADE * eye_distance) * kept
    return flow * weight[..., None]


def follow(where: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """A backward map (H, W, 2) that reads, at each pixel, where ``where`` reads at that pixel + ``flow``.

    Only the box of the pixels that ``flow`` moves is remapped: elsewhere a pixel reads ``where`` at its
    own place, which bilinear interpolation gives exactly (weights 1, 0, 0, 0): the same floats as
    remapping the whole frame (residual_motion's flow reaches the face and its context alone)."""
    moved = np.any(flow != 0, axis=-1)
    out = np.array(where, dtype=np.float32)
    if not moved.any():
        return out
    rows, cols = crop_box(moved, 0)
    ys, xs = np.mgrid[rows, cols].astype(np.float32)
    out[rows, cols] = remap(where, (np.stack([xs, ys], -1) + flow[rows, cols]).astype(np.float32))
    return out


# -- what the source shows and the target's photo cannot (beyond the paper) ------------------------

# A mouth is open where its inner lips' polygon covers more than this share of the mouth's width squared
# (teeth or the mouth's inside may show); closed lips measure about 0.
MOUTH_OPEN = 0.03
# An eye has closed where its opening (height over width, the eye aspect ratio) falls below this share
# of the neutral's.
EYE_CLOSED = 0.45
EYES = {"right eye": list(range(36, 42)), "left eye": list(range(42, 48))}
INNER_LIPS = list(range(60, 68))


def polygon_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def mouth_opening(points: np.ndarray) -> float:
    """The inner lips' area over the mouth's width (corners 48, 54) squared."""
    return polygon_area(points[INNER_LIPS]) / float(np.sum((points[54] - points[48]) ** 2))


def eye_opening(points: np.ndarray, eye: list[int]) -> float:
    """The eye aspect ratio: the lids' two gaps over the corners' distance, halved."""
    p = points[eye]
    gaps = np.linalg.norm(p[1] - p[5]) + np.linalg.norm(p[2] - p[4])
    return float(gaps / (2 * np.linalg.norm(p[0] - p[3])))


def polygon_mask(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    import cv2

    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.round(points * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool)


def opening_regions(s, e, t, t_moved, shape) -> dict[str, tuple[np.ndarray, int]]:
    """The target pixels to take from the source: its opened mouth (where the source's inner lips part
    and the target's are closed: a target that shows its teeth keeps them), and each eye the source
    closes (where the target's eye was and where its lids now meet). 68 points each, pixels."""
    import cv2

    regions = {}
    if mouth_opening(e) > max(MOUTH_OPEN, mouth_opening(s)) and mouth_opening(t) <= MOUTH_OPEN:
        ring = max(2, round(0.06 * np.linalg.norm(t_moved[54] - t_moved[48])))
        regions["mouth"] = (polygon_mask(t_moved[INNER_LIPS], shape), ring)
    for name, eye in EYES.items():
        if eye_opening(e, eye) < EYE_CLOSED * eye_opening(s, eye):
            width = np.linalg.norm(t[eye[3]] - t[eye[0]])
            where = polygon_mask(t[eye], shape) | polygon_mask(t_moved[eye], shape)
            # grown by a tenth of the eye: the warp's triangles at the corners squeeze the eye's white a
            # few pixels past its lids' points
            grow = max(1, round(0.1 * width))
            where = cv2.dilate(where.astype(np.uint8), np.ones((2 * grow + 1,) * 2, np.uint8)).astype(bool)
            regions[name] = (where, max(2, round(0.15 * width)))
    return regions


def fill_openings(image: np.ndarray, geometry: FrameGeometry) -> np.ndarray:
    """The source's own pixels where its mouth opened or its eye closed (``FrameGeometry.openings``):
    read through the landmark correspondence (so warped by the inner lips' and lids' points), matched to
    the target's brightness by the ratio of the ring around the region in the result and in the source,
    and blended over a pixel at the region's contour. Neither VTC nor ERI can show teeth the target's
    photo lacks or lid skin over an eye it shows open: each carries changes of the target's own
    appearance.

    A closed lid is skin between skin, and takes the ring's ratio per channel: the target's skin tone.
    The mouth's inside takes one ratio, of the ring's luminance: that ring is the lips, and their
    colours' ratio, carried onto teeth, tinted them (London Set pairs of ``bench_2d``'s sheets: the teeth
    4.7-10.6 apart from the source's in Lab chroma, green and cyan)."""
    import cv2

    if not geometry.openings:
        return image
    source = remap(geometry.source_expressive.astype(np.float32), geometry.target_to_source)
    out = image.copy()
    for name, (where, ring) in geometry.openings.items():
        grown = cv2.dilate(where.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        reach = np.ones((2 * ring + 1,) * 2, np.uint8)
        around = cv2.dilate(where.astype(np.uint8), reach).astype(bool) & ~grown
        if not around.any():
            continue
        ring_image, ring_source = image[around].mean(0), source[around].mean(0)
        if name == "mouth":
            ring_image, ring_source = (rgb_to_yuv(x[None, None])[0, 0, 0] for x in (ring_image, ring_source))
        gain = np.clip(ring_image / np.maximum(ring_source, 1e-3), 0.5, 2.0)
        alpha = np.clip(cv2.GaussianBlur(grown.astype(np.float32), (0, 0), 1.0) * grown, 0, 1)[..., None]
        out = alpha * np.clip(source * gain, 0, 1) + (1 - alpha) * out
    return out.astype(image.dtype)


def crop_box(mask: np.ndarray, pad: int) -> tuple[slice, slice]:
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    top, bottom = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, mask.shape[0])
    left, right = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, mask.shape[1])
    return slice(top, bottom), slice(left, right)


# The face's surroundings take the source's brightening, low-passed: its ratio S' / S_warped blurred by
# this share of the source's eye distance, fading out over this share of the target's beyond the margin.
# Blurs of 0.12, 0.18 and 16 pixels (bench_2d: London self-maps at 311 x 419 and 1350 x 1350, rendered
# heads across people): 38.0 / 36.1 / 37.36 dB (the last: the jaw open's face), 37.8 / 35.6 / 36.88 and
# 37.8 / 36.8 / 37.37; before, 36.0 / 34.1 / 36.63. A blur in pixels would change with the photo's size.
EXTERIOR_BLUR = 0.12
EXTERIOR_FADE = 0.25


def shrunk_low_pass(image: np.ndarray, sigma: float) -> np.ndarray:
    """A Gaussian low-pass of ``sigma`` pixels, taken on the image scaled down to some 4 pixels per
    sigma (the same low-pass at a fraction of the cost on a 720p frame), and left at that smaller size."""
    import cv2

    shrink = max(1.0, sigma / 4.0)
    height, width = image.shape[:2]
    small = (max(1, round(width / shrink)), max(1, round(height / shrink)))
    shrunk = cv2.resize(image.astype(np.float32), small, interpolation=cv2.INTER_AREA)
    return cv2.GaussianBlur(shrunk, (0, 0), sigma / shrink)


class SourceBrightening:
    """How much the source brightens (S' / S_warped - 1, low-passed by EXTERIOR_BLUR of its eye distance,
    shrunk_low_pass): taken once per frame, then read at the target's pixels (``on``) by the face's
    surroundings (exterior_luminance) and its low frequencies (low_frequencies) alike."""

    def __init__(self, geometry: FrameGeometry, source_y: np.ndarray, expressive_y: np.ndarray):
        sigma = EXTERIOR_BLUR * geometry.eye_distances[0]
        self.ratio = (shrunk_low_pass(expressive_y, sigma) + 1e-3) / (shrunk_low_pass(source_y, sigma) + 1e-3)
        self.geometry, self.source_shape = geometry, source_y.shape

    def on(self, rows: slice, cols: slice) -> np.ndarray:
        """The brightening on the target's crop (``rows``, ``cols``), at each pixel's source pixel."""
        hs, ws = self.source_shape
        # a small pixel (i, j) covers the source's [j, j + 1) * shrink: its centre at (j + 0.5) * shrink
        scale = [self.ratio.shape[1] / ws, self.ratio.shape[0] / hs]
        at = (self.geometry.target_to_source[rows, cols] + 0.5) * scale - 0.5
        return remap(self.ratio, at.astype(np.float32)) - 1.0


def exterior_luminance(
    geometry: FrameGeometry, target_y: np.ndarray, brightening: SourceBrightening
) -> np.ndarray:
    """The warped target's luminance ``target_y`` around the face (H_t, W_t), brightened as the source
    brightens there (``brightening``).

    VTC carries the source's transforms inside the face and holds its surroundings; held at the target's
    neutral values, they pin the face's low frequencies there, though the source's expression (or its
    photo's exposure) brightens or darkens its whole face: on the London Set's self-maps VTC then
    stayed 0.8 dB below ERI, whose ratios carry it (29.5 dB against 36.1 on one person, an error that
    a blur of 8 pixels keeps nearly whole), and 38.0 against 36.8 with this. So the surroundings take the
    source's ratio S' / S_warped (where its pixel lies), blurred by EXTERIOR_BLUR eye distances so that
    neither the landmark warp's misregistration nor a strand of hair is carried, in full up to
    FACE_MARGIN pixels from the face and fading to none over EXTERIOR_FADE of the target's eye distance
    beyond (no seam)."""
    import cv2

    # The change is read on the box where the fade reaches alone: beyond it the fade is 0 and a pixel
    # keeps target_y (times 1.0, exactly). (The distances are the whole frame's: OpenCV's, taken on the
    # box, differed from them in the last bit.)
    fading = EXTERIOR_FADE * geometry.eye_distances[1]
    rows, cols = crop_box(geometry.face, int(np.ceil(FACE_MARGIN + fading)) + 1)
    change = brightening.on(rows, cols)
    away = cv2.distanceTransform((~geometry.face).astype(np.uint8), cv2.DIST_L2, 5)[rows, cols]
    fade = np.clip(1.0 - (away - FACE_MARGIN) / fading, 0.0, 1.0)
    out = target_y.copy()
    out[rows, cols] = target_y[rows, cols] * (1.0 + change * fade)
    return out


# The face's own low frequencies follow the source's low-passed brightening as well: VTC fits
# differences of neighbouring pixels, and on a large photo small errors in them add up over hundreds of
# pixels into blotches of brightness, which ERI's per-pixel ratio does not have. Past this share of the
# target's eye distance, the solved face takes the low frequencies of the warped target times that
# brightening (SourceBrightening); its detail stays VTC's. bench_2d's London self-maps, VTC's face PSNR
# (dB) at 1350 x 1350, without and then with blurs of 0.15, 0.25 and 0.35: person 001 37.58 / 39.54,
# 39.87, 39.56 (ERI 40.69); 002 44.25 / 43.95, 45.92, 46.35; 009 45.96 / 43.55, 46.01, 46.18; 012
# 39.18 / 44.52, 43.64, 42.50 (a first trial, in colour after the hold: 0.12 and 0.5 below 0.25).
LOW_FREQUENCY_BLUR = 0.25


def low_frequencies(
    geometry: FrameGeometry, solved_y: np.ndarray, target_y: np.ndarray, brightening: SourceBrightening
) -> np.ndarray:
    """``solved_y`` (H_t, W_t) with its face's low frequencies, past LOW_FREQUENCY_BLUR of the target's eye
    distance, those of the warped target ``target_y`` brightened as the source brightens
    (``brightening``): a low-pass of their difference over the face alone (normalized, so the hull's
    edge does not darken it; shrunk_low_pass, brought back to the crop's size)."""
    import cv2

    sigma = LOW_FREQUENCY_BLUR * geometry.eye_distances[1]
    rows, cols = crop_box(geometry.face, int(np.ceil(3 * sigma)))
    face = geometry.face[rows, cols]
    guide = target_y[rows, cols] * (1.0 + brightening.on(rows, cols))
    difference = np.where(face, guide - solved_y[rows, cols], 0.0).astype(np.float32)
    h, w = face.shape

    def low_pass(image):
        return cv2.resize(shrunk_low_pass(image, sigma), (w, h), interpolation=cv2.INTER_LINEAR)

    weight = low_pass(face.astype(np.float32))
    correction = low_pass(difference) / np.maximum(weight, 1e-6)
    out = solved_y.copy()
    out[rows, cols] = np.where(face, solved_y[rows, cols] + correction, solved_y[rows, cols])
    return out


# What the source keeps still, the target keeps still (as 3D's stages.retarget.hold_still): where the
# source's luminance changes by less than STILL_CHANGE within HOLD_REACH eye distances of a pixel, the
# target takes its own warped luminance plus that change, fading to VTC's by STILL_FADE_CHANGE (0-1).
# bench_2d's rendered heads across people (384 px, a reach of 2 pixels), VTC's face PSNR (dB) against
# none, holding up to 1/255 fading by 4/255: jaw open 39.41 -> 39.67, smile 38.51 -> 38.83, smile open
# 35.67 -> 35.95; 2 and 8: 39.88, 39.22, 36.25; 4 and 16: 40.21, 39.69, 36.56 (the blink 35.85 -> 35.72,
# the rest 0.05-0.3 up). "Within" is a disk: the square around a pixel that the hold first looked at
# reached 1.4 times as far on its diagonals, and its corners left square patches in VTC's error at
# 1350 px. With the disk, the rendered heads' faces 0.00-0.09 dB up on five expressions, the blink's
# 0.01 down (jaw open 40.19 -> 40.25, look 41.40 -> 41.49); London self-maps 43.83 -> 44.26 dB at
# 311 px and 42.85 -> 43.20 at 1350 px, every person up (001 39.87 -> 40.20; a self-map gains more,
# since a held pixel is exact on one).
STILL_CHANGE = 4 / 255
STILL_FADE_CHANGE = 16 / 255
HOLD_REACH = 0.012


# The source pair's luminance is low-passed (a Gaussian of TRANSFORM_BLUR pixels) before its per-pixel
# transforms are taken. A transform is made of the tent's edge vectors, differences of neighbouring
# pixels, so a thin line that moves by a pixel (a lower lid on a jaw open) gives large ones, and where
# the target's warp puts that line a pixel off, VTC drew it beside the target's own: on bench_2d's
# rendered heads the eyes came out below the warp alone's on the jaw open (42.11 against 42.21 dB) and
# the brows (27.99 against 28.12), as ERI, which blurs its ratio by a pixel, did not. The price is the
# self-map's detail, which no other person's face has. Measured (bench_2d, sigma 0 / 0.45 / 0.5 / 0.6 /
# 1.0 px): eyes on the jaw open 42.11 / 42.34 / 42.39 / 42.42 / 42.41, on the brows 27.99 / 28.14 /
# 28.18 / 28.24 / 28.36; the face on the look 40.67 / 41.31 / 41.36 / 41.44 / 40.91, on the smile with
# the mouth open 36.56 / 36.52 / 36.49 / 36.44 / 36.06; London self-maps at 1350 px 41.2 / 40.6 / 40.1
# / 39.4 / - (ERI 40.0), at 311 px 44.8 / 43.3 / 42.3 / 40.9 / - (ERI 39.1). The hold (below) and the
# check that takes the solve apart (vtc_appearance's source_margin) read the sharp luminance.
TRANSFORM_BLUR = 0.5


def hold_still(solved_y: np.ndarray, geometry: FrameGeometry, target_y: np.ndarray, source_y: np.ndarray,
               expressive_y: np.ndarray) -> np.ndarray:  # fmt: skip
    """VTC's luminance ``solved_y`` (H_t, W_t) with the face's pixels whose source pixel keeps still held
    at the warped target's ``target_y`` plus the source's change (S' - S_warped) there.

    Why: VTC fits every pixel's transform in the least-squares sense, so the residual of what changes
    spreads into what does not: on a jaw open, the eyes of the rendered heads came out at 40.97 dB where
    the warp alone gives 42.21. Where the source changes nothing, the answer is the target's own
    appearance, as ERI's ratio of 1 gives it; and a self-map stays exact (the target's pixel plus the
    source's change is the source's expressive pixel)."""
    import cv2

    change = (expressive_y - source_y).astype(np.float32)
    reach = max(1, round(HOLD_REACH * geometry.eye_distances[0]))
    across = np.arange(-reach, reach + 1)
    within = (across[:, None] ** 2 + across[None, :] ** 2 <= reach**2).astype(np.uint8)
    near = cv2.dilate(np.abs(change), within)  # the largest change within the reach
    hold = np.clip((STILL_FADE_CHANGE - near) / (STILL_FADE_CHANGE - STILL_CHANGE), 0.0, 1.0)
    # read on the face's box alone: the rest keeps solved_y (each pixel's interpolation is its own)
    rows, cols = crop_box(geometry.face, 0)
    where = geometry.target_to_source[rows, cols].astype(np.float32)
    hold, change = remap(hold, where), remap(change, where)
    solved = solved_y[rows, cols]
    out = solved_y.copy()
    out[rows, cols] = np.where(
        geometry.face[rows, cols], solved + hold * (target_y[rows, cols] + change - solved), solved
    )
    return out


# Frames of one capture are solved on one system's pattern while the union of their solved regions
# stays within SHARED_GROWTH of the smallest (shared_systems): the factorization's analysis of the
# pattern (0.13-0.25 s of a fresh 0.39-0.51 s factorization of a 720p face's 62.5k unknowns) is then
# made once, but every pixel of the union is an unknown of each frame's system, so a union much larger
# than a frame's region would cost its numeric factorization more than the analysis saves. On
# bench_video's 720p video each 25-frame job made one or two groups, their unions 3-5 % larger than
# their frames' regions; 300 frames through the workflow took 308.3 -> 258.4 s cold (docs/method.md).
SHARED_GROWTH = 0.1


@dataclass
class SharedSystem:
    """The pattern of the appearance systems of consecutive frames: the target pixels their solves
    cover, the unknowns (the union of the frames' solved regions), and the factorization that keeps
    its analysis of that pattern."""

    rows: slice
    cols: slice
    unknowns: np.ndarray  # (rows, cols) bool
    factor: RepeatedFactor
    grid: Mesh  # the pixel grid of (rows, cols), and its tents
    tents: Tents


def shared_systems(regions: list[np.ndarray]) -> list[SharedSystem | None]:
    """Per frame, given each frame's solved region (H_t, W_t), the SharedSystem it solves on: consecutive
    frames share one while the union of their regions has at most SHARED_GROWTH more pixels than the
    smallest of them. A frame alone shares none (None)."""
    groups: list[tuple[list[int], np.ndarray]] = []
    smallest = 0
    for k, region in enumerate(regions):
        size = int(region.sum())
        if groups:
            grown = groups[-1][1] | region
            if grown.sum() <= (1 + SHARED_GROWTH) * min(smallest, size):
                groups[-1][0].append(k)
                groups[-1] = (groups[-1][0], grown)
                smallest = min(smallest, size)
                continue
        groups.append(([k], region))
        smallest = size
    shared: list[SharedSystem | None] = []
    for members, union in groups:
        if len(members) == 1:
            shared.append(None)
            continue
        rows, cols = crop_box(union, FACE_MARGIN)
        grid = grid_mesh(rows.stop - rows.start, cols.stop - cols.start)
        system = SharedSystem(rows, cols, union[rows, cols], RepeatedFactor(), grid, Tents.of(grid))
        shared += [system] * len(members)
    return shared


def vtc_appearance(
    geometry: FrameGeometry,
    exterior: np.ndarray | None = None,
    source_margin: bool = False,
    shared: SharedSystem | None = None,
) -> np.ndarray:
    """Step 5: the warped target's luminance solved with the source's per-pixel VTC transforms.

    The pixels outside the face take the luminance of ``exterior`` (default:
    the warped target brightened as the source brightens around its face,
    :func:`exterior_luminance`), and the margin between the landmarks' hull
    and that boundary takes the identity transform unless ``source_margin``
    (then every pixel takes the source's, and they are taken from the sharp
    luminance, without TRANSFORM_BLUR). Both options exist to take the
    robustness check apart (``benchmarks/bench_2d.py``): with the source's
    paper transforms everywhere and the expressive photo's own exterior, a
    self-map reproduces that photo. ``shared``: the system pattern this frame
    shares with others (:func:`shared_systems`); the same result.
    """
    import cv2

    source_y = rgb_to_yuv(geometry.source_warped)[..., 0]
    expressive_y = rgb_to_yuv(geometry.source_expressive)[..., 0]
    blur = 0.0 if source_margin else TRANSFORM_BLUR
    smooth_source_y, smooth_expressive_y = (
        cv2.GaussianBlur(y, (0, 0), blur) if blur else y for y in (source_y, expressive_y)
    )
    t_rows, t_cols = (shared.rows, shared.cols) if shared else crop_box(geometry.face, FACE_MARGIN)
    # (the target pixels the solve covers:
    # every tent touching a solved pixel counts, so "everywhere" is that whole crop)
    transformed = geometry.features
    if source_margin:
        transformed = np.zeros_like(geometry.face)
        transformed[t_rows, t_cols] = True
    # per-pixel source transforms, on a crop around the pixels the transformed ones will read
    where = geometry.target_to_source[transformed]
    hs, ws = source_y.shape
    read = np.zeros((hs, ws), bool)
    read[np.clip(where[:, 1].astype(int), 0, hs - 1), np.clip(where[:, 0].astype(int), 0, ws - 1)] = True
    rows, cols = crop_box(read, 3)
    grid = grid_mesh(rows.stop - rows.start, cols.stop - cols.start)
    source = SourceNeutral(Tents.of(grid), height_field(grid, smooth_source_y[rows, cols]))
    transforms = source.transforms(height_field(grid, smooth_expressive_y[rows, cols]))
    transforms = transforms.reshape(rows.stop - rows.start, cols.stop - cols.start, 9).astype(np.float32)
    # the target: its face pixels (on a crop) take the transform of their source pixel
    target_yuv = rgb_to_yuv(geometry.target_warped)
    face = geometry.face[t_rows, t_cols]
    lookup = geometry.target_to_source[t_rows, t_cols] - [cols.start, rows.start]
    sampled = remap(transforms, lookup.astype(np.float32)).reshape(-1, 3, 3).astype(np.float64)
    sampled[~transformed[t_rows, t_cols].ravel()] = np.eye(3)
    target_grid = shared.grid if shared else grid_mesh(*face.shape)
    heights = height_field(target_grid, target_yuv[t_rows, t_cols, 0])
    if exterior is None:
        brightening = SourceBrightening(geometry, source_y, expressive_y)
        outside = exterior_luminance(geometry, target_yuv[..., 0], brightening)
    else:
        brightening, outside = None, rgb_to_yuv(exterior)[..., 0]
    boundary = height_field(target_grid, outside[t_rows, t_cols])
    # each frame warps the target anew: its system is factored for this one solve, of the height alone
    sharing = {}
    if shared:
        sharing = {"tents": shared.tents, "unknowns": shared.unknowns.ravel(), "repeated": shared.factor}
    solver = VTCSolver(target_grid.with_vertices(heights), fixed=~face.ravel(), solves=1, **sharing)
    solved = solver.solve(sampled, fixed_positions=boundary[~face.ravel()], coordinates=(2,))
    out = target_yuv.copy()
    out[..., 0] = np.where(geometry.face, out[..., 0], outside)
    out[t_rows, t_cols, 0] = solved[:, 0].reshape(face.shape) / HEIGHT_SCALE
    if brightening is not None and not source_margin:  # (the check that takes the solve apart stays exact)
        out[..., 0] = low_frequencies(geometry, out[..., 0], target_yuv[..., 0], brightening)
    out[..., 0] = hold_still(out[..., 0], geometry, target_yuv[..., 0], source_y, expressive_y)
    return yuv_to_rgb(out)


def eri_appearance(geometry: FrameGeometry, blur: float = 1.0) -> np.ndarray:
    """Expression ratio image: the target times the source's S' / S_warped ratio, per channel."""
    import cv2

    ratio = (geometry.source_expressive + 1e-3) / (geometry.source_warped + 1e-3)
    if blur:
        ratio = cv2.GaussianBlur(ratio, (0, 0), blur)
    read = remap(ratio.astype(np.float32), geometry.target_to_source)
    out = geometry.target_warped.copy()
    out[geometry.face] = np.clip(geometry.target_warped[geometry.face] * read[geometry.face], 0, None)
    return out


def analogy(geometry: FrameGeometry, method: str, shared: SharedSystem | None = None) -> np.ndarray:
    """One frame's result: the appearance step of ``method`` (``vtc`` or ``eri``), then the openings."""
    appearance = vtc_appearance(geometry, shared=shared) if method == "vtc" else eri_appearance(geometry)
    return fill_openings(appearance, geometry)


# -- command line ----------------------------------------------------------------------------------


# A result frame is a PNG of zlib's level 3: on a 720p frame 0.036 s and 373 KB, against 0.088 s and 337 KB
# at OpenImageIO's default (6), the same pixels (best of 5 writes, one core; levels 1, 2, 4 and 5 took
# 0.043, 0.045, 0.045 and 0.065 s). A video's 300 frames are then 11 % larger, and take 15 job-seconds less.
RESULT_PNG_COMPRESSION = 3

# The warped pictures of --intermediates are PNGs of zlib's fastest level: on a 720p frame 0.041 s each
# and 505 KB, against 0.093 s and 442 KB at the default level (6; core.image_io's row filter either way);
# two of them a frame had cost a video more than its factorizations did.
# The workflow leaves them out with its pictures (config `pictures: false`, --no-warped-pictures): they
# are pictures to look at, as the 3D pictures are, and bench_video's video made 600 of them, 264 MB.
INTERMEDIATE_PNG_COMPRESSION = 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.analogy2d", description=__doc__.split("\n")[0])
    parser.add_argument("--source-neutral", required=True, type=Path)
    parser.add_argument("--source-frames", required=True, nargs="+", type=Path)
    parser.add_argument("--target-neutral", required=True, type=Path)
    parser.add_argument("--out-dir", required=True, type=Path)
    parser.add_argument("--method", choices=["vtc", "eri"], default="vtc")
    parser.add_argument("--suffix", default=".png", help="output format; the bit depth follows the target")
    parser.add_argument(
        "--intermediates",
        type=Path,
        help="also write the landmarks used (the landmarks.json schema: correct them and put them beside the "
        "photos to override) and, per frame, the warped target and the source warped to the expression",
    )
    parser.add_argument(
        "--no-warped-pictures",
        action="store_true",
        help="with --intermediates, write the landmarks alone (and remove these frames' warped pictures "
        "of an earlier run): the workflow's `pictures: false`",
    )
    parser.add_argument("--target-landmarks-out", type=Path, help="also write the target's landmarks used")

    def work(args: argparse.Namespace) -> None:
        source, _ = read_image(args.source_neutral)
        target, target_info = read_image(args.target_neutral)
        source_landmarks = landmarks_2d(args.source_neutral, source)
        target_landmarks = landmarks_2d(args.target_neutral, target)
        frames = []
        for path in args.source_frames:
            image, _ = read_image(path)
            frames.append((path, image, landmarks_2d(path, image)))
        info = ImageInfo(target_info.format, target_info.channels, target_info.alpha)
        if args.target_landmarks_out:
            write_landmarks(target_landmarks, args.target_landmarks_out)
        keep = args.intermediates
        if keep:
            write_landmarks(source_landmarks, keep / "landmarks" / "source.json")
            write_landmarks(target_landmarks, keep / "landmarks" / "target.json")
        regions = [
            solved_region(feature_motion(source_landmarks, landmarks, target_landmarks), target.shape[:2])
            for _, _, landmarks in frames
        ]
        for (path, image, landmarks), shared in zip(frames, shared_systems(regions), strict=True):
            geometry = frame_geometry(source, source_landmarks, image, landmarks, target, target_landmarks)
            result = analogy(geometry, args.method, shared)
            write_image(
                args.out_dir / f"{path.stem}{args.suffix}",
                result,
                info,
                png_compression=RESULT_PNG_COMPRESSION,
            )
            if keep:
                write_landmarks(landmarks, keep / "landmarks" / f"{path.stem}.json")
                for name, image in (("target", geometry.target_warped), ("source", geometry.source_warped)):
                    warped = keep / f"{path.stem}_{name}_warped.png"
                    if args.no_warped_pictures:
                        warped.unlink(missing_ok=True)  # not left to be taken for this run's
                    else:
                        write_image(warped, image, png_compression=INTERMEDIATE_PNG_COMPRESSION)
        print(f"{args.method}: {len(frames)} frames to {args.out_dir}", file=sys.stderr)

    return run_stage(parser, argv, work, errors=(ImageError, LandmarkError, ValueError))


if __name__ == "__main__":
    exit_now(main())
