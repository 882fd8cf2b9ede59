"""MediaPipe FaceMesh's 468 points, and the 68 iBUG points (plus forehead and cheeks) taken from them.

Shared by the 3D detection (a front render of the mesh, stages/landmarks3d.py)
and the 2D one (the photo itself, core/photo_landmarks.py). The two models
(Apache-2.0) ship in ``stages/core/facemesh_models/`` and run through LiteRT
(``ai-edge-litert``); what MediaPipe's face-mesh graph does around them is
here, after its graph files:

1. BlazeFace (short range) on the picture letterboxed to 128 x 128: 896 SSD
   anchors, each a box and six keypoints; the best-scoring face, its
   overlapping detections averaged by score (MediaPipe's weighted NMS).
2. The landmark crop: centred on that box, square, 1.5 times its longer side,
   turned so that the eyes (keypoints 0 and 1) lie level.
3. FaceMesh on the 192 x 192 crop; its points go back through the crop's
   affine map. (A second pass on the crop that MediaPipe's video tracking takes
   from the points themselves was measured worse on ICT FaceKit: 4.63 mm mean
   against 4.22, benchmarks/bench_landmarks.py; still pictures need none.)
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np

from stages.core.landmarks import LandmarkError, Landmarks

MODELS = Path(__file__).resolve().parent / "facemesh_models"
DETECTOR_SIZE = 128
MESH_SIZE = 192
MIN_FACE_SCORE = 0.5  # BlazeFace's and FaceMesh's own thresholds in MediaPipe's graphs
OVERLAP = 0.3  # detections overlapping the best by this intersection over union are merged with it
CROP_SCALE = 1.5
IRIS_SIZE = 64  # the iris model's crop
IRIS_CROP_SCALE = 2.3  # its crop's side over the eye's corner distance (MediaPipe's iris graph)
# Each eye's corners among the 468, image left to right: the subject's right eye (outer, inner), then the
# left eye (inner, outer)
EYE_CORNERS = {"iris_right": (33, 133), "iris_left": (362, 263)}

# The FaceMesh point taken for each iBUG point: for each of the 68, the one of
# the 468 nearest on average to ICT FaceKit's own landmark vertices on five
# identities (renders lifted to 3D), starting from the published
# correspondence (Peizhi Yan, Mediapipe_2_Dlib_Landmarks). Held out on five
# other identities: 4.6 mm mean error against that table's 6.7 mm
# (benchmarks/bench_landmarks.py). 62 takes 13, not 14 as 66 does: on a
# closed mouth both fit 14, and two landmarks must not coincide.
FACEMESH_TO_IBUG68 = [
    162, 227, 137, 215, 138, 150, 149, 171, 175, 396, 395, 379, 367, 435, 366, 447, 389,  # jaw line
    70, 63, 105, 66, 107, 336, 296, 334, 293, 300,  # eyebrows
    168, 197, 195, 4, 240, 97, 2, 326, 460,  # nose
    33, 160, 158, 155, 153, 144, 382, 385, 387, 263, 373, 380,  # eyes
    61, 39, 37, 0, 267, 269, 375, 405, 314, 17, 181, 91,  # outer lips
    76, 81, 13, 311, 307, 402, 14, 178,  # inner lips
]  # fmt: skip


FACEMESH_FOREHEAD = 151


FACEMESH_CHEEKS = (50, 280)


@cache
def _interpreter(name: str):
    from ai_edge_litert.interpreter import Interpreter

    interpreter = Interpreter(model_path=str(MODELS / name))
    interpreter.allocate_tensors()
    return interpreter


def _run(name: str, tensor: np.ndarray) -> list[np.ndarray]:
    """The model's outputs, in the order of its output details, for one input (H, W, 3) float32."""
    interpreter = _interpreter(name)
    interpreter.set_tensor(interpreter.get_input_details()[0]["index"], tensor[None].astype(np.float32))
    interpreter.invoke()
    return [interpreter.get_tensor(d["index"])[0] for d in interpreter.get_output_details()]


@cache
def anchors() -> np.ndarray:
    """BlazeFace's 896 anchor centres (x, y) in [0, 1]: MediaPipe's SsdAnchorsCalculator with the short
    range model's options (strides 8, 16, 16, 16; two anchors per layer; fixed size 1)."""
    centres = []
    for stride, per_cell in ((8, 2), (16, 6)):
        cells = DETECTOR_SIZE // stride
        y, x = np.meshgrid((np.arange(cells) + 0.5) / cells, (np.arange(cells) + 0.5) / cells, indexing="ij")
        centres.append(np.repeat(np.stack([x.ravel(), y.ravel()], 1), per_cell, axis=0))
    return np.concatenate(centres)


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Intersection over union of one box (x0, y0, x1, y1) with each of ``boxes``."""
    low, high = np.maximum(box[:2], boxes[:, :2]), np.minimum(box[2:], boxes[:, 2:])
    inter = np.prod(np.clip(high - low, 0, None), axis=1)
    area = np.prod(box[2:] - box[:2]) + np.prod(boxes[:, 2:] - boxes[:, :2], axis=1)
    return inter / np.maximum(area - inter, 1e-12)


def detect_face(image: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The most likely face: its box (x0, y0, x1, y1) and six keypoints (6, 2), in pixels; None: no face."""
    import cv2

    height, width = image.shape[:2]
    side = max(height, width)  # letterbox: the picture centred in a square, zeros around it
    pad_x, pad_y = (side - width) / 2, (side - height) / 2
    square = cv2.copyMakeBorder(image, int(pad_y), side - height - int(pad_y), int(pad_x),
                                side - width - int(pad_x), cv2.BORDER_CONSTANT, value=0)  # fmt: skip
    tensor = cv2.resize(square, (DETECTOR_SIZE, DETECTOR_SIZE), interpolation=cv2.INTER_AREA)
    regressors, scores = _run("face_detection_short_range.tflite", tensor.astype(np.float32) / 127.5 - 1.0)
    score = 1 / (1 + np.exp(-np.clip(scores[:, 0].astype(np.float64), -100, 100)))
    found = np.flatnonzero(score >= MIN_FACE_SCORE)
    if len(found) == 0:
        return None
    raw = regressors[found] / DETECTOR_SIZE
    centre = anchors()[found] + raw[:, :2]
    half = raw[:, 2:4] / 2
    boxes = np.concatenate([centre - half, centre + half], axis=1)
    keypoints = anchors()[found][:, None] + raw[:, 4:16].reshape(-1, 6, 2)
    best = int(np.argmax(score[found]))
    merged = _iou(boxes[best], boxes) >= OVERLAP
    weight = score[found][merged] / score[found][merged].sum()
    box = weight @ boxes[merged]
    keypoints = np.einsum("n,nkd->kd", weight, keypoints[merged])
    unpad = np.array([pad_x, pad_y])  # back from the letterboxed square to the picture's pixels
    return (box.reshape(2, 2) * side - unpad).ravel(), keypoints * side - unpad


def crop_frame(
    centre: np.ndarray, size: float, level_from: np.ndarray, level_to: np.ndarray, pixels: int = MESH_SIZE
):
    """The (2, 3) affine map from a crop's ``pixels`` x ``pixels`` to the picture's: a square of ``size``
    pixels about ``centre``, turned so that the direction ``level_from -> level_to`` is the crop's x axis."""
    across = level_to - level_from
    across = across / max(float(np.linalg.norm(across)), 1e-12)
    down = np.array([-across[1], across[0]])
    scale = size / pixels
    linear = np.stack([across, down], axis=1) * scale
    return np.column_stack([linear, centre - linear @ np.full(2, pixels / 2)])


def mesh_in_crop(image: np.ndarray, to_picture: np.ndarray) -> tuple[np.ndarray, float]:
    """FaceMesh's 468 points (468, 2) in the picture's pixels from the crop ``to_picture``, and its face
    score."""
    import cv2

    crop = cv2.warpAffine(image, cv2.invertAffineTransform(to_picture), (MESH_SIZE, MESH_SIZE),
                          flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)  # fmt: skip
    points, flag = _run("face_landmark.tflite", crop.astype(np.float32) / 255.0)
    points = points.reshape(468, 3)[:, :2]
    score = float(1 / (1 + np.exp(-np.clip(float(flag.ravel()[0]), -100, 100))))
    return points @ to_picture[:, :2].T + to_picture[:, 2], score


def iris_centres(image: np.ndarray, points: np.ndarray) -> dict[str, np.ndarray]:
    """Each iris' centre in the picture's pixels, by MediaPipe's iris model on a crop about the eye's
    corners (``points``: FaceMesh's 468 in pixels). The model was trained on one eye side: each eye's
    centre is the mean of the crop read as it is and mirrored, which on rendered ICT heads with a known
    answer came within 2 pixels of 384 either way (``benchmarks/rendered_heads.py``)."""
    import cv2

    centres = {}
    for name, (outer, inner) in EYE_CORNERS.items():
        a, b = points[outer], points[inner]
        size = IRIS_CROP_SCALE * float(np.linalg.norm(b - a))
        to_picture = crop_frame((a + b) / 2, size, a, b, IRIS_SIZE)
        crop = cv2.warpAffine(image, cv2.invertAffineTransform(to_picture), (IRIS_SIZE, IRIS_SIZE),
                              flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)  # fmt: skip
        found = []
        for mirrored in (False, True):
            tensor = np.ascontiguousarray(crop[:, ::-1] if mirrored else crop).astype(np.float32) / 255.0
            centre = _run("iris_landmark.tflite", tensor)[1].reshape(5, 3)[0, :2].astype(np.float64)
            found.append([IRIS_SIZE - centre[0], centre[1]] if mirrored else centre)
        centres[name] = to_picture[:, :2] @ np.mean(found, axis=0) + to_picture[:, 2]
    return centres


def facemesh_points(image: np.ndarray) -> np.ndarray | None:
    """FaceMesh's 468 points on an RGB uint8 picture, (468, 2) in [0, 1] (x right, y down); None: no face."""
    try:
        _interpreter("face_landmark.tflite")
    except ImportError:
        raise LandmarkError(
            "automatic landmark detection needs LiteRT: pip install ai-edge-litert (pip install -e . brings "
            "it), or write a landmarks.json"
        ) from None
    image = np.ascontiguousarray(image[..., :3])
    face = detect_face(image)
    if face is None:
        return None
    box, keypoints = face
    size = CROP_SCALE * float(max(box[2] - box[0], box[3] - box[1]))
    points, score = mesh_in_crop(image, crop_frame((box[:2] + box[2:]) / 2, size, keypoints[0], keypoints[1]))
    if score < MIN_FACE_SCORE:
        return None
    height, width = image.shape[:2]
    return points / [width, height]


def facemesh_landmarks(pixels: np.ndarray, points: np.ndarray, irises: dict | None = None) -> Landmarks:
    """The iBUG 68 and the extras out of FaceMesh's 468 (``points``: their positions, 2D or 3D), with
    ``irises`` (iris_centres) the iris centres too."""
    cheeks = sorted(FACEMESH_CHEEKS, key=lambda i: pixels[i, 0])  # image left is the subject's right
    extra = {
        "forehead": points[FACEMESH_FOREHEAD],
        "cheek_right": points[cheeks[0]],
        "cheek_left": points[cheeks[1]],
    }
    return Landmarks(points[FACEMESH_TO_IBUG68], extra | dict(irises or {}))
